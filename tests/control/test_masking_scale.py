"""The Newton route of the masking solver (barrier Newton CCP steps, policy-iteration LP
steps, rank-one edge search, block-structured KKT polish) against independent references."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

import control
from control import fisher
from control.masking import MaskingProblem
from control.masking.barrier import barrier_newton, lagrangian_lp
from control.masking.edges import deterministic_occupation, near_px_cost
from control.masking.polish import newton_polish


def balance_rows(mdp):
    X, U = mdp.n_states, mdp.n_actions
    A = np.kron(np.eye(X), np.ones((1, U))) - np.transpose(mdp.P, (2, 1, 0)).reshape(X, X * U)
    return np.vstack([A[:-1], np.ones((1, X * U))]), np.r_[np.zeros(X - 1), 1.0]


@pytest.fixture(scope="module")
def large():
    """A 100 x 4 exact-form budget problem (b = 0.2), solved from the "pi0" start."""
    mdp = control.random_mdp(100, 4, np.random.default_rng(100))
    pi0 = control.solve_plan(mdp).pi
    # b_max from the "pi0" and "uniform" starts only: the test needs a KKT point, not the best
    prob = MaskingProblem(mdp, pi0, fisher_form="exact", n_random_starts=0)
    return mdp, pi0, prob, prob.solve_budget(0.2, starts=("pi0",))


def test_100x4_answer_is_a_kkt_point(large):
    """Stationarity recomputed here from fisher.logdet_grad: grad L + A^T nu + lam c = 0
    with lam >= 0 on the active budget; the plan is strictly positive (exact form)."""
    mdp, pi0, prob, r = large
    assert r.converged and r.budget_active
    assert r.kkt_residual <= 1e-9
    g = fisher.logdet_grad(r.pi, mdp.P, "exact", "both").ravel()
    A, _ = balance_rows(mdp)
    M = np.hstack([A.T, mdp.c.ravel()[:, None]])
    z = np.linalg.lstsq(M, -g, rcond=None)[0]
    assert z[-1] > 0
    assert np.max(np.abs(g + M @ z)) / np.max(np.abs(g)) <= 1e-9
    assert np.sum(mdp.c * r.pi) == pytest.approx(1.2 * np.sum(mdp.c * pi0), rel=1e-10)
    assert r.pi.min() > 0


def test_100x4_answer_is_a_fixed_point_of_the_clarabel_ccp_step(large):
    """Second route: the CCP subproblem linearised at the answer, solved by cvxpy + Clarabel
    (the exponential-cone route), returns the answer itself (a KKT point of a DC problem is
    a fixed point of its CCP map), to Clarabel's accuracy."""
    mdp, pi0, prob, r = large
    X, U = mdp.n_states, mdp.n_actions
    x = r.pi.ravel()
    px = r.pi.sum(axis=1)
    a = prob.dc.a
    A, rhs = balance_rows(mdp)
    cost0 = np.sum(mdp.c * pi0)
    # in y = x / x*: min a sum_i mu(u|i) y - sum log y (the linearised concave part)
    y = cp.Variable(X * U)
    w = a * np.repeat(1.0 / px, U) * x
    problem = cp.Problem(
        cp.Minimize(w @ y / a - cp.sum(cp.log(y)) / a),
        [(A * x) @ y == rhs, (mdp.c.ravel() * x) @ y <= 1.2 * cost0],
    )
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert problem.status == cp.OPTIMAL
    at_answer = (w @ np.ones(X * U)) / a  # the subproblem's objective at y = 1 (x = x*)
    # x* is the subproblem's minimiser: Clarabel finds nothing lower (beyond its tolerance)
    # and its minimiser is x* to the accuracy an interior-point solve reaches (flat
    # directions of the log barrier weighted 1/a = 1/1600)
    assert at_answer <= problem.value + 1e-8 * abs(problem.value)
    np.testing.assert_allclose(y.value, 1.0, atol=1e-3)  # measured: 1.5e-4


def test_barrier_newton_matches_clarabel():
    """min w . y - sum log y s.t. G y = h against cvxpy + Clarabel on a random instance."""
    rng = np.random.default_rng(3)
    mdp = control.random_mdp(12, 3, rng)
    A, h = balance_rows(mdp)
    s = rng.uniform(0.5, 2.0, size=36) / 36
    G = A * s
    w = rng.uniform(0.5, 3.0, size=36)
    y, nu, _ = barrier_newton(G, h, w, np.ones(36))
    v = cp.Variable(36)
    cp.Problem(cp.Minimize(w @ v - cp.sum(cp.log(v))), [G @ v == h]).solve(
        solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11
    )
    np.testing.assert_allclose(y, v.value, rtol=1e-6)
    np.testing.assert_allclose(w - 1.0 / y + G.T @ nu, 0.0, atol=1e-10)


def test_lagrangian_lp_matches_highs():
    """The budgeted LP by policy iteration on the Lagrangian against HiGHS."""
    rng = np.random.default_rng(5)
    mdp = control.random_mdp(20, 3, rng)
    A, h = balance_rows(mdp)
    w = rng.uniform(size=(20, 3))
    pi0 = control.solve_plan(mdp).pi
    cost0 = np.sum(mdp.c * pi0)
    ctil = (mdp.c - cost0) / cost0
    for beta in (0.05, 0.3, None):
        x, lam = lagrangian_lp(mdp.P, w, ctil, beta)
        ub = {} if beta is None else {"A_ub": ctil.ravel()[None], "b_ub": [beta]}
        ref = linprog(w.ravel(), A_eq=A, b_eq=h, bounds=(0, None), method="highs", **ub)
        assert ref.status == 0
        assert w.ravel() @ x == pytest.approx(ref.fun, rel=1e-10)
        np.testing.assert_allclose(A @ x, h, atol=1e-12)
        if beta is not None:
            assert ctil.ravel() @ x <= beta + 1e-12
            assert lam == pytest.approx(-ref.ineqlin.marginals[0], rel=1e-6, abs=1e-12)


def test_rank_one_occupations_match_direct_solves():
    mdp = control.random_mdp(30, 4, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    bases = [rng.integers(0, 4, 30), rng.integers(0, 4, 30)]
    D = np.array([b.copy() for b in bases for _ in range(10)])
    for k in range(D.shape[0]):
        if k % 10:
            D[k, k % 30] = (D[k, k % 30] + 1 + k % 3) % 4
    px, cost = near_px_cost(mdp.P, mdp.c, bases, D)
    pi = deterministic_occupation(mdp.P, D)
    np.testing.assert_allclose(px, pi.sum(axis=2), atol=1e-14)
    np.testing.assert_allclose(cost, np.einsum("kiu,iu->k", pi, mdp.c), atol=1e-14)


def test_structured_polish_equals_the_dense_one():
    """The Schur-complement KKT solves and the inertia check give the dense route's point."""
    mdp = control.random_mdp(10, 4, np.random.default_rng(10))
    pi0 = control.solve_plan(mdp).pi
    prob = MaskingProblem(mdp, pi0)
    r = prob.solve_budget(0.3 * prob.b_max, starts=("pi0",))
    x = (
        0.9 * r.pi.ravel()
        + 0.1 * control.stationary_occupation(mdp.P, np.full((10, 4), 0.25)).ravel()
    )
    kw = {"budget_cost": (1 + 0.3 * prob.b_max) * prob.cost0, "gamma": None, "cost0": prob.cost0}
    xs = newton_polish(prob.poly, prob.dc, x, structured=True, **kw)
    xd = newton_polish(prob.poly, prob.dc, x, structured=False, **kw)
    assert xs is not None and xd is not None
    np.testing.assert_allclose(xs, xd, rtol=1e-10, atol=1e-15)


def test_routes_agree_on_a_small_problem():
    """Both routes from every documented start on a 6 x 3 model: the same best objective."""
    mdp = control.random_mdp(6, 3, np.random.default_rng(10))
    pi0 = control.solve_plan(mdp).pi
    new = MaskingProblem(mdp, pi0, solver="newton")
    old = MaskingProblem(mdp, pi0, solver="clarabel")
    assert new.b_max == pytest.approx(old.b_max, rel=1e-9)
    rn, ro = new.solve_budget(0.2), old.solve_budget(0.2)
    assert rn.objective <= ro.objective + 1e-6 * abs(ro.objective)
    assert rn.kkt_residual <= 1e-9


def test_unknown_solver_is_refused():
    mdp = control.random_mdp(4, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="solver"):
        MaskingProblem(mdp, control.solve_plan(mdp).pi, solver="ipopt")
