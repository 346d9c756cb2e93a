"""Total-variation errors and the two conventions for unvisited rows."""

import json

import numpy as np
import pytest

import adversary as adv
from control import MDP


def _model():
    P = np.array([[[0.7, 0.3], [0.4, 0.6]], [[0.1, 0.9], [0.5, 0.5]]])  # (U, X, X)
    mu = np.array([[1.0, 0.0], [0.2, 0.8]])  # state 0 never plays action 1
    return MDP(P, np.zeros((2, 2))), mu


def test_unvisited_rows_scored_as_documented():
    mdp, mu = _model()
    truth = adv.TrueModel.from_mdp(mdp, mu)
    traj = adv.sample_trajectory(mdp, mu, 2000, np.random.default_rng(0))
    est = adv.estimate_mle(traj, 2, 2)
    assert est.P_row_counts[1, 0] == 0  # (i=0, u=1) never visited
    uni = adv.estimation_error(est, truth, unvisited="uniform")
    exc = adv.estimation_error(est, truth, unvisited="exclude")
    # uniform guess vs P[1, 0] = (0.1, 0.9): TV = 0.4
    assert uni.P.tv_rows[1, 0] == pytest.approx(0.4)
    assert np.isnan(exc.P.tv_rows[1, 0])
    assert uni.P.n_unvisited == exc.P.n_unvisited == 1
    assert (uni.P.n_scored, exc.P.n_scored) == (4, 3)
    visited = est.P_row_counts > 0
    tv = 0.5 * np.abs(est.P - mdp.P).sum(axis=2)
    assert exc.P.tv_sum == pytest.approx(tv[visited].sum(), rel=1e-12)
    assert uni.P.tv_sum == pytest.approx(tv[visited].sum() + 0.4, rel=1e-12)
    assert uni.P.l1_sum == pytest.approx(2 * uni.P.tv_sum)
    assert exc.P.tv_mean == pytest.approx(exc.P.tv_sum / 3)
    # rows of A: (0, 1) unvisited; its truth row is mu(u'|j) P_0j(1)
    A_true = np.einsum("uij,jv->iujv", mdp.P, mu).reshape(4, 4)
    assert uni.A.tv_rows[1] == pytest.approx(0.5 * np.abs(0.25 - A_true[1]).sum())
    assert exc.A.n_unvisited == 1 and np.isnan(exc.A.tv_rows[1])
    # the policy is fully visited here and identical under both conventions
    assert uni.policy.n_unvisited == 0 and uni.policy.tv_sum == exc.policy.tv_sum
    json.dumps(uni.to_dict())


def test_exact_estimate_has_zero_error():
    mdp, mu = _model()
    truth = adv.TrueModel(mdp.P, mu)
    N = 1000 * np.einsum(
        "iu,iujv->iujv", np.full((2, 2), 0.25), truth.A.reshape(2, 2, 2, 2)
    ).reshape(4, 4)
    est = adv.estimate_from_counts(N, 2, 2)
    err = adv.estimation_error(est, truth, unvisited="exclude")
    assert err.P.tv_sum == pytest.approx(0, abs=1e-12)
    assert err.policy.max_abs == pytest.approx(0, abs=1e-12)


def test_bad_convention_raises():
    mdp, mu = _model()
    est = adv.estimate_mle(adv.Trajectory([0, 1], [0, 0]), 2, 2)
    with pytest.raises(ValueError, match="unvisited must be one of"):
        adv.estimation_error(est, adv.TrueModel(mdp.P, mu), unvisited="zero")
