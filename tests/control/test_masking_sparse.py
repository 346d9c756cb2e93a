"""The Newton route on sparse, nearly decomposable MDPs (issue 17.4, docs/masking.md).

``control.feature_state_mdp(20, default_rng(20))`` is the smallest of the masking benchmark's
feature-state MDPs on which the Newton route failed before the fix ("subproblem Newton step
failed (budget-free step)", KKT residual 0.33, objective 13629.9 against the Clarabel
route's 6901.4, b_max 1.39 against 0.315): the references here are the Clarabel route (a
second algorithm for every CCP step), a KKT check computed in the test from
``fisher.logdet_grad``, and cvxpy + Clarabel on one CCP step."""

import cvxpy as cp
import numpy as np
import pytest

import control
from control import fisher
from control.masking import MaskingProblem
from control.masking.barrier import SCALE_FLOOR, barrier_homotopy, barrier_newton
from control.masking.common import uniform_policy_plan


def balance_rows(mdp):
    X, U = mdp.n_states, mdp.n_actions
    A = np.kron(np.eye(X), np.ones((1, U))) - np.transpose(mdp.P, (2, 1, 0)).reshape(X, X * U)
    return np.vstack([A[:-1], np.ones((1, X * U))]), np.r_[np.zeros(X - 1), 1.0]


@pytest.fixture(scope="module")
def sparse():
    mdp = control.feature_state_mdp(20, np.random.default_rng(20))
    pi0 = control.solve_plan(mdp).pi
    newton = MaskingProblem(mdp, pi0, fisher_form="exact", solver="newton")
    clarabel = MaskingProblem(mdp, pi0, fisher_form="exact", solver="clarabel")
    return mdp, pi0, newton, clarabel, newton.solve_budget(0.2), clarabel.solve_budget(0.2)


def test_feature_state_mdp_has_the_documented_level_law():
    """Summed over the next bin, a row's level law is (1 - leak) Pl + leak / L (closed form:
    the level kept w.p. 0.95, else a neighbour; the leak spread uniformly)."""
    leak, n_core, L = 1e-3, 10, 5
    mdp = control.feature_state_mdp(n_core * L, np.random.default_rng(0), leak=leak)
    P = mdp.P.reshape(4, n_core * L, n_core, L).sum(axis=2)  # (u, (i, l), l')
    Pl = np.zeros((L, L))
    for lev in range(L):
        nb = [v for v in (lev - 1, lev + 1) if 0 <= v < L]
        Pl[lev, lev] = 0.95
        Pl[lev, nb] = 0.05 / len(nb)
    want = (1 - leak) * Pl + leak / L
    levels = np.arange(n_core * L) % L
    np.testing.assert_allclose(P, np.broadcast_to(want[levels], P.shape), atol=1e-15)
    np.testing.assert_allclose(mdp.P.sum(axis=2), 1.0, atol=1e-14)
    assert mdp.P.min() == pytest.approx(leak / (n_core * L))
    with pytest.raises(ValueError, match="multiple of n_core"):
        control.feature_state_mdp(25, np.random.default_rng(0))


def test_newton_route_agrees_with_clarabel_route(sparse):
    mdp, pi0, newton, clarabel, rn, rc = sparse
    assert rn.converged and rc.converged
    assert newton.b_max == pytest.approx(clarabel.b_max, rel=1e-8)
    assert rn.objective == pytest.approx(rc.objective, rel=1e-10)
    assert rn.kkt_residual <= 1e-12


def test_answer_is_a_kkt_point(sparse):
    """Stationarity recomputed here: grad L + A^T nu + lam c = 0, lam > 0, on the budget."""
    mdp, pi0, _, _, r, _ = sparse
    g = fisher.logdet_grad(r.pi, mdp.P, "exact", "both").ravel()
    A, h = balance_rows(mdp)
    M = np.hstack([A.T, mdp.c.ravel()[:, None]])
    z = np.linalg.lstsq(M, -g, rcond=None)[0]
    assert z[-1] > 0
    assert np.max(np.abs(g + M @ z)) / np.max(np.abs(g)) <= 1e-9
    np.testing.assert_allclose(A @ r.pi.ravel(), h, atol=1e-12)
    assert np.sum(mdp.c * r.pi) == pytest.approx(1.2 * np.sum(mdp.c * pi0), rel=1e-10)
    assert r.pi.min() > 0


def test_every_start_converges(sparse):
    """The "pi0" start (a vertex) failed its first step before; now each start alone ends
    at a KKT point of the budget problem."""
    _, _, newton, _, _, _ = sparse
    for name in newton._starts_with(None, None, 0.2):
        r = newton.solve_budget(0.2, starts=(name,))
        assert r.converged, (name, r.status)
        assert r.kkt_residual <= 1e-12


def pi0_step(mdp, pi0, prob):
    """The budget-free CCP step at the vertex pi0, in y = x / s: (G, h, w, y0)."""
    x = pi0.ravel()
    s = np.maximum(x, SCALE_FLOOR / x.size)
    w = prob.dc.concave_grad(x, mdp.n_states) * s / prob.dc.convex_b
    A, h = balance_rows(mdp)
    x0 = (1 - SCALE_FLOOR) * x + SCALE_FLOOR * uniform_policy_plan(mdp).ravel()
    return A * s, h, w, x0 / s


def step_reference(G, h, w):
    # divided by max w, as the Clarabel route does (unscaled, Clarabel ends "inaccurate")
    v, kappa = cp.Variable(G.shape[1]), float(np.max(w))
    prob = cp.Problem(cp.Minimize((w @ v - cp.sum(cp.log(v))) / kappa), [G @ v == h])
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert prob.status == cp.OPTIMAL
    return v.value, w @ v.value - np.sum(np.log(v.value))


def test_pi0_step_stops_at_the_roundoff_floor(sparse):
    """The step whose dual residual stalled at ~1e-10 (terms of 1e6 cancel) against the
    absolute 1e-12: it now stops, at Clarabel's minimiser of the same step."""
    mdp, pi0, newton, _, _, _ = sparse
    G, h, w, y0 = pi0_step(mdp, pi0, newton)
    y, nu, _ = barrier_newton(G, h, w, y0)
    ref, f_ref = step_reference(G, h, w)
    f = w @ y - np.sum(np.log(y))
    # Clarabel finds nothing lower; its minimiser is only ~1e-2 accurate in the step's flat
    # directions (measured 1.1e-2 relative), so the point is checked by its own KKT system
    assert f <= f_ref + 1e-9 * abs(f_ref)
    np.testing.assert_allclose(y, ref, rtol=5e-2)
    np.testing.assert_allclose(G @ y, h, atol=1e-12)
    mult = np.linalg.lstsq(G.T, 1.0 / y - w, rcond=None)[0]  # fitted here, not Newton's nu
    assert np.max(np.abs(y * (w - 1.0 / y + G.T @ mult))) <= 1e-8


def test_continuation_reaches_the_same_step_answer(sparse):
    """The continuation w0 -> w alone (no Newton from the start) ends at the same minimiser."""
    mdp, pi0, newton, _, _, _ = sparse
    G, h, w, y0 = pi0_step(mdp, pi0, newton)
    y, nu, _ = barrier_homotopy(G, h, w, y0, newton_first=False)
    yd, _, _ = barrier_newton(G, h, w, y0)
    np.testing.assert_allclose(y, yd, rtol=1e-8)
    np.testing.assert_allclose(G @ y, h, atol=1e-12)
    assert np.max(np.abs(y * (w - 1.0 / y + G.T @ nu))) <= 1e-8
