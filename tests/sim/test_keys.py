"""Every scenario key does what it says (issue 16.3): a key that changes nothing is a defect.

The keys are generated from the scenario's field specs (sim.scenario.fields): every key of
[control] (with [control.masking]), [run], [radar.processing] and [adversary]. Each is
changed in turn to another valid value (the next choice, the negated bool, a positive
scale doubled or halved, another number moved by a tenth of its range, a shorter array; the
first candidate the loader accepts) and the effect
is looked for where the key acts:

* ``ENGINE`` keys: the exploration's epoch records of a short engine run (states, actions,
  measured SINRs, costs, every dwell's SINRs and detections);
* ``ANALYSIS`` keys: :func:`sim.analysis.plans.analyse_exploration` (what ``mfrsim run``
  calls) on the baseline's cached exploration: the empirical MDP and both plans;
* ``OUTPUT`` keys: the files of a whole micro ``run_scenario`` (summary.json, run.mcap,
  PNGs).

A key that acts elsewhere or only labels is listed in ``ELSEWHERE`` with its reason; a key
in no list fails the test (declare where a new key acts). ``CONTEXT`` gives the settings a
key needs to act (e.g. ``masking.n_starts`` with ``solver = multistart``), applied to the
baseline and the change alike. ``AWAITING_ENGINE``: keys that do not reach the engine
yet (issue 16.2); their tests are strict xfails and fail loudly once they take effect: then
delete them from the set.
"""

from __future__ import annotations

import dataclasses
import functools
import typing

import numpy as np
import pytest

from sim import load_scenario
from sim.analysis.explore import Transitions, explore
from sim.analysis.plans import analyse_exploration
from sim.analysis.run import run_scenario
from sim.engine import Engine
from sim.scenario.fields import SPEC_KEY, ConfigError, hints, is_spec_class, split_optional
from sim.scenario.scenario import Scenario

SCENARIO = "scenarios/test-small.toml"
#: the micro scenario: 3 SINR bins, few epochs (every pair visited >= run.min_pair_visits times)
MICRO = [
    "control.n_states=3",
    "run.exploration_epochs=36",
    "run.closed_loop_epochs=8",
    "run.min_pair_visits=2",
]
#: the engine keys' exploration is shorter still (the least that n_states = 4 allows)
ENGINE_MICRO = ["run.exploration_epochs=16"]
SECTIONS = ("control", "run", "radar.processing", "adversary")

ENGINE = {
    "control.n_states",
    "control.sinr_min_db",
    "control.sinr_max_db",
    "control.no_detection_sinr_db",
    "control.actions",
    "radar.processing.adaptive",
    "radar.processing.detector",
    "radar.processing.pfa",
    "radar.processing.training_cells",
    "radar.processing.guard_cells",
    "radar.processing.n_range_bins",
    "radar.processing.rank",
    "radar.processing.fixed_rank",
    "radar.processing.diagonal_loading",
    "run.seed",
    "run.epoch_s",
    "run.exploration_epochs",
    "run.exploration",
    "run.fidelity",
    "run.background_search",
    "run.track_maintenance",
    "run.state_task",
}
ANALYSIS = {
    "control.chi_db",
    "control.dirichlet_prior_mode",
    "control.dirichlet_prior",
    "control.fisher_form",
    "control.masking.problem",
    "control.masking.budget",
    "control.masking.solver",
    "control.masking.n_starts",
    "control.masking.gamma1",
    "control.masking.gamma2",
    "control.masking.pi_min",
    "run.min_pair_visits",
    "control.state.select",
    "control.state.features",
}
OUTPUT = {
    "run.closed_loop_epochs",
    "run.log",
    "run.plots",
    "run.log_topics",
    "run.log_chunk_size_bytes",
    "run.log_flush_every_epochs",
    "run.log_compression",
}
#: [adversary.receiver] keys: they act on the listening adversary (its intercepts of a
#: cached exploration, its training), checked by test_receiver_key_changes_the_listener
LISTENER = {
    "adversary.receiver.host",
    "adversary.receiver.host_target",
    "adversary.receiver.position_m",
    "adversary.receiver.sensitivity_dbm",
    "adversary.receiver.bandwidth_hz",
    "adversary.receiver.noise_figure_db",
    "adversary.receiver.antenna_gain_db",
    "adversary.receiver.losses_db",
    "adversary.receiver.rise_time_s",
    "adversary.receiver.df_beamwidth_deg",
    "adversary.receiver.training_epochs",
    "adversary.receiver.range_classes_km",
}
ELSEWHERE = {
    "adversary.receiver.enabled": "adds the listening adversary to mfrsim run "
    "(tests/sim/test_intercept_run.py: summary block, topics, byte-identical when off)",
    "control.model": "selects the command: 'paper' is refused by mfrsim run and read by "
    "mfrsim plan / mask (tests/sim/test_plan_command.py)",
    "control.cost": "one choice ('paper', eq:Cost): names the cost for the reader",
    "control.sinr_point": "the bin SINR of the study's paper-model fit (sim/study/points.py); "
    "mfrsim run's cost is C_rho of each epoch's measured SINR, not of a bin's",
    "control.paper": "the paper model's constants, read by mfrsim plan / mask / study",
    "run.output_dir": "the default --out of the mfrsim run command (sim/cli/run.py)",
    "adversary.sinr_noise_db": "read by mfrsim replay (the adversary's view of a logged run)",
    "adversary.action_confusion": "read by mfrsim replay",
    "adversary.estimator": "read by mfrsim replay",
    "adversary.dirichlet_prior": "read by mfrsim replay (estimator = 'bayes')",
    "adversary.sample_sizes": "read by mfrsim replay (error-vs-N curves)",
    "adversary.n_trials": "read by mfrsim replay (error-vs-N curves)",
}
#: settings a key needs to act (applied to its baseline and its change)
CONTEXT = {
    "control.masking.n_starts": ["control.masking.solver=multistart"],
    "control.masking.gamma1": ["control.masking.problem=state_action_cost"],
    "control.masking.gamma2": ["control.masking.problem=state_action_cost"],
    "control.masking.pi_min": ["control.fisher_form=structured_mu"],
    "control.dirichlet_prior": ["control.dirichlet_prior_mode=fixed"],
    "control.state.select": ['control.state.features=["previous_mode"]'],
    "radar.processing.fixed_rank": ["radar.processing.rank=fixed", "radar.processing.fixed_rank=2"],
    "radar.processing.diagonal_loading": [
        "radar.processing.adaptive=loaded_smi",
        "radar.processing.diagonal_loading=1.0",
    ],
}
_RX = ["adversary.receiver.enabled=true", "adversary.receiver.training_epochs=8"]
CONTEXT.update({k: list(_RX) for k in LISTENER})
CONTEXT["adversary.receiver.host_target"] = [*_RX, 'adversary.receiver.host="target"']
#: candidate values where the generic rule cannot make one
CANDIDATES = {
    "run.log_topics": [["/control/epoch", "/control/mdp", "/control/plan", "/run/summary"]],
    "control.masking.n_starts": [3],
    "control.masking.pi_min": [0.01],
    # 3 changes nothing here (bin 2 has 2 visits: merged either way); 4 merges bin 0 too
    "run.min_pair_visits": [4],
    "control.state.features": [["previous_mode"]],
}
#: keys that do not reach the fast fidelity's engine yet (issue 16.2): strict xfail, so the
#: test fails loudly once they take effect (then delete them here). Every dwell's range
#: window sets its false-alarm cells, so the full CPI's B (n_range_bins) is read only for a
#: dwell without one, and the guard cells around the cell under test are not modelled by
#: the fast fidelity's statistical shortcut. (The detector, the adaptive processor, its
#: rank and the diagonal loading were here until branch `engine` was merged: they act now.)
AWAITING_ENGINE = {
    "radar.processing.guard_cells",
    "radar.processing.n_range_bins",
}


def _leaves(cls: type, prefix: str) -> list[tuple[str, typing.Any, typing.Any]]:
    """(dotted key, type, FieldSpec) of every spec'd key of ``cls`` (nested tables walked)."""
    out = []
    th = hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        tp, _ = split_optional(th[f.name])
        if is_spec_class(tp) and f.name != "paper":
            out += _leaves(tp, key)
        elif f.metadata.get(SPEC_KEY) is not None:
            out.append((key, th[f.name], f.metadata[SPEC_KEY]))
    return out


def _section_class(path: str) -> type:
    cls = Scenario
    for name in path.split("."):
        cls = hints(cls)[name]
    return cls


KEYS = [leaf for sec in SECTIONS for leaf in _leaves(_section_class(sec), sec)]


def _value(scn, key: str):
    obj = scn
    for name in key.split("."):
        obj = getattr(obj, name)
    return obj


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def _candidates(key: str, tp, fs, current) -> list:
    """Other valid-looking values of ``key`` from its spec, nearest first."""
    if key in CANDIDATES:
        return CANDIDATES[key]
    base, _ = split_optional(tp)
    if fs.choices is not None and typing.get_origin(base) is not tuple:
        return [c for c in fs.choices if c != current]
    if base is bool:
        return [not current]
    if typing.get_origin(base) is tuple:
        cur = list(current)
        return [cur[:-1], cur[1:], cur[::-1]] if len(cur) > 1 else []
    lo = fs.ge if fs.ge is not None else fs.gt
    hi = fs.le if fs.le is not None else fs.lt
    if base is int:
        vals = [current + 1, current - 1, 2 * current]
    elif lo is not None and lo >= 0 and current > 0:  # a positive scale: a factor of two
        vals = [2 * current, current / 2]
    else:  # a tenth of the allowed span (a change that matters)
        step = (hi - lo) / 10 if lo is not None and hi is not None else max(1.0, abs(current))
        vals = [current + step, current - step]
    return [v for v in vals if (lo is None or v > lo or v == fs.ge) and (hi is None or v < hi)]


def _changed(key: str, tp, fs, extra: tuple[str, ...] = ()):
    """(baseline overrides, the change ``key=value``, the new value) for ``key``."""
    base = MICRO + list(extra) + CONTEXT.get(key, [])
    current = _value(load_scenario(SCENARIO, overrides=base), key)
    for v in _candidates(key, tp, fs, current):
        change = f"{key}={_toml(v)}"
        try:
            load_scenario(SCENARIO, overrides=[*base, change])
        except ConfigError:
            continue
        return base, change, v
    pytest.fail(f"{key}: no other valid value found from its spec (current {current!r})")


@functools.cache
def _engine_fingerprint(overrides: tuple[str, ...]) -> list:
    scn = load_scenario(SCENARIO, overrides=overrides)
    recs = []
    explore(Engine(scn, observers=(recs.append,)))  # warm-up and exploration
    return [
        (
            r.state_bin,
            r.action,
            r.sinr_db,
            r.resource_cost,
            r.next_bin,
            len(r.result.detections),
            tuple((d.sinr_db, d.detected, d.n_false_alarms) for d in r.result.dwells),
        )
        for r in recs
    ]


_ANALYSES: dict[tuple[str, ...], str] = {}


def _analysis(overrides: tuple[str, ...], tr: Transitions) -> str:
    if overrides in _ANALYSES:
        return _ANALYSES[overrides]
    scn = load_scenario(SCENARIO, overrides=overrides)
    a = analyse_exploration(
        tr,
        scn.control,
        scn.seed,
        level=0.99,
        min_pair_visits=scn.run.min_pair_visits,
        prior_sweep=False,
    )
    parts = [a.emp.to_dict(), a.masking.resolved(), a.state and a.state.to_dict()]
    for p in a.plans.values():
        parts += [p.policy.round(12).tolist(), p.pi.round(12).tolist(), p.info]
    _ANALYSES[overrides] = repr(parts)
    return _ANALYSES[overrides]


@pytest.fixture(scope="module")
def exploration():
    scn = load_scenario(SCENARIO, overrides=MICRO)
    eng = Engine(scn)
    return Transitions.from_records(explore(eng))


def _outputs(overrides, out) -> dict[str, bytes]:
    scn = load_scenario(SCENARIO, overrides=overrides)
    run_scenario(scn, out, n_draws=5)
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@pytest.fixture(scope="module")
def baseline_outputs(tmp_path_factory):
    return _outputs(MICRO, tmp_path_factory.mktemp("baseline"))


def test_every_key_of_the_sections_is_declared():
    keys = {k for k, _, _ in KEYS}
    declared = ENGINE | ANALYSIS | OUTPUT | LISTENER | set(ELSEWHERE)
    assert keys - declared == set(), "declare where these keys act"
    assert declared - keys - {"control.paper"} == set(), "stale declarations"
    assert not (ENGINE & ANALYSIS or ENGINE & OUTPUT or ANALYSIS & OUTPUT)


def _params(group: set[str]):
    out = []
    for key, tp, fs in KEYS:
        if key not in group:
            continue
        marks = []
        if key in AWAITING_ENGINE:
            marks.append(
                pytest.mark.xfail(
                    strict=True, reason="does not reach the fast fidelity's engine yet (16.2)"
                )
            )
        out.append(pytest.param(key, tp, fs, id=key, marks=marks))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("key", "tp", "fs"), _params(ENGINE))
def test_engine_key_changes_the_exploration(key, tp, fs):
    base, change, v = _changed(key, tp, fs, tuple(ENGINE_MICRO))
    base = tuple(base)
    assert _engine_fingerprint((*base, change)) != _engine_fingerprint(base), f"{key} = {v!r}"


@pytest.mark.slow
@pytest.mark.parametrize(("key", "tp", "fs"), _params(ANALYSIS))
def test_analysis_key_changes_the_mdp_or_plans(key, tp, fs, exploration):
    base, change, v = _changed(key, tp, fs)
    new, old = _analysis((*base, change), exploration), _analysis(tuple(base), exploration)
    assert new != old, f"{key} = {v!r}"


@pytest.mark.slow
@pytest.mark.parametrize(("key", "tp", "fs"), _params(OUTPUT))
def test_output_key_changes_the_run_files(key, tp, fs, baseline_outputs, tmp_path):
    base, change, v = _changed(key, tp, fs)
    assert base == MICRO  # the cached baseline
    assert _outputs([*base, change], tmp_path) != baseline_outputs, f"{key} = {v!r}"


@pytest.mark.slow
def test_summary_records_the_settings_that_ran(tmp_path):
    scn = load_scenario(
        SCENARIO,
        overrides=[
            *MICRO,
            "control.masking.problem=transition",
            "control.masking.gamma1=0.5",
            "control.fisher_form=paper",
            'run.log_topics=["/control/epoch", "/run/summary"]',
        ],
    )
    s, _ = run_scenario(scn, tmp_path, plots=False, n_draws=5)
    assert s["settings"]["control"]["masking"] == {
        "problem": "transition",
        "fisher_form": "paper",
        "gamma1": 0.5,
        "gamma2": scn.control.masking.gamma2,
    }
    assert s["plans"]["masked"]["info"]["problem"] == "transition"
    assert s["settings"]["run"]["log_topics"] == ["/control/epoch", "/run/summary"]
    assert s["fidelity"] == scn.run.fidelity == "fast"
    from sim import load_log

    topics = {m.topic for m in load_log(tmp_path / "run.mcap").messages}
    assert topics == {"/control/epoch", "/run/summary"}
    # the plan Algorithm 2 ran is the policy's occupation under the true P
    P = np.array(s["empirical_mdp"]["P"])
    pi = np.array(s["plans"]["masked"]["occupation"])
    inflow = np.einsum("iu,uij->j", pi, P)
    np.testing.assert_allclose(pi.sum(axis=1), inflow, atol=1e-9)


@functools.cache
def _listened_records() -> tuple:
    """A short exploration's records and its engine (the receiver keys do not reach it)."""
    scn = load_scenario(SCENARIO, overrides=MICRO + ENGINE_MICRO)
    recs: list = []
    eng = Engine(scn, observers=(recs.append,))
    explore(eng)
    return eng, tuple(recs)


@functools.cache
def _listener_fingerprint(overrides: tuple[str, ...]) -> str:
    import numpy as np

    from sim.intercept import Interceptor, train_listener

    scn = load_scenario(SCENARIO, overrides=overrides)
    eng, recs = _listened_records()
    rx = scn.adversary.receiver
    icp = Interceptor(rx, eng.physics, eng.epoch_config.background_mode)
    rng = np.random.default_rng(5)
    ics = [icp.epoch(r, rng) for r in recs if r.phase == "exploration"]
    n = eng.grid.n_bins
    tr = train_listener(scn, {}, np.arange(n), n, np.random.default_rng(6))
    return repr(
        [[ic.features.tolist(), ic.received.tolist(), ic.range_class] for ic in ics]
    ) + repr(tr.to_dict())


@pytest.mark.slow
@pytest.mark.parametrize(("key", "tp", "fs"), _params(LISTENER))
def test_receiver_key_changes_the_listener(key, tp, fs):
    base, change, v = _changed(key, tp, fs)
    new = _listener_fingerprint((*base, change))
    assert new != _listener_fingerprint(tuple(base)), f"{key} = {v!r}"
