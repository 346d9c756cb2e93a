"""control.MDP: validation on construction, errors naming the offending index and value."""

import numpy as np
import pytest

from control import MDP, random_mdp


def _valid(n_states=3, n_actions=2):
    rng = np.random.default_rng(0)
    P = rng.dirichlet(np.ones(n_states), size=(n_actions, n_states))
    c = rng.uniform(size=(n_states, n_actions))
    return P, c


def test_valid_mdp_keeps_shapes_and_is_read_only():
    P, c = _valid()
    mdp = MDP(P, c, state_labels=["a", "b", "c"], action_labels=("x", "y"))
    assert (mdp.n_states, mdp.n_actions) == (3, 2)
    assert mdp.state_labels == ("a", "b", "c")
    np.testing.assert_array_equal(mdp.P, P)
    with pytest.raises(ValueError):
        mdp.P[0, 0, 0] = 0.5
    P[0, 0, 0] = 99.0  # the MDP holds a copy
    assert mdp.P[0, 0, 0] != 99.0


def test_bad_shapes_are_reported():
    P, c = _valid()
    with pytest.raises(ValueError, match=r"P must have shape \(U, X, X\), got \(2, 3\)"):
        MDP(P[:, 0, :], c)
    with pytest.raises(ValueError, match=r"c must have shape \(X, U\) = \(3, 2\).*got \(2, 3\)"):
        MDP(P, c.T)


def test_negative_entry_names_its_index_and_value():
    P, c = _valid()
    P[1, 2, 0] += 1.25
    P[1, 2, 1] -= 1.25
    with pytest.raises(ValueError, match=r"P\[1, 2, 1\] = .* is negative"):
        MDP(P, c)


def test_non_finite_values_name_their_index():
    P, c = _valid()
    c[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"c\[2, 1\] = nan is not finite"):
        MDP(P, c)
    P, c = _valid()
    P[0, 1, 2] = np.inf
    with pytest.raises(ValueError, match=r"P\[0, 1, 2\] = inf is not finite"):
        MDP(P, c)


def test_row_sum_tolerance_is_stated_and_enforced():
    P, c = _valid()
    P[1, 0] *= 1 + 1e-10  # within 1e-8: accepted
    MDP(P, c)
    P[1, 0] *= 1 + 1e-6
    with pytest.raises(ValueError, match=r"row P\[1, 0, :\] sums to .* not 1 \(tolerance 1e-08\)"):
        MDP(P, c)


def test_label_count_must_match():
    P, c = _valid()
    with pytest.raises(ValueError, match="action_labels has 3 entries, expected 2"):
        MDP(P, c, action_labels=("a", "b", "c"))


def test_with_costs_and_with_transitions_revalidate():
    P, c = _valid()
    mdp = MDP(P, c)
    assert mdp.with_costs(2 * c).c[0, 0] == pytest.approx(2 * c[0, 0])
    with pytest.raises(ValueError, match="is negative"):
        mdp.with_transitions(-P)


def test_random_mdp_is_strictly_positive_and_reproducible():
    a = random_mdp(4, 3, np.random.default_rng(5))
    b = random_mdp(4, 3, np.random.default_rng(5))
    assert np.all(a.P > 0)
    np.testing.assert_array_equal(a.P, b.P)
