"""`mfrsim run`, its replay and the same scenario as a one-point study share one pipeline:
identical empirical MDP, plans and log det F in every form from all three."""

from pathlib import Path

import numpy as np
import pytest

import control
from sim.analysis.run import run_scenario
from sim.replay import replay_file
from sim.scenario import scenario_from_dict
from sim.study import load_study, run_study
from sim.study.spec import build_tasks

SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "test-small.toml"
MIN_PAIR_VISITS = 5

STUDY = f"""
[study]
scenario = "{SMALL}"
point = "engine"
seed = 11
quantities = ["logdet_exact", "reachable_states"]
[overrides]
"run.exploration_epochs" = 160
"run.closed_loop_epochs" = 40
"control.n_states" = 4
"radar.array.n_elements" = 4
"radar.modes.fine_scan.n_pulses" = 4
"radar.modes.coarse_scan.n_pulses" = 4
"radar.modes.fine_track.n_pulses" = 4
"radar.modes.coarse_track.n_pulses" = 4
"radar.processing.training_cells" = 64
"environment.clutter.n_patches" = 30
[analysis]
adversary_epochs = 100
posterior_draws = 3
min_pair_visits = {MIN_PAIR_VISITS}
"""


@pytest.fixture(scope="module")
def three_ways(tmp_path_factory):
    d = tmp_path_factory.mktemp("pipeline")
    (d / "study.toml").write_text(STUDY)
    spec = load_study(d / "study.toml")
    (task,) = build_tasks(spec)
    run_study(spec, d / "study", workers=1, plots=False)
    (point,) = [p for p in (d / "study" / "points").glob("*.json")]
    study = __import__("json").loads(point.read_text())["result"]["details"]
    scn = scenario_from_dict(
        {**task.scenario, "run": {**task.scenario["run"], "seed": task.seed % 2**63}}, source="test"
    )  # as the engine point seeds its run
    run, _ = run_scenario(scn, d / "run", plots=False, n_draws=50, min_pair_visits=MIN_PAIR_VISITS)
    replay = replay_file(d / "run" / "run.mcap", n_trials=0).summary
    return run, replay, study


@pytest.mark.slow
def test_run_replay_and_study_get_the_same_empirical_mdp(three_ways):
    run, replay, study = three_ways
    for key in ("counts", "P", "bins", "cost"):
        a = np.array(run["empirical_mdp"][key])
        np.testing.assert_array_equal(a, np.array(replay["empirical_mdp"][key]), err_msg=key)
        np.testing.assert_array_equal(a, np.array(study["empirical_mdp"][key]), err_msg=key)
    assert replay["empirical_mdp"]["source"] == "logged (/control/mdp)"
    assert replay["empirical_mdp"]["counts_match_exploration_epochs"] is True
    assert replay["markov_test"]["equal"] is True


@pytest.mark.slow
def test_run_replay_and_study_get_the_same_plans_and_logdets_in_every_form(three_ways):
    run, replay, study = three_ways
    for kind in ("unmasked", "masked"):
        r, p, s = run["plans"][kind], replay["plans"][kind], study["plans"][kind]
        for key in ("occupation", "policy"):
            np.testing.assert_array_equal(np.array(r[key]), np.array(p[key]))
            np.testing.assert_array_equal(np.array(r[key]), np.array(s[key]))
        assert set(r["logdet"]) == set(control.FISHER_FORMS)
        assert r["logdet"] == p["logdet"] == s["logdet"], kind
        assert r["cost"] == s["cost"]
    assert replay["run_summary_check"]["all_equal"] is True


def test_a_plan_that_costs_nothing_is_not_masked_and_says_so():
    """Tracking modes with no track spend nothing: the unmasked plan can cost 0, and the
    budget (1 + b) c0 . pi0 is then undefined — the run keeps the unmasked plan and warns."""
    from sim.analysis.checks import solver_warnings
    from sim.analysis.plans import MaskingSettings, solve_masked

    P = np.full((2, 2, 2), 0.5)
    c = np.array([[0.0, 1.0], [0.0, 1.0]])
    mdp = control.MDP(P=P, c=c)
    p0 = control.solve_plan(mdp)
    assert p0.cost == 0.0
    plan, raw = solve_masked(mdp, p0, MaskingSettings(problem="total_cost", budget=0.2))
    assert raw is None and np.array_equal(plan.policy, p0.policy)
    (w,) = solver_warnings({"masked": plan})
    assert w.code == "masking_skipped.masked" and not w.fails and "c0 . pi0 = 0.0" in w.message
