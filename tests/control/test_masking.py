"""Masked sensing plans (eq:ECCMLog1): KKT conditions, budgets, multipliers, bad input."""

import numpy as np
import pytest
from scipy.linalg import null_space

import control
from control import fisher
from control.masking import MaskingProblem, kkt_residual
from control.masking.common import dc_coefficients, polytope
from control.masking.edges import deterministic_occupation

# KKT residual (relative to ||grad||_inf) accepted for the default solver's answers: the
# Newton polish solves the KKT equations to ~1e-13; 1e-8 leaves room for conditioning.
KKT_TEST_TOL = 1e-8


@pytest.fixture(scope="module")
def paper():
    mdp = control.paper_model()
    return mdp, control.solve_plan(mdp).pi


@pytest.fixture(scope="module")
def exact_problem(paper):
    return MaskingProblem(*paper, form="exact")


@pytest.fixture(scope="module")
def small():
    mdp = control.random_mdp(5, 3, np.random.default_rng(7))
    return mdp, control.solve_plan(mdp).pi


def test_dc_coefficients_reproduce_fisher_logdet_and_gradient(small):
    mdp, _ = small
    rng = np.random.default_rng(0)
    mu = rng.dirichlet(np.ones(3), size=5)
    pi = control.stationary_occupation(mdp.P, mu)
    for form, block in (("exact", "both"), ("paper", "both"), ("structured", "policy")):
        dc = dc_coefficients(mdp.P, form, block)
        np.testing.assert_allclose(
            dc.value(pi.ravel(), 5), fisher.logdet(pi, mdp.P, form, block), rtol=1e-12
        )
        np.testing.assert_allclose(
            dc.grad(pi.ravel(), 5),
            fisher.logdet_grad(pi, mdp.P, form, block).ravel(),
            rtol=1e-12,
        )


def test_deterministic_occupation_matches_the_plan_module(small):
    mdp, _ = small
    D = np.array([[0, 1, 2, 0, 1], [2, 2, 2, 2, 2]])
    pis = deterministic_occupation(mdp.P, D)
    for k in range(2):
        policy = np.eye(3)[D[k]]
        np.testing.assert_allclose(pis[k], control.stationary_occupation(mdp.P, policy), atol=1e-12)


@pytest.mark.parametrize("budget", [0.02, 0.2, 0.6])
def test_exact_form_meets_budget_and_kkt(exact_problem, budget):
    res = exact_problem.solve_budget(budget)
    assert res.converged, res.status
    assert abs(res.cost_perturbation - budget) <= 1e-3 * budget
    assert res.budget_active and res.multiplier > 0
    assert res.kkt_residual <= KKT_TEST_TOL
    # independent stationarity check: the gradient is orthogonal to every direction that
    # keeps the balance, the normalisation and the (active) budget (the answer is interior)
    x = res.pi.ravel()
    assert x.min() > 0
    poly = exact_problem.poly
    A, _ = poly.equality(drop_redundant=False)
    Z = null_space(np.vstack([A, poly.c[None]]))
    g = fisher.logdet_grad(res.pi, exact_problem.mdp.P, "exact").ravel()
    assert np.max(np.abs(Z.T @ g)) <= 1e-7 * np.max(np.abs(g))
    # and the objective is the closed-form log det
    np.testing.assert_allclose(res.logdet, fisher.logdet(res.pi, exact_problem.mdp.P), rtol=1e-12)


def test_multiplier_is_the_slope_of_the_front(exact_problem):
    # envelope theorem: dL*/dB = -lambda with B = (1 + b) c0.pi0; central difference
    b, h = 0.2, 1e-4
    mid = exact_problem.solve_budget(b)
    lo, hi = exact_problem.solve_budget(b - h), exact_problem.solve_budget(b + h)
    slope = (hi.logdet - lo.logdet) / (2 * h * exact_problem.cost0)
    np.testing.assert_allclose(-slope, mid.multiplier, rtol=1e-4)  # O(h^2) difference error


def test_gamma_of_a_budget_point_is_stationary_for_eq_eccmlog1(exact_problem):
    mid = exact_problem.solve_budget(0.2)
    poly = exact_problem.poly
    x = mid.pi.ravel()
    grad = 2 * (poly.c @ x - exact_problem.cost0) * poly.c + mid.gamma * exact_problem.dc.grad(
        x, 10
    )
    res, _ = kkt_residual(poly, x, grad, budget_cost=None)
    assert res <= KKT_TEST_TOL
    sol = exact_problem.solve_gamma(mid.gamma, warm_start=mid.pi)
    assert sol.converged and sol.kkt_residual <= KKT_TEST_TOL
    f_mid = (mid.cost - exact_problem.cost0) ** 2 + mid.gamma * mid.logdet
    assert sol.objective <= f_mid + 1e-9 * abs(f_mid)


def test_b_max_is_the_unconstrained_minimiser(exact_problem):
    free = exact_problem.unconstrained
    assert free.converged and free.kkt_residual <= KKT_TEST_TOL
    at_max = exact_problem.solve_budget(exact_problem.b_max)
    np.testing.assert_allclose(at_max.logdet, free.logdet, rtol=1e-9)
    front = exact_problem.front(exact_problem.b_max * np.array([0.05, 0.2, 0.5, 0.9]))
    L = [r.logdet for r in front]
    assert all(r.converged for r in front)
    assert np.all(np.diff(L) < 0) and L[-1] > free.logdet  # more budget, less information


def test_paper_form_answers_are_kkt_points_on_an_edge(paper):
    prob = MaskingProblem(*paper, form="paper")
    res = prob.solve_budget(0.2)
    assert res.converged and res.kkt_residual <= KKT_TEST_TOL
    assert abs(res.cost_perturbation - 0.2) <= 1e-3 * 0.2
    # on an edge: every state but one is deterministic
    randomised = np.sum(res.policy > 1e-9, axis=1)
    assert np.sum(randomised > 1) == 1 and randomised.max() == 2


def test_budget_and_gamma_errors_name_the_value(exact_problem):
    with pytest.raises(ValueError, match=r"budget b = -0\.1 must be > 0"):
        exact_problem.solve_budget(-0.1)
    with pytest.raises(ValueError, match=r"budget b = 0\.0 must be > 0"):
        exact_problem.solve_budget(0)
    with pytest.raises(ValueError, match=r"exceeds b_max = 1\.05"):
        exact_problem.solve_budget(5.0)
    with pytest.raises(ValueError, match=r"gamma = -1.0 must be > 0"):
        exact_problem.solve_gamma(-1.0)


def test_ill_posed_blocks_refused_without_a_floor_and_floor_reported(small):
    mdp, pi0 = small
    for block in ("transition", "both"):
        with pytest.raises(ValueError, match="ill-posed.*unmasked plan"):
            MaskingProblem(mdp, pi0, form="structured", block=block)
    prob = MaskingProblem(mdp, pi0, form="structured", block="transition", pi_min=1e-3)
    res = prob.solve_budget(0.5 * prob.b_max)
    assert res.floor_binds and res.pi.min() >= 1e-3 * (1 - 1e-9)


def test_zero_transition_entries_refused_by_forms_that_need_them(small):
    mdp, pi0 = small
    P = mdp.P.copy()
    P[0, 0, 1] += P[0, 0, 0]
    P[0, 0, 0] = 0.0
    bad = mdp.with_transitions(P)
    with pytest.raises(ValueError, match=r"P\[0, 0, 0\] = 0\.0"):
        MaskingProblem(bad, control.solve_plan(bad).pi, form="exact")


def test_polytope_matrices_hold_for_stationary_plans(small):
    mdp, _ = small
    pi = control.stationary_occupation(mdp.P, np.full((5, 3), 1 / 3))
    poly = polytope(mdp)
    np.testing.assert_allclose(poly.E @ pi.ravel(), 0.0, atol=1e-12)


def test_policy_block_refuses_a_p_that_lets_a_state_go_unvisited():
    # action 1 returns to state 0 from everywhere, so "always action 1" never visits states
    # 1 and 2: pi_X can be 0 there and the policy block's a sum log pi_X is unbounded below
    X = 3
    P = np.stack([np.full((X, X), 1 / X), np.tile(np.eye(X)[0], (X, 1))])
    mdp = control.MDP(P, np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]]))
    pi0 = control.solve_plan(mdp).pi
    with pytest.raises(ValueError, match=r"state 1 can be left unvisited"):
        MaskingProblem(mdp, pi0, form="structured", block="policy")


def test_paper_start_survives_a_concave_problem_whose_b_max_is_zero():
    # when pi0 itself minimises sum_j log pi_X (the concave problem's b_max is 0), the
    # "paper" start must fall back to that minimiser instead of asking for a zero budget.
    # Build it: action 1 costs more and spreads the chain, action 0 is cheap and
    # concentrates it in state 0, so the cheapest plan is also the most concentrated.
    X = 3
    P = np.stack([np.tile([0.98, 0.01, 0.01], (X, 1)), np.full((X, X), 1 / X)])
    mdp = control.MDP(P, np.array([[1.0, 2.0]] * X))
    pi0 = control.solve_plan(mdp).pi
    concave = MaskingProblem(mdp, pi0, coefficients=(1.0, 0.0))
    assert concave.b_max <= 1e-12
    exact = MaskingProblem(mdp, pi0)
    res = exact.solve_budget(0.5 * exact.b_max)
    assert res.converged and res.kkt_residual <= KKT_TEST_TOL
