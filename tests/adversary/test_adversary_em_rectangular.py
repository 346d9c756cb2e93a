"""EM with a rectangular action confusion (U, V > U): an extra observed outcome that is no
action, the intercept receiver's "not intercepted" (docs/intercept.md)."""

from __future__ import annotations

import numpy as np
import pytest

import adversary
from adversary import Confusion, Trajectory


def test_uninformative_outcome_gives_the_count_mle_of_the_read_epochs():
    # one state, actions iid from mu; each is read exactly with prob 1 - q, else "none"
    # independently of the action: the MLE of mu is the share of each label among the read
    # epochs 1..n (u_0 is drawn from the initial law, a separate parameter)
    rng = np.random.default_rng(3)
    mu, q, n = np.array([0.2, 0.5, 0.3]), 0.4, 4000
    u = rng.choice(3, size=n, p=mu)
    seen = np.where(rng.random(n) < q, 3, u)
    Ca = np.hstack([(1 - q) * np.eye(3), np.full((3, 1), q)])
    est = adversary.estimate_em(
        Trajectory(np.zeros(n, int), seen), 1, 3, Confusion(actions=Ca), tol=1e-12
    )
    read = seen[1:][seen[1:] < 3]
    closed = np.bincount(read, minlength=3) / read.size
    np.testing.assert_allclose(est.policy[0], closed, atol=1e-7)
    assert est.P.shape == (3, 1, 1)


def test_never_intercepted_learns_nothing_beyond_the_start():
    # every epoch "none": the likelihood is flat and EM stays at the uniform start
    n = 500
    Ca = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    rng = np.random.default_rng(0)
    est = adversary.estimate_em(
        Trajectory(rng.integers(2, size=n), np.full(n, 2)), 2, 2, Confusion(actions=Ca)
    )
    np.testing.assert_allclose(est.policy, 0.5, atol=1e-12)


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="V >= U"):
        Confusion(actions=np.full((3, 2), 0.5))
    with pytest.raises(ValueError, match="square"):
        Confusion(states=np.full((2, 3), 1 / 3))
    c = Confusion(actions=np.full((2, 3), 1 / 3))
    assert c.n_observed_actions(2) == 3 and c.emission(4, 2).shape == (8, 12)
    with pytest.raises(ValueError, match="out of range"):
        adversary.estimate_em(Trajectory(np.zeros(3, int), np.array([0, 3, 1])), 1, 2, c)
