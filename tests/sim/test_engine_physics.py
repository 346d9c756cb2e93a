"""The statistical checks of issue 9 on the station-keeping scene (scenarios/station.toml,
the default until issue 17; the full run: 2000 exploration and 1200 closed-loop epochs,
~20 s at low load), with its fixed SINR-only state.

The station scene is built so that the SINR state is first-order Markov (docs/engine.md): a
formation holding station relative to the platform, a telegraph jammer whose on/off state
the SINR bins resolve, tracks maintained by the fine background raster, and the Dirichlet
prior's strength fitted by marginal likelihood. The moving "transit" scene
(scenarios/engine.toml) is not Markov in SINR, and the test says so.
"""

from pathlib import Path

import numpy as np
import pytest

from sim import load_scenario
from sim.analysis.plans import PRIOR_SWEEP
from sim.analysis.run import run_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def summary():
    # The full scene on purpose (one run shared by the six checks below): the claims are
    # those docs/engine.md makes of scenarios/station.toml as shipped (>= 50 transitions
    # behind every pair of its 2000 exploration epochs, its Markov test, its 1200-epoch
    # closed loop inside the predicted intervals); a shorter run would test another scene.
    path = Path(__file__).parents[2] / "scenarios" / "station.toml"
    s, _ = run_scenario(load_scenario(path), None, log=False, plots=False)
    return s


def test_every_reachable_pair_has_at_least_50_transitions(summary):
    emp = summary["empirical_mdp"]
    counts = np.array(emp["pair_counts"])
    assert len(emp["bins"]) >= 3  # the physics reaches several bins
    assert counts.min() >= 50
    # the counts are those of the exploration epochs that start in a reachable state
    assert counts.sum() == summary["n_epochs"]["exploration"]


def test_fine_and_coarse_modes_change_the_transition_law(summary):
    eff = {e["fine"]: e for e in summary["action_effect"]}
    assert eff["fine_scan"]["differ"] and eff["fine_track"]["differ"]


def test_prior_strength_is_fitted_inside_its_bounds(summary):
    fit = summary["empirical_mdp"]["alpha_fit"]
    assert not fit["at_bound"] and fit["std_error"] > 0
    assert summary["empirical_mdp"]["alpha"] == fit["alpha"]


def test_prior_sensitivity_is_reported_for_every_strength(summary):
    sens = summary["prior_sensitivity"]
    assert [s["alpha"] for s in sens] == list(PRIOR_SWEEP)
    assert all(0.0 <= s["masked_policy_tv_vs_default"] <= 1.0 for s in sens)


def test_markov_order_test_does_not_reject_at_one_percent(summary):
    assert summary["markov_test"]["p_value"] > 0.01


def test_closed_loop_falls_inside_the_predicted_intervals(summary):
    ins = summary["inside_predicted"]
    assert ins["cost"] and ins["occupation_tv"] and ins["adversary_tv_policy"]
    assert ins["adversary_tv_P"] and ins["occupation_entries_inside"] == 1.0


def test_markov_test_rejects_the_moving_transit_scene():
    """The same test has the power to see hidden scene memory: on the transit scene
    (targets flying through the region, tracks updated by the action's dwells) it rejects
    first-order dynamics (docs/engine.md). 1500 exploration epochs, not 2000: the fewest
    at which >= 3 SINR bins reach min_pair_visits x |U| = 200 visits (at 1200 one bin does
    and the test is vacuous); there G = 252 on 46 dof, p ~ 3e-30 (2000: G = 454 on 144 dof,
    p ~ 8e-34), 24 orders of magnitude inside the bound."""
    from pathlib import Path

    from control import estimate_empirical_mdp, markov_order_test
    from sim.engine.engine import Engine

    scn = load_scenario(Path(__file__).parents[2] / "scenarios" / "engine.toml", seed=0)
    eng = Engine(scn, background="coarse_scan")
    eng.warm_up(2 * eng.n_actions)
    ex = eng.explore(1500)
    bins = np.array([r.state_bin for r in ex] + [ex[-1].next_bin])
    acts = np.array([r.action for r in ex] + [0])
    emp = estimate_empirical_mdp(
        bins,
        acts,
        np.array([r.sinr_db for r in ex]),
        np.array([r.resource_cost for r in ex]),
        n_bins=eng.grid.n_bins,
        action_labels=eng.action_labels,
        alpha=1.0,
        level=0.99,
        chi=10.0,
        min_pair_visits=50,
    )
    assert emp.n_states >= 3  # not the vacuous one-state test
    test = markov_order_test(emp.bin_map[bins], acts, emp.n_states, eng.n_actions)
    assert test.p_value < 1e-6
