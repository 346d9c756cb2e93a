"""Output SINR: optimal and adaptive, SMI loss, and target SNR from the radar equation.

Every SINR uses the interference-plus-noise covariance R_u (DESIGN §3), never a covariance
that contains the target. The paper's rho = z^H R^{-1} z with R = R_t + R_c + sigma^2 I
(Sec. "Radar-Jammer Interaction") equals rho_u / (1 + rho_u) for a rank-one target; here
rho = sigma_t^2 v^H R_u^{-1} v.
"""

from __future__ import annotations

import numpy as np

from ._checks import as_covariance, last_dim
from .config import Scene
from .covariance import look_spatial_frequency, pattern_gain, radar_constant
from .steering import spatial_frequency

SWERLING_CASES = (0, 1, 2, 3, 4)


def optimal_sinr(R: np.ndarray, v: np.ndarray, *, target_power: float = 1.0) -> np.ndarray:
    r"""Optimal output SINR rho = sigma_t^2 v^H R_u^{-1} v (Brennan & Reed 1973).

    R : (..., NM, NM) complex, interference-plus-noise covariance R_u (noise power 1)
    v : (..., NM) complex, target signal vector (pulse-major); broadcast against R
    target_power : sigma_t^2, the target's power per element per pulse (its SNR)
    Returns (...,) float, linear. Raises ValueError if R is not Hermitian positive definite.
    """
    R = as_covariance(R, "optimal_sinr: R")
    v = last_dim(v, R.shape[-1], "optimal_sinr: v")
    Rinv_v = np.linalg.solve(R, v[..., None])[..., 0]  # R^{-1} v; never form R^{-1}
    return target_power * np.real(np.einsum("...i,...i->...", v.conj(), Rinv_v))


def adaptive_sinr(
    R: np.ndarray, w: np.ndarray, v: np.ndarray, *, target_power: float = 1.0
) -> np.ndarray:
    r"""Output SINR of weights w: sigma_t^2 |w^H v|^2 / (w^H R_u w), with the TRUE R_u.

    R : (..., NM, NM) true interference-plus-noise covariance
    w : (..., NM) weights (any scale); v : (..., NM) target signal vector
    Returns (...,) float, linear.
    """
    R = as_covariance(R, "adaptive_sinr: R", check_pd=False)
    n = R.shape[-1]
    w = last_dim(w, n, "adaptive_sinr: w")
    v = last_dim(v, n, "adaptive_sinr: v")
    num = np.abs(np.einsum("...i,...i->...", w.conj(), v)) ** 2
    den = np.real(np.einsum("...i,...ij,...j->...", w.conj(), R, w))
    return target_power * num / den


def projected_sinr(lam: np.ndarray, cw: np.ndarray, cs: np.ndarray) -> np.ndarray:
    """SINR |w^H s|^2 / (w^H R_u w) of weights w = U c_w for the signal s = U c_s, in the
    eigenbasis of R_u = U diag(lam) U^H: |c_w^H c_s|^2 / sum lam |c_w|^2. Rows (..., n)."""
    num = np.abs(np.sum(cw.conj() * cs, axis=-1)) ** 2
    return num / np.sum(lam * (cw.real**2 + cw.imag**2), axis=-1)


def sinr_loss(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Clairvoyant SINR loss L = v^H R_u^{-1} v / (v^H v) (noise power 1): 1 in white
    noise, the notch at the clutter ridge (Ward eq. 95). (...,) float, linear."""
    v = np.asarray(v)
    return optimal_sinr(R, v) / np.real(np.einsum("...i,...i->...", v.conj(), v))


def smi_loss_mean(n: int, K: int) -> float:
    """Reed-Mallett-Brennan mean SMI loss E[rho_SMI / rho_opt] = (K + 2 - n) / (K + 1)."""
    if K < n:
        raise ValueError(f"smi_loss_mean: needs K >= n (K = {K}, n = NM = {n})")
    return (K + 2 - n) / (K + 1)


def smi_loss_draw(n: int, K: int, *, rng: np.random.Generator, size=None) -> np.ndarray:
    """Draw SMI losses rho_SMI / rho_opt ~ Beta(K - n + 2, n - 1) (Reed, Mallett &
    Brennan 1974), exact for w = S^{-1} v with K i.i.d. Gaussian target-free training
    snapshots and any R_u, v. Cost O(1) per draw."""
    if K < n:
        raise ValueError(f"smi_loss_draw: needs K >= n (K = {K}, n = NM = {n})")
    if n == 1:
        return np.ones(size)
    return rng.beta(K - n + 2, n - 1, size=size)


def low_rank_loss_draw(K: int, ranks, *, rng: np.random.Generator) -> np.ndarray:
    """Draw the loss of low-rank (eigencanceller / loaded) weights trained on K target-free
    cells with ``ranks`` interference dimensions removed: Beta(K - r + 1, r) per entry (the
    cheap fidelity's shortcut law; r = 0 gives no loss)."""
    r = np.asarray(ranks)
    return rng.beta(np.maximum(K - r + 1, 1), np.maximum(r, 1e-12))


def target_snr(
    scene: Scene,
    *,
    range_m,
    rcs_m2,
    azimuth_deg,
    look_azimuth_deg=None,
    elevation_deg=None,
) -> np.ndarray | float:
    """Target SNR per element per pulse from the radar equation (linear).

    SNR = P_t tau G_t g lambda^2 sigma / ((4 pi)^3 k T0 F L_s R^4), with the same element
    and transmit patterns as the clutter (:func:`physical.pattern_gain`: transmit beam of
    ``scene.n_tx`` elements at ``look_azimuth_deg``, default the target's azimuth).
    ``elevation_deg`` defaults to the depression of the ground at that range (a low-flying or
    ground target). Integration over NM adds the array and pulse gain: in white noise the
    optimal output SINR is NM * SNR. Every argument broadcasts (vectorised over targets); a
    float for scalar arguments.
    """
    rng_m = np.asarray(range_m, dtype=float)
    rcs = np.asarray(rcs_m2, dtype=float)
    if not np.all(np.isfinite(rng_m) & (rng_m > 0)):
        raise ValueError(f"target_snr: range_m must be > 0, got {range_m!r}")
    if not np.all(np.isfinite(rcs) & (rcs >= 0)):
        raise ValueError(f"target_snr: rcs_m2 must be >= 0, got {rcs_m2!r}")
    look = azimuth_deg if look_azimuth_deg is None else look_azimuth_deg
    h = scene.platform.altitude_m
    el = (
        -np.arcsin(np.minimum(h / rng_m, 1.0))
        if elevation_deg is None
        else np.radians(np.asarray(elevation_deg, dtype=float))
    )
    az = np.radians(np.asarray(azimuth_deg, dtype=float))
    th = spatial_frequency(scene, az, el)
    vl = look_spatial_frequency(scene, rng_m, look)
    out = radar_constant(scene) * pattern_gain(scene, az, th, vl) * rcs / rng_m**4
    return float(out) if np.ndim(out) == 0 else out


def swerling_amplitudes(
    case, *, n_pulses: int, rng: np.random.Generator, size: tuple[int, ...] = ()
) -> np.ndarray:
    """Complex target amplitudes per pulse, E|a_m|^2 = 1: (*size, M) complex for an int
    ``case``, (*case.shape, M) for an array of cases (one target each, vectorised).

    0: constant RCS, random phase; 1: RCS exponential, constant over the CPI; 2: RCS
    exponential and independent from pulse to pulse; 3: RCS chi^2 with 4 degrees of freedom
    (Gamma(2, 1/2)) per CPI; 4: the same per pulse. Pulse-to-pulse cases (2, 4) also draw
    an independent phase per pulse, which spreads the target's Doppler.
    """
    if np.ndim(case) > 0:
        cases = np.asarray(case)
        bad = ~np.isin(cases, SWERLING_CASES)
        if bad.any():
            raise ValueError(
                f"swerling case must be one of {SWERLING_CASES}, got {cases[bad][0]!r}"
            )
        shape = (*cases.shape, n_pulses)
        per_pulse = np.isin(cases, (2, 4))[..., None]
        first = np.zeros(n_pulses, dtype=int)  # per-CPI cases repeat pulse 0
        idx = np.where(per_pulse, np.arange(n_pulses), first)
        phase = np.take_along_axis(np.exp(2j * np.pi * rng.random(shape)), idx, axis=-1)
        expo = np.take_along_axis(rng.exponential(1.0, shape), idx, axis=-1)
        gam = np.take_along_axis(rng.gamma(2.0, 0.5, shape), idx, axis=-1)
        c = cases[..., None]
        power = np.where(c == 0, 1.0, np.where(c <= 2, expo, gam))
        return np.sqrt(power) * phase
    if case not in SWERLING_CASES:
        raise ValueError(f"swerling case must be one of {SWERLING_CASES}, got {case!r}")
    per_pulse = case in (2, 4)
    shape = (*size, n_pulses) if per_pulse else (*size, 1)
    phase = np.exp(2j * np.pi * rng.random(shape))
    if case == 0:
        power = np.ones(shape)
    elif case in (1, 2):
        power = rng.exponential(1.0, shape)
    else:
        power = rng.gamma(2.0, 0.5, shape)
    return np.broadcast_to(np.sqrt(power) * phase, (*size, n_pulses)).copy()
