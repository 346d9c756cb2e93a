r"""A full CPI over a range window of one dwell: data, :func:`physical.process_cpi` on the
cells under test around each target, and the adaptive SINR of the named processor on the
true R_u (the engine's full-CPI fidelity, DESIGN §3).

The window holds B = K + 2G + 1 + 2 margin bins around each target's bin (windows of
targets closer than that are merged into one, so a target can sit in another's training
cells). Every bin is drawn from CN(0, R_u) of the window's ring (the R_u of the first
target's range and look: one range ring per window, an approximation over the window's
B c/(2B_w) metres); with a clutter texture (``texture_shape`` nu) the clutter of bin b is
scaled by sqrt(tau_b), tau_b ~ Gamma(nu, 1/nu) (compound-Gaussian, as
:func:`physical.simulate_cpi`): x_b = sqrt(tau_b) c_b + n_b, c_b ~ CN(0, R_c), n_b ~
CN(0, R_u - R_c) (:func:`clutter_split`). Each target's echo sqrt(snr) (a_m b_m) kron
a(vartheta) is added in its bin. For each target
``process_cpi`` runs the named detector steered to the target (its spatial frequency and
Doppler, one hypothesis) on its bin and ``margin`` bins either side; its statistic at its
bin against the detector's threshold decides the detection, and crossings in the other
cells under test are false alarms. The weights of the named adaptive processor, trained on
the same training cells as process_cpi's (:func:`physical.training_window`), give the
target's SINR |w^H s|^2 / (w^H R_u w) for its mean-RCS signal s.

process_cpi runs without subspace tracking (``refresh = 0``, a full eigendecomposition per
bin): on the default scene (NM = 128, 3 bins per target) a tracking step (block Lanczos,
an m ~ 55-75 eigh, the residual probes, ~2.3 ms) cost more than the full eigh (~2.0 ms)
and 451 of 666 steps fell back to it anyway; x1.29 epochs/s (docs/engine.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from .adaptive import low_rank_weights, rank_threshold, sample_covariance, smi_weights
from .covariance import CachedCovariance, clutter_covariance
from .data import gaussian_snapshots
from .process import process_cpi, training_window
from .sinr import adaptive_sinr
from .texture import textured_cells
from .threshold import cached_detection_threshold

ADAPTIVE = ("smi", "loaded", "low-rank")


@dataclass(frozen=True)
class WindowTarget:
    """A target in a window: its bin (index into the window), its CPI echo (NM,) (with the
    Swerling amplitudes), its mean-RCS signal (NM,) and the processor's steering (NM,)."""

    bin: int
    echo: np.ndarray
    mean_signal: np.ndarray
    steering: np.ndarray
    spatial_freq: float
    doppler: float


@dataclass(frozen=True, eq=False)
class WindowOutcome:
    """One target's processing: ``bins`` (2 margin + 1,) the window bins under test,
    ``statistics`` (same,) the detector's statistic there, ``thresholds`` (same,) its
    threshold per bin, ``ranks`` (same,) the LR-ANMF ranks (0 for the SMI detectors),
    ``detected`` (statistic at the target's bin above its threshold), ``n_false_alarms``
    (crossings in the other bins), ``sinr`` the named processor's SINR on the true R_u and
    ``rank`` its rank (low-rank; else 0); ``detector`` its name."""

    bins: np.ndarray
    statistics: np.ndarray
    thresholds: np.ndarray
    ranks: np.ndarray
    detected: bool
    n_false_alarms: int
    sinr: float
    rank: int
    detector: str = ""


def clutter_split(entry: CachedCovariance, scene, look_azimuth_deg: float):
    """(F_c, L_n): R_c = F_c F_c^H (eigen-factor of the ring's clutter covariance, its
    eigenvalues above 1e-12 of the largest) and the Cholesky factor of R_u - R_c (jammers and
    noise), for compound-Gaussian windows; computed once per cache entry."""
    memo = entry.__dict__.get("_clutter_split")
    if memo is None:
        Rc = clutter_covariance(scene, entry.range_m, look_azimuth_deg=look_azimuth_deg)
        lam, U = np.linalg.eigh(Rc)
        keep = lam > 1e-12 * max(lam[-1], 1e-300)
        memo = (U[:, keep] * np.sqrt(lam[keep]), np.linalg.cholesky(entry.covariance - Rc))
        object.__setattr__(entry, "_clutter_split", memo)
    return memo


def window_bins(K: int, guard_cells: int, margin: int) -> int:
    """Half-width K/2 + G + margin (bins) a target needs on each side of its bin."""
    return K - K // 2 + guard_cells + margin


def process_window(
    entry: CachedCovariance,
    n_bins: int,
    targets: list[WindowTarget],
    *,
    n_elements: int,
    n_pulses: int,
    training_cells: int,
    guard_cells: int,
    margin: int,
    detector: str,
    adaptive: str,
    rank: int | str,
    loading: float,
    pfa: float,
    rng: np.random.Generator,
    texture_shape: float | None = None,
    scene=None,
    look_azimuth_deg: float = 0.0,
) -> tuple[list[WindowOutcome], np.ndarray]:
    """Draw a window of ``n_bins`` bins with ``targets``, process them (module doc).

    rank : "auto" (estimated per bin, :func:`physical.estimate_rank`) or an int, for the
    LR-ANMF and the low-rank weights; loading : diagonal load of the "loaded" weights (the
    detectors run unloaded, with their closed-form thresholds); texture_shape : nu of a
    compound-Gaussian clutter (None: Gaussian), which needs the ring's ``scene`` and
    ``look_azimuth_deg`` (those of ``entry``) to split R_u.
    Returns (one :class:`WindowOutcome` per target, the data (B, NM))."""
    if adaptive not in ADAPTIVE:
        raise ValueError(f"process_window: adaptive must be one of {ADAPTIVE}, got {adaptive!r}")
    n = n_elements * n_pulses
    K = training_cells
    if texture_shape is None:
        data = gaussian_snapshots(None, n_bins, rng=rng, cholesky=entry.cholesky)
    else:
        data = textured_cells(clutter_split(entry, scene, look_azimuth_deg), n_bins,
                              texture_shape, rng)  # fmt: skip
    for t in targets:
        data[t.bin] += t.echo
    thr_smi = None if detector == "lr-anmf" else cached_detection_threshold(detector, pfa, n, K)
    share = detector == "lr-anmf" and adaptive == "low-rank"
    cuts = [np.arange(max(t.bin - margin, 0), min(t.bin + margin + 1, n_bins)) for t in targets]
    common = dict(
        n_elements=n_elements,
        n_pulses=n_pulses,
        training_cells=K,
        guard_cells=guard_cells,
        detectors=(detector,),
        rank=rank,
        pfa=pfa,
        thresholds=None if detector == "lr-anmf" else {detector: thr_smi},
        keep_subspaces=share,
        refresh=0,  # no tracking: at NM = 128 a step costs more than a full eigh
    )
    out = []
    for t, cut, (stats, res_ranks, U) in zip(
        targets, cuts, _cut_statistics(data, targets, cuts, common, detector), strict=True
    ):
        if detector == "lr-anmf":
            ranks = np.minimum(res_ranks, n - 2).astype(int)
            thr = np.array(
                [cached_detection_threshold("lr-anmf", pfa, n, K, int(r)) for r in ranks]
            )
        else:
            ranks = np.zeros(cut.size, dtype=int)
            thr = np.full(cut.size, thr_smi)
        cross = stats > thr
        at = int(np.nonzero(cut == t.bin)[0][0])
        U = U[at] if share else None  # the same training cells' subspace
        sinr, used = _weights_sinr(entry, data, t, K, guard_cells, adaptive, rank, loading, U)
        out.append(
            WindowOutcome(
                cut,
                stats,
                thr,
                ranks,
                bool(cross[at]),
                int(cross.sum() - cross[at]),
                sinr,
                used,
                detector,
            )
        )
    return out, data


def _cut_statistics(data, targets, cuts, common: dict, detector: str):
    """Per target (statistics at its cut (c,), LR-ANMF ranks (c,), subspaces or None) from
    process_cpi steered to the target (its spatial frequency, its Doppler). For the LR-ANMF,
    targets whose cuts are disjoint go through one call: each bin under test steered to its target's
    spatial frequency, every target's Doppler a hypothesis (its own column taken), and S
    updated from bin to bin by the cells that change (``max_change`` K - 1: cheaper than a
    new sum of K cells) — the same statistics as one call per target, with one training
    sum and one call's set-up per window instead of per target (x1.10 epochs/s on the
    default scene; the SMI detectors' chunked Woodbury gained nothing, x0.98)."""
    allb = np.concatenate(cuts)
    K = common["training_cells"]
    if detector != "lr-anmf" or np.unique(allb).size < allb.size or len(targets) == 1:
        return [
            _one_call(data, [t], [c], common, detector)[0]
            for t, c in zip(targets, cuts, strict=True)
        ]
    return _one_call(data, targets, cuts, dict(common, max_change=K - 1), detector)


def _one_call(data, targets, cuts, kw: dict, detector: str):
    """process_cpi on the union of the (disjoint) cuts (:func:`_cut_statistics`)."""
    allb = np.concatenate(cuts)
    order = np.argsort(allb, kind="stable")
    sf = np.zeros(data.shape[0])
    for t, c in zip(targets, cuts, strict=True):
        sf[c] = t.spatial_freq
    res = process_cpi(
        data,
        spatial_freq=sf,
        bins=allb[order],
        dopplers=np.array([t.doppler for t in targets]),
        **kw,
    )
    pos = np.empty_like(order)
    pos[order] = np.arange(order.size)  # row of each entry of allb in the call's bins
    out, lo = [], 0
    for j, c in enumerate(cuts):
        rows = pos[lo : lo + c.size]
        lo += c.size
        U = None if res.subspaces is None else [res.subspaces[i] for i in rows]
        out.append((res.statistics[detector][rows, j], res.ranks[rows], U))
    return out


def _weights_sinr(entry, data, t: WindowTarget, K, G, adaptive, rank, loading, U=None):
    """SINR |w^H s|^2 / (w^H R_u w) of the named processor trained on t's training cells;
    U : the LR-ANMF's subspace on those cells (process_cpi's), reused by the low rank."""
    if U is not None:
        w = low_rank_weights(None, t.steering, subspace=U)
        val = float(adaptive_sinr(entry.covariance, w, t.mean_signal))
        return (val if math.isfinite(val) else 0.0), int(U.shape[1])
    win = training_window(data.shape[0], t.bin, K=K, guard_cells=G)
    Z = data[win]
    used = 0
    if adaptive == "low-rank":
        R_hat = sample_covariance(Z, allow_singular=True)
        n = t.steering.size
        if rank == "auto":  # estimate_rank's eigenvalues and their vectors in one call
            lam, U = eigh(R_hat, subset_by_value=(rank_threshold(n, K), np.inf), driver="evr")
        else:
            lam, U = eigh(R_hat, subset_by_index=(n - int(rank), n - 1), driver="evr")
        used = lam.size
        w = low_rank_weights(None, t.steering, subspace=U)
    else:
        w = smi_weights(
            sample_covariance(Z, loading=loading if adaptive == "loaded" else 0.0), t.steering
        )
    val = float(adaptive_sinr(entry.covariance, w, t.mean_signal))
    return (val if math.isfinite(val) else 0.0), int(used)
