"""Process a CPI: per range bin, training cells, adaptive statistics, thresholds, reports.

Two paths compute the same statistics:

* plain (``fast=False``): for every bin under test, R_hat = S/K from its K training cells
  (O(K n^2)), a Cholesky factor for the SMI detectors (O(n^3/3)) and a full
  eigendecomposition for the LR-ANMF (O(n^3)); n = NM;
* fast (``fast=True``): S is updated from one bin to the next by the few cells that enter
  and leave the training window (O(k n^2), k ~ 4) and re-summed every ``refresh`` bins so
  that rounding errors do not accumulate; S^{-1} by the Woodbury identity, every solve
  refined once (iterative refinement with S), with a residual check on a probe vector
  (re-factorised when ||S S^{-1} p - p|| > 1e-6 ||p||, and every ``refresh`` bins); the
  clutter subspace by Chebyshev-filtered subspace iteration warm-started from the previous
  bin's block of r + ``oversample`` vectors (O(n^2 (r + p)) per product), accepted by the
  residual (Davis-Kahan) check of :func:`_warm_subspace` with ``subspace_tol`` and otherwise
  replaced by a full eigh (counted in ``CPIResult.fallbacks``).

Training window of bin b: ``guard_cells`` G on each side excluded, K/2 cells below and K/2
above (moved to the other side at the edges of the data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .adaptive import estimate_rank, marchenko_pastur_edge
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
    the fast path fell back to a full eigendecomposition; refactorisations : of S^{-1}."""

    bins: np.ndarray
    dopplers: np.ndarray
    statistics: dict[str, np.ndarray]
    thresholds: dict[str, float]
    detections: tuple[Detection, ...]
    ranks: np.ndarray
    fallbacks: int = 0
    refactorisations: int = 0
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
    subspace_tol: float = 1e-11,
    oversample: int = 2,
    max_sweeps: int = 30,
    refresh: int = 64,
) -> CPIResult:
    """Adaptive detection over a CPI (see the module docstring for the two paths).

    data : (B, NM) complex, pulse-major; spatial_freq : look vartheta, scalar or (B,) per
    bin; training_cells : K; bins : indices under test (default all); dopplers : (D,)
    hypotheses (default ``arange(M)/M - 1/2``); detectors : subset of PROCESS_DETECTORS;
    rank : LR-ANMF rank, an int or "auto" (per bin, :func:`physical.estimate_rank` on the
    eigenvalues of R_hat with noise power 1); loading : diagonal load of R_hat (then the
    closed-form thresholds do not apply and ``thresholds`` must be given); pfa : for the
    closed-form thresholds; thresholds : overrides per detector.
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
    want_smi = any(d != "lr-anmf" for d in dets)
    want_lr = "lr-anmf" in dets
    fallbacks = refacts = 0
    S = Sinv = Q = None
    probe = np.exp(2j * np.pi * np.arange(n) * 0.6180339887)  # fixed deterministic probe
    prev = None
    for i, b in enumerate(bins):
        x = data[b]
        V = steering_vector(th[b], dop, n_elements=n_elements, n_pulses=n_pulses)  # (D, n)
        win = windows[i]
        if not fast or S is None or i % refresh == 0:  # fast: re-sum S to stop drift
            Z = data[win]
            S = Z.T @ Z.conj() + K * loading * np.eye(n)
            S = 0.5 * (S + S.conj().T)
            Sinv = None
        else:
            add = np.setdiff1d(win, prev, assume_unique=True)
            rem = np.setdiff1d(prev, win, assume_unique=True)
            A = np.concatenate([data[add], data[rem]]).T  # (n, k)
            c = np.concatenate([np.ones(add.size), -np.ones(rem.size)])
            if A.shape[1]:
                S = S + (A * c) @ A.conj().T
                if want_smi and Sinv is not None:
                    SA = Sinv @ A
                    core = np.diag(1.0 / c) + A.conj().T @ SA
                    Sinv = Sinv - SA @ np.linalg.solve(core, SA.conj().T)
        prev = win
        R_hat = S / K
        if want_smi:
            rhs = np.concatenate([x[:, None], V.T], axis=1)
            if not fast:
                Y = cho_solve(cho_factor(R_hat, lower=True), rhs)
            else:
                if Sinv is not None and (i % refresh == 0 or np.linalg.norm(
                    S @ (Sinv @ probe) - probe) > 1e-6 * np.linalg.norm(probe)):  # fmt: skip
                    Sinv = None
                if Sinv is None:
                    Sinv = cho_solve(cho_factor(S, lower=True), np.eye(n))
                    refacts += 1
                Y = K * (Sinv @ rhs)  # R_hat^{-1} rhs
                for _ in range(1):  # iterative refinement: error x ||I - Sinv S|| per step
                    Y = Y + K * (Sinv @ (rhs - R_hat @ Y))
            qvx = V.conj() @ Y[:, 0]
            qvv = np.real(np.einsum("di,id->d", V.conj(), Y[:, 1:]))
            qxx = float(np.real(np.vdot(x, Y[:, 0])))
            amf = _smi_stats(qvx, qvv, qxx, K, dets, stats, i)
            for d in dets:
                if d != "lr-anmf":
                    sinr[d][i] = np.maximum(amf - 1.0, 0.0)
        if want_lr:
            U, r = None, None
            if fast and Q is not None:
                U, r = _warm_subspace(R_hat, Q, rank, K, oversample, subspace_tol, max_sweeps)
                if U is None:
                    fallbacks += 1
            if U is None:
                lam, E = np.linalg.eigh(R_hat)
                r = estimate_rank(lam, K=K) if rank == "auto" else int(rank)
                r = min(r, n - 2)
                U = E[:, n - r :][:, ::-1]
                Q = E[:, max(n - r - oversample, 0) :][:, ::-1]
            else:
                Q = U[1]
                U = U[0]
            ranks[i] = r
            lr, vx, vv = _lr_stats(x, V, U)
            stats["lr-anmf"][i] = lr
            W = V - (V @ U.conj()) @ U.T  # rows w_d = P v_d
            wRw = np.real(np.sum((W.conj() @ R_hat) * W, axis=1))
            sinr["lr-anmf"][i] = np.maximum(np.abs(vx) ** 2 / wRw - 1.0, 0.0)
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
                     detections=tuple(dets_out), ranks=ranks, fallbacks=fallbacks,
                     refactorisations=refacts, sinr_estimates=sinr)  # fmt: skip


def _warm_subspace(R_hat, Q0, rank, K, oversample, tol, max_sweeps, degree=4):
    """Warm-started subspace iteration with Rayleigh-Ritz and locking.

    Q0 (n, r0 + p) is the previous bin's block. One Rayleigh-Ritz step on R_hat Q0, then
    sweeps of Chebyshev-filtered subspace iteration (Zhou & Saad 2007) on the not yet
    converged (active) columns only, deflated against the locked ones. Residual check: a
    Ritz pair (theta_i, q_i) with residual res_i = ||R_hat q_i - theta_i q_i|| has
    ||P_unwanted q_i|| <= res_i / (theta_i - lambda_{r+1}) (Davis-Kahan for one vector;
    lambda_{r+1} estimated by theta_{r+1}); the subspace is accepted when the root sum of
    squares of these angle bounds, less each vector's rounding floor
    8 eps theta_1 sqrt(n) / (theta_i - theta_{r+1}) (which a full eigh has too), is below
    ``tol``; a vector is locked when its own bound is below tol / (2 sqrt(r)). Returns
    ((U, Q), r), or (None, None) so that the caller falls back to a full eigendecomposition.
    """
    n = R_hat.shape[0]
    Y = R_hat @ Q0
    theta, W = np.linalg.eigh(0.5 * (Q0.conj().T @ Y + Y.conj().T @ Q0))
    theta, W = theta[::-1], W[:, ::-1]
    Q, Y = Q0 @ W, Y @ W
    if rank == "auto":
        r = estimate_rank(np.concatenate([theta, np.zeros(n - theta.size)]), K=K)
        if r > Q.shape[1] - 2:  # the block must hold every eigenvalue above the threshold
            return None, None
    else:
        r = int(rank)
    if r == 0:
        return (Q[:, :0], Q[:, : max(oversample, 1)]), 0
    if r >= Q.shape[1]:
        return None, None
    locked = 0
    eps = np.finfo(float).eps
    for _ in range(max_sweeps):
        res = np.linalg.norm(Y[:, :r] - Q[:, :r] * theta[:r], axis=0)
        gaps = theta[:r] - theta[r]  # theta_i - (estimate of lambda_{r+1})
        if gaps[-1] <= 0:
            return None, None
        # ||P_unwanted q_i|| <= res_i / (theta_i - lambda_{r+1}); rounding floor of R_hat q_i
        angle = res / gaps
        floor = 8.0 * eps * theta[0] * np.sqrt(n) / gaps
        if np.sqrt(np.sum(np.maximum(angle - floor, 0.0) ** 2)) < tol:  # residual check
            return (Q[:, :r], Q[:, : min(r + oversample, Q.shape[1])]), r
        ok = angle < np.maximum(tol / (2.0 * np.sqrt(r)), floor)
        locked = max(locked, int(np.argmin(ok)) if not ok.all() else r)
        QL, YL = Q[:, :locked], Y[:, :locked]

        def defl(Z, QL=QL):  # remove the locked directions
            return Z - QL @ (QL.conj().T @ Z)

        # Chebyshev filter of degree `degree` on the active columns, damping [0, b] with
        # b = max(theta_{r+1}, Marchenko-Pastur edge): gain T_d(2 lambda/b - 1) per pass
        b_hi = max(theta[r], marchenko_pastur_edge(n, K))
        c = e = b_hi / 2.0
        X0 = defl(Q[:, locked:])
        X1 = defl(Y[:, locked:] - c * Q[:, locked:]) / e
        for _ in range(degree - 1):
            X0, X1 = X1, 2.0 * defl(R_hat @ X1 - c * X1) / e - X0
        X, _ = np.linalg.qr(X1)
        YX = R_hat @ X
        ta, Wa = np.linalg.eigh(0.5 * (X.conj().T @ YX + YX.conj().T @ X))
        ta, Wa = ta[::-1], Wa[:, ::-1]
        Q = np.concatenate([QL, X @ Wa], axis=1)
        Y = np.concatenate([YL, YX @ Wa], axis=1)
        theta = np.concatenate([theta[:locked], ta])
    return None, None
