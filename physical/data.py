"""Space-time data: one CPI of B range bins, or snapshots drawn from a covariance.

Clutter of a range bin is drawn patch by patch: x_c = sum_p sqrt(xi_p) (alpha_p o b_p) kron
a_p with independent patch amplitudes alpha_p ~ CN(0, T) over the M pulses (T the ICM
taper), so E[x_c x_c^H] = R_c of :func:`physical.clutter_covariance` exactly and the cost
is O(P M N) per bin instead of a Cholesky factor of R_c. Compound-Gaussian clutter
multiplies the clutter of bin b by sqrt(tau_b), tau_b ~ Gamma(nu, 1/nu) (mean 1: the
clutter amplitude is K-distributed with shape nu). Barrage jammers are white over pulses:
x_j = sum_j sqrt(xi_j) w_j kron a_j, w_j ~ CN(0, I_M). Noise is CN(0, I).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.blas import ztrmm

from ._checks import as_covariance
from .config import Scene
from .covariance import clutter_patches, icm_taper, jammer_spatial
from .sinr import SWERLING_CASES, swerling_amplitudes, target_snr
from .steering import element_errors, spatial_frequency, spatial_steering, temporal_steering


def complex_normal(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """i.i.d. CN(0, 1) samples (E|z|^2 = 1)."""
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2.0)


def gaussian_snapshots(
    R: np.ndarray, n_snapshots: int, *, rng: np.random.Generator, cholesky: np.ndarray | None = None
) -> np.ndarray:
    """(n_snapshots, NM) rows z_k ~ CN(0, R), z = L w with R = L L^H. Cost O(K (NM)^2)."""
    if cholesky is None:
        R = as_covariance(R, "gaussian_snapshots: R")
        cholesky = np.linalg.cholesky(R)
    W = complex_normal(rng, (n_snapshots, cholesky.shape[0]))
    # rows L w: (L W^T)^T by a triangular product (half a general product's flops), in place
    # on the F-ordered view W^T of W, with L as (L^T)^T (L^T: L's F-ordered view, no copy)
    Lt = np.asarray(cholesky).T
    return ztrmm(1.0, Lt, W.T, lower=0, trans_a=1, overwrite_b=1).T


@dataclass(frozen=True)
class TargetConfig:
    """A point target in one range bin of a CPI.

    range_bin : index into the CPI's bins; azimuth_deg : from broadside; doppler : normalised
    Doppler omega (cycles/pulse); snr_db : mean SNR per element per pulse, or, if None,
    from the radar equation with ``rcs_m2``; swerling : 0-4.
    """

    range_bin: int
    azimuth_deg: float
    doppler: float
    snr_db: float | None = None
    rcs_m2: float | None = None
    swerling: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.range_bin, int) or self.range_bin < 0:
            raise ValueError(f"TargetConfig: range_bin must be an int >= 0, got {self.range_bin!r}")
        if (self.snr_db is None) == (self.rcs_m2 is None):
            raise ValueError("TargetConfig: give exactly one of snr_db and rcs_m2")
        if self.rcs_m2 is not None and not self.rcs_m2 >= 0:
            raise ValueError(f"TargetConfig: rcs_m2 must be >= 0, got {self.rcs_m2!r}")
        if self.swerling not in SWERLING_CASES:
            raise ValueError(f"TargetConfig: swerling must be 0-4, got {self.swerling!r}")
        for name in ("azimuth_deg", "doppler"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(
                    f"TargetConfig: {name} must be finite, got {getattr(self, name)!r}"
                )


@dataclass(frozen=True, eq=False)
class CPIData:
    """One simulated CPI.

    data : (B, NM) complex snapshots, pulse-major; ranges_m : (B,) slant range of each bin;
    texture : (B,) clutter texture tau_b (ones for Gaussian clutter); targets : the injected
    targets; target_signals : (T, NM) the signal each target added to its bin;
    look_azimuth_deg : the transmit beam's azimuth.
    """

    data: np.ndarray
    ranges_m: np.ndarray
    texture: np.ndarray
    look_azimuth_deg: float
    targets: tuple[TargetConfig, ...] = field(default=())
    target_signals: np.ndarray | None = None


def simulate_cpi(
    scene: Scene,
    *,
    first_range_m: float,
    n_bins: int,
    rng: np.random.Generator,
    look_azimuth_deg: float = 0.0,
    targets: tuple[TargetConfig, ...] = (),
) -> CPIData:
    """Simulate B = ``n_bins`` consecutive range bins starting at ``first_range_m`` (m),
    spaced c/(2B_w): clutter (Gaussian, or compound-Gaussian if the scene's
    ``clutter.texture_shape`` is set), jammers, noise and the given targets (also inside
    other bins' training cells, if placed there). Cost O(B P M N) plus O(B NM) noise.
    """
    if not isinstance(n_bins, int) or n_bins < 1:
        raise ValueError(f"simulate_cpi: n_bins must be an int >= 1, got {n_bins!r}")
    if not (math.isfinite(first_range_m) and first_range_m > 0):
        raise ValueError(f"simulate_cpi: first_range_m must be > 0, got {first_range_m!r}")
    n, m = scene.array.n_elements, scene.waveform.n_pulses
    wf = scene.waveform
    ranges = first_range_m + wf.range_resolution_m * np.arange(n_bins)
    x = complex_normal(rng, (n_bins, m, n))
    cl = scene.clutter
    texture = np.ones(n_bins)
    if cl is not None:
        if cl.texture_shape is not None:
            texture = rng.gamma(cl.texture_shape, 1.0 / cl.texture_shape, n_bins)
        taper = icm_taper(cl, n_pulses=m, prf_hz=wf.prf_hz, wavelength_m=wf.wavelength_m)
        lam, Q = np.linalg.eigh(taper)
        sqrt_t = Q * np.sqrt(np.clip(lam, 0, None))  # T = sqrt_t sqrt_t^H
        for b, r in enumerate(ranges):
            p = clutter_patches(scene, float(r), look_azimuth_deg=look_azimuth_deg)
            if p.cnr.size == 0:
                continue
            alpha = complex_normal(rng, (p.cnr.size, m)) @ sqrt_t.T  # rows ~ CN(0, T)
            c = alpha * temporal_steering(p.doppler, n_pulses=m) * np.sqrt(p.cnr)[:, None]
            x[b] += math.sqrt(texture[b]) * (c.T @ p.spatial)  # (M, N)
    if scene.jammers:
        a = jammer_spatial(scene)
        jnr = np.sqrt([10.0 ** (j.jnr_db / 10.0) for j in scene.jammers])
        w = complex_normal(rng, (n_bins, m, len(scene.jammers)))
        x += (w * jnr) @ a
    x = x.reshape(n_bins, n * m)
    targets = tuple(targets)
    signals = np.zeros((len(targets), n * m), complex)
    h = scene.platform.altitude_m
    for i, t in enumerate(targets):
        if not isinstance(t, TargetConfig):
            raise ValueError(f"simulate_cpi: targets must be TargetConfig, got {t!r}")
        if t.range_bin >= n_bins:
            raise ValueError(f"simulate_cpi: target range_bin {t.range_bin} >= n_bins {n_bins}")
        r = float(ranges[t.range_bin])
        if t.snr_db is not None:
            snr = 10.0 ** (t.snr_db / 10.0)
        else:
            snr = target_snr(scene, range_m=r, rcs_m2=t.rcs_m2, azimuth_deg=t.azimuth_deg,
                             look_azimuth_deg=look_azimuth_deg)  # fmt: skip
        el = -math.asin(min(h / r, 1.0))
        th = spatial_frequency(scene, math.radians(t.azimuth_deg), el)
        a = spatial_steering(th, n_elements=n) * element_errors(scene.array)
        bm = temporal_steering(t.doppler, n_pulses=m) * swerling_amplitudes(
            t.swerling, n_pulses=m, rng=rng
        )
        signals[i] = math.sqrt(snr) * (bm[:, None] * a[None, :]).ravel()
        x[t.range_bin] += signals[i]
    return CPIData(data=x, ranges_m=ranges, texture=texture, look_azimuth_deg=look_azimuth_deg,
                   targets=targets, target_signals=signals)  # fmt: skip
