"""Per-target SINR for the simulation engine, vectorised over targets (DESIGN §2, §3).

:func:`target_sinr` gives the optimal and the adaptive output SINR of T targets at given
ranges, azimuths, radial velocities and RCS without simulating whole CPIs. Costs per
target, with n = NM and R_u from a :class:`~physical.CovarianceCache` hit (a miss adds
O(n^2 P + n^3/3)); the work of all targets that share an R_u is one call (one triangular
solve with its Cholesky factor, or for the low-rank and loaded methods one product with
U^H of its eigendecomposition R_u = U diag(lam) U^H, in whose basis the optimal SINR is
sum |U^H s|^2 / lam and the clairvoyant weights are diagonal):

* ``method="optimal"``: clairvoyant weights R_u^{-1} v, O(n^2);
* ``method="smi-beta"``: the optimal value times an SMI loss drawn from its exact
  Beta(K - n + 2, n - 1) law (Reed-Mallett-Brennan), O(n^2). Exact when the target's
  signal is proportional to the steering vector (ideal array, ``matched``) and the training
  cells are target-free Gaussian; otherwise the loss is applied to the clairvoyant
  mismatched SINR (an approximation);
* ``method="low-rank-beta"``: the clairvoyant eigencanceler w = (I - U_r U_r^H) v on the
  r principal eigenvectors of the TRUE R_u, times a loss ~ Beta(K - r + 1, r), the
  asymptotic law of the estimated-subspace loss for interference well above the noise
  (Haimovich 1997). r is ``rank`` or, by default, the rank :func:`physical.estimate_rank`
  finds on the large-K sample spectrum (each spike lambda > 1 + sqrt(c) seen at
  lambda (1 + c / (lambda - 1)), c = n/K). Calibrated against the data-level processor
  (tests/physical/test_shortcut.py): mean loss within 0.5 %, spread ~15 % narrower (the
  estimated rank fluctuates by one). O(n^2) per target plus one eigh per R_u (cached);
* ``method="loaded-beta"``: the clairvoyant loaded weights (R_u + delta I)^{-1} v times the
  same Beta(K - r + 1, r) loss (loaded SMI converges like the eigencanceler, Carlson 1988;
  an approximation). Against the data-level loaded SMI (NM = 16, K = 32 and 64): the loss
  law agrees at delta = 10 (KS p 0.25-0.29) and is 3-4 % optimistic at delta = 1 (mean
  0.783 vs 0.750 at K = 32, 0.889 vs 0.868 at K = 64; KS rejects);
* ``method="smi" | "loaded" | "low-rank"``: K training snapshots drawn from CN(0, R_u)
  (O(K n^2)), the sample covariance, its weights (O(n^3)) and their SINR on the true R_u.

SINRs are those of the target's mean RCS (``rcs_m2``); ``fluctuation`` is this CPI's
coherent power factor |mean_m a_m|^2 of its Swerling amplitudes a_m (mean 1 for the
per-CPI cases 0, 1, 3; for the pulse-to-pulse cases 2, 4 it is the matched filter's
coherent gain in white noise, mean about 1/M).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import ztrtrs

from .adaptive import (
    estimate_rank,
    low_rank_weights,
    marchenko_pastur_edge,
    sample_covariance,
    smi_weights,
)
from .config import Scene
from .covariance import CachedCovariance, CovarianceCache, interference_covariance
from .sinr import (
    low_rank_loss_draw,
    projected_sinr,
    smi_loss_draw,
    swerling_amplitudes,
    target_snr,
)
from .steering import (
    element_errors,
    radial_velocity_to_doppler,
    spatial_frequency,
    spatial_steering,
    steering_vector,
    temporal_steering,
)

SINR_METHODS = ("optimal", "smi-beta", "low-rank-beta", "loaded-beta", "smi", "loaded", "low-rank")
BETA_METHODS = ("smi-beta", "low-rank-beta", "loaded-beta")
#: the methods computed in R_u's eigenbasis (clairvoyant low-rank and loaded weights)
EIGEN_METHODS = ("low-rank-beta", "loaded-beta")


@dataclass(frozen=True)
class TargetSINR:
    """Result of :func:`target_sinr` (linear, not dB); floats for scalar inputs, else (T,).

    snr : mean SNR per element per pulse from the radar equation
    optimal_sinr : s^H R_u^{-1} s for the mean-RCS signal s (clairvoyant, matched to s)
    adaptive_sinr : |w^H s|^2 / (w^H R_u w) for the method's weights
    spatial_freq, doppler : the target's vartheta (cycles/element) and omega (cycles/pulse)
    method; rank : the low-rank / loaded processor's rank (else None)
    fluctuation : this CPI's coherent power factor; amplitudes : (T, M) Swerling amplitudes
    steering : (T, NM) the processor's steering vectors; signal : (T, NM) the mean-RCS
    signals s (this CPI's echo is s with its pulses scaled by ``amplitudes``)
    """

    snr: np.ndarray | float
    optimal_sinr: np.ndarray | float
    adaptive_sinr: np.ndarray | float
    spatial_freq: np.ndarray | float
    doppler: np.ndarray | float
    method: str
    rank: np.ndarray | int | None = None
    fluctuation: np.ndarray | float = 1.0
    amplitudes: np.ndarray | None = None
    steering: np.ndarray | None = None
    signal: np.ndarray | None = None


def asymptotic_rank(eigenvalues: np.ndarray, K: int, *, margin: float = 1.5) -> int:
    """The rank :func:`physical.estimate_rank` finds on R_hat for K -> large at fixed c =
    n/K: the eigenvalues lambda of R_u (noise 1) whose sample image lambda (1 + c/(lambda-1))
    (a spike beyond 1 + sqrt(c); the bulk ends at the Marchenko-Pastur edge) exceeds
    ``margin`` times the edge."""
    lam = np.asarray(eigenvalues, dtype=float)
    c = lam.size / K
    spike = lam > 1.0 + math.sqrt(c)
    img = np.where(spike, lam * (1.0 + c / np.where(spike, lam - 1.0, 1.0)), 0.0)
    return int(np.sum(img > margin * marchenko_pastur_edge(lam.size, K)))


def _cached_rank(e: CachedCovariance, K: int) -> int:
    """:func:`asymptotic_rank` of a cached R_u for K training cells, kept on the entry."""
    memo = e.__dict__.setdefault("_asymptotic_ranks", {})
    if K not in memo:
        memo[K] = asymptotic_rank(e.eigen()[0], K)
    return memo[K]


def _entries(scene, range_m, look_deg, cache, covariances) -> list[CachedCovariance]:
    if covariances is not None:
        if len(covariances) != range_m.size:
            raise ValueError(
                f"target_sinr: {len(covariances)} covariances for {range_m.size} targets"
            )
        return list(covariances)
    out = []
    for r, lk in zip(range_m, look_deg, strict=True):
        if cache is not None:
            out.append(cache.get(float(r), look_azimuth_deg=float(lk)))
        else:
            R = interference_covariance(scene, float(r), look_azimuth_deg=float(lk))
            out.append(CachedCovariance(float(r), R, np.linalg.cholesky(R)))
    return out


def _check(method, training_cells, n, loading):
    if method not in SINR_METHODS:
        raise ValueError(f"target_sinr: method must be one of {SINR_METHODS}, got {method!r}")
    if method == "optimal":
        return
    if not isinstance(training_cells, int | np.integer) or training_cells < 1:
        raise ValueError(
            f"target_sinr: method {method!r} needs training_cells = K >= 1, got {training_cells!r}"
        )
    if method in ("smi", "smi-beta") and training_cells < n:
        raise ValueError(
            f"target_sinr: SMI needs K >= NM = {n} (got K = {training_cells}); "
            f"use method='loaded' or 'low-rank'"
        )
    if method in ("loaded", "loaded-beta") and not loading > 0:
        raise ValueError(f"target_sinr: method {method!r} needs loading > 0, got {loading!r}")


def target_sinr(
    scene: Scene,
    *,
    range_m,
    azimuth_deg,
    radial_velocity_mps,
    rcs_m2,
    rng: np.random.Generator,
    swerling=0,
    look_azimuth_deg=None,
    elevation_deg=None,
    training_cells: int | None = None,
    method: str = "smi-beta",
    loading: float = 0.0,
    rank: int | None = None,
    cache: CovarianceCache | None = None,
    covariances: Sequence[CachedCovariance] | None = None,
    matched: bool = False,
) -> TargetSINR:
    """Optimal and adaptive output SINR of T targets (module docstring for methods, costs).

    range_m : slant range (m); azimuth_deg : from broadside; radial_velocity_mps : closing
    speed relative to the platform (> 0 approaching); rcs_m2 : mean RCS; swerling : 0-4;
    look_azimuth_deg : transmit beam azimuth (default: the target's); elevation_deg : the
    target's (default: the ground's depression at its range); all broadcast to (T,).
    training_cells : K (every method but "optimal"); loading : diagonal load for the loaded
    methods; rank : the low-rank processor's rank (default: estimated, see the module doc);
    cache : R_u cache keyed by range ring; covariances : T cached R_u (overrides ``cache``).
    The processor steers with an ideal-array steering vector to (the look, or with
    ``matched`` the target's own spatial frequency, and the target's Doppler); the signal
    includes element errors.
    """
    n_el, n_p = scene.array.n_elements, scene.waveform.n_pulses
    n = n_el * n_p
    _check(method, training_cells, n, loading)
    scalar = all(
        np.ndim(a) == 0
        for a in (range_m, azimuth_deg, radial_velocity_mps, rcs_m2, look_azimuth_deg, swerling)
    )
    look_in = azimuth_deg if look_azimuth_deg is None else look_azimuth_deg
    r_m, az, vr, rcs, look, sw = (
        np.atleast_1d(a).astype(float)
        for a in np.broadcast_arrays(
            range_m, azimuth_deg, radial_velocity_mps, rcs_m2, look_in, swerling
        )
    )
    sw = sw.astype(int)
    T = r_m.size
    h = scene.platform.altitude_m
    el = (
        -np.arcsin(np.minimum(h / r_m, 1.0))
        if elevation_deg is None
        else np.radians(np.broadcast_to(np.asarray(elevation_deg, float), (T,)))
    )
    entries = _entries(scene, r_m, look, cache, covariances)
    snr = np.atleast_1d(
        target_snr(
            scene,
            range_m=r_m,
            rcs_m2=rcs,
            azimuth_deg=az,
            look_azimuth_deg=look,
            elevation_deg=np.degrees(el),
        )
    )
    th_t = np.asarray(spatial_frequency(scene, np.radians(az), el), float).reshape(T)
    th_l = (
        th_t
        if matched
        else np.asarray(spatial_frequency(scene, np.radians(look), el), float).reshape(T)
    )
    om = np.asarray(radial_velocity_to_doppler(scene, vr), float).reshape(T)
    amp = swerling_amplitudes(sw, n_pulses=n_p, rng=rng)  # (T, M)
    fluct = np.abs(amp.mean(axis=1)) ** 2
    a_true = spatial_steering(th_t, n_elements=n_el) * element_errors(scene.array)
    b = temporal_steering(om, n_pulses=n_p)
    S = np.sqrt(snr)[:, None] * (b[:, :, None] * a_true[:, None, :]).reshape(T, n)
    V = steering_vector(th_l, om, n_elements=n_el, n_pulses=n_p)
    opt, adapt = np.empty(T), np.empty(T)
    ranks = (
        np.zeros(T, dtype=int) if method in ("low-rank-beta", "loaded-beta", "low-rank") else None
    )
    groups: dict[int, list[int]] = {}
    for q, e in enumerate(entries):
        groups.setdefault(id(e), []).append(q)
    if method in EIGEN_METHODS:  # in R_u's eigenbasis: one product per shared R_u
        _eigenbasis_sinr(
            entries, groups, V, S, method, training_cells, loading, rank, opt, adapt, ranks
        )
    else:  # whitened by R_u's Cholesky factor: one triangular solve per shared R_u
        _whitened_sinr(
            entries, groups, V, S, method, training_cells, loading, rank, opt, adapt, ranks, rng
        )
    if method == "smi-beta":
        adapt *= smi_loss_draw(n, int(training_cells), rng=rng, size=T)
    elif method in ("low-rank-beta", "loaded-beta"):
        adapt *= low_rank_loss_draw(int(training_cells), ranks, rng=rng)
    out = TargetSINR(
        snr=snr,
        optimal_sinr=opt,
        adaptive_sinr=adapt,
        spatial_freq=th_t,
        doppler=om,
        method=method,
        rank=ranks,
        fluctuation=fluct,
        amplitudes=amp,
        steering=V,
        signal=S,
    )
    if not scalar:
        return out
    return TargetSINR(
        float(snr[0]),
        float(opt[0]),
        float(adapt[0]),
        float(th_t[0]),
        float(om[0]),
        method,
        None if ranks is None else int(ranks[0]),
        float(fluct[0]),
        amp,
        V,
        S,
    )


def _whitened_sinr(entries, groups, V, S, method, K, loading, rank, opt, adapt, ranks, rng):
    """Optimal SINR |L^-1 s|^2 (R_u = L L^H) and the SMI / data-level methods' SINR, one
    triangular solve for every signal and steering vector sharing an R_u. Fills opt, adapt
    and ranks in place."""
    for idx in groups.values():
        e, ii = entries[idx[0]], np.asarray(idx)
        # LAPACK directly: L is C-ordered, so L.T is L^T in Fortran order (no copy)
        Y, info = ztrtrs(e.cholesky.T, np.concatenate([S[ii], V[ii]]).T, lower=0, trans=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"target_sinr: singular Cholesky factor (info {info})")
        ys, yv = Y[:, : ii.size], Y[:, ii.size :]
        opt[ii] = np.sum(np.abs(ys) ** 2, axis=0)
        if method in ("optimal", "smi-beta"):  # w = R^-1 v: |v^H R^-1 s|^2 / v^H R^-1 v
            adapt[ii] = np.abs(np.sum(yv.conj() * ys, axis=0)) ** 2 / np.sum(np.abs(yv) ** 2, 0)
            continue
        for q in ii:
            adapt[q], rq = _data_level(e, V[q], S[q], method, int(K), loading, rank, rng)
            if ranks is not None:
                ranks[q] = rq


def _eigenbasis_sinr(entries, groups, V, S, method, K, loading, rank, opt, adapt, ranks):
    """Optimal and clairvoyant low-rank / loaded SINR in each R_u's eigenbasis, R_u = U diag(
    lam) U^H: with c_v = U^H v, c_s = U^H s (one product per shared R_u for all its targets),
    opt = sum |c_s|^2 / lam (= s^H R_u^-1 s), and w = U f(lam) c_v with f = 1 below the r
    principal eigenvalues (low rank: w = P_perp v) or 1 / (lam + delta) (loaded), whose SINR
    is |sum f conj(c_v) c_s|^2 / sum lam |f c_v|^2. Fills opt, adapt and ranks (T,) in place."""
    T, n = V.shape
    C = np.empty((2, T, n), dtype=complex)  # c_v, c_s per target
    lam = np.empty((T, n))
    VS = np.stack([V, S])
    for idx in groups.values():
        e = entries[idx[0]]
        lam_e, _, Uh = e.eigen()
        C[:, idx] = VS[:, idx] @ Uh.T  # rows v^T U^* : (U^H v)^T
        lam[idx] = lam_e
        ranks[idx] = _cached_rank(e, int(K)) if rank is None else int(rank)
    cv, cs = C[0], C[1]
    opt[:] = np.sum((cs.real**2 + cs.imag**2) / lam, axis=1)
    if method == "low-rank-beta":
        f = (np.arange(n)[None, :] < (n - ranks)[:, None]).astype(float)  # 1 below the clutter
    else:
        f = 1.0 / (lam + loading)
    adapt[:] = projected_sinr(lam, f * cv, cs)


def _data_level(e, v, s, method, K, loading, rank, rng) -> tuple[float, int]:
    """SINR of the weights of ``method`` trained on K snapshots drawn from CN(0, R_u)."""
    n = v.size
    W = rng.standard_normal((K, n)) + 1j * rng.standard_normal((K, n))
    Z = (W / math.sqrt(2.0)) @ e.cholesky.T  # rows z_k = L w_k ~ CN(0, R_u)
    used = 0
    if method == "low-rank":
        R_hat = sample_covariance(Z, allow_singular=True)
        used = estimate_rank(np.linalg.eigvalsh(R_hat), K=K) if rank is None else int(rank)
        w = low_rank_weights(R_hat, v, rank=used)
    else:
        w = smi_weights(sample_covariance(Z, loading=loading if method == "loaded" else 0.0), v)
    R = e.covariance
    return float(np.abs(np.vdot(w, s)) ** 2 / np.real(np.vdot(w, R @ w))), used
