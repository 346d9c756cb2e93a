"""Cheap per-epoch SINR of a target, for the simulation engine (DESIGN §2, §3).

:func:`target_sinr` gives the optimal and the adaptive output SINR of one target at a given
range, azimuth, radial velocity and RCS without simulating a whole CPI. Costs, with n = NM
and R_u from a :class:`~physical.CovarianceCache` hit (a miss adds O(n^2 P + n^3/3)):

* ``method="optimal"``: clairvoyant weights R_u^{-1} v — two triangular solves, O(n^2);
* ``method="smi-beta"``: the optimal value times an SMI loss drawn from its exact
  Beta(K - n + 2, n - 1) law (Reed-Mallett-Brennan) — O(n^2). The law is exact when the
  target's signal is proportional to the assumed steering vector (ideal array, Swerling
  0/1/3) and the training cells are target-free Gaussian; with array errors or Swerling 2/4
  it applies the loss to the clairvoyant mismatched SINR (an approximation);
* ``method="smi" | "loaded" | "low-rank"``: K training snapshots drawn from CN(0, R_u)
  (O(K n^2)), the sample covariance, its weights (O(n^3)) and their SINR on the true R_u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from .adaptive import estimate_rank, low_rank_weights, sample_covariance, smi_weights
from .config import Scene
from .covariance import CovarianceCache, interference_covariance
from .sinr import smi_loss_draw, swerling_amplitudes, target_snr
from .steering import (
    element_errors,
    radial_velocity_to_doppler,
    spatial_frequency,
    spatial_steering,
    steering_vector,
    temporal_steering,
)

SINR_METHODS = ("optimal", "smi-beta", "smi", "loaded", "low-rank")


@dataclass(frozen=True)
class TargetSINR:
    """Result of :func:`target_sinr` (all linear, not dB).

    snr : mean SNR per element per pulse from the radar equation
    optimal_sinr : s^H R_u^{-1} s for the realised signal s (clairvoyant, matched to s)
    adaptive_sinr : |w^H s|^2 / (w^H R_u w) for the method's weights
    spatial_freq, doppler : the target's vartheta (cycles/element) and omega (cycles/pulse)
    method : the method used; rank : the low-rank processor's rank (else None)
    """

    snr: float
    optimal_sinr: float
    adaptive_sinr: float
    spatial_freq: float
    doppler: float
    method: str
    rank: int | None = None


def target_sinr(
    scene: Scene,
    *,
    range_m: float,
    azimuth_deg: float,
    radial_velocity_mps: float,
    rcs_m2: float,
    rng: np.random.Generator,
    swerling: int = 0,
    look_azimuth_deg: float | None = None,
    training_cells: int | None = None,
    method: str = "smi-beta",
    loading: float = 0.0,
    rank: int | None = None,
    cache: CovarianceCache | None = None,
) -> TargetSINR:
    """Optimal and adaptive output SINR of one target (see the module docstring for costs).

    range_m : slant range (m); azimuth_deg : from broadside; radial_velocity_mps : closing
    speed relative to the platform (> 0 approaching); rcs_m2 : mean RCS; swerling : 0-4;
    look_azimuth_deg : beam and steering azimuth (default: the target's, i.e. on beam);
    training_cells : K (required for every method but "optimal"); loading : diagonal load
    for "loaded"; rank : low-rank processor's rank (default: estimated from the sample
    eigen-spectrum, :func:`physical.estimate_rank`); cache : R_u cache keyed by range ring.
    The processor steers to (look azimuth, target Doppler) with an ideal-array steering
    vector; the target's signal includes element errors and Swerling fluctuation.
    """
    if method not in SINR_METHODS:
        raise ValueError(f"target_sinr: method must be one of {SINR_METHODS}, got {method!r}")
    n_el, n_p = scene.array.n_elements, scene.waveform.n_pulses
    n = n_el * n_p
    if method != "optimal":
        if not isinstance(training_cells, int) or training_cells < 1:
            raise ValueError(
                f"target_sinr: method {method!r} needs training_cells = K >= 1, "
                f"got {training_cells!r}"
            )
        if method in ("smi", "smi-beta") and training_cells < n:
            raise ValueError(
                f"target_sinr: SMI needs K >= NM = {n} (got K = {training_cells}); "
                f"use method='loaded' or 'low-rank'"
            )
    look = azimuth_deg if look_azimuth_deg is None else look_azimuth_deg
    if cache is not None:
        entry = cache.get(range_m, look_azimuth_deg=look)
        R, L = entry.covariance, entry.cholesky
    else:
        R = interference_covariance(scene, range_m, look_azimuth_deg=look)
        L = np.linalg.cholesky(R)
    snr = target_snr(
        scene, range_m=range_m, rcs_m2=rcs_m2, azimuth_deg=azimuth_deg, look_azimuth_deg=look
    )
    h = scene.platform.altitude_m
    el = -math.asin(min(h / range_m, 1.0))
    th_t = float(spatial_frequency(scene, math.radians(azimuth_deg), el))
    th_l = float(spatial_frequency(scene, math.radians(look), el))
    om = float(radial_velocity_to_doppler(scene, radial_velocity_mps))
    amp = swerling_amplitudes(swerling, n_pulses=n_p, rng=rng)
    a_true = spatial_steering(th_t, n_elements=n_el) * element_errors(scene.array)
    b_true = temporal_steering(om, n_pulses=n_p) * amp
    s = math.sqrt(snr) * (b_true[:, None] * a_true[None, :]).ravel()
    v = steering_vector(th_l, om, n_elements=n_el, n_pulses=n_p)

    def rinv(x: np.ndarray) -> np.ndarray:  # R^{-1} x from the Cholesky factor, O(n^2)
        y = solve_triangular(L, x, lower=True)
        return solve_triangular(L.conj().T, y, lower=False)

    def sinr_of(w: np.ndarray) -> float:
        return float(np.abs(np.vdot(w, s)) ** 2 / np.real(np.vdot(w, R @ w)))

    opt = float(np.real(np.vdot(s, rinv(s))))
    used_rank = None
    if method in ("optimal", "smi-beta"):
        adapt = sinr_of(rinv(v))
        if method == "smi-beta":
            adapt *= float(smi_loss_draw(n, training_cells, rng=rng))
    else:
        W = rng.standard_normal((training_cells, n)) + 1j * rng.standard_normal((training_cells, n))
        Z = (W / math.sqrt(2.0)) @ L.T  # rows z_k = L w_k ~ CN(0, R_u)
        if method == "low-rank":
            R_hat = sample_covariance(Z, allow_singular=True)
            used_rank = rank
            if used_rank is None:
                used_rank = estimate_rank(np.linalg.eigvalsh(R_hat), K=training_cells)
            w = low_rank_weights(R_hat, v, rank=used_rank)
        else:
            lam = loading if method == "loaded" else 0.0
            if method == "loaded" and lam <= 0:
                raise ValueError(f"target_sinr: method 'loaded' needs loading > 0, got {loading!r}")
            w = smi_weights(sample_covariance(Z, loading=lam), v)
        adapt = sinr_of(w)
    return TargetSINR(
        snr=snr,
        optimal_sinr=opt,
        adaptive_sinr=adapt,
        spatial_freq=th_t,
        doppler=om,
        method=method,
        rank=used_rank,
    )
