"""Algorithm 2 (alg:BCDTransition) for eq:ECCMLogTransition: the P-step against a second
solver, monotone decrease on the iterates, P row-stochastic and positive, pi stationary."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.special import softmax

import control
from control.masking.transition import TransitionStep


@pytest.fixture(scope="module")
def small():
    """A 3-state, 2-action random MDP (all P > 0) and its LP plan."""
    mdp = control.random_mdp(3, 2, np.random.default_rng(7))
    return mdp, control.solve_plan(mdp)


def _J(mdp, pi0, pi, P, g1, g2):
    """eq:ECCMLogTransition with the exact form, written out here:
    (c0.(pi-pi0))^2 + g1 sum|P-P0| + g2 (-sum log pi + X U^2 sum log pi_X - U sum log P)."""
    X, U = mdp.n_states, mdp.n_actions
    d = np.sum(mdp.c * (pi - pi0))
    T = -np.sum(np.log(pi)) + X * U * U * np.sum(np.log(pi.sum(1))) - U * np.sum(np.log(P))
    return d * d + g1 * np.sum(np.abs(P - mdp.P)) + g2 * T


def test_p_step_matches_a_first_order_solver_and_is_feasible(small):
    mdp, _ = small
    U, X, _ = mdp.P.shape
    mu = np.random.default_rng(8).dirichlet(np.ones(U), size=X)
    pi = control.stationary_occupation(mdp.P, mu)
    g1, g2, pw = 0.05, 0.01, float(U)
    P_ours, status = TransitionStep(mdp.P, pw).solve(pi, g1, g2)
    assert status == "optimal"
    assert np.all(P_ours > 0)
    np.testing.assert_allclose(P_ours.sum(axis=2), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("uij,iu->j", P_ours, pi), pi.sum(1), atol=1e-8)
    # second algorithm: SCS (ADMM, first order) on the split form P = P0 + dp - dm
    dp = cp.Variable((U * X, X), nonneg=True)
    dm = cp.Variable((U * X, X), nonneg=True)
    R = mdp.P.reshape(U * X, X) + dp - dm
    w = pi.T.ravel()
    prob = cp.Problem(
        cp.Minimize(g1 * cp.sum(dp + dm) - g2 * pw * cp.sum(cp.log(R))),
        [cp.sum(R, axis=1) == 1, R.T @ w == pi.sum(1)],
    )
    prob.solve(solver=cp.SCS, eps_abs=1e-9, eps_rel=1e-9, max_iters=200000)
    assert prob.status == "optimal"
    ours = g1 * np.sum(np.abs(P_ours - mdp.P)) - g2 * pw * np.sum(np.log(P_ours))
    # one convex problem, two algorithms: values agree to SCS's accuracy (~1e-6 relative)
    assert ours == pytest.approx(prob.value, rel=1e-5)
    np.testing.assert_allclose(P_ours.reshape(U * X, X), R.value, atol=1e-4)


@pytest.mark.parametrize("seed", [1, 2])
def test_monotone_feasible_iterates_from_random_starts(small, seed):
    mdp, plan = small
    g1, g2 = 0.05, 0.01
    r = control.mask_transitions(
        mdp, plan.pi, gamma1=g1, gamma2=g2, init="random", rng=np.random.default_rng(seed)
    )
    vals = np.array([_J(mdp, plan.pi, pi, P, g1, g2) for pi, P in r.iterates])
    np.testing.assert_allclose(vals, r.history, rtol=1e-10)
    # each block step starts at a feasible point (Clarabel accuracy ~1e-10)
    assert np.all(np.diff(vals) <= 1e-9 * np.abs(vals[:-1]).clip(1.0))
    assert vals[-1] < vals[0]
    for pi, P in r.iterates:
        assert np.all(P > 0)
        np.testing.assert_allclose(P.sum(axis=2), 1.0, atol=1e-12)
        inflow = np.einsum("uij,iu->j", P, pi)
        np.testing.assert_allclose(pi.sum(axis=1), inflow, atol=1e-8)  # pi stationary for P
        assert pi.sum() == pytest.approx(1.0, abs=1e-12) and np.all(pi >= 0)
    assert r.converged, r.status
    assert r.balance_gap <= 1e-8 and r.row_sum_gap <= 1e-12 and r.min_P > 0


def test_stops_at_a_block_stationary_point_on_the_paper_model():
    mdp = control.paper_model()
    plan = control.solve_plan(mdp)
    r = control.mask_transitions(mdp, plan.pi, gamma1=1e-2, gamma2=1e-3)
    assert r.converged, r.status
    assert r.residual_pi <= 1e-6  # KKT of the pi-block (CCP + Newton polish)
    assert r.residual_P <= 1e-4  # KKT of the P-block (Clarabel, interior point)
    assert np.isfinite(r.residual_joint)  # reported: BCD guarantees block-wise optimality
    # the answer is a fixed point: more iterations from it change J by no more than the
    # P-step's resolution and stop at once. P itself is pinned down only to ~1e-4: the l1
    # term leaves J flat along some directions of P, and two Clarabel solves of the same
    # P-step at r.pi (tolerances 1e-9 and 1e-11) differ by 6e-5..3e-4 in ||.||_1 with J
    # 4e-10..9e-10 apart; bounds: 5x those spreads
    again = control.mask_transitions(
        mdp, plan.pi, gamma1=1e-2, gamma2=1e-3, P_init=r.P, pi_init=r.pi, max_iter=3
    )
    assert again.converged and again.iterations <= 2, again.status
    assert again.objective <= r.objective + 1e-9 * abs(r.objective)
    assert again.objective >= r.objective - 5e-9
    assert np.sum(np.abs(again.P - r.P)) <= 1.5e-3


def test_bad_input(small):
    mdp, plan = small
    with pytest.raises(ValueError, match="gamma2"):
        control.mask_transitions(mdp, plan.pi, gamma1=1.0, gamma2=-1.0)
    P = mdp.P.copy()
    P[0, 0] = [1.0, 0.0, 0.0]
    zero = control.MDP(P, mdp.c)
    with pytest.raises(ValueError, match="zero entries"):
        control.mask_transitions(zero, control.solve_plan(zero).pi, gamma1=1.0, gamma2=1.0)
    with pytest.raises(ValueError, match="together"):
        control.mask_transitions(mdp, plan.pi, gamma1=1.0, gamma2=1.0, P_init=mdp.P)


def test_joint_residual_detects_that_the_bcd_point_is_not_jointly_stationary():
    """The balance constraint couples pi and P, so a BCD fixed point need not be a KKT
    point of eq:ECCMLogTransition. Independent check of the reported residual_joint: with
    the plan written as mu (softmax logits) and pi the stationary law of P under mu (always
    feasible), a central-difference gradient step in the logits of P lowers J."""
    mdp = control.paper_model()
    plan = control.solve_plan(mdp)
    g1, g2 = 1e-2, 1e-3
    r = control.mask_transitions(mdp, plan.pi, gamma1=g1, gamma2=g2)
    assert r.converged and r.residual <= 1e-4 and r.residual_joint > 0.1
    term = control.library_term("exact", mdp.n_states, mdp.n_actions)

    def J(phi):
        P = softmax(phi, axis=2)
        pi = control.stationary_occupation(P, r.policy)
        return control.eccm_log_transition(
            pi, P, c0=mdp.c, pi0=plan.pi, P0=mdp.P, gamma1=g1, gamma2=g2, term=term
        ).total

    phi0 = np.log(r.P)
    free = ~(np.abs(r.P - mdp.P) <= 1e-6).any(axis=2)  # rows off the l1 kinks: J smooth
    grad = np.zeros_like(phi0)
    h = 1e-6
    for u, i in zip(*np.nonzero(free), strict=True):
        for j in range(mdp.n_states):
            e = np.zeros_like(phi0)
            e[u, i, j] = h
            grad[u, i, j] = (J(phi0 + e) - J(phi0 - e)) / (2 * h)
    step = 1e-3 / np.max(np.abs(grad))
    drop = J(phi0) - J(phi0 - step * grad)
    # first order: drop ~ step * ||grad||^2; a stationary point would give O(step^2)
    assert drop > 0.5 * step * np.sum(grad**2) > 1e-6


def test_a_fisher_term_without_log_p_is_refused():
    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    with pytest.raises(ValueError, match="no log P part"):
        control.mask_transitions(mdp, pi0, gamma1=1.0, gamma2=1e-3, fisher="structured_mu")
