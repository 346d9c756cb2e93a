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
baseline and the change alike.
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
#: the physics keys' (the least that n_states x actions allows)
PHYSICS_MICRO = ["run.exploration_epochs=12"]
SECTIONS = ("control", "run", "radar.processing", "adversary")
#: the physics, environment and target sections: every key there acts on the engine (the
#: exploration's fingerprint, as ``ENGINE``) unless listed in ``ELSEWHERE``; arrays of
#: tables are walked through their first entry (``targets.0.rcs_class``)
PHYSICS_SECTIONS = ("platform", "radar", "environment", "targets")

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
    "run.workers": "processes sharing the full CPI's windows: the same results for any "
    "number, by design (tests/sim/test_cpi_pool.py checks 1 and 2 workers agree)",
    "adversary.sinr_noise_db": "read by mfrsim replay (the adversary's view of a logged run)",
    "adversary.action_confusion": "read by mfrsim replay",
    "adversary.estimator": "read by mfrsim replay",
    "adversary.dirichlet_prior": "read by mfrsim replay (estimator = 'bayes')",
    "adversary.sample_sizes": "read by mfrsim replay (error-vs-N curves)",
    "adversary.n_trials": "read by mfrsim replay (error-vs-N curves)",
    "environment.clutter_regions.0.name": "labels the region (scenario file and docs)",
    "environment.jammers.0.name": "labels the jammer (scenario file and docs)",
    "targets.0.name": "labels the target (scenario file, docs; the run logs target ids)",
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
    "environment.jammers.0.on_intervals_s": [
        'environment.jammers.0.schedule="intervals"',
        "environment.jammers.0.on_intervals_s=[[0.0, 5.0]]",
    ],
    "environment.clutter.icm_dc_to_ac": ['environment.clutter.icm="billingsley"'],
    "environment.clutter.icm_shape_per_mps": ['environment.clutter.icm="billingsley"'],
    # the first region (sea, ground range 0-20 km) stretched to 30 km (the second starting
    # there), so its bounds cut through the targets' rings (the helicopter's, ~20 km)
    **{
        f"environment.clutter_regions.0.{k}": [
            "environment.clutter_regions.0.range_max_m=30000.0",
            "environment.clutter_regions.1.range_min_m=30000.0",
        ]
        for k in ("range_min_m", "azimuth_min_deg", "azimuth_max_deg")
    },
    # target 0 leaves the region in its first seconds (respawned or gone)
    "targets.0.on_exit": [
        "targets.0.position_m=[-29500.0, 30000.0, 5000.0]",
        "targets.0.velocity_mps=[-250.0, 0.0, 0.0]",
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
    # B sets a scan dwell's false-alarm opportunities B M (Binomial(B M, pfa) crossings):
    # one bin more moves their mean by 1/B (1e-6 M per dwell), invisible in a short run;
    # doubling B doubles them
    "radar.processing.n_range_bins": [2048],
    # arrays and optional keys the generic rule cannot vary (empty, or omitted)
    "radar.array.gain_errors_db": [[0.5, -0.5, 0.3, -0.3, 0.2, -0.2, 0.1, -0.1]],
    "radar.array.phase_errors_deg": [[3.0, -3.0, 2.0, -2.0, 1.0, -1.0, 0.5, -0.5]],
    "environment.clutter.max_range_m": [60000.0],
    "environment.clutter.texture_shape": [1.0],
    "environment.jammers.0.on_intervals_s": [[[0.0, 50.0]]],
    "targets.0.rcs_dbsm": [10.0],
    "environment.clutter_regions.0.range_min_m": [25000.0],
    "environment.clutter_regions.0.azimuth_min_deg": [0.0],
    "environment.clutter_regions.0.azimuth_max_deg": [-30.0],
    "environment.surveillance_x_m": [[-35000.0, 35000.0]],
    "environment.surveillance_y_m": [[10000.0, 65000.0]],
    "radar.scan_sector_deg": [[-50.0, 50.0]],
    # the dwell holds M = 16 pulses at 3 kHz (>= 5.3 ms); 12 ms overloads the timeline
    "radar.modes.fine_track.dwell_s": [0.008],
    "targets.0.position_m": [[-8000.0, 32000.0, 5000.0]],
    "targets.0.manoeuvres": [[{"start_s": 0.0, "duration_s": 30.0, "turn_rate_dps": 10.0}]],
}


def _table_array(tp) -> type | None:
    """The table class of an array of tables ``tuple[Cls, ...]`` (else None)."""
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis and is_spec_class(args[0]):
            return args[0]
    return None


def _leaves(
    cls: type, prefix: str, scn=None, skip: tuple[str, ...] = ()
) -> list[tuple[str, typing.Any, typing.Any]]:
    """(dotted key, type, FieldSpec) of every spec'd key of ``cls`` (nested tables walked;
    an array of tables through its first entry when ``scn`` has one, else as one key)."""
    out = []
    th = hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}"
        if key in skip:
            continue
        tp, _ = split_optional(th[f.name])
        elem = _table_array(tp)
        if is_spec_class(tp) and f.name != "paper":
            out += _leaves(tp, key, scn, skip)
        elif elem is not None and scn is not None and len(_value(scn, key)) > 0:
            out += _leaves(elem, f"{key}.0", scn, skip)
        elif f.metadata.get(SPEC_KEY) is not None:
            out.append((key, th[f.name], f.metadata[SPEC_KEY]))
    return out


def _section_class(path: str) -> type:
    cls = Scenario
    for name in path.split("."):
        cls = hints(cls)[name]
    return cls


def _value(scn, key: str):
    obj = scn
    for name in key.split("."):
        obj = obj[int(name)] if name.isdigit() else getattr(obj, name)
    return obj


KEYS = [leaf for sec in SECTIONS for leaf in _leaves(_section_class(sec), sec)]


def _physics_keys() -> list[tuple[str, typing.Any, typing.Any]]:
    scn = load_scenario(SCENARIO, overrides=MICRO)
    out = []
    for sec in PHYSICS_SECTIONS:
        tp = _section_class(sec)
        if _table_array(tp) is not None:
            out += _leaves(_table_array(tp), f"{sec}.0", scn)
        else:
            out += _leaves(tp, sec, scn, skip=tuple(f"{s}" for s in SECTIONS))
    return out


PHYSICS_KEYS = _physics_keys()


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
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
    physics = {k for k, _, _ in PHYSICS_KEYS}
    assert declared - keys - physics - {"control.paper"} == set(), "stale declarations"
    assert not (ENGINE & ANALYSIS or ENGINE & OUTPUT or ANALYSIS & OUTPUT)
    assert not (physics & keys), "a key in two section lists"


def _params(group: set[str]):
    out = []
    for key, tp, fs in KEYS:
        if key not in group:
            continue
        out.append(pytest.param(key, tp, fs, id=key))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("key", "tp", "fs"), _params(ENGINE))
def test_engine_key_changes_the_exploration(key, tp, fs):
    base, change, v = _changed(key, tp, fs, tuple(ENGINE_MICRO))
    base = tuple(base)
    assert _engine_fingerprint((*base, change)) != _engine_fingerprint(base), f"{key} = {v!r}"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("key", "tp", "fs"),
    [pytest.param(k, tp, fs, id=k) for k, tp, fs in PHYSICS_KEYS if k not in ELSEWHERE],
)
def test_physics_key_changes_the_exploration(key, tp, fs):
    base, change, v = _changed(key, tp, fs, tuple(PHYSICS_MICRO))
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
