"""eq:LPPrim (cvxpy + Clarabel) against relative value iteration and brute force."""

import itertools

import numpy as np
import pytest

from control import (
    MDP,
    PlanLP,
    PlanSolverError,
    evaluate_policy,
    paper_model,
    random_mdp,
    relative_value_iteration,
    solve_plan,
    stationary_occupation,
)


def _brute_force_cost(mdp: MDP) -> float:
    """Minimum average cost over all |U|^|X| deterministic stationary policies."""
    best = np.inf
    for actions in itertools.product(range(mdp.n_actions), repeat=mdp.n_states):
        pi = stationary_occupation(mdp.P, np.eye(mdp.n_actions)[list(actions)])
        best = min(best, float(np.sum(mdp.c * pi)))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("n_states", "n_actions"), [(2, 2), (5, 3), (12, 4)])
def test_lp_equals_rvi_on_random_unichain_mdps(seed, n_states, n_actions):
    mdp = random_mdp(n_states, n_actions, np.random.default_rng(seed))
    plan = solve_plan(mdp)
    rvi = relative_value_iteration(mdp)
    assert plan.status == "optimal"
    np.testing.assert_allclose(plan.cost, rvi.cost, rtol=0, atol=1e-8)
    np.testing.assert_allclose(plan.lp_cost, rvi.cost, rtol=0, atol=1e-8)
    # LP duals are the relative values of the optimality equation (same ref state 0)
    np.testing.assert_allclose(plan.bias, rvi.bias, rtol=0, atol=1e-7)
    np.testing.assert_allclose(plan.gain, rvi.cost, rtol=0, atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_lp_optimum_is_the_best_deterministic_policy(seed):
    mdp = random_mdp(4, 3, np.random.default_rng(100 + seed))
    np.testing.assert_allclose(solve_plan(mdp).cost, _brute_force_cost(mdp), rtol=0, atol=1e-9)


@pytest.mark.parametrize("chi", [5.0, 10.0, 20.0])
@pytest.mark.parametrize("sinr_point", ["centre", "left"])
def test_lp_equals_rvi_on_the_paper_model(chi, sinr_point):
    mdp = paper_model(chi=chi, sinr_point=sinr_point)
    plan = solve_plan(mdp)
    rvi = relative_value_iteration(mdp)
    np.testing.assert_allclose(plan.cost, rvi.cost, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(plan.actions, rvi.actions)


def test_paper_plan_is_purified_to_its_vertex():
    mdp = paper_model()
    plan = solve_plan(mdp)
    assert plan.deterministic and plan.purified
    # exactly one non-zero action per state (no 1e-10 interior-point residue)
    assert np.all(np.count_nonzero(plan.pi, axis=1) == 1)
    np.testing.assert_array_equal(plan.policy, np.eye(4)[plan.actions])
    # the vertex lies in the occupation polytope of eq:LPPrim
    np.testing.assert_allclose(plan.pi.sum(), 1.0, atol=1e-14)
    inflow = np.einsum("uij,iu->j", mdp.P, plan.pi)
    np.testing.assert_allclose(plan.pi.sum(axis=1), inflow, atol=1e-14)


def test_tied_actions_give_a_randomised_plan_that_is_not_purified():
    # two identical actions: the optimal face is an edge; interior point returns its middle
    rng = np.random.default_rng(3)
    P1 = rng.dirichlet(np.ones(3), size=3)
    P = np.stack([P1, P1])
    c = np.repeat(rng.uniform(size=(3, 1)), 2, axis=1)
    plan = solve_plan(MDP(P, c))
    assert not plan.deterministic and not plan.purified
    np.testing.assert_allclose(plan.cost, relative_value_iteration(MDP(P, c)).cost, atol=1e-8)


def test_parameterised_resolve_matches_fresh_solves():
    lp = PlanLP(n_states=5, n_actions=3)
    for seed in range(3):
        mdp = random_mdp(5, 3, np.random.default_rng(seed))
        np.testing.assert_allclose(lp.solve(mdp).pi, solve_plan(mdp).pi, atol=1e-9)
    with pytest.raises(ValueError, match=r"built for \(X, U\) = \(5, 3\)"):
        lp.solve(random_mdp(4, 3, np.random.default_rng(0)))


def test_non_optimal_status_raises():
    with pytest.raises(PlanSolverError, match="status 'user_limit'"):
        solve_plan(paper_model(), max_iter=1)


def test_rvi_handles_a_periodic_chain_and_reports_non_convergence():
    # deterministic 2-cycle, one action: g = mean cost; periodic without the tau transform
    P = np.array([[[0.0, 1.0], [1.0, 0.0]]])
    c = np.array([[1.0], [3.0]])
    mdp = MDP(P, c)
    np.testing.assert_allclose(relative_value_iteration(mdp).cost, 2.0, atol=1e-12)
    with pytest.raises(PlanSolverError, match="span"):
        relative_value_iteration(mdp, tau=1.0, max_iter=1000)
    with pytest.raises(ValueError, match="tau must be in"):
        relative_value_iteration(mdp, tau=0.0)


def test_stationary_occupation_rejects_a_multichain_policy():
    P = np.stack([np.eye(2), np.eye(2)])
    with pytest.raises(ValueError, match="not unichain"):
        stationary_occupation(P, np.array([[1.0, 0.0], [1.0, 0.0]]))


@pytest.mark.parametrize("seed", [0, 2, 8, 17])
def test_sparse_unichain_mdps_with_transient_states(seed):
    # ~70 % zeros, state 0 reachable from everywhere: unichain and aperiodic; the optimal
    # plan leaves some states transient (pi_X = 0), whose action comes from the LP duals
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(8, 0.5), size=(3, 8)) * (rng.random((3, 8, 8)) < 0.3)
    P[:, :, 0] += 0.05
    P /= P.sum(axis=2, keepdims=True)
    mdp = MDP(P, rng.uniform(size=(8, 3)))
    plan = solve_plan(mdp)
    rvi = relative_value_iteration(mdp)
    assert plan.purified and np.any(plan.pi.sum(axis=1) == 0)
    np.testing.assert_allclose(plan.cost, rvi.cost, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(plan.actions, rvi.actions)


def test_evaluate_policy_gain_is_the_stationary_cost_and_h_solves_poisson():
    mdp = random_mdp(6, 3, np.random.default_rng(9))
    mu = np.random.default_rng(10).dirichlet(np.ones(3), size=6)
    g, h = evaluate_policy(mdp.P, mdp.c, mu)
    np.testing.assert_allclose(g, np.sum(mdp.c * stationary_occupation(mdp.P, mu)), atol=1e-13)
    P_mu = np.einsum("iu,uij->ij", mu, mdp.P)
    np.testing.assert_allclose(g + h, np.sum(mu * mdp.c, axis=1) + P_mu @ h, atol=1e-13)
    assert h[0] == 0.0
