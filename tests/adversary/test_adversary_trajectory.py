"""Sampling and observation: the blocked sampler against a sequential reference."""

import numpy as np
import pytest
from scipy import stats

import adversary as adv
from control import MDP, random_mdp, stationary_occupation


def _sequential(mdp, mu, n, v, x0):
    """Plain per-step inverse-CDF sampler fed the documented uniforms v[1..n], v[n+1]."""
    X = mdp.n_states
    x, xs, us = x0, [x0], []
    for k in range(n):
        row = (mu[x][:, None] * mdp.P[:, x, :]).ravel()  # outcome u*X + j
        o = int(np.searchsorted(np.cumsum(row), v[k + 1], side="right"))
        us.append(o // X)
        x = o % X
        xs.append(x)
    us.append(int(np.searchsorted(np.cumsum(mu[x]), v[n + 1], side="right")))
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("n", [0, 1, 2, 7, 100, 1001, 20_000])
def test_blocked_sampler_equals_sequential_draw_for_draw(n):
    rng = np.random.default_rng(11)
    mdp = random_mdp(4, 3, rng)
    mu = rng.dirichlet(np.ones(3), size=4)
    traj = adv.sample_trajectory(mdp, mu, n, np.random.default_rng(n), initial_state=2)
    v = np.random.default_rng(n).random(n + 2)
    xs, us = _sequential(mdp, mu, n, v, 2)
    np.testing.assert_array_equal(traj.states, xs)
    np.testing.assert_array_equal(traj.actions, us)
    assert traj.n_transitions == n


def test_sampler_handles_zero_probabilities():
    # deterministic plan and a zero column of P: zero-probability outcomes never occur
    P = np.array([[[0.5, 0.5, 0.0], [0.2, 0.8, 0.0], [1.0, 0.0, 0.0]]] * 2)
    P[1, 0] = [0.0, 0.0, 1.0]
    mdp = MDP(P, np.zeros((3, 2)))
    mu = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    traj = adv.sample_trajectory(mdp, mu, 5000, np.random.default_rng(0))
    assert np.all(mu[traj.states, traj.actions] > 0)
    assert np.all(P[traj.actions[:-1], traj.states[:-1], traj.states[1:]] > 0)
    v = np.random.default_rng(0).random(5002)
    law = stationary_occupation(P, mu).sum(axis=1)
    x0 = int(np.searchsorted(np.cumsum(law), v[0], side="right"))
    xs, us = _sequential(mdp, mu, 5000, v, x0)
    np.testing.assert_array_equal(traj.states, xs)
    np.testing.assert_array_equal(traj.actions, us)


def test_periodic_chain_that_never_coalesces():
    # x -> x+1 mod 3 whatever the action: walkers from different starts never meet, so the
    # sampler must fall back to the full start -> end maps
    P = np.stack([np.roll(np.eye(3), 1, axis=1)] * 2)
    mdp = MDP(P, np.zeros((3, 2)))
    mu = np.array([[0.5, 0.5], [0.2, 0.8], [0.9, 0.1]])
    traj = adv.sample_trajectory(mdp, mu, 20_000, np.random.default_rng(8), initial_state=1)
    np.testing.assert_array_equal(traj.states, (1 + np.arange(20_001)) % 3)
    v = np.random.default_rng(8).random(20_002)
    xs, us = _sequential(mdp, mu, 20_000, v, 1)
    np.testing.assert_array_equal(traj.actions, us)


def test_transition_frequencies_match_the_chain(small_mdp, small_policy):
    # Pearson chi-square of the joint (u_k, x_{k+1}) counts given x_k against
    # mu(u|i) P_ij(u): df = X (UX - 1); with the seed fixed, p > 1e-3 is a 1-in-1000 check.
    n = 200_000
    traj = adv.sample_trajectory(small_mdp, small_policy, n, np.random.default_rng(3))
    X, U = small_mdp.n_states, small_mdp.n_actions
    obs = np.zeros((X, U, X))
    np.add.at(obs, (traj.states[:-1], traj.actions[:-1], traj.states[1:]), 1)
    expected = (small_policy[:, :, None] * np.transpose(small_mdp.P, (1, 0, 2))) * obs.sum(
        axis=(1, 2)
    )[:, None, None]
    chi2 = float(np.sum((obs - expected) ** 2 / expected))
    assert stats.chi2.sf(chi2, X * (U * X - 1)) > 1e-3


def test_initial_state_is_drawn_from_the_stationary_law(small_mdp, small_policy):
    rng = np.random.default_rng(4)
    x0 = np.array(
        [adv.sample_trajectory(small_mdp, small_policy, 0, rng).states[0] for _ in range(3000)]
    )
    law = stationary_occupation(small_mdp.P, small_policy).sum(axis=1)
    counts = np.bincount(x0, minlength=3)
    assert stats.chisquare(counts, 3000 * law).pvalue > 1e-3


def test_observe_misreads_with_the_confusion_frequencies():
    rng = np.random.default_rng(6)
    true = adv.Trajectory(np.repeat([0, 1, 2], 20_000), np.tile([0, 1], 30_000))
    Cs = np.array([[0.8, 0.15, 0.05], [0.1, 0.8, 0.1], [0.0, 0.3, 0.7]])
    Ca = np.array([[0.9, 0.1], [0.25, 0.75]])
    seen = adv.observe(true, adv.Confusion(states=Cs, actions=Ca), rng)
    for C, t, o in ((Cs, true.states, seen.states), (Ca, true.actions, seen.actions)):
        for r in range(C.shape[0]):
            got = np.bincount(o[t == r], minlength=C.shape[0])
            keep = C[r] > 0
            assert np.all(got[~keep] == 0)
            assert stats.chisquare(got[keep], got.sum() * C[r, keep]).pvalue > 1e-3


def test_observe_without_confusion_returns_the_trajectory():
    traj = adv.Trajectory([0, 1, 2], [1, 0, 1])
    assert adv.observe(traj) is traj
    same = adv.observe(traj, adv.Confusion(states=np.eye(3)), np.random.default_rng(0))
    np.testing.assert_array_equal(same.states, traj.states)


def test_bad_inputs_raise_clear_errors(small_mdp, small_policy):
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="same length"):
        adv.Trajectory([0, 1], [0])
    with pytest.raises(ValueError, match=r"states\[1\] = -1"):
        adv.Trajectory([0, -1], [0, 0])
    with pytest.raises(ValueError, match="integers"):
        adv.Trajectory([0.5, 1.0], [0, 0])
    with pytest.raises(ValueError, match="policy must have shape"):
        adv.sample_trajectory(small_mdp, np.ones((2, 2)) / 2, 10, rng)
    with pytest.raises(ValueError, match="row 0 sums to"):
        adv.sample_trajectory(small_mdp, np.ones((3, 2)), 10, rng)
    with pytest.raises(ValueError, match="n .number of transitions"):
        adv.sample_trajectory(small_mdp, small_policy, -1, rng)
    with pytest.raises(ValueError, match="initial_state"):
        adv.sample_trajectory(small_mdp, small_policy, 3, rng, initial_state=5)
    with pytest.raises(ValueError, match="rng is required"):
        adv.observe(adv.Trajectory([0], [0]), adv.Confusion(states=np.eye(3)))
    with pytest.raises(ValueError, match=r"Confusion.states\[0, 1\]"):
        adv.Confusion(states=np.array([[1.5, -0.5], [0.5, 0.5]]))
    with pytest.raises(ValueError, match="out of range"):
        adv.estimate_mle(adv.Trajectory([0, 3], [0, 0]), 3, 2)
