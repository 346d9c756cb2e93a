"""GNN association against exhaustive enumeration on constructed cases."""

import itertools

import numpy as np
import pytest
from scipy.stats import chi2

import tracking


def _brute_force(d2, gamma):
    """Best sum of (gamma - d2) over partial one-to-one assignments inside the gate."""
    T, M = d2.shape
    best, best_set = 0.0, frozenset()
    for k in range(0, min(T, M) + 1):
        for rows in itertools.combinations(range(T), k):
            for cols in itertools.permutations(range(M), k):
                if all(d2[r, c] < gamma for r, c in zip(rows, cols, strict=True)):
                    v = sum(gamma - d2[r, c] for r, c in zip(rows, cols, strict=True))
                    if v > best + 1e-12:
                        best, best_set = v, frozenset(zip(rows, cols, strict=True))
    return best, best_set


def _dense_pairs(d2):
    T, M = d2.shape
    i, j = np.meshgrid(np.arange(T), np.arange(M), indexing="ij")
    return i.ravel(), j.ravel(), d2.ravel()


def test_gnn_beats_greedy_nearest_neighbour_on_the_textbook_case():
    # Track 0 is closest to measurement 0, but giving it away leaves track 1 nothing:
    # greedy NN scores (g-1) + 0, GNN assigns 0->1 and 1->0 for (g-2) + (g-2) > g-1.
    a = tracking.GNNAssociator(gate_probability=0.99)
    g = a.threshold(2)
    d2 = np.array([[1.0, 2.0], [2.0, g + 1.0]])
    i, j, d = _dense_pairs(d2)
    assert a.assign(2, 2, i, j, d, np.full(4, 2)) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("seed", range(30))
def test_gnn_equals_exhaustive_search_on_random_cases(seed):
    rng = np.random.default_rng(seed)
    T, M = rng.integers(1, 5), rng.integers(1, 6)
    a = tracking.GNNAssociator(gate_probability=0.95)
    g = a.threshold(2)
    d2 = rng.uniform(0, 1.6 * g, size=(T, M))
    i, j, d = _dense_pairs(d2)
    got = a.assign(T, M, i, j, d, np.full(T * M, 2))
    best, best_set = _brute_force(d2, g)
    value = sum(g - d2[r, c] for r, c in got)
    assert value == pytest.approx(best, abs=1e-9)
    assert set(got) == best_set  # continuous random costs: the optimum is unique


def test_components_give_the_same_answer_as_one_dense_problem():
    # two far-apart clusters in one call vs each cluster on its own
    rng = np.random.default_rng(5)
    a = tracking.GNNAssociator(gate_probability=0.99)
    g = a.threshold(3)
    d2a = rng.uniform(0, 1.3 * g, size=(3, 4))
    d2b = rng.uniform(0, 1.3 * g, size=(2, 2))
    big = np.full((5, 6), np.inf)
    big[:3, :4], big[3:, 4:] = d2a, d2b
    i, j, d = _dense_pairs(big)
    keep = np.isfinite(d)
    got = a.assign(5, 6, i[keep], j[keep], d[keep], np.full(keep.sum(), 3))
    _, sa = _brute_force(d2a, g)
    _, sb = _brute_force(d2b, g)
    assert set(got) == sa | {(r + 3, c + 4) for r, c in sb}


def test_gate_thresholds_are_chi_square_quantiles():
    a = tracking.GNNAssociator(gate_probability=0.999)
    assert a.threshold(2) == pytest.approx(-2 * np.log(0.001))  # chi2_2 closed form
    assert a.threshold(3) == pytest.approx(chi2.ppf(0.999, 3))
    with pytest.raises(ValueError, match="gate_probability"):
        tracking.GNNAssociator(gate_probability=1.0)


@pytest.mark.parametrize("seed", range(10))
def test_ranked_assignment_equals_brute_force_per_rank(seed):
    # rank-0 tracks get the exhaustive optimum over all measurements; rank-1 tracks then the
    # exhaustive optimum over the measurements rank 0 left
    rng = np.random.default_rng(100 + seed)
    gnn = tracking.GNNAssociator()
    gamma = gnn.threshold(2)
    d2 = rng.uniform(0, 1.5 * gamma, (5, 4))
    rank = np.array([0, 1, 0, 1, 1])
    i, j, d = _dense_pairs(d2)
    got = set(gnn.assign(5, 4, i, j, d, np.full(i.size, 2), rank=rank))
    first = np.flatnonzero(rank == 0)
    _, s0 = _brute_force(d2[first], gamma)
    s0 = {(int(first[r]), c) for r, c in s0}
    left = [c for c in range(4) if c not in {c for _, c in s0}]
    second = np.flatnonzero(rank == 1)
    _, s1 = _brute_force(d2[np.ix_(second, left)], gamma)
    s1 = {(int(second[r]), left[c]) for r, c in s1}
    assert got == s0 | s1


def test_confirmed_track_keeps_its_detection_from_a_wide_tentative_gate():
    # one measurement in both gates, nearer (in d^2) to the tentative track: the joint
    # assignment gives it to the tentative track, confirmed_first to the confirmed one
    i, j, d2, dims = np.array([0, 1]), np.array([0, 0]), np.array([6.0, 0.5]), np.array([2, 2])
    rank = np.array([0, 1])
    assert tracking.GNNAssociator(confirmed_first=False).assign(2, 1, i, j, d2, dims) == [(1, 0)]
    assert tracking.GNNAssociator().assign(2, 1, i, j, d2, dims, rank=rank) == [(0, 0)]
    with pytest.raises(ValueError, match="rank must have shape"):
        tracking.GNNAssociator().assign(2, 1, i, j, d2, dims, rank=np.array([0]))


@pytest.mark.parametrize("confirmed_first", [True, False])
def test_tracker_gives_confirmed_tracks_priority(confirmed_first):
    # a target tracked for 6 s; an extra detection 200 m cross-range at t = 6 starts a
    # tentative track; at t = 7 the target's detection lies 60 m off toward it
    v, p0 = np.array([100.0, -40.0]), np.array([20e3, 10e3])
    u = p0 / np.hypot(*p0)
    cross = np.array([-u[1], u[0]])

    def meas(t, p):
        return tracking.Measurement(
            range_m=float(np.hypot(*p)),
            azimuth_rad=float(np.arctan2(p[1], p[0])),
            time_s=t,
            sigma_range_m=10.0,
            sigma_azimuth_rad=1e-3,
        )

    tr = tracking.Tracker(
        measurement_model=tracking.PolarEKF(range_rate="ignore"),
        associator=tracking.GNNAssociator(confirmed_first=confirmed_first),
    )
    for k in range(1, 7):
        extra = [meas(6.0, p0 + v * 6 + 200.0 * cross)] if k == 6 else []
        tr.step([meas(float(k), p0 + v * k)] + extra, float(k))
    out = tr.step([meas(7.0, p0 + v * 7 + 60.0 * cross)], 7.0)
    by_id = {x.track_id: x for x in out}
    assert by_id[1].status == "confirmed"
    assert by_id[1].updated is confirmed_first and by_id[2].updated is not confirmed_first
    # joint assignment: the tentative track takes the target's detection and is confirmed
    # on it, a duplicate of the target (which is how the benchmark's extra breaks arose)
    assert by_id[2].status == ("tentative" if confirmed_first else "confirmed")
