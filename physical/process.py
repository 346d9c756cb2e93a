"""Process a CPI: per range bin, training cells, adaptive statistics, thresholds, reports.

Two paths compute the same statistics:

* plain (``fast=False``): for every bin under test, R_hat = S/K from its K training cells
  (O(K n^2)), a Cholesky factor for the SMI detectors (O(n^3/3)) and a full
  eigendecomposition for the LR-ANMF (O(n^3)); n = NM;
* fast (``fast=True``, :mod:`physical._fast`): bins are taken in chunks of ``chunk``
  consecutive entries of ``bins``. SMI (ANMF, AMF, Kelly): one Cholesky factor of the
  chunk's common training cells S_C, one triangular solve for every snapshot, steering
  vector and extra cell of the chunk, then each bin's quadratic forms by the Woodbury
  identity (core I + Z~^H Z~, eigenvalues >= 1), batched. LR-ANMF: S updated from one bin
  to the next by the cells entering/leaving the window (re-summed at every chunk start)
  and the clutter subspace tracked by Rayleigh-Ritz on span{U_prev, krylov_blocks Krylov
  blocks of the changed cells in the complement of U_prev}, accepted by a probe estimate
  of the Davis-Kahan angle bounds (below ``subspace_tol``), otherwise replaced by a full
  eigh (``CPIResult.fallbacks``); also a full eigh every ``refresh`` bins and when more than
  ``max_change`` cells change between consecutive bins under test.

Both loops, with the small types they share, are in :mod:`physical._loops`.

Training window of bin b: ``guard_cells`` G on each side excluded, K/2 cells below and K/2
above (moved to the other side at the edges of the data).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ._loops import PROCESS_DETECTORS as PROCESS_DETECTORS
from ._loops import CPIBins, FastSettings, Maps, Processor, fast_loop, plain_loop
from .threshold import detection_threshold


def training_window(n_total: int, b: int, *, K: int, guard_cells: int) -> np.ndarray:
    """Indices (K,) of the training cells of bin b among n_total bins (see module doc)."""
    G = guard_cells
    if n_total - (2 * G + 1) < K:
        raise ValueError(
            f"training_window: {n_total} bins leave fewer than K = {K} cells outside the "
            f"cell under test and {G} guard cells on each side"
        )
    lo_n, hi_n = K // 2, K - K // 2
    avail_lo, avail_hi = max(b - G, 0), max(n_total - (b + G + 1), 0)
    if avail_lo < lo_n:
        lo_n, hi_n = avail_lo, K - avail_lo
    elif avail_hi < hi_n:
        lo_n, hi_n = K - avail_hi, avail_hi
    return np.concatenate([np.arange(b - G - lo_n, b - G), np.arange(b + G + 1, b + G + 1 + hi_n)])


@dataclass(frozen=True)
class Detection:
    """One threshold crossing: range bin, Doppler (cycles/pulse), spatial frequency of the
    look (cycles/element), detector, statistic, threshold and estimated output SINR (linear:
    |w^H x|^2 / (w^H R_hat w) - 1, clipped at 0, with the detector's weights)."""

    range_bin: int
    doppler: float
    spatial_freq: float
    detector: str
    statistic: float
    threshold: float
    sinr_estimate: float


@dataclass(frozen=True, eq=False)
class CPIResult:
    """statistics[det] : (B_t, D) for the bins under test ``bins`` and ``dopplers``;
    thresholds[det] (NaN for the LR-ANMF with ``rank="auto"``: its closed-form threshold
    then follows each bin's rank and is reported in each Detection); detections;
    sinr_estimates[det] (B_t, D); ranks (B_t,) LR-ANMF ranks used; fallbacks : bins where
    the fast path's residual check failed and a full eigendecomposition replaced the
    tracked subspace; refactorisations : Cholesky factorisations (per bin in the plain
    loop, per chunk in the fast path); eigendecompositions : full n x n eigh calls;
    subspaces : with ``keep_subspaces``, per bin under test the LR-ANMF's orthonormal
    subspace U (NM, r) (else None)."""

    bins: np.ndarray
    dopplers: np.ndarray
    statistics: dict[str, np.ndarray]
    thresholds: dict[str, float]
    detections: tuple[Detection, ...]
    ranks: np.ndarray
    fallbacks: int = 0
    refactorisations: int = 0
    eigendecompositions: int = 0
    sinr_estimates: dict[str, np.ndarray] = field(default_factory=dict)
    subspaces: tuple | None = None


def process_cpi(
    data: np.ndarray,
    *,
    n_elements: int,
    n_pulses: int,
    spatial_freq: float | np.ndarray,
    training_cells: int,
    guard_cells: int = 2,
    bins: np.ndarray | None = None,
    dopplers: np.ndarray | None = None,
    detectors: tuple[str, ...] = ("lr-anmf", "anmf"),
    rank: int | str = "auto",
    loading: float = 0.0,
    pfa: float = 1e-6,
    thresholds: dict[str, float] | None = None,
    fast: bool = True,
    subspace_tol: float = 2e-9,
    krylov_blocks: int = 8,
    refresh: int = 128,
    chunk: int = 32,
    max_change: int = 8,
    keep_subspaces: bool = False,
) -> CPIResult:
    """Adaptive detection over a CPI (see the module docstring for the two paths).

    data : (B, NM) complex, pulse-major; spatial_freq : look vartheta, scalar or (B,) per
    bin; training_cells : K; bins : indices under test (default all); dopplers : (D,)
    hypotheses (default ``arange(M)/M - 1/2``); detectors : subset of PROCESS_DETECTORS;
    rank : LR-ANMF rank, an int or "auto" (per bin, :func:`physical.estimate_rank` on the
    eigenvalues of R_hat with noise power 1); loading : diagonal load of R_hat (then the
    closed-form thresholds do not apply and ``thresholds`` must be given); pfa : for the
    closed-form thresholds; thresholds : overrides per detector. Fast-path settings (module
    doc): subspace_tol (angle bound, radians), krylov_blocks, refresh, chunk (bins), and
    max_change (cells). keep_subspaces : return each bin's LR-ANMF subspace (e.g. for the
    low-rank weights trained on the same cells).

    Steps: check the settings (:class:`physical._loops.Processor`, ``FastSettings``), the
    thresholds, lay out the bins under test with their training windows and looks
    (``CPIBins``), one loop filling the maps (``plain_loop`` or ``fast_loop``), the reports.
    """
    data = np.asarray(data)
    n = n_elements * n_pulses
    if data.ndim != 2 or data.shape[1] != n:
        raise ValueError(f"process_cpi: data must be (B, NM = {n}), got shape {data.shape}")
    B = data.shape[0]
    proc = Processor(n_elements, n_pulses, int(training_cells), loading, tuple(detectors), rank)
    settings = FastSettings(subspace_tol, krylov_blocks, refresh, chunk, max_change)
    bins = np.arange(B) if bins is None else np.asarray(bins, dtype=int)
    if bins.ndim != 1 or bins.size == 0 or bins.min() < 0 or bins.max() >= B:
        raise ValueError(f"process_cpi: bins must be indices in [0, {B}), got {bins!r}")
    dop = np.arange(n_pulses) / n_pulses - 0.5 if dopplers is None else np.asarray(dopplers, float)
    thr = _thresholds(proc, thresholds, pfa)
    cb = CPIBins(
        data=data,
        bins=bins,
        windows=tuple(
            training_window(B, int(b), K=proc.training_cells, guard_cells=guard_cells) for b in bins
        ),  # fmt: skip
        spatial_freq=np.broadcast_to(np.asarray(spatial_freq, dtype=float), (B,)),
        dopplers=dop,
    )
    maps = Maps.empty(proc.detectors, bins.size, dop.size, keep=keep_subspaces)
    counts = fast_loop(cb, proc, settings, maps) if fast else plain_loop(cb, proc, maps)
    subspaces = None if maps.subspaces is None else tuple(maps.subspaces)
    return CPIResult(bins=bins, dopplers=dop, statistics=maps.statistics, thresholds=thr,
                     detections=_reports(cb, proc, maps, thr, pfa), ranks=maps.ranks,
                     fallbacks=counts.fallbacks, refactorisations=counts.refactorisations,
                     eigendecompositions=counts.eigendecompositions,
                     sinr_estimates=maps.sinr,
                     subspaces=subspaces)  # fmt: skip


# ANMF's and AMF's closed forms invert a quadrature by Brent's method (about 20 ms each):
# computed once per (detector, pfa, NM, K, rank) in a process, not once per call
_cached_threshold = lru_cache(maxsize=1024)(detection_threshold)


def _closed_form(detector: str, pfa, n: int, K: int, *, rank: int | None) -> float:
    """detection_threshold, cached; uncached for an unhashable pfa (its check then names it)."""
    try:
        return _cached_threshold(detector, pfa, n, K, rank=rank)
    except TypeError:
        return detection_threshold(detector, pfa, n, K, rank=rank)


def _auto_lr_threshold(proc: Processor, d: str) -> bool:
    """Whether detector d's threshold follows each bin's estimated rank."""
    return d == "lr-anmf" and proc.rank == "auto"


def _thresholds(proc: Processor, given: dict[str, float] | None, pfa: float) -> dict[str, float]:
    """Threshold per detector: given, else closed form for ``pfa`` (NaN for the LR-ANMF with
    rank "auto": set per bin from the estimated rank)."""
    thr = dict(given or {})
    for d in proc.detectors:
        if d not in thr:
            if proc.loading > 0:
                raise ValueError(
                    f"process_cpi: no closed-form threshold for {d} with loading; pass "
                    f"thresholds (e.g. from calibrate_threshold)"
                )
            if _auto_lr_threshold(proc, d):
                thr[d] = float("nan")
            else:
                lr_rank = proc.rank if d == "lr-anmf" else None
                thr[d] = _closed_form(d, pfa, proc.n, proc.training_cells, rank=lr_rank)
    return thr


def _reports(cb: CPIBins, proc: Processor, maps: Maps, thr: dict[str, float], pfa: float):
    """Detections, detector by detector and bin by bin: every statistic above its threshold."""
    n, K = proc.n, proc.training_cells
    out = []
    for d in proc.detectors:
        stats, sinr = maps.statistics[d], maps.sinr[d]
        for i, b in enumerate(cb.bins):
            t = thr[d]
            if _auto_lr_threshold(proc, d):
                t = _closed_form("lr-anmf", pfa, n, K, rank=int(min(maps.ranks[i], n - 2)))
            for j in np.nonzero(stats[i] > t)[0]:
                out.append(Detection(int(b), float(cb.dopplers[j]), float(cb.spatial_freq[b]), d,
                                     float(stats[i, j]), float(t), float(sinr[i, j])))  # fmt: skip
    return tuple(out)
