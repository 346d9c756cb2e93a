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

Training window of bin b: ``guard_cells`` G on each side excluded, K/2 cells below and K/2
above (moved to the other side at the edges of the data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg.blas import zgemm

from ._fast import lr_rank, noise_edge, smi_chunk, subspace_residual, track_subspace
from .adaptive import estimate_rank
from .steering import steering_vector
from .threshold import detection_threshold

PROCESS_DETECTORS = ("anmf", "amf", "kelly", "lr-anmf")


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
    loop, per chunk in the fast path); eigendecompositions : full n x n eigh calls."""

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


def _smi_stats(qvx, qvv, qxx, K, dets, out, b):
    amf = np.abs(qvx) ** 2 / qvv
    if "amf" in dets:
        out["amf"][b] = amf
    if "anmf" in dets:
        out["anmf"][b] = amf / qxx
    if "kelly" in dets:
        out["kelly"][b] = amf / (K + qxx)
    return amf


def _lr_stats(x, V, U):
    ux = U.conj().T @ x
    uv = V @ U.conj()  # (D, r) rows (U^H v)^T
    vx = V.conj() @ x - uv.conj() @ ux
    vv = np.sum(np.abs(V) ** 2, axis=1) - np.sum(np.abs(uv) ** 2, axis=1)
    xx = np.real(np.vdot(x, x)) - np.sum(np.abs(ux) ** 2)
    return np.abs(vx) ** 2 / (vv * xx), vx, vv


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
    max_change (cells).
    """
    data = np.asarray(data)
    n = n_elements * n_pulses
    if data.ndim != 2 or data.shape[1] != n:
        raise ValueError(f"process_cpi: data must be (B, NM = {n}), got shape {data.shape}")
    B = data.shape[0]
    K = int(training_cells)
    dets = tuple(detectors)
    for d in dets:
        if d not in PROCESS_DETECTORS:
            raise ValueError(f"process_cpi: unknown detector {d!r}; expected {PROCESS_DETECTORS}")
    if K < n and loading == 0 and any(d != "lr-anmf" for d in dets):
        raise ValueError(
            f"process_cpi: K = {K} training cells < NM = {n} without loading makes R_hat "
            f"singular for {dets}; add loading or use only lr-anmf"
        )
    if not (loading >= 0 and math.isfinite(loading)):
        raise ValueError(f"process_cpi: loading must be >= 0, got {loading!r}")
    if isinstance(rank, str):
        if rank != "auto":
            raise ValueError(f"process_cpi: rank must be an int or 'auto', got {rank!r}")
    elif not 0 <= int(rank) <= n - 2:
        raise ValueError(f"process_cpi: rank must lie in [0, NM-2] = [0, {n - 2}], got {rank!r}")
    for name, val, lo in (("krylov_blocks", krylov_blocks, 1), ("refresh", refresh, 1),
                          ("chunk", chunk, 1), ("max_change", max_change, 1)):  # fmt: skip
        if int(val) != val or val < lo:
            raise ValueError(f"process_cpi: {name} must be an integer >= {lo}, got {val!r}")
    if not subspace_tol > 0:
        raise ValueError(f"process_cpi: subspace_tol must be > 0, got {subspace_tol!r}")
    bins = np.arange(B) if bins is None else np.asarray(bins, dtype=int)
    if bins.ndim != 1 or bins.size == 0 or bins.min() < 0 or bins.max() >= B:
        raise ValueError(f"process_cpi: bins must be indices in [0, {B}), got {bins!r}")
    dop = np.arange(n_pulses) / n_pulses - 0.5 if dopplers is None else np.asarray(dopplers, float)
    th = np.broadcast_to(np.asarray(spatial_freq, dtype=float), (B,))
    thr = dict(thresholds or {})
    for d in dets:
        if d not in thr:
            if loading > 0:
                raise ValueError(
                    f"process_cpi: no closed-form threshold for {d} with loading; pass "
                    f"thresholds (e.g. from calibrate_threshold)"
                )
            if d == "lr-anmf" and rank == "auto":
                thr[d] = float("nan")  # set per bin from the estimated rank
            else:
                thr[d] = detection_threshold(d, pfa, n, K, rank=rank if d == "lr-anmf" else None)
    windows = [training_window(B, int(b), K=K, guard_cells=guard_cells) for b in bins]
    D = dop.size
    stats = {d: np.empty((bins.size, D)) for d in dets}
    sinr = {d: np.empty((bins.size, D)) for d in dets}
    ranks = np.zeros(bins.size, dtype=int)
    counts = {"fallbacks": 0, "refactorisations": 0, "eigendecompositions": 0}
    args = (data, bins, windows, th, dop, n_elements, n_pulses, K, loading, dets, rank)
    if fast:
        _fast_loop(*args, stats, sinr, ranks, counts, subspace_tol=subspace_tol,
                   krylov_blocks=krylov_blocks, refresh=refresh, chunk=chunk,
                   max_change=max_change)  # fmt: skip
    else:
        _plain_loop(*args, stats, sinr, ranks, counts)
    dets_out = []
    thr_used = dict(thr)
    for d in dets:
        for i, b in enumerate(bins):
            t = thr[d]
            if d == "lr-anmf" and rank == "auto":
                t = detection_threshold("lr-anmf", pfa, n, K, rank=int(min(ranks[i], n - 2)))
            for j in np.nonzero(stats[d][i] > t)[0]:
                st, est = float(stats[d][i, j]), float(sinr[d][i, j])
                dets_out.append(
                    Detection(int(b), float(dop[j]), float(th[b]), d, st, float(t), est)
                )
    return CPIResult(bins=bins, dopplers=dop, statistics=stats, thresholds=thr_used,
                     detections=tuple(dets_out), ranks=ranks, sinr_estimates=sinr,
                     **counts)  # fmt: skip


def _plain_loop(data, bins, windows, th, dop, N, M, K, loading, dets, rank, stats, sinr, ranks,
                counts):  # fmt: skip
    """What a competent user writes: per bin, R_hat from its K cells, a Cholesky solve for
    the SMI detectors and a full eigh for the LR-ANMF, statistics vectorised over D."""
    n = N * M
    want_smi = any(d != "lr-anmf" for d in dets)
    for i, b in enumerate(bins):
        x = data[b]
        V = steering_vector(th[b], dop, n_elements=N, n_pulses=M)  # (D, n)
        Z = data[windows[i]]
        S = Z.T @ Z.conj() + K * loading * np.eye(n)
        R_hat = 0.5 * (S + S.conj().T) / K
        if want_smi:
            rhs = np.concatenate([x[:, None], V.T], axis=1)
            Y = cho_solve(cho_factor(R_hat, lower=True), rhs)
            counts["refactorisations"] += 1
            qvx = V.conj() @ Y[:, 0]
            qvv = np.real(np.einsum("di,id->d", V.conj(), Y[:, 1:]))
            qxx = float(np.real(np.vdot(x, Y[:, 0])))
            _smi_out(qvx, qvv, qxx, K, dets, stats, sinr, i)
        if "lr-anmf" in dets:
            lam, E = np.linalg.eigh(R_hat)
            counts["eigendecompositions"] += 1
            r = min(estimate_rank(lam, K=K), n - 2) if rank == "auto" else int(rank)
            ranks[i] = r
            _lr_out(x, V, E[:, n - r :][:, ::-1], R_hat, stats, sinr, i)


def _smi_out(qvx, qvv, qxx, K, dets, stats, sinr, i):
    amf = _smi_stats(qvx, qvv, qxx, K, dets, stats, i)
    for d in dets:
        if d != "lr-anmf":
            sinr[d][i] = np.maximum(amf - 1.0, 0.0)


def _lr_out(x, V, U, R_hat, stats, sinr, i):
    lr, vx, vv = _lr_stats(x, V, U)
    stats["lr-anmf"][i] = lr
    W = V - (V @ U.conj()) @ U.T  # rows w_d = P v_d
    wRw = np.real(np.sum((W.conj() @ R_hat) * W, axis=1))
    sinr["lr-anmf"][i] = np.maximum(np.abs(vx) ** 2 / wRw - 1.0, 0.0)


def _fast_loop(data, bins, windows, th, dop, N, M, K, loading, dets, rank, stats, sinr, ranks,
               counts, *, subspace_tol, krylov_blocks, refresh, chunk, max_change):  # fmt: skip
    """Chunked SMI by Woodbury from the chunk's common cells, and the LR-ANMF subspace
    tracked by Krylov-enriched Rayleigh-Ritz with a residual check (see physical._fast)."""
    n = N * M
    want_smi = any(d != "lr-anmf" for d in dets)
    want_lr = "lr-anmf" in dets
    U = theta = SV = sv_th = lam_next = None
    nblk = krylov_blocks  # Krylov depth, adapted between krylov_blocks and 3 krylov_blocks
    mark = np.zeros(data.shape[0], dtype=bool)
    since = 0  # bins since the last full eigendecomposition
    edge = K * noise_edge(K, n)
    for c0 in range(0, bins.size, chunk):
        pos = np.arange(c0, min(c0 + chunk, bins.size))
        ths, v_index = np.unique(th[bins[pos]], return_inverse=True)
        Vs = steering_vector(ths[:, None], dop[None, :], n_elements=N, n_pulses=M)  # (u, D, n)
        base = None
        if want_smi:
            base = _smi_chunked(data, bins, windows, pos, Vs, v_index.ravel(), K, loading, dets,
                                stats, sinr, counts, max_extra=2 * chunk)  # fmt: skip
        if not want_lr:
            continue
        for i in pos:
            x, V, win = data[bins[i]], Vs[v_index.ravel()[i - c0]], windows[i]
            change = None
            if i > 0 and U is not None:
                prev = windows[i - 1]
                mark[prev] = True
                add = win[~mark[win]]
                mark[prev] = False
                mark[win] = True
                rem = prev[~mark[prev]]
                mark[win] = False
                if 0 < add.size + rem.size <= max_change:
                    change = (np.concatenate([data[add], data[rem]]).T,
                              np.concatenate([np.ones(add.size), -np.ones(rem.size)]))  # fmt: skip
            if i == c0 or change is None:  # re-sum S at every chunk start (no drift)
                if base is not None:  # S_C of the chunk's common cells + this bin's others
                    Sc, common = base
                    Ze = data[win[~np.isin(win, common, assume_unique=True)]]
                    S = Sc + Ze.T @ Ze.conj()
                else:
                    Z = data[win]
                    S = Z.T @ Z.conj()
                    if loading:
                        S[np.diag_indices(n)] += K * loading
                S = 0.5 * (S + S.conj().T)
                SV, sv_th = None, None
            else:
                A, c = change
                Ac = A.conj()
                # S += A diag(c) A^H in place: BLAS on the F-ordered view S^T = conj(S)
                zgemm(1.0, Ac * c, Ac, beta=1.0, c=S.T, trans_b=2, overwrite_c=1)
                if SV is not None:
                    SV += (A * c) @ (Ac.T @ V.T)
            if SV is None or sv_th != th[bins[i]]:
                SV, sv_th = S @ V.T, th[bins[i]]
            ok = False
            if change is not None and since < refresh and U is not None:
                A, c = change
                out = track_subspace(S, U, theta, A, c, blocks=nblk, rank=rank, K=K)
                if out is not None:  # None: no room for a Krylov block (a full eigh is cheap)
                    Uk, Th, lam1 = out
                    if Uk is not None:  # None: the rank left the tracked range
                        lam_next = max(lam1, edge)
                        lq = _lr_quantities(Uk, Th, V, x, SV)
                        # one product with S for the residual probes and the columns P v
                        # whose w^H S w is formed directly
                        res, SWb = subspace_residual(S, Uk, Th, lam_next, extra=lq[-1])
                        ok = res < subspace_tol
                        # adapt the depth to the gap: one block ~ a decade at
                        # theta_r / lambda_{r+1} ~ 3, fewer decades as the gap closes
                        if res > 0.5 * subspace_tol:
                            nblk = min(nblk + 1, 3 * krylov_blocks)
                        elif res < 0.01 * subspace_tol:
                            nblk = max(nblk - 1, krylov_blocks)
                    if ok:
                        U, theta = Uk, Th
                    else:
                        counts["fallbacks"] += 1
            if ok:
                since += 1
            else:
                lam, E = np.linalg.eigh(S / K)
                counts["eigendecompositions"] += 1
                r = lr_rank(lam[::-1], rank=rank, K=K, n=n)
                U, theta = E[:, n - r :][:, ::-1], K * lam[n - r :][::-1]
                lam_next = max(K * lam[n - r - 1], edge)
                since = 0
                lq = _lr_quantities(U, theta, V, x, SV)
                SWb = S @ lq[-1] if lq[-1] is not None else None
            ranks[i] = U.shape[1]
            lr, vx, wSw, bad, Wb = lq
            stats["lr-anmf"][i] = lr
            if bad.size:
                wSw[bad] = np.real(np.sum(Wb.conj() * SWb, axis=0))
            wRw = wSw / K
            sinr["lr-anmf"][i] = np.maximum(np.abs(vx) ** 2 / wRw - 1.0, 0.0)


def _lr_quantities(U, theta, V, x, SV):
    """LR-ANMF statistics (D,) as :func:`_lr_stats`, v^H P x (D,), w^H S w (D,) for w = P v
    by w^H S w = v^H S v - 2 Re(uv^H U^H S v) + uv^H theta uv (uv = U^H v; U^H S U = theta
    for Ritz vectors; SV = S V^T kept up to date with S), and the Dopplers ``bad`` (with
    their columns P v, (n, nb), else None) where that cancels by more than 1e4 (v near
    the clutter ridge): their w^H S w is to be formed directly."""
    D = V.shape[0]
    P = U.conj().T @ np.concatenate([V.T, x[:, None], SV], axis=1)  # (r, 2D + 1)
    uv, ux, uSv = P[:, :D], P[:, D], P[:, D + 1 :]
    vx = V.conj() @ x - uv.T.conj() @ ux
    vv = np.sum(np.abs(V) ** 2, axis=1) - np.sum(np.abs(uv) ** 2, axis=0)
    xx = np.real(np.vdot(x, x)) - np.sum(np.abs(ux) ** 2)
    lr = np.abs(vx) ** 2 / (vv * xx)
    vSv = np.real(np.sum(V.conj() * SV.T, axis=1))
    wSw = (vSv - 2.0 * np.real(np.sum(uv.conj() * uSv, axis=0))
           + np.sum(theta[:, None] * np.abs(uv) ** 2, axis=0))  # fmt: skip
    bad = np.nonzero(vSv > 1e4 * np.abs(wSw))[0]
    Wb = V[bad].T - U @ uv[:, bad] if bad.size else None
    return lr, vx, wSw, bad, Wb


def _smi_chunked(data, bins, windows, pos, Vs, v_index, K, loading, dets, stats, sinr, counts,
                 *, max_extra):  # fmt: skip
    """SMI statistics for the bins at positions ``pos`` (halving a chunk that smi_chunk
    refuses, down to single bins, whose common cells are their whole window). Returns the
    chunk's (S_C, common cells) when it was processed whole, else None."""
    out = smi_chunk(data, [windows[i] for i in pos], data[bins[pos]], Vs, v_index, K=K,
                    loading=loading, max_extra=max_extra)  # fmt: skip
    if out is None:
        if pos.size == 1:
            raise np.linalg.LinAlgError(f"process_cpi: R_hat of bin {bins[pos[0]]} is singular")
        h = pos.size // 2
        for part, vi in ((pos[:h], v_index[:h]), (pos[h:], v_index[h:])):
            _smi_chunked(data, bins, windows, part, Vs, vi, K, loading, dets, stats, sinr,
                         counts, max_extra=max_extra)  # fmt: skip
        return None
    qxx, qvx, qvv, nf, base = out
    counts["refactorisations"] += nf
    for j, i in enumerate(pos):
        _smi_out(qvx[j], qvv[j], float(qxx[j]), K, dets, stats, sinr, i)
    return base
