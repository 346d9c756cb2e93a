"""The misreading adversary of replay (sim.replay.observe): confusion matrices against
closed forms (scipy.stats.norm) and misread rates against binomial bounds (seeded)."""

import numpy as np
import pytest
from scipy import stats

from control import StateGrid
from sim.replay.observe import (
    action_confusion_matrix,
    misread,
    raw_bin_probabilities,
    state_confusion_matrix,
)

GRID = StateGrid(5, 0.0, 35.0)  # edges 0, 7, 14, 21, 28, 35 dB


def test_action_confusion_matrix_closed_form():
    C = action_confusion_matrix(4, 0.3)
    np.testing.assert_allclose(np.diag(C), 0.7, rtol=1e-15)
    np.testing.assert_allclose(C[~np.eye(4, dtype=bool)], 0.1, rtol=1e-15)
    np.testing.assert_allclose(C.sum(axis=1), 1.0, rtol=1e-15)
    with pytest.raises(ValueError, match="action_confusion = 1.5"):
        action_confusion_matrix(4, 1.5)


def test_raw_bin_probabilities_match_the_normal_cdf_with_open_end_bins():
    rho, s = np.array([10.0, 1.0, 34.0]), 3.0
    p = raw_bin_probabilities(rho, GRID, s)
    e = np.array([-np.inf, 7, 14, 21, 28, np.inf])
    ref = stats.norm.cdf(e[None, 1:], rho[:, None], s) - stats.norm.cdf(
        e[None, :-1], rho[:, None], s
    )
    np.testing.assert_allclose(p, ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-14)


def test_state_confusion_averages_over_epochs_and_merges_bins():
    bin_map = np.array([0, 1, 2, 3, 3])  # the top raw bin merged into state 3
    rho = np.array([3.5, 10.0, 12.0, 30.0, 24.0])
    s = 2.0
    C = state_confusion_matrix(rho, GRID, bin_map, s)
    p = raw_bin_probabilities(rho, GRID, s)
    merged = np.column_stack([p[:, 0], p[:, 1], p[:, 2], p[:, 3] + p[:, 4]])
    np.testing.assert_allclose(C[0], merged[0], rtol=1e-12)
    np.testing.assert_allclose(C[1], merged[1:3].mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(C[2], np.eye(4)[2])  # no epoch in state 2: identity row
    np.testing.assert_allclose(C[3], merged[3:5].mean(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(state_confusion_matrix(rho, GRID, bin_map, 0.0), np.eye(4))


def test_misread_rates_within_binomial_bounds():
    rng = np.random.default_rng(11)
    n = 40_000
    rho = rng.uniform(0.0, 35.0, n)
    bin_map = np.arange(5)
    states = GRID.bin(rho)
    actions = rng.integers(0, 4, n)
    c, s = 0.2, 1.5
    obs = misread(
        states,
        actions,
        rho,
        GRID,
        bin_map,
        n_actions=4,
        sigma_db=s,
        action_confusion=c,
        rng=np.random.default_rng(12),
    )
    # actions: Binomial(n, c); 5 sigma
    k = np.sum(obs.actions != actions)
    assert abs(k - n * c) <= 5 * np.sqrt(n * c * (1 - c))
    # a misread action is uniform over the other three: each share 1/3, 5 sigma
    wrong = obs.actions != actions
    shift = (obs.actions[wrong] - actions[wrong]) % 4
    for d in (1, 2, 3):
        m = np.sum(shift == d)
        assert abs(m - k / 3) <= 5 * np.sqrt(k * (1 / 3) * (2 / 3))
    # states: misread with probability 1 - p_k(own bin); sum of Bernoullis, 5 sigma
    p_same = raw_bin_probabilities(rho, GRID, s)[np.arange(n), states]
    ks = np.sum(obs.states != states)
    assert abs(ks - np.sum(1 - p_same)) <= 5 * np.sqrt(np.sum(p_same * (1 - p_same)))


def test_misread_without_noise_is_the_identity():
    st, ac = np.array([0, 1, 2, 3]), np.array([1, 0, 3, 2])
    obs = misread(
        st,
        ac,
        np.array([1.0, 8.0, 15.0, 22.0]),
        GRID,
        np.arange(5),
        n_actions=4,
        sigma_db=0.0,
        action_confusion=0.0,
        rng=np.random.default_rng(0),
    )
    np.testing.assert_array_equal(obs.states, st)
    np.testing.assert_array_equal(obs.actions, ac)
