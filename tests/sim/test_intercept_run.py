"""The listening adversary in mfrsim run and replay (issue 19, docs/intercept.md): the
receiver's run logs its topics (schemas checked) and replays from the file alone to the
same classification and EM estimate; the listener never perturbs the run (with the block
removed, the summary is the byte-identical summary of the run without the section); the
classifier is ~ the identity on separable modes; an out-of-range receiver intercepts
nothing, classifies every epoch "not intercepted" and its EM estimate stays at its start."""

from __future__ import annotations

import json

import numpy as np
import pytest

import adversary
import physical
from sim import load_scenario
from sim.analysis.explore import explore
from sim.analysis.run import run_scenario
from sim.engine import Engine
from sim.intercept import LISTENER_TOPICS, Interceptor, ModeClassifier, train_listener
from sim.intercept.classify import FLOOR, confusion, cross_validated
from sim.log.reader import load_log
from sim.replay.plots import plot_replay
from sim.replay.replay import replay_file
from tests.sim.test_plots import problems, saved_figures

SCENARIO = "scenarios/test-small.toml"
MICRO = [
    "control.n_states=3",
    "run.exploration_epochs=36",
    "run.closed_loop_epochs=24",
    "run.min_pair_visits=2",
]
RX = ["adversary.receiver.enabled=true", "adversary.receiver.training_epochs=40"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name, extra in (("off", []), ("on", RX)):
        d = tmp_path_factory.mktemp(name)
        scn = load_scenario(SCENARIO, overrides=MICRO + extra)
        with saved_figures() as figs:
            run_scenario(scn, d, n_draws=5, validate=True, plots=name == "on")
        out[name] = (d, json.loads((d / "summary.json").read_text()), figs)
    return out


def test_listener_does_not_perturb_the_run(runs):
    off = json.loads(json.dumps(runs["off"][1]))
    on = json.loads(json.dumps(runs["on"][1]))  # copies: the fixture is shared
    assert "listening_adversary" not in off
    block = on.pop("listening_adversary")
    assert set(on["settings"]["run"]["log_topics"]) - set(
        off["settings"]["run"]["log_topics"]
    ) == set(LISTENER_TOPICS)
    on["settings"]["run"]["log_topics"] = off["settings"]["run"]["log_topics"]
    assert json.dumps(on, sort_keys=True) == json.dumps(off, sort_keys=True)
    # the block: a confusion U x (U+1), rows stochastic; errors beside the label adversary's
    U = len(off["action_labels"])
    C = np.array(block["training"]["confusion_actions"])
    assert C.shape == (U, U + 1)
    np.testing.assert_allclose(C.sum(axis=1), 1.0)
    assert block["n_epochs"] == off["n_epochs"]["closed_loop"]
    curve = block["error_curve"]
    assert curve["n"][-1] == block["n_epochs"] - 1
    assert curve["label_tv_policy"][-1] == pytest.approx(off["realised"]["adversary_tv_policy"])
    assert block["error"]["tv_policy"] == curve["listener_tv_policy"][-1]


def test_the_run_logs_the_listener_and_replays_it(runs, tmp_path):
    d_on, on, figs = runs["on"]
    log = load_log(d_on / "run.mcap")
    for t in LISTENER_TOPICS:
        assert t in log.topics
    n = on["n_epochs"]["closed_loop"]
    assert len(log.records("/adversary/intercepts")) == n
    assert len(log.records("/adversary/classified")) == n
    with saved_figures() as rfigs:
        res = replay_file(d_on / "run.mcap", sample_sizes=(8, 20), n_trials=2)
        plot_replay(res, tmp_path)
    rep = res.summary["listening_adversary"]
    assert rep["classified_matches_log"] and rep["inferred_states_match_log"]
    assert rep["estimate_max_abs_diff_vs_log"] == 0.0
    assert rep["error"] == on["listening_adversary"]["error"]
    assert rep["error_curve"] == on["listening_adversary"]["error_curve"]
    assert (tmp_path / "listener.png").is_file() and (d_on / "listener.png").is_file()
    for fig, path, dpi in [*figs, *rfigs]:
        if path.endswith("listener.png"):
            assert problems(fig, dpi) == [], path
    # a replay of a run without the receiver has no block
    off = replay_file(runs["off"][0] / "run.mcap", sample_sizes=(8, 20), n_trials=2)
    assert "listening_adversary" not in off.summary


def test_classifier_on_separable_modes_is_the_identity():
    rng = np.random.default_rng(11)
    U, n, F = 4, 400, 9
    y = rng.integers(U, size=n)
    centres = 10.0 * rng.standard_normal((U, F))
    X = centres[y] + rng.standard_normal((n, F))
    X[:, 2] = 333.3  # a feature constant across modes (the PRI of one-PRF radar) is dropped
    pred = cross_validated(
        lambda idx: ModeClassifier.fit(X[idx], y[idx], U), lambda m, idx: m.predict(X[idx]), n
    )
    C = confusion(y, pred, U, U + 1)
    counts = np.bincount(y, minlength=U)
    # every epoch right: the identity, floored
    eps = FLOOR
    np.testing.assert_allclose(C, (np.eye(U, U + 1) + eps) / (1 + (U + 1) * eps))
    assert counts.min() > 50
    m = ModeClassifier.fit(X, y, U)
    assert np.array_equal(ModeClassifier.from_dict(m.to_dict()).predict(X), m.predict(X))
    assert m.predict(np.full((2, F), np.nan)).tolist() == [U, U]


def test_out_of_range_receiver_intercepts_nothing_and_learns_nothing():
    far = [
        *MICRO,
        "run.exploration_epochs=12",
        "adversary.receiver.enabled=true",
        "adversary.receiver.training_epochs=8",
        "adversary.receiver.position_m=[0.0, 9000000.0, 3000.0]",
    ]
    scn = load_scenario(SCENARIO, overrides=far)
    recs: list = []
    eng = Engine(scn, observers=(recs.append,))
    explore(eng, warmup_epochs=2)
    icp = Interceptor(scn.adversary.receiver, eng.physics, eng.epoch_config.background_mode)
    rng = np.random.default_rng(0)
    ics = [icp.epoch(r, rng) for r in recs]
    assert all(ic.received.sum() == 0 for ic in ics)
    assert all(np.isnan(ic.features).all() for ic in ics)
    noise_dbm = 10 * np.log10(physical.receiver_noise_w(icp.config) / 1e-3)
    top = max(float(np.max(ic.snr_db)) for ic in ics) + noise_dbm
    assert top < scn.adversary.receiver.sensitivity_dbm - 20  # far below the sensitivity
    X = eng.grid.n_bins
    tr = train_listener(scn, {}, np.arange(X), X, np.random.default_rng(1))
    U = eng.n_actions
    C = tr.confusion_actions
    # "not intercepted" from every mode, every row alike
    np.testing.assert_allclose(C, np.tile(C[0], (U, 1)), rtol=0, atol=0)
    assert np.argmax(C[0]) == U
    # EM on the all-"not intercepted" sequence: a flat likelihood in mu, the estimate stays
    # at its uniform start (the prior): nothing learnt about the plan
    n = 200
    seq = adversary.Trajectory(np.zeros(n, int), np.full(n, U))
    est = adversary.estimate_em(seq, X, U, adversary.Confusion(actions=C))
    np.testing.assert_allclose(est.policy, 1.0 / U, atol=1e-12)


def test_bad_receiver_settings_are_named():
    from sim.scenario.fields import ConfigError

    with pytest.raises(ConfigError, match="adversary.receiver.host_target"):
        load_scenario(SCENARIO, overrides=[*RX, 'adversary.receiver.host="target"',
                                           "adversary.receiver.host_target=6"])  # fmt: skip
    with pytest.raises(ConfigError, match="range_classes_km"):
        load_scenario(SCENARIO, overrides=["adversary.receiver.range_classes_km=[80.0, 40.0]"])
    with pytest.raises(ConfigError, match="sensitivity_dbm"):
        load_scenario(SCENARIO, overrides=["adversary.receiver.sensitivity_dbm=-400.0"])
