"""The Fisher information of misread observations (adversary.hmm_fisher): equal to the
label adversary's for an identity confusion, smaller for a noisy one (data processing),
and the inverse of N Cov of the EM estimates (Monte Carlo, tolerances from the CLT)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import control
from adversary import Confusion, TrueModel, estimate_em, observe, sample_trajectory
from adversary.crb import parameter_vector
from adversary.hmm_fisher import observed_fim, observed_score

X, U = 3, 2


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(11)
    P = rng.dirichlet(np.ones(X) * 3, size=(U, X))
    mu = rng.dirichlet(np.ones(U) * 3, size=X)
    return control.MDP(P=P, c=np.ones((X, U))), mu


def _noisy(eps_s=0.15, eps_a=0.1):
    Cs = (1 - eps_s) * np.eye(X) + eps_s / X
    Ca = (1 - eps_a) * np.eye(U) + eps_a / U
    return Confusion(states=Cs, actions=Ca)


def test_score_of_an_identity_confusion_is_the_label_score(model):
    mdp, mu = model
    rng = np.random.default_rng(0)
    traj = sample_trajectory(mdp, mu, 400, rng)
    s = observed_score(traj, mu, mdp.P, Confusion())
    # the label score from the counts directly
    N = np.zeros((U, X, X))
    np.add.at(N, (traj.actions[:-1], traj.states[:-1], traj.states[1:]), 1)
    M = np.zeros((X, U))
    np.add.at(M, (traj.states[1:], traj.actions[1:]), 1)
    s_mu = M[:, :-1] / mu[:, :-1] - (M[:, -1] / mu[:, -1])[:, None]
    rP = N / mdp.P
    s_P = (rP[..., :-1] - rP[..., -1:]).transpose(1, 0, 2)
    assert s == pytest.approx(np.concatenate([s_mu.ravel(), s_P.ravel()]), rel=1e-9)


@pytest.mark.slow
def test_identity_equals_the_label_fim_and_noise_only_loses_information(model):
    mdp, mu = model
    pi = control.stationary_occupation(mdp.P, mu)
    F_label = control.fisher.fim(pi, mdp.P, params="structured")
    ident = observed_fim(
        mdp, mu, Confusion(), n_steps=200, n_runs=400, rng=np.random.default_rng(1)
    )
    # entrywise within 4 standard errors (CLT over runs; 4 sigma over r^2 = 196 entries)
    z = np.abs(ident.F - F_label) / np.maximum(ident.std_error, 1e-12)
    assert z.max() < 4.5, z.max()
    noisy = observed_fim(mdp, mu, _noisy(), n_steps=200, n_runs=400, rng=np.random.default_rng(2))
    # Loewner order: the largest generalised eigenvalue of F_int against F_label is <= 1;
    # its Monte Carlo error from the runs' scores along the top eigenvector v (v' F_label
    # v = 1): lambda = mean_r (v' s_r)^2, one-sided 99.95 % CLT bound
    L = np.linalg.cholesky(F_label)
    W = np.linalg.solve(L, np.linalg.solve(L, noisy.F).T)
    w, V = np.linalg.eigh(W)
    v = np.linalg.solve(L.T, V[:, -1])
    proj = (noisy.scores @ v) ** 2
    se = proj.std(ddof=1) / np.sqrt(noisy.n_runs)
    assert w[-1] - 1.0 < stats.norm.ppf(0.9995) * se, (w[-1], se)
    assert w[0] > 0
    assert np.linalg.slogdet(noisy.F)[1] < np.linalg.slogdet(F_label)[1] - 1.0


@pytest.mark.slow
def test_n_cov_of_the_em_estimates_approaches_the_inverse_observed_fim(model):
    mdp, mu = model
    conf = _noisy()
    rng = np.random.default_rng(3)
    F = observed_fim(mdp, mu, conf, n_steps=400, n_runs=300, rng=rng).F
    N, R = 1500, 60
    truth = parameter_vector(TrueModel(mdp.P, mu), "structured")
    thetas = []
    for _ in range(R):
        obs = observe(sample_trajectory(mdp, mu, N, rng), conf, rng)
        est = estimate_em(obs, X, U, conf, tol=1e-8)
        thetas.append(parameter_vector(est, "structured"))
    th = np.asarray(thetas)
    d = th - th.mean(axis=0)
    p = truth.size
    q = N * np.einsum("ri,ij,rj->r", d, F, d) / p * R / (R - 1)
    t, se = q.mean(), q.std(ddof=1) / np.sqrt(R)
    # t = tr(F N Cov) / p -> 1 when EM attains the observed-data bound; 99.9 % CLT band
    # widened by the relative error of the Monte Carlo F (its 300 runs)
    z = stats.norm.ppf(0.9995)
    assert abs(t - 1.0) < z * se + 0.15, (t, se)
