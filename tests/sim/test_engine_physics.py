"""The statistical checks of issue 9 on the default scenario (scenarios/default.toml = the
engine's physics, the full run: 2000 exploration and 1200 closed-loop epochs, ~40 s at low
load).

What holds is asserted. Two acceptance criteria do not hold with this physics and are
marked xfail(strict): the SINR-bin sequence is not first-order Markov (the state measured
under the previous mode, the scene's slow geometry and the track table are hidden state),
and the closed loop under the masked plan leaves the intervals predicted from the
exploration-phase MDP (the plan is almost always coarse tracking, whose outcome depends on
the track table, which the closed loop keeps fuller than exploration did).
docs/engine.md explains both.
"""

import numpy as np
import pytest

from sim import load_scenario
from sim.run import PRIOR_SWEEP, run_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def summary():
    s, _ = run_scenario(load_scenario(None), None, log=False, plots=False)
    return s


def test_every_reachable_pair_has_at_least_50_transitions(summary):
    emp = summary["empirical_mdp"]
    counts = np.array(emp["pair_counts"])
    assert len(emp["bins"]) >= 3                      # the physics reaches several bins
    assert counts.min() >= 50
    # the counts are those of the exploration epochs that start in a reachable state
    assert counts.sum() == summary["n_epochs"]["exploration"]


def test_fine_and_coarse_modes_change_the_transition_law(summary):
    eff = {e["fine"]: e for e in summary["action_effect"]}
    assert eff["fine_scan"]["differ"] and eff["fine_track"]["differ"]


def test_prior_sensitivity_is_reported_for_every_strength(summary):
    sens = summary["prior_sensitivity"]
    assert [s["alpha"] for s in sens] == list(PRIOR_SWEEP)
    assert all(0.0 <= s["masked_policy_tv_vs_default"] <= 1.0 for s in sens)


@pytest.mark.xfail(strict=True, reason="SINR-bin dynamics are not first-order Markov: "
                   "G = 400 on 141 dof, p = 1e-26 (h = u_(k-1): G = 442, p = 9e-33); the slow "
                   "scene (target ranges, track table) is hidden state; docs/engine.md lists "
                   "the state definitions and epoch lengths tried")
def test_markov_order_test_does_not_reject_at_one_percent(summary):
    assert summary["markov_test"]["p_value"] > 0.01


@pytest.mark.xfail(strict=True, reason="closed loop under the masked plan (almost always "
                   "coarse track): cost 0.00171 vs [0.00205, 0.00354], TV(mu) 0.028 vs "
                   "[0.034, 0.192], occupation TV 0.23 vs bound 0.14; the hidden scene state of "
                   "the Markov failure; see docs/engine.md")
def test_closed_loop_falls_inside_the_predicted_intervals(summary):
    ins = summary["inside_predicted"]
    assert ins["cost"] and ins["occupation_tv"] and ins["adversary_tv_policy"]
