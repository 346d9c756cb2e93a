"""Budgeted masking (eq:ECCMLog1, budget form) on an empirical MDP with small costs.

Regression for a failure of ``mfrsim run``'s prior sweep
(sim.analysis.run.prior_sensitivity): on the 4x4 empirical MDP below (transition counts of a
simulated run, Dirichlet alpha = 0.1; costs 1e-3..5e-2, c0 . pi0 = 1.1e-3)
``solve_budget(0.2)`` returned the budget-free minimiser, 8.6x over the budget ("budget
excess 7.64"), so every start was "not converged". Two causes: the Newton polish dropped a
budget that was not active to 1e-6 at the CCP's point and kept the point it reached without
checking the budget; and that CCP point was 1e-4 short of the budget because Clarabel solved
the unscaled CCP steps only to "optimal_inaccurate".

The checks below do not use the solver's own residuals: feasibility, the KKT conditions
(multipliers by least squares, gradient and Hessian of log det F from the closed form of
DESIGN §5) and the second-order condition are computed here, and SciPy's SLSQP, started at
the answer and from random feasible plans, finds nothing lower.
"""

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import minimize

import control
from control.masking.ccp import CCPSolver, newton_polish
from control.masking.common import DC, polytope

# Transition counts n[u, i, j] (4 actions, 4 SINR bins) of the run that failed, and its
# estimated costs c(i, u) rounded to 4 digits (the failure does not depend on the rounding).
COUNTS = np.array(
    [
        [[26, 42, 0, 47], [21, 21, 0, 32], [17, 16, 0, 124], [16, 23, 0, 117]],
        [[69, 0, 45, 0], [49, 0, 24, 0], [37, 3, 118, 0], [30, 4, 122, 0]],
        [[0, 63, 5, 45], [0, 39, 1, 33], [0, 41, 2, 114], [0, 42, 2, 111]],
        [[68, 0, 44, 0], [50, 0, 24, 0], [39, 0, 118, 0], [32, 0, 124, 0]],
    ]
)
COST = np.array(
    [
        [0.02667, 0.04577, 0.008394, 0.001444],
        [0.02643, 0.05223, 0.007886, 0.001533],
        [0.01381, 0.02676, 0.005454, 0.0009554],
        [0.01515, 0.02474, 0.005576, 0.0008663],
    ]
)
BUDGET = 0.2
X, U = COST.shape


def empirical_mdp(alpha: float) -> control.MDP:
    """P = (n + alpha) / (sum_j n + X alpha): the posterior mean (as sim.analysis.run does)."""
    return control.MDP((COUNTS + alpha) / (COUNTS.sum(axis=2, keepdims=True) + X * alpha), COST)


def balance_matrix(P: np.ndarray) -> np.ndarray:
    """(X+1, X*U): rows pi_X(j) - sum_{i,u} P_ij(u) pi(i,u), then sum pi (built entry by entry)."""
    A = np.zeros((X + 1, X * U))
    for i in range(X):
        for u in range(U):
            A[i, i * U + u] += 1.0
            A[:X, i * U + u] -= P[u, i]
    A[X] = 1.0
    return A


def exact_logdet(x: np.ndarray, P: np.ndarray | None = None) -> float:
    """log det F (exact form, DESIGN §5) = -sum log pi(i,u) + X U^2 sum_j log pi_X(j)
    - U sum log P_ij(u); without P, up to that last (P-only) constant."""
    f = float(-np.sum(np.log(x)) + X * U**2 * np.sum(np.log(x.reshape(X, U).sum(1))))
    return f if P is None else f - U * float(np.sum(np.log(P)))


def exact_grad_hess(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    px = x.reshape(X, U).sum(1)
    S = np.kron(np.eye(X), np.ones((1, U)))
    g = -1.0 / x + np.repeat(X * U**2 / px, U)
    H = np.diag(1.0 / x**2) - X * U**2 * S.T @ np.diag(1.0 / px**2) @ S
    return g, H


@pytest.fixture(scope="module", params=[0.1, 5.0], ids=["alpha0.1", "alpha5"])
def solved(request):
    mdp = empirical_mdp(request.param)
    plan = control.solve_plan(mdp)
    prob = control.MaskingProblem(mdp, plan.pi)
    return mdp, plan, prob, prob.solve_budget(BUDGET)


def test_budgeted_plan_is_feasible_and_a_strict_local_minimum(solved):
    mdp, plan, prob, r = solved
    assert r.converged, r.status
    x = r.pi.ravel()
    cost0 = float(np.sum(COST * plan.pi))
    assert cost0 < 2e-3  # the regime of the bug: tiny costs, a relative budget
    A = balance_matrix(mdp.P)
    rhs = np.r_[np.zeros(X), 1.0]
    np.testing.assert_allclose(A @ x, rhs, atol=1e-12)  # stationary and normalised
    assert np.all(x > 0)
    c = COST.ravel()
    # on the budget, not over it (it was 8.6x over): relative rounding only
    assert c @ x == pytest.approx((1 + BUDGET) * cost0, rel=1e-10)
    assert r.budget_active and r.cost_perturbation == pytest.approx(BUDGET, rel=1e-9)
    # the objective is log det F (exact form) of this plan, by the closed form
    assert r.logdet == pytest.approx(exact_logdet(x, mdp.P), abs=1e-9)
    # KKT: grad + A^T nu + lam c = 0 with lam >= 0 (all x > 0: no bound multipliers)
    g, H = exact_grad_hess(x)
    G = np.vstack([A, c])
    mult, *_ = np.linalg.lstsq(G.T, -g, rcond=None)
    resid = np.max(np.abs(g + G.T @ mult)) / np.max(np.abs(g))
    assert resid <= 1e-9
    assert mult[-1] > 0  # the budget binds: more cost would lower log det F
    # second-order sufficient condition on the tangent space of the active constraints
    Z = null_space(G)
    assert np.linalg.eigvalsh(Z.T @ H @ Z)[0] > 0


def test_slsqp_finds_nothing_lower(solved):
    mdp, plan, prob, r = solved
    cost0 = float(np.sum(COST * plan.pi))
    A = balance_matrix(mdp.P)
    rhs = np.r_[np.zeros(X), 1.0]
    ctil = (COST.ravel() - cost0) / cost0  # c . x <= (1+b) cost0 on the simplex

    def slsqp(x0):
        res = minimize(
            exact_logdet,
            x0,
            jac=lambda x: exact_grad_hess(x)[0],
            method="SLSQP",
            bounds=[(1e-12, 1.0)] * (X * U),
            constraints=[
                {"type": "eq", "fun": lambda x: A[1:] @ x - rhs[1:], "jac": lambda x: A[1:]},
                {"type": "ineq", "fun": lambda x: BUDGET - ctil @ x, "jac": lambda x: -ctil[None]},
            ],
            options={"maxiter": 1000, "ftol": 1e-15},
        )
        x = res.x
        ok = np.max(np.abs(A @ x - rhs)) <= 1e-9 and ctil @ x <= BUDGET * (1 + 1e-9) and x.min() > 0
        return exact_logdet(x) if ok else np.inf

    f = exact_logdet(r.pi.ravel())
    # a local method started at the answer cannot go lower (beyond its own tolerance)
    assert slsqp(r.pi.ravel()) >= f - 1e-8 * abs(f)
    # nor from 40 random feasible plans (random policies, mixed with pi0 into the budget)
    rng = np.random.default_rng(3)
    best = np.inf
    for mu in rng.dirichlet(np.ones(U), size=(40, X)):
        x0 = control.stationary_occupation(mdp.P, mu).ravel()
        t = min(1.0, 0.99 * BUDGET / (ctil @ x0))
        best = min(best, slsqp(t * x0 + (1 - t) * plan.pi.ravel()))
    assert np.isfinite(best)
    assert f <= best + 1e-6 * max(1.0, abs(best))


def test_newton_polish_never_returns_a_point_over_the_budget():
    """From a point strictly inside the budget, the budget-free Newton system leads to the
    unconstrained minimiser (cost perturbation 9.36 > 0.2): that answer must be refused and
    the budget-active system solved instead."""
    mdp = empirical_mdp(0.1)
    plan = control.solve_plan(mdp)
    prob = control.MaskingProblem(mdp, plan.pi)
    r = prob.solve_budget(BUDGET)
    assert prob.b_max > 9  # the budget-free minimiser is far over the budget
    # 95 % of the answer + 5 % of pi0: interior (x > 0), cost perturbation 0.19
    x = 0.95 * r.pi.ravel() + 0.05 * plan.pi.ravel()
    budget_cost = (1 + BUDGET) * prob.cost0
    assert prob.poly.c @ x < budget_cost * (1 - 1e-3)
    xp = newton_polish(prob.poly, prob.dc, x, budget_cost=budget_cost, gamma=None, cost0=prob.cost0)
    assert xp is not None
    assert prob.poly.c @ xp <= budget_cost * (1 + 1e-12)
    np.testing.assert_allclose(xp, r.pi.ravel(), rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("start", ["pi0", "uniform"])
def test_ccp_alone_converges_on_small_costs(start):
    """Without the Newton polish the CCP itself descends to the answer (unscaled steps
    stalled at Clarabel's 'optimal_inaccurate' and oscillated for 300 iterations)."""
    mdp = empirical_mdp(0.1)
    plan = control.solve_plan(mdp)
    prob = control.MaskingProblem(mdp, plan.pi)
    solver = CCPSolver(prob.poly, prob.dc, cost0=prob.cost0, mode="budget")
    x0 = (
        plan.pi.ravel()
        if start == "pi0"
        else control.stationary_occupation(mdp.P, np.full((X, U), 1 / U)).ravel()
    )
    run = solver.run(x0, budget_cost=(1 + BUDGET) * prob.cost0, max_iter=50)
    assert run.converged, run.status
    f = prob.solve_budget(BUDGET).objective
    # CCP stops when its decrease is <= 1e-9 relative twice; its steps are Clarabel answers
    # (tolerance 1e-9), so it lies within ~1e-8 relative of the polished optimum
    assert run.objective == pytest.approx(f, rel=1e-8)
    assert prob.poly.c @ run.x <= (1 + BUDGET) * prob.cost0 * (1 + 1e-8)


@pytest.mark.parametrize("alpha", [0.1, 0.5, 1.0, 2.0, 5.0])
def test_prior_sweep_converges_at_every_alpha(alpha):
    """The sweep of sim.analysis.run.prior_sensitivity: every alpha gives a converged plan on the
    budget (b = 0.2 < b_max)."""
    mdp = empirical_mdp(alpha)
    plan = control.solve_plan(mdp)
    prob = control.MaskingProblem(mdp, plan.pi)
    assert prob.b_max > BUDGET
    r = prob.solve_budget(BUDGET)
    assert r.converged, r.status
    assert r.cost <= (1 + BUDGET) * prob.cost0 * (1 + 1e-10)
    assert r.kkt_residual <= 1e-9


@pytest.mark.parametrize("pi_min", [0.0, 5e-4])
def test_scaled_steps_match_a_direct_convex_solve(pi_min):
    """A fully convex L (a, b < 0: -2 sum log pi_X - sum log pi, nothing linearised) by the
    CCP in its scaled variables against one cvxpy solve of the unscaled problem (Clarabel at
    1e-12; at its default 1e-8 the unscaled reference itself is off by 3e-8 relative). The
    floor 5e-4 binds (the free optimum has min pi = 2.5e-4); 1e-3 would be infeasible."""
    mdp = empirical_mdp(0.1)
    plan = control.solve_plan(mdp)
    poly = polytope(mdp)
    cost0 = float(np.sum(COST * plan.pi))
    dc = DC(-2.0, -1.0)
    solver = CCPSolver(poly, dc, cost0=cost0, mode="budget", pi_min=pi_min)
    run = solver.run(plan.pi.ravel(), budget_cost=(1 + BUDGET) * cost0, max_iter=20)
    assert run.converged, run.status
    x = cp.Variable(X * U)
    A = balance_matrix(mdp.P)
    prob = cp.Problem(
        cp.Minimize(-2.0 * cp.sum(cp.log(poly.S @ x)) - cp.sum(cp.log(x))),
        [A @ x == np.r_[np.zeros(X), 1.0], COST.ravel() @ x <= (1 + BUDGET) * cost0, x >= pi_min],
    )
    prob.solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, max_iter=500
    )
    assert prob.status == cp.OPTIMAL
    # the CCP's steps are Clarabel answers at 1e-9: ~1e-10 relative in f, ~1e-7 in x
    assert run.objective == pytest.approx(prob.value, rel=1e-9)
    np.testing.assert_allclose(run.x, x.value, atol=1e-6)
    if pi_min > 0:
        assert run.x.min() == pytest.approx(pi_min, rel=1e-6)


@pytest.mark.slow
def test_budget_solve_converges_on_a_50x8_model():
    """The scaled steps at the other end of the size range: on a 50x8 random MDP (a = 3200)
    the budget solve from "pi0" and "uniform" at b = 0.05 is a converged KKT point (before
    the objective was divided by its largest coefficient, Clarabel stopped with
    'InsufficientProgress' on y-scaled steps; the unscaled steps ended unconverged here)."""
    mdp = control.random_mdp(50, 8, np.random.default_rng(0))
    plan = control.solve_plan(mdp)
    prob = control.MaskingProblem(mdp, plan.pi, n_random_starts=0)
    r = prob.solve_budget(0.05, starts=("pi0", "uniform"))
    assert r.converged, r.status
    assert r.budget_active and r.cost <= 1.05 * prob.cost0 * (1 + 1e-10)
    assert r.kkt_residual <= 1e-9
