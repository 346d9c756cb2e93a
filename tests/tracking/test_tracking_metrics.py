"""OSPA, GOSPA, NEES/NIS and track quality against hand-computed values."""

import math

import numpy as np
import pytest
from scipy.stats import chi2

import tracking


def test_ospa_hand_computed():
    X = np.array([[0.0, 0.0], [10.0, 0.0]])
    Y = np.array([[0.0, 3.0], [10.0, 4.0], [100.0, 100.0]])
    # optimal: (0,0)-(0,3) d=3, (10,0)-(10,4) d=4, one unmatched: c^p
    c, p = 20.0, 2.0
    expect = math.sqrt((9 + 16 + 400) / 3)
    assert tracking.ospa(X, Y, c, p) == pytest.approx(expect, rel=1e-14)
    assert tracking.ospa(Y, X, c, p) == pytest.approx(expect, rel=1e-14)  # symmetric
    # p = 1 and a cut-off distance: (0,0)-(0,30) is cut to c = 20
    assert tracking.ospa([[0, 0]], [[0, 30]], 20.0, 1.0) == pytest.approx(20.0)
    assert tracking.ospa(np.zeros((0, 2)), np.zeros((0, 2)), 5.0, 2.0) == 0.0
    assert tracking.ospa(np.zeros((0, 2)), X, 5.0, 2.0) == 5.0


def test_ospa_picks_the_optimal_not_the_greedy_pairing():
    X = np.array([[0.0], [2.0]])
    Y = np.array([[1.0], [3.5]])
    # pairings: (0-1, 2-3.5): 1 + 2.25 = 3.25;  (0-3.5, 2-1): 12.25 + 1;  so sqrt(3.25/2)
    assert tracking.ospa(X, Y, 10.0, 2.0) == pytest.approx(math.sqrt(3.25 / 2))


def test_gospa_hand_computed_and_decomposed():
    X = np.array([[0.0, 0.0], [10.0, 0.0], [50.0, 50.0]])  # truth
    Y = np.array([[0.0, 3.0], [10.0, 4.0], [-60.0, 0.0], [90.0, 90.0]])
    c, p = 20.0, 2.0
    # assigned: d=3, d=4; missed: (50,50); false: (-60,0), (90,90) [all > c apart]
    expect = math.sqrt(9 + 16 + c**p / 2 * (1 + 2))
    assert tracking.gospa(X, Y, c, p) == pytest.approx(expect, rel=1e-14)
    dec = tracking.gospa_decomposition(X, Y, c, p)
    assert dec.distance == pytest.approx(expect, rel=1e-14)
    assert (dec.localisation, dec.missed, dec.false) == pytest.approx((25.0, 200.0, 400.0))
    assert (dec.n_assigned, dec.n_missed, dec.n_false) == (2, 1, 2)
    # alpha = 1: unmatched pay c^p each; |Y| - |X| = 1, and the cut pairs pay c^p
    assert tracking.gospa(X, Y, c, p, alpha=1.0) == pytest.approx(
        math.sqrt(9 + 16 + c**p * 1 + c**p * 1)
    )
    assert tracking.gospa(np.zeros((0, 2)), Y, c, 1.0) == pytest.approx(c / 2 * 4)


def test_nees_and_nis_equal_the_quadratic_form():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((5, 4, 4))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(4)
    e = rng.standard_normal((5, 4))
    ref = np.array([e[k] @ np.linalg.inv(P[k]) @ e[k] for k in range(5)])
    np.testing.assert_allclose(tracking.nees(e, np.zeros(4), P), ref, rtol=1e-12)
    np.testing.assert_allclose(tracking.nis(e, P), ref, rtol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        tracking.nis(e, P[:, :3, :3])


def test_chi2_band_is_the_quantile_of_the_mean():
    lo, hi = tracking.chi2_band(4, 50)
    assert lo == pytest.approx(chi2.ppf(0.025, 200) / 50)
    assert hi == pytest.approx(chi2.ppf(0.975, 200) / 50)
    assert lo < 4 < hi


def test_track_quality_counts_covered_truths_and_false_tracks():
    truths = [np.array([[0.0, 0.0], [100.0, 0.0]]), np.array([[0.0, 0.0], [100.0, 0.0]])]
    tracks = [np.array([[1.0, 1.0]]), np.array([[1.0, 1.0], [100.0, 3.0], [500.0, 0.0]])]
    q = tracking.track_quality(truths, tracks, threshold_m=10.0)
    assert (q.n_covered, q.n_truth_steps, q.n_false) == (3, 4, 1)
    assert q.completeness == pytest.approx(0.75) and q.false_track_rate == pytest.approx(0.5)


def test_track_breaks_count_changes_of_the_paired_track_id():
    X = np.array([[0.0, 0.0], [1000.0, 0.0]])
    truths = [X] * 5
    # truth 0: tracks 3, none, 3, 7, 7 -> one break; truth 1: 5 throughout, then a track
    # 50 m off (beyond the threshold) which is no pairing
    tracks = [
        np.array([[1.0, 0.0], [1001.0, 0.0]]),
        np.array([[1001.0, 0.0]]),
        np.array([[1.0, 0.0], [1001.0, 0.0]]),
        np.array([[1.0, 0.0], [1001.0, 0.0]]),
        np.array([[1.0, 0.0], [1050.0, 0.0]]),
    ]
    ids = [[3, 5], [5], [3, 5], [7, 5], [7, 9]]
    assert tracking.track_breaks(truths, tracks, ids, threshold_m=10.0) == 1
    # the same with truths listed in swapped order each step, named by truth_ids
    sw = [X[::-1]] * 5
    assert tracking.track_breaks(sw, tracks, ids, threshold_m=10.0, truth_ids=[[1, 0]] * 5) == 1
    # truth 1 now meets track 9 inside the threshold: a second break
    assert tracking.track_breaks(truths, tracks, ids, threshold_m=100.0) == 2
    with pytest.raises(ValueError, match="one entry per step"):
        tracking.track_breaks(truths, tracks[:4], ids, threshold_m=10.0)
    with pytest.raises(ValueError, match="ids and positions"):
        tracking.track_breaks(truths, tracks, [[3]] * 5, threshold_m=10.0)
