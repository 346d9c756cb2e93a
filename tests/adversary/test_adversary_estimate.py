"""Count MLE and Dirichlet posterior against hand counts, a plain loop and closed forms."""

import json

import numpy as np
import pytest
from scipy import stats

import adversary as adv


def _loop_counts(traj, X, U):
    """Second algorithm: a plain Python counting loop."""
    M = X * U
    N = np.zeros((M, M))
    for k in range(traj.n_transitions):
        m = int(traj.states[k]) * U + int(traj.actions[k])
        n = int(traj.states[k + 1]) * U + int(traj.actions[k + 1])
        N[m, n] += 1
    return N


def test_mle_on_a_hand_counted_trajectory():
    # X = 2, U = 2; y = (0,1) (1,0) (0,1) (1,1) (1,0); m = 2x + u: 1, 2, 1, 3, 2
    traj = adv.Trajectory([0, 1, 0, 1, 1], [1, 0, 1, 1, 0])
    est = adv.estimate_mle(traj, 2, 2)
    N = np.zeros((4, 4))
    N[1, 2] = 1  # (0,1)->(1,0)
    N[2, 1] = 1
    N[1, 3] = 1
    N[3, 2] = 1
    np.testing.assert_array_equal(est.transition_counts, N)
    np.testing.assert_allclose(est.A[1], [0, 0, 0.5, 0.5])
    np.testing.assert_allclose(est.A[0], [0.25] * 4)  # unvisited row: uniform guess
    np.testing.assert_array_equal(est.A_row_counts, [0, 2, 1, 1])
    # P_ij(u): from (0, u=1): to state 1 twice -> P[1, 0] = (0, 1); from (1, 0): to 0 -> (1, 0)
    np.testing.assert_allclose(est.P[1, 0], [0, 1])
    np.testing.assert_allclose(est.P[0, 1], [1, 0])
    np.testing.assert_allclose(est.P[1, 1], [0, 1])
    np.testing.assert_allclose(est.P[0, 0], [0.5, 0.5])  # (0, u=0) never visited
    # mu from the targets y_1..y_4: state 1 seen with u = 0, 1, 0; state 0 with u = 1
    np.testing.assert_allclose(est.policy, [[0, 1], [2 / 3, 1 / 3]])
    np.testing.assert_array_equal(est.P_row_counts, [[0, 1], [2, 1]])


def test_bincount_equals_a_plain_counting_loop(small_mdp, small_policy):
    traj = adv.sample_trajectory(small_mdp, small_policy, 3000, np.random.default_rng(1))
    est = adv.estimate_mle(traj, 3, 2)
    N = _loop_counts(traj, 3, 2)
    np.testing.assert_array_equal(est.transition_counts, N)
    np.testing.assert_allclose(est.A, N / N.sum(axis=1, keepdims=True), rtol=1e-12)
    # P from counts of (x_k, u_k, x_{k+1}) directly
    NP = np.zeros((2, 3, 3))
    np.add.at(NP, (traj.actions[:-1], traj.states[:-1], traj.states[1:]), 1)
    np.testing.assert_allclose(est.P, NP / NP.sum(axis=2, keepdims=True), rtol=1e-12)
    Nmu = np.zeros((3, 2))
    np.add.at(Nmu, (traj.states[1:], traj.actions[1:]), 1)
    np.testing.assert_allclose(est.policy, Nmu / Nmu.sum(axis=1, keepdims=True), rtol=1e-12)
    np.testing.assert_allclose(est.occupation.sum(), 1.0)


def test_bayes_equals_counts_plus_prior(small_mdp, small_policy):
    traj = adv.sample_trajectory(small_mdp, small_policy, 500, np.random.default_rng(2))
    N = _loop_counts(traj, 3, 2)
    prior = adv.DirichletPrior(A=0.5, P=2.0, policy=1.0)
    est = adv.estimate_bayes(traj, 3, 2, prior=prior, level=0.9)
    np.testing.assert_allclose(est.A, (N + 0.5) / (N.sum(axis=1, keepdims=True) + 0.5 * 6))
    NP = N.reshape(3, 2, 3, 2).sum(axis=3).transpose(1, 0, 2)
    np.testing.assert_allclose(est.P, (NP + 2.0) / (NP.sum(axis=2, keepdims=True) + 2.0 * 3))
    Nmu = N.reshape(3, 2, 3, 2).sum(axis=(0, 1))
    np.testing.assert_allclose(est.policy, (Nmu + 1) / (Nmu.sum(axis=1, keepdims=True) + 2))
    # a row's marginal is Beta(N_k + a, N + K a - N_k - a)
    a, b = NP[1, 2, 0] + 2.0, NP[1, 2].sum() + 6.0 - NP[1, 2, 0] - 2.0
    np.testing.assert_allclose(
        est.intervals["P"][:, 1, 2, 0], stats.beta.ppf([0.05, 0.95], a, b), rtol=1e-10
    )


def test_credible_interval_matches_dirichlet_samples():
    # Second route: quantiles of 200k posterior draws. The s.e. of a sample quantile q is
    # sqrt(q(1-q)/n)/f(x_q) ~ 5e-4 here; tolerance 3e-3 is > 5 s.e.
    traj = adv.Trajectory([0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0], [0] * 11)
    est = adv.estimate_bayes(traj, 2, 1, prior=1.0, level=0.8)
    N = est.transition_counts  # (2, 2)
    draws = np.random.default_rng(7).dirichlet(N[0] + 1.0, size=200_000)
    np.testing.assert_allclose(
        est.intervals["A"][:, 0, 0], np.quantile(draws[:, 0], [0.1, 0.9]), atol=3e-3
    )
    assert np.all(est.intervals["A"][0] <= est.A) and np.all(est.A <= est.intervals["A"][1])


def test_bayes_unvisited_row_is_the_prior_mean():
    traj = adv.Trajectory([0, 0, 0], [0, 0, 0])
    est = adv.estimate_bayes(traj, 2, 2, prior=3.0)
    np.testing.assert_allclose(est.P[1, 1], [0.5, 0.5])
    assert est.P_row_counts[1, 1] == 0
    with pytest.raises(ValueError, match="DirichletPrior.P"):
        adv.estimate_bayes(traj, 2, 2, prior=adv.DirichletPrior(P=0.0))
    with pytest.raises(ValueError, match="level"):
        adv.estimate_bayes(traj, 2, 2, level=1.0)


def test_estimate_to_dict_is_json(small_mdp, small_policy):
    traj = adv.sample_trajectory(small_mdp, small_policy, 50, np.random.default_rng(0))
    for est in (adv.estimate_mle(traj, 3, 2), adv.estimate_bayes(traj, 3, 2)):
        d = json.loads(json.dumps(est.to_dict()))
        np.testing.assert_allclose(d["P"], est.P)
        assert d["n_transitions"] == 50
        assert d["method"] in ("mle", "bayes")
        back = adv.Estimate.from_dict(d)
        for name in ("A", "P", "policy", "transition_counts", "A_row_counts"):
            np.testing.assert_array_equal(getattr(back, name), getattr(est, name))
        if est.intervals is not None:
            np.testing.assert_array_equal(back.intervals["P"], est.intervals["P"])
        assert not back.P.flags.writeable
    t2 = adv.Trajectory.from_dict(json.loads(json.dumps(traj.to_dict())))
    np.testing.assert_array_equal(t2.states, traj.states)


@pytest.mark.slow
def test_credible_intervals_cover_at_their_level_for_large_n(small_mdp, small_policy):
    # Bernstein-von Mises: at N = 4000 (every row seen >= 500 times) the 90 % intervals of
    # P cover the truth in about 90 % of runs. Per entry, coverage over R = 300 runs is
    # Binomial(300, 0.9): s.d. 0.017; accept within 4.5 s.d. (Bonferroni over 18 entries
    # at family level ~1e-4), leaving room for O(1/sqrt(N pi)) skewness.
    R = 300
    rng = np.random.default_rng(12)
    hits = np.zeros_like(small_mdp.P)
    for _ in range(R):
        est = adv.estimate_bayes(
            adv.sample_trajectory(small_mdp, small_policy, 4000, rng), 3, 2, prior=0.5, level=0.9
        )
        lo, hi = est.intervals["P"]
        hits += (lo <= small_mdp.P) & (small_mdp.P <= hi)
    cover = hits / R
    assert np.all(np.abs(cover - 0.9) < 4.5 * np.sqrt(0.9 * 0.1 / R)), cover
