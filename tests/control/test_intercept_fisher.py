"""control.intercept_fisher: the closed-form FIM of a listening adversary that reads states
exactly and actions through a memoryless confusion — against the label FIM (identity
confusion), the Monte Carlo score covariance of adversary.observed_fim, a finite-difference
Jacobian of the observed pair law, and its own gradient by central differences."""

from __future__ import annotations

import numpy as np
import pytest

import control
from control.intercept_fisher import intercept_fim, intercept_logdet, intercept_logdet_grad

X, U = 3, 2
CA3 = np.array([[0.85, 0.1, 0.05], [0.2, 0.7, 0.1]])  # third outcome: "not intercepted"


@pytest.fixture(scope="module")
def model():
    mdp = control.random_mdp(X, U, np.random.default_rng(5), concentration=3.0)
    mu = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
    return mdp, mu, control.stationary_occupation(mdp.P, mu)


def test_identity_confusion_is_the_label_fim(model):
    mdp, _, pi = model
    F = control.fisher.fim(pi, mdp.P, params="structured")
    assert np.abs(intercept_fim(pi, mdp.P, np.eye(U)) - F).max() < 1e-12
    ld = control.fisher.logdet(pi, mdp.P, "structured", "both")
    assert intercept_logdet(pi, mdp.P, np.eye(U)) == pytest.approx(ld, abs=1e-10)
    g = control.fisher.logdet_grad(pi, mdp.P, "structured", "both")
    assert np.abs(intercept_logdet_grad(pi, mdp.P, np.eye(U)) - g).max() < 1e-10


def test_against_a_finite_difference_jacobian_of_the_pair_law(model):
    """F = sum_i pi_X(i) J_i' diag(1/q_i) J_i with J_i = dq_i/dtheta by central differences
    in the free parameters (an independent route to the same matrix)."""
    mdp, mu, pi = model
    pX = pi.sum(axis=1)

    def q_of(theta):
        m = theta[: X * (U - 1)].reshape(X, U - 1)
        m = np.hstack([m, 1 - m.sum(axis=1, keepdims=True)])
        Pf = theta[X * (U - 1) :].reshape(X, U, X - 1)
        Pf = np.concatenate([Pf, 1 - Pf.sum(axis=2, keepdims=True)], axis=2)  # [i, u, j]
        return np.einsum("iu,uk,iuj->ijk", m, CA3, Pf)

    theta = np.concatenate([mu[:, :-1].ravel(), mdp.P[..., :-1].transpose(1, 0, 2).ravel()])
    e = 1e-6
    J = np.stack(
        [(q_of(theta + e * d) - q_of(theta - e * d)) / (2 * e) for d in np.eye(theta.size)],
        axis=-1,
    )  # [i, j, k, param]
    q = q_of(theta)
    F = np.einsum("i,ijkp,ijk,ijkr->pr", pX, J, 1 / q, J)
    assert np.abs(intercept_fim(pi, mdp.P, CA3) - F).max() < 1e-7 * np.abs(F).max()


def test_gradient_by_central_differences(model):
    mdp, _, pi = model
    g = intercept_logdet_grad(pi, mdp.P, CA3)
    e = 1e-6
    fd = np.zeros_like(pi)
    for i in range(X):
        for u in range(U):
            d = np.zeros_like(pi)
            d[i, u] = e
            fd[i, u] = (
                intercept_logdet(pi + d, mdp.P, CA3) - intercept_logdet(pi - d, mdp.P, CA3)
            ) / (2 * e)
    assert np.abs(g - fd).max() < 1e-6 * max(1.0, np.abs(g).max())


def test_noise_only_loses_information_and_out_of_range_is_singular(model):
    mdp, _, pi = model
    F_label = control.fisher.fim(pi, mdp.P, params="structured")
    F = intercept_fim(pi, mdp.P, CA3)
    L = np.linalg.cholesky(F_label)
    w = np.linalg.eigvalsh(np.linalg.solve(L, np.linalg.solve(L, F).T))
    assert w.max() <= 1 + 1e-10 and w.min() > 0  # data processing, exactly
    blind = np.hstack([np.zeros((U, U)), np.ones((U, 1))])  # always "not intercepted"
    assert intercept_logdet(pi, mdp.P, blind) == -np.inf
    # it still learns the state chain: rank X-1 per state of the UX-1 parameters
    assert np.linalg.matrix_rank(intercept_fim(pi, mdp.P, blind)) == X * (X - 1)


@pytest.mark.slow
def test_against_the_monte_carlo_score_covariance(model):
    from adversary import Confusion
    from adversary.hmm_fisher import observed_fim

    mdp, mu, pi = model
    Ca = np.array([[0.85, 0.15], [0.25, 0.75]])
    mc = observed_fim(
        mdp, mu, Confusion(actions=Ca), n_steps=200, n_runs=400, rng=np.random.default_rng(8)
    )
    F = intercept_fim(pi, mdp.P, Ca)
    # entrywise within 4.5 standard errors (CLT over runs; r^2 = 225 entries), and the
    # trace within 4 of its own standard error
    z = np.abs(mc.F - F) / np.maximum(mc.std_error, 1e-12)
    assert z.max() < 4.5, z.max()
    tr = (mc.scores**2).sum(axis=1)
    assert abs(tr.mean() - np.trace(F)) < 4 * tr.std(ddof=1) / np.sqrt(mc.n_runs)


def test_policy_block_is_the_efficient_information_about_mu(model):
    mdp, _, pi = model
    ld = control.fisher.logdet(pi, mdp.P, "structured", "policy")
    assert intercept_logdet(pi, mdp.P, np.eye(U), "policy") == pytest.approx(ld, abs=1e-10)
    g = control.fisher.logdet_grad(pi, mdp.P, "structured", "policy")
    assert np.abs(intercept_logdet_grad(pi, mdp.P, np.eye(U), "policy") - g).max() < 1e-10
    # = -log det of the mu block of F^-1 (the plan's CRB)
    r = X * (U - 1)
    Finv = np.linalg.inv(intercept_fim(pi, mdp.P, CA3))
    ref = -np.linalg.slogdet(Finv[:r, :r])[1]
    assert intercept_logdet(pi, mdp.P, CA3, "policy") == pytest.approx(ref, abs=1e-9)
    gp = intercept_logdet_grad(pi, mdp.P, CA3, "policy")
    e = 1e-6
    for i, u in ((0, 0), (1, 1), (2, 0)):
        d = np.zeros_like(pi)
        d[i, u] = e
        fd = (
            intercept_logdet(pi + d, mdp.P, CA3, "policy")
            - intercept_logdet(pi - d, mdp.P, CA3, "policy")
        ) / (2 * e)
        assert gp[i, u] == pytest.approx(fd, rel=1e-6, abs=1e-6)
