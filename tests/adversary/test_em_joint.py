"""EM with the state confusion estimated jointly (adversary.em_joint): recovery of a known
HMM's mu, P and state confusion within the observed-FIM (CRB) error, the action confusion's
non-identifiability as an exact likelihood ridge, and the methods' agreement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import control
from adversary import (
    Confusion,
    estimate_em_joint,
    hmm_log_likelihood,
    observe,
    sample_trajectory,
)
from adversary.hmm_fisher import observed_fim

X, U = 3, 2


@pytest.fixture(scope="module")
def hmm():
    rng = np.random.default_rng(7)
    P = 0.9 * rng.dirichlet(np.ones(X) * 0.8, size=(U, X)) + 0.1 / X
    mu = rng.dirichlet(np.ones(U) * 3, size=X)
    Cs = 0.9 * np.eye(X) + 0.1 / X
    Ca = 0.9 * np.eye(U) + 0.1 / U
    return control.MDP(P=P, c=np.ones((X, U))), mu, Cs, Ca


def _theta(mu, P, Cs):
    return np.concatenate(
        [mu[:, :-1].ravel(), P[..., :-1].transpose(1, 0, 2).ravel(), Cs[:, :-1].ravel()]
    )


@pytest.mark.slow
def test_joint_em_recovers_mu_p_and_the_state_confusion_within_the_crb(hmm):
    mdp, mu, Cs, Ca = hmm
    conf = Confusion(states=Cs, actions=Ca)
    fim = observed_fim(
        mdp, mu, conf, n_steps=1000, n_runs=300, rng=np.random.default_rng(1),
        with_state_confusion=True,
    )  # fmt: skip
    F = fim.F
    p = F.shape[0]
    assert np.linalg.eigvalsh(F)[0] > 0.02  # identified: the FIM is well conditioned
    N = 10_000
    truth = _theta(mu, mdp.P, Cs)
    qs = []
    for seed in (100, 101):
        rng = np.random.default_rng(seed)
        obs = observe(sample_trajectory(mdp, mu, N, rng), conf, rng)
        r = estimate_em_joint(obs, X, U, Ca, 0.8 * np.eye(X) + 0.2 / X, method="lbfgs")
        assert r.converged
        d = _theta(r.estimate.policy, r.estimate.P, r.state_confusion) - truth
        qs.append(N * d @ F @ d)
    # asymptotically N d' F d ~ chi2_p; F is a 300-run Monte Carlo mean (relative error of
    # its quadratic forms ~ sqrt(2/300) = 8 %), so the 99.9 % quantile is widened by 25 %
    bound = stats.chi2.ppf(0.999, p) * 1.25
    assert max(qs) < bound, (qs, bound)
    # and the pair is not degenerate-small either (both below the 0.1 % lower quantile
    # would mean the errors are not at the CRB's scale)
    assert max(qs) > stats.chi2.ppf(0.001, p) * 0.75, qs


def test_methods_reach_the_same_maximum_and_squarem_is_monotone(hmm):
    mdp, mu, Cs, Ca = hmm
    rng = np.random.default_rng(5)
    obs = observe(sample_trajectory(mdp, mu, 3000, rng), Confusion(states=Cs, actions=Ca), rng)
    Cs0 = 0.8 * np.eye(X) + 0.2 / X
    a = estimate_em_joint(obs, X, U, Ca, Cs0, method="lbfgs", tol=1e-8)
    b = estimate_em_joint(obs, X, U, Ca, Cs0, method="squarem", tol=1e-8, max_iter=5000)
    assert a.converged and b.converged
    # one maximum: the likelihoods agree to 1e-6 relative and the parameters closely
    assert a.log_likelihood == pytest.approx(b.log_likelihood, rel=1e-6)
    assert np.abs(a.state_confusion - b.state_confusion).max() < 5e-3
    assert np.abs(a.estimate.P - b.estimate.P).max() < 5e-3
    # the answer is a maximum: the likelihood there is not below the truth's
    ll_true = hmm_log_likelihood(obs, mu, mdp.P, Cs, Ca)
    ll_hat = hmm_log_likelihood(obs, a.estimate.policy, a.estimate.P, a.state_confusion, Ca)
    assert ll_hat >= ll_true


def test_the_action_confusion_is_not_identifiable_an_exact_ridge(hmm):
    """Ca = T Ca' with T stochastic: (mu', P') from w' = T^T w gives the same law."""
    mdp, mu, Cs, Ca = hmm
    rng = np.random.default_rng(9)
    obs = observe(sample_trajectory(mdp, mu, 2000, rng), Confusion(states=Cs, actions=Ca), rng)
    Ca2 = 0.96 * np.eye(U) + 0.04 / U  # a cleaner classifier
    T = Ca @ np.linalg.inv(Ca2)
    assert T.min() >= 0 and np.allclose(T.sum(axis=1), 1)
    w = mu[:, :, None] * mdp.P.transpose(1, 0, 2)  # w_i(u, j)
    w2 = np.einsum("uv,iuj->ivj", T, w)
    mu2 = w2.sum(axis=2)
    P2 = (w2 / mu2[:, :, None]).transpose(1, 0, 2)
    assert np.abs(mu2 - mu).max() > 0.01  # another plan
    ll = hmm_log_likelihood(obs, mu, mdp.P, Cs, Ca)
    ll2 = hmm_log_likelihood(obs, mu2, P2, Cs, Ca2)
    assert ll2 == pytest.approx(ll, rel=1e-12, abs=1e-9)


def test_a_not_intercepted_outcome_and_bad_input(hmm):
    mdp, mu, Cs, Ca = hmm
    # K = U + 1 outcomes: the last one "not intercepted" (20 % of epochs, any mode)
    Ca3 = np.hstack([0.8 * Ca, np.full((U, 1), 0.2)])
    rng = np.random.default_rng(2)
    traj = sample_trajectory(mdp, mu, 3000, rng)
    v = rng.random(traj.actions.size)
    cum = np.cumsum(Ca3, axis=1)
    acts = (v[:, None] > cum[traj.actions]).sum(axis=1)
    from adversary import Trajectory

    obs = Trajectory(traj.states, acts)
    r = estimate_em_joint(obs, X, U, Ca3, np.eye(X) * 0.8 + 0.2 / X)
    assert r.converged and r.action_confusion.shape == (U, U + 1)
    with pytest.raises(ValueError, match="rank < U"):  # the MLE is not unique
        estimate_em_joint(obs, X, U, np.full((U, U + 1), 1 / (U + 1)), np.eye(X))
    with pytest.raises(ValueError, match="out of range"):
        estimate_em_joint(obs, X, U, Ca, np.eye(X))
    with pytest.raises(ValueError, match="method"):
        estimate_em_joint(obs, X, U, Ca3, np.eye(X), method="newton")


def test_a_receiver_out_of_range_learns_nothing_beyond_the_prior(hmm):
    """Every epoch "not intercepted" and no state information: the likelihood is flat, the
    score is zero (no Fisher information) and the MAP stays at the prior's mean, so the
    error is the prior's; an in-range receiver on the same radar does better."""
    from adversary import Trajectory, TrueModel, estimation_error
    from adversary.em_joint import joint_score

    mdp, mu, Cs, Ca = hmm
    n = 2000
    Ca_none = np.hstack([np.zeros((U, U)), np.ones((U, 1))])  # always "not intercepted"
    Cs_none = np.zeros((X, X))
    Cs_none[:, 0] = 1.0  # its own state tells it nothing about the radar's
    blind = Trajectory(np.zeros(n + 1, dtype=int), np.full(n + 1, U))
    rng = np.random.default_rng(4)
    for _ in range(3):  # flat: the same log-likelihood (0) at any parameters
        mu_r = rng.dirichlet(np.ones(U), size=X)
        P_r = rng.dirichlet(np.ones(X), size=(U, X))
        assert hmm_log_likelihood(blind, mu_r, P_r, Cs_none, Ca_none) == pytest.approx(0, abs=1e-9)
    # zero score (to round-off on counts of order n): no Fisher information about (mu, P)
    s = joint_score(blind, mu, mdp.P, Cs_none, Ca_none)[: X * (U - 1) + X * U * (X - 1)]
    assert np.abs(s).max() < 1e-10 * n
    r = estimate_em_joint(blind, X, U, Ca_none, Cs_none, prior=2.0, method="lbfgs")
    truth = TrueModel(mdp.P, mu)
    err = estimation_error(r.estimate, truth)
    assert np.abs(r.estimate.policy - 1 / U).max() < 1e-6
    assert np.abs(r.estimate.P - 1 / X).max() < 1e-6
    uniform_err = np.abs(mu - 1 / U).sum() / 2
    assert err.policy.tv_sum == pytest.approx(uniform_err, rel=1e-5)
    # in range (the fixture's confusion), the same prior: a smaller error
    rng = np.random.default_rng(6)
    obs = observe(sample_trajectory(mdp, mu, n, rng), Confusion(states=Cs, actions=Ca), rng)
    r_in = estimate_em_joint(obs, X, U, Ca, 0.8 * np.eye(X) + 0.2 / X, prior=2.0)
    err_in = estimation_error(r_in.estimate, truth)
    assert err_in.P.tv_sum < 0.5 * err.P.tv_sum


def test_exact_states_closed_form_e_step_equals_forward_backward(hmm):
    """With Cs = I the hidden actions are independent given the observed states: the
    closed-form E-step gives forward-backward's counts and likelihood."""
    from adversary.em_joint import _Model

    mdp, mu, _, _ = hmm
    Ca3 = np.array([[0.85, 0.1, 0.05], [0.2, 0.7, 0.1]])
    rng = np.random.default_rng(1)
    obs = observe(sample_trajectory(mdp, mu, 500, rng), Confusion(actions=Ca3), rng)
    fb, cf = _Model(obs, X, U, Ca3, False), _Model(obs, X, U, Ca3, False, exact_states=True)
    rho = np.random.default_rng(2).dirichlet(np.ones(X * U))
    theta = fb.pack([mu, mdp.P, np.eye(X), rho])
    (c1, l1, x1), (c2, l2, x2) = fb.counts(theta), cf.counts(theta)
    assert l1 == pytest.approx(l2, rel=1e-12)
    assert np.abs(x1 - x2).max() < 1e-10
    for a, b in zip(c1, c2, strict=True):
        assert np.abs(a - b).max() < 1e-10


def test_n_cov_of_em_agrees_with_the_closed_form_intercept_fim():
    """States read exactly, modes through a 3-outcome Ca: N Cov of the EM estimates over
    R runs against the closed-form F_int^-1 (control.intercept_fim, no Monte Carlo in the
    reference): t = tr(F N Cov)/p -> 1, 99.9 % CLT band over runs."""
    mdp = control.random_mdp(X, U, np.random.default_rng(5), concentration=3.0)
    mu = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
    Ca3 = np.array([[0.85, 0.1, 0.05], [0.2, 0.7, 0.1]])
    F = control.intercept_fim(control.stationary_occupation(mdp.P, mu), mdp.P, Ca3)
    N, R = 2000, 80
    rng = np.random.default_rng(12)
    th = []
    for _ in range(R):
        obs = observe(sample_trajectory(mdp, mu, N, rng), Confusion(actions=Ca3), rng)
        e = estimate_em_joint(obs, X, U, Ca3, np.eye(X), tol=1e-9).estimate
        th.append(_theta(e.policy, e.P, np.eye(X))[: F.shape[0]])
    d = np.asarray(th) - np.mean(th, axis=0)
    p = F.shape[0]
    q = N * np.einsum("ri,ij,rj->r", d, F, d) / p * R / (R - 1)
    t, se = q.mean(), q.std(ddof=1) / np.sqrt(R)
    assert abs(t - 1.0) < stats.norm.ppf(0.9995) * se, (t, se)
