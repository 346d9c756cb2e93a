"""The sensing plan: policy iteration (solve_plan) against the LP (cvxpy + Clarabel), relative
value iteration, brute force and closed forms, unichain and multichain."""

import itertools

import numpy as np
import pytest

from control import (
    MDP,
    PlanLP,
    PlanSolverError,
    closed_classes,
    evaluate_chain,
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


def _assert_three_methods_agree(mdp: MDP) -> None:
    """solve_plan (policy iteration) = LP = RVI to 1e-10 in gain, same actions and pi."""
    plan = solve_plan(mdp)
    lp = solve_plan(mdp, method="lp")
    rvi = relative_value_iteration(mdp)
    assert plan.method == "policy_iteration" and lp.method == "lp"
    assert plan.status == "optimal" and plan.policy_chain == "unichain"
    for g in (lp.cost, lp.lp_cost, lp.gain, rvi.cost):
        assert abs(plan.gain - g) <= 1e-10
    assert plan.cost == pytest.approx(plan.gain, abs=1e-13)
    np.testing.assert_array_equal(plan.actions, lp.actions)
    np.testing.assert_array_equal(plan.actions, rvi.actions)
    np.testing.assert_allclose(plan.pi, lp.pi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.gains, plan.gain, rtol=0, atol=1e-12)
    # the vertex lies in eq:LPPrim's polytope, with exact zeros off the policy
    inflow = np.einsum("uij,iu->j", mdp.P, plan.pi)
    np.testing.assert_allclose(plan.pi.sum(axis=1), inflow, rtol=0, atol=1e-13)
    assert np.all(np.count_nonzero(plan.pi, axis=1) <= 1)
    # relative values: the Poisson solution (exact), the RVI fixed point and the LP duals
    # (unique where the plan goes)
    np.testing.assert_allclose(plan.bias, rvi.bias, rtol=0, atol=1e-9)
    visited = plan.pi.sum(axis=1) > 0  # elsewhere the LP dual is only a lower bound
    np.testing.assert_allclose(plan.bias[visited], lp.bias[visited], rtol=0, atol=1e-9)
    assert np.all(lp.bias <= plan.bias + 1e-9)  # a dual-feasible h is a sub-solution
    assert plan.solver_stats["optimality_gap_bound"] <= 1e-12 * max(1.0, np.abs(plan.bias).max())


@pytest.mark.parametrize(
    ("n_states", "n_actions", "concentration", "seed"),
    [(2, 2, 1.0, 0), (5, 3, 0.1, 1), (10, 4, 1.0, 2), (10, 4, 0.1, 3), (50, 8, 0.1, 4),
     (200, 10, 0.1, 5)],
)  # fmt: skip
def test_policy_iteration_equals_lp_and_rvi_on_random_unichain_mdps(
    n_states, n_actions, concentration, seed
):
    rng = np.random.default_rng(seed)
    _assert_three_methods_agree(random_mdp(n_states, n_actions, rng, concentration=concentration))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("method", ["policy_iteration", "lp"])
def test_plan_is_the_best_deterministic_policy(seed, method):
    mdp = random_mdp(4, 3, np.random.default_rng(100 + seed), concentration=0.3)
    cost = solve_plan(mdp, method=method).cost
    np.testing.assert_allclose(cost, _brute_force_cost(mdp), rtol=0, atol=1e-12)


@pytest.mark.parametrize("chi", [5.0, 10.0, 20.0])
@pytest.mark.parametrize("sinr_point", ["centre", "left"])
def test_three_methods_agree_on_the_paper_model(chi, sinr_point):
    _assert_three_methods_agree(paper_model(chi=chi, sinr_point=sinr_point))


def test_paper_plan_is_purified_to_its_vertex():
    mdp = paper_model()
    plan = solve_plan(mdp, method="lp")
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
    plan = solve_plan(MDP(P, c), method="lp")
    assert not plan.deterministic and not plan.purified
    np.testing.assert_allclose(plan.cost, relative_value_iteration(MDP(P, c)).cost, atol=1e-8)
    # policy iteration keeps its first action on a tie: deterministic, same cost
    pi_plan = solve_plan(MDP(P, c))
    assert pi_plan.deterministic and np.all(pi_plan.actions == 0)
    np.testing.assert_allclose(pi_plan.cost, plan.cost, atol=1e-8)


def test_parameterised_resolve_matches_fresh_solves():
    lp = PlanLP(n_states=5, n_actions=3)
    for seed in range(3):
        mdp = random_mdp(5, 3, np.random.default_rng(seed))
        np.testing.assert_allclose(lp.solve(mdp).pi, solve_plan(mdp, method="lp").pi, atol=1e-9)
    with pytest.raises(ValueError, match=r"built for \(X, U\) = \(5, 3\)"):
        lp.solve(random_mdp(4, 3, np.random.default_rng(0)))


def test_non_optimal_status_and_non_convergence_raise():
    with pytest.raises(PlanSolverError, match="status 'user_limit'"):
        solve_plan(paper_model(), method="lp", max_iter=1)
    # the paper model needs 3 policy-iteration steps from the myopic policy
    with pytest.raises(PlanSolverError, match="still changes after 2 steps"):
        solve_plan(paper_model(), max_iter=2)
    assert solve_plan(paper_model(), max_iter=3).solver_stats["iterations"] == 3
    with pytest.raises(ValueError, match="method must be one of"):
        solve_plan(paper_model(), method="simplex")
    with pytest.raises(TypeError, match="purify_tol"):  # an LP option: no silent no-op
        solve_plan(paper_model(), purify_tol=1e-3)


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
    # plan leaves some states transient (pi_X = 0); there the LP's action comes from its duals
    # and policy improvement, policy iteration's from its own improvement step
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(8, 0.5), size=(3, 8)) * (rng.random((3, 8, 8)) < 0.3)
    P[:, :, 0] += 0.05
    P /= P.sum(axis=2, keepdims=True)
    mdp = MDP(P, rng.uniform(size=(8, 3)))
    plan = solve_plan(mdp)
    assert plan.purified and np.any(plan.pi.sum(axis=1) == 0)
    _assert_three_methods_agree(mdp)  # incl. the actions at the transient states


def test_evaluate_policy_gain_is_the_stationary_cost_and_h_solves_poisson():
    mdp = random_mdp(6, 3, np.random.default_rng(9))
    mu = np.random.default_rng(10).dirichlet(np.ones(3), size=6)
    g, h = evaluate_policy(mdp.P, mdp.c, mu)
    np.testing.assert_allclose(g, np.sum(mdp.c * stationary_occupation(mdp.P, mu)), atol=1e-13)
    P_mu = np.einsum("iu,uij->ij", mu, mdp.P)
    np.testing.assert_allclose(g + h, np.sum(mu * mdp.c, axis=1) + P_mu @ h, atol=1e-13)
    assert h[0] == 0.0


def test_multichain_mdp_with_start_dependent_optimum():
    """Known answer: states 0 and 2 absorb under both actions (costs 1 and 0.5 / 2); from
    state 1, "stay" (cost 0) goes to 0, "move" (cost 3) to 2. g* = (1, 0.5, 0.5); eq:LPPrim's
    optimum is min g* = 0.5, all mass on (2, stay). RVI needs a constant gain: no span."""
    P = np.zeros((2, 3, 3))
    P[:, 0, 0] = P[:, 2, 2] = 1.0
    P[0, 1, 0] = P[1, 1, 2] = 1.0
    c = np.array([[1.0, 1.0], [0.0, 3.0], [0.5, 2.0]])
    mdp = MDP(P, c)
    plan = solve_plan(mdp)
    assert plan.policy_chain == "multichain" and plan.solver_stats["multichain_steps"] >= 1
    np.testing.assert_allclose(plan.gains, [1.0, 0.5, 0.5], rtol=0, atol=1e-15)
    assert plan.gain == plan.cost == 0.5
    np.testing.assert_array_equal(plan.actions[1:], [1, 0])  # move to 2, stay there
    np.testing.assert_array_equal(plan.pi, [[0, 0], [0, 0], [1, 0]])
    # g + h = c_d + P_d h and P_d g = g at the optimum (the multichain optimality equations)
    P_d = P[plan.actions, np.arange(3)]
    c_d = c[np.arange(3), plan.actions]
    np.testing.assert_allclose(plan.gains + plan.bias, c_d + P_d @ plan.bias, atol=1e-15)
    lp = solve_plan(mdp, method="lp")
    assert lp.lp_cost == pytest.approx(0.5, abs=1e-9) and lp.cost == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(lp.pi, plan.pi, atol=1e-12)
    with pytest.raises(PlanSolverError, match="span"):
        relative_value_iteration(mdp, max_iter=2000)


def test_communicating_mdp_through_multichain_policies():
    """Every state can stay (costs 0.3, 0.1, 0.9) or move to the next state mod 3 (cost 1):
    the myopic start (stay everywhere) has three closed classes; the optimum walks to state 1
    and stays, g* = 0.1 from every start (a constant gain: all three methods apply)."""
    P = np.stack([np.eye(3), np.roll(np.eye(3), 1, axis=1)])
    c = np.array([[0.3, 1.0], [0.1, 1.0], [0.9, 1.0]])
    mdp = MDP(P, c)
    plan = solve_plan(mdp)
    assert plan.solver_stats["multichain_steps"] >= 1 and plan.policy_chain == "unichain"
    np.testing.assert_array_equal(plan.actions, [1, 0, 1])
    np.testing.assert_allclose(plan.gains, 0.1, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(plan.pi, [[0, 0], [1, 0], [0, 0]])
    assert abs(solve_plan(mdp, method="lp").cost - 0.1) <= 1e-10
    assert abs(relative_value_iteration(mdp).cost - 0.1) <= 1e-10


def test_closed_classes_and_chain_values_against_closed_forms():
    # 0 <-> 1 (rates p, q) closed; 2 -> {0, 3} transient; 3 absorbing
    p, q = 0.3, 0.15
    P = np.array([[1 - p, p, 0, 0], [q, 1 - q, 0, 0], [0.25, 0, 0.5, 0.25], [0, 0, 0, 1.0]])
    c = np.array([2.0, 5.0, 7.0, 4.0])
    classes = closed_classes(P)
    assert [list(s) for s in classes] == [[0, 1], [3]]
    v = evaluate_chain(P, c)
    g01 = (2.0 * q + 5.0 * p) / (p + q)
    # from 2: absorbed in {0,1} with prob 1/2 (0.25 / (0.25 + 0.25)), in 3 with 1/2
    np.testing.assert_allclose(v.gain, [g01, g01, 0.5 * g01 + 2.0, 4.0], rtol=1e-14)
    np.testing.assert_allclose(v.gain + v.bias, c + P @ v.bias, atol=1e-14)
    assert v.bias[0] == 0.0 and v.bias[3] == 0.0 and not v.unichain
    with pytest.raises(ValueError, match="2 closed classes"):
        evaluate_policy(P[None], c[:, None], np.ones((4, 1)))
