r"""Filter-consistency and multi-target metrics.

* NEES  e' P^-1 e,  e = x_true - x_est  (Bar-Shalom et al. 2001, Sec. 5.4.2, eq. 5.4.2-1)
* NIS   y' S^-1 y   (ibid., Sec. 5.4.2, eq. 5.4.2-5). Averaged over N Monte Carlo runs,
  N * mean ~ chi^2_{N n}: :func:`chi2_band` gives the two-sided acceptance interval.
* OSPA (Schuhmacher, Vo & Vo, "A consistent metric for performance evaluation of
  multi-object filters", IEEE TSP 56(8), 2008, eq. (3)): for |X| = m <= n = |Y|,
      d_p^(c)(X, Y) = ( (1/n) [ min_pi sum_i d^(c)(x_i, y_pi(i))^p + c^p (n - m) ] )^(1/p),
  d^(c)(x, y) = min(c, ||x - y||); 0 when both are empty.
* GOSPA (Rahmathullah, García-Fernández & Svensson, "Generalized optimal sub-pattern
  assignment metric", FUSION 2017, eq. (1)): the same without the 1/n normalisation and
  with c^p/alpha per unmatched point; for alpha = 2 it splits into localisation, missed
  and false parts (ibid., Prop. 1), see :func:`gospa_decomposition`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist
from scipy.stats import chi2

from .measurement import check_covariance


def _quadratic(e: np.ndarray, C: np.ndarray, name: str) -> np.ndarray:
    e = np.asarray(e, dtype=float)
    C = np.asarray(C, dtype=float)
    if C.shape != e.shape + (e.shape[-1],):
        raise ValueError(f"{name} must have shape {e.shape + (e.shape[-1],)}, got {C.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError(f"error vector must be finite, got {e!r}")
    check_covariance(name, C, strict=True)
    L = np.linalg.cholesky(C)
    w = np.linalg.solve(L, e[..., None])[..., 0]  # L w = e, so e' C^-1 e = |w|^2
    return np.einsum("...i,...i->...", w, w)


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared; x (..., n), P (..., n, n). Returns (...)."""
    return _quadratic(np.asarray(x_true, float) - np.asarray(x_est, float), P, "P")


def nis(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Normalised innovation squared; y (..., m), S (..., m, m). Returns (...)."""
    return _quadratic(y, S, "S")


def chi2_band(dof: int, n_runs: int, *, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided interval for the mean of n_runs independent chi^2_dof variables."""
    a = (1.0 - probability) / 2.0
    k = dof * n_runs
    return float(chi2.ppf(a, k) / n_runs), float(chi2.ppf(1.0 - a, k) / n_runs)


def _points(name: str, X) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim == 1 and X.size == 0:
        X = X.reshape(0, 1)
    if X.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of points (rows), got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} must be finite")
    return X


def _check_cp(c: float, p: float) -> None:
    if not (math.isfinite(c) and c > 0):
        raise ValueError(f"c must be finite and > 0, got {c!r}")
    if not (math.isfinite(p) and p >= 1):
        raise ValueError(f"p must be finite and >= 1, got {p!r}")


def _cut_cost(X, Y, c, p):
    if X.shape[1] != Y.shape[1] and len(X) and len(Y):
        raise ValueError(f"X and Y points differ in dimension: {X.shape[1]} vs {Y.shape[1]}")
    D = np.minimum(cdist(X, Y), c) ** p
    rows, cols = linear_sum_assignment(D)
    return D, rows, cols


def ospa(X, Y, c: float, p: float = 2.0) -> float:
    """OSPA distance between point sets X (m, d) and Y (n, d) (rows are points).

    c : cut-off distance (> 0, units of the points); p : order (>= 1).
    """
    _check_cp(c, p)
    X, Y = _points("X", X), _points("Y", Y)
    m, n = len(X), len(Y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return float(c)
    D, rows, cols = _cut_cost(X, Y, c, p)
    total = D[rows, cols].sum() + c**p * abs(n - m)
    return float((total / max(m, n)) ** (1.0 / p))


@dataclass(frozen=True)
class GospaDecomposition:
    """GOSPA^p (alpha = 2) = localisation + missed + false (each already raised to p)."""

    distance: float
    localisation: float
    missed: float
    false: float
    n_assigned: int
    n_missed: int
    n_false: int


def gospa_decomposition(X, Y, c: float, p: float = 2.0) -> GospaDecomposition:
    """GOSPA with alpha = 2 split into parts; X the truth (missed), Y the estimate (false)."""
    _check_cp(c, p)
    X, Y = _points("X", X), _points("Y", Y)
    m, n = len(X), len(Y)
    loc, n_ass = 0.0, 0
    if m and n:
        Dfull = cdist(X, Y)
        D, rows, cols = _cut_cost(X, Y, c, p)
        real = Dfull[rows, cols] < c  # pairs at distance >= c count as miss + false
        loc = float((Dfull[rows, cols][real] ** p).sum())
        n_ass = int(real.sum())
    n_miss, n_false = m - n_ass, n - n_ass
    missed = c**p / 2.0 * n_miss
    false = c**p / 2.0 * n_false
    return GospaDecomposition(
        float((loc + missed + false) ** (1.0 / p)), loc, missed, false, n_ass, n_miss, n_false
    )


def gospa(X, Y, c: float, p: float = 2.0, *, alpha: float = 2.0) -> float:
    """GOSPA distance between X (m, d) and Y (n, d) (rows are points).

    c : cut-off distance (> 0); p : order (>= 1); alpha in (0, 2], default 2 (the value
    for which GOSPA splits into localisation, missed and false parts).
    """
    _check_cp(c, p)
    if not (0 < alpha <= 2):
        raise ValueError(f"alpha must lie in (0, 2], got {alpha!r}")
    X, Y = _points("X", X), _points("Y", Y)
    m, n = len(X), len(Y)
    total = c**p / alpha * abs(n - m)
    if m and n:
        D, rows, cols = _cut_cost(X, Y, c, p)
        total += D[rows, cols].sum()
    return float(total ** (1.0 / p))


def track_breaks(truths, tracks, track_ids, *, threshold_m: float, truth_ids=None) -> int:
    """Number of track breaks over a run: times a truth's paired track id differs from the
    id it was last paired with (a truth paired to track 3, then nothing, then track 7 is
    one break; 3, nothing, 3 is none).

    truths, tracks : per step, (k, 2) truth and confirmed-track positions; track_ids : per
        step, the (k,) ids of the track rows; truth_ids : per step, the ids of the truth
        rows (default: the row index, for truths listed in the same order every step).
    Pairs come from the optimal one-to-one assignment on min(distance, threshold_m),
    counted only below threshold_m (GOSPA's assignment with c = threshold_m).
    """
    if not (len(truths) == len(tracks) == len(track_ids)):
        raise ValueError(
            f"truths, tracks and track_ids need one entry per step, got {len(truths)}, "
            f"{len(tracks)} and {len(track_ids)}"
        )
    if truth_ids is not None and len(truth_ids) != len(truths):
        raise ValueError(f"truth_ids needs one entry per step, got {len(truth_ids)}")
    if not (math.isfinite(threshold_m) and threshold_m > 0):
        raise ValueError(f"threshold_m must be finite and > 0, got {threshold_m!r}")
    last: dict = {}
    breaks = 0
    for k, (X, Y) in enumerate(zip(truths, tracks, strict=True)):
        X, Y = _points("truth", X), _points("tracks", Y)
        ids = np.asarray(track_ids[k]).reshape(-1)
        tid = np.arange(len(X)) if truth_ids is None else np.asarray(truth_ids[k]).reshape(-1)
        if len(ids) != len(Y) or len(tid) != len(X):
            raise ValueError(f"step {k}: ids and positions differ in length")
        if not (len(X) and len(Y)):
            continue
        D = cdist(X, Y)
        rows, cols = linear_sum_assignment(np.minimum(D, threshold_m))
        for r, c in zip(rows, cols, strict=True):
            if D[r, c] < threshold_m:
                key, trk = tid[r].item(), ids[c].item()
                if key in last and last[key] != trk:
                    breaks += 1
                last[key] = trk
    return breaks


@dataclass(frozen=True)
class TrackQuality:
    """completeness: fraction of (truth, step) pairs covered by a confirmed track;
    false_track_rate: mean number of confirmed tracks per step matched to no truth."""

    completeness: float
    false_track_rate: float
    n_truth_steps: int
    n_covered: int
    n_false: int
    n_steps: int


def track_quality(truths, tracks, *, threshold_m: float) -> TrackQuality:
    """Completeness and false-track rate over a run.

    truths, tracks : sequences (one entry per step) of (k, 2) position arrays (truth, and
        confirmed-track estimates). A track covers a truth at a step when the optimal
        one-to-one assignment pairs them at distance < threshold_m.
    """
    if len(truths) != len(tracks):
        raise ValueError(
            f"truths and tracks need one entry per step, got {len(truths)} and {len(tracks)}"
        )
    if not (math.isfinite(threshold_m) and threshold_m > 0):
        raise ValueError(f"threshold_m must be finite and > 0, got {threshold_m!r}")
    n_truth = n_cov = n_false = 0
    for X, Y in zip(truths, tracks, strict=True):
        X, Y = _points("truth", X), _points("tracks", Y)
        n_truth += len(X)
        matched = 0
        if len(X) and len(Y):
            D = cdist(X, Y)
            rows, cols = linear_sum_assignment(np.minimum(D, threshold_m))
            matched = int((D[rows, cols] < threshold_m).sum())
        n_cov += matched
        n_false += len(Y) - matched
    steps = len(truths)
    return TrackQuality(
        n_cov / n_truth if n_truth else float("nan"),
        n_false / steps if steps else float("nan"),
        n_truth,
        n_cov,
        n_false,
        steps,
    )
