"""EM under a known confusion matrix against the biased naive count estimate."""

import numpy as np
import pytest
from scipy import stats

import adversary as adv
from control import stationary_occupation

CS = np.array([[0.85, 0.10, 0.05], [0.10, 0.80, 0.10], [0.05, 0.10, 0.85]])
CA = np.array([[0.95, 0.05], [0.05, 0.95]])


def _naive_limit(P, mu, Cs, Ca):
    """Closed form: the count MLE on misread labels converges to the P of the observed
    pair law Q[o, o'] = sum_{m,n} pi_m B[m, o] A[m, n] B[n, o']  (Q = B^T diag(pi) A B)."""
    U, X, _ = P.shape
    A = np.einsum("uij,jv->iujv", P, mu).reshape(X * U, X * U)
    pi = stationary_occupation(P, mu).ravel()
    B = np.kron(Cs, Ca)
    Q = B.T @ (pi[:, None] * A) @ B
    QP = Q.reshape(X, U, X, U).sum(axis=3).transpose(1, 0, 2)
    return QP / QP.sum(axis=2, keepdims=True)


@pytest.mark.slow
def test_em_recovers_P_where_the_naive_estimate_is_biased(small_mdp, small_policy):
    conf = adv.Confusion(states=CS, actions=CA)
    R, n = 8, 5000
    rng = np.random.default_rng(9)
    em_P, naive_P = [], []
    for _ in range(R):
        seen = adv.observe(adv.sample_trajectory(small_mdp, small_policy, n, rng), conf, rng)
        em = adv.estimate_em(seen, 3, 2, conf)
        assert em.info["converged"]
        em_P.append(em.P)
        naive_P.append(adv.estimate_mle(seen, 3, 2).P)
    em_P, naive_P = np.array(em_P), np.array(naive_P)
    # t-test per entry over R runs, Bonferroni over the 18 entries at family level 1e-3
    t_crit = stats.t.ppf(1 - 1e-3 / (2 * 18), R - 1)
    em_se = em_P.std(axis=0, ddof=1) / np.sqrt(R)
    assert np.all(np.abs(em_P.mean(axis=0) - small_mdp.P) <= t_crit * em_se)
    naive_se = naive_P.std(axis=0, ddof=1) / np.sqrt(R)
    limit = _naive_limit(small_mdp.P, small_policy, CS, CA)
    assert np.all(np.abs(naive_P.mean(axis=0) - limit) <= t_crit * naive_se)
    # the naive estimate is biased: its mean is off P far beyond its own sampling error
    bias = np.abs(limit - small_mdp.P).max()
    assert bias > 0.05
    assert np.abs(naive_P.mean(axis=0) - small_mdp.P).max() > 10 * naive_se.max()
    # and the EM error (TV summed over rows) is below the naive one in every run
    tv_em = 0.5 * np.abs(em_P - small_mdp.P).sum(axis=3).sum(axis=(1, 2))
    tv_naive = 0.5 * np.abs(naive_P - small_mdp.P).sum(axis=3).sum(axis=(1, 2))
    assert np.mean(tv_em < tv_naive) >= 0.75


def test_em_with_perfect_observation_is_the_count_mle(small_mdp, small_policy):
    traj = adv.sample_trajectory(small_mdp, small_policy, 2000, np.random.default_rng(1))
    em = adv.estimate_em(traj, 3, 2, adv.Confusion(), tol=1e-12)
    mle = adv.estimate_mle(traj, 3, 2)
    np.testing.assert_allclose(em.P, mle.P, atol=1e-12)
    np.testing.assert_allclose(em.policy, mle.policy, atol=1e-12)
    np.testing.assert_allclose(em.transition_counts, mle.transition_counts, atol=1e-9)
    assert em.info["iterations"] <= 3


def test_em_log_likelihood_matches_brute_force_on_a_short_sequence():
    # forward algorithm vs explicit sum over all M^(n+1) hidden paths (M = 2, n = 5)
    A = np.array([[0.7, 0.3], [0.2, 0.8]])
    rho = np.array([0.4, 0.6])
    B = np.array([[0.9, 0.1], [0.3, 0.7]])
    o = np.array([0, 1, 1, 0, 1, 0])
    from adversary.em import forward_backward

    _, gamma0, loglik = forward_backward(A, rho, B[:, o].T)
    total, post0 = 0.0, np.zeros(2)
    for path in np.ndindex(*(2,) * o.size):
        p = rho[path[0]] * B[path[0], o[0]]
        for k in range(1, o.size):
            p *= A[path[k - 1], path[k]] * B[path[k], o[k]]
        total += p
        post0[path[0]] += p
    assert loglik == pytest.approx(np.log(total), rel=1e-12)
    np.testing.assert_allclose(gamma0, post0 / total, rtol=1e-12)


def _scaled_forward_backward(A, rho, Bo):
    """Reference: Rabiner's scaled recursions, one step at a time."""
    T, M = Bo.shape
    alpha, beta, c = np.empty((T, M)), np.empty((T, M)), np.empty(T)
    a = rho * Bo[0]
    c[0] = a.sum()
    alpha[0] = a / c[0]
    for k in range(1, T):
        a = (alpha[k - 1] @ A) * Bo[k]
        c[k] = a.sum()
        alpha[k] = a / c[k]
    beta[-1] = 1.0
    for k in range(T - 2, -1, -1):
        beta[k] = A @ (Bo[k + 1] * beta[k + 1]) / c[k + 1]
    xi = A * (alpha[:-1].T @ (Bo[1:] * beta[1:] / c[1:, None]))
    return xi, alpha[0] * beta[0], np.log(c).sum()


@pytest.mark.parametrize("blocked", [True, False])
def test_blocked_forward_backward_equals_the_scaled_recursions(blocked, monkeypatch):
    from adversary import em

    if not blocked:
        monkeypatch.setattr(em, "BLOCKED_MAX_STATES", 0)
    rng = np.random.default_rng(3)
    M, n = 6, 3000
    A = rng.dirichlet(np.ones(M), size=M)
    rho = rng.dirichlet(np.ones(M))
    Bo = rng.dirichlet(np.ones(M) * 3, size=M)[:, rng.integers(0, M, n + 1)].T
    xi, g0, ll = em.forward_backward(A, rho, Bo)
    xi_r, g0_r, ll_r = _scaled_forward_backward(A, rho, Bo)
    np.testing.assert_allclose(xi, xi_r, rtol=1e-9)
    np.testing.assert_allclose(g0, g0_r, rtol=1e-9)
    assert ll == pytest.approx(ll_r, rel=1e-12)


def test_em_keeps_the_uniform_guess_for_a_state_never_observed():
    # states read without error and state 2 never seen: its hidden rows have no expected
    # visit, so (as in the count MLE) they hold 1/K with zero row count, never NaN
    conf = adv.Confusion(actions=CA)
    seen = adv.Trajectory([0, 1, 0, 1, 1, 0], [0, 1, 1, 0, 0, 1])
    em = adv.estimate_em(seen, 3, 2, conf)
    assert em.info["converged"]
    np.testing.assert_array_equal(em.P[:, 2], np.full((2, 3), 1 / 3))
    np.testing.assert_array_equal(em.policy[2], [0.5, 0.5])
    assert em.policy_row_counts[2] == 0 and np.all(em.P_row_counts[:, 2] == 0)
    assert np.all(np.isfinite(em.A))
