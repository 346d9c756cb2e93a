"""Space-time steering vectors and the array's angular responses (DESIGN §3).

Snapshot ordering is pulse-major with the element index fastest:
``v[m * N + n] = b(omega)_m * a(vartheta)_n``, i.e. ``v = b(omega) kron a(vartheta)`` with
``a_n = exp(j 2 pi vartheta n)`` and ``b_m = exp(j 2 pi omega m)``.
"""

from __future__ import annotations

import numpy as np

from .config import ArrayConfig, Scene


def spatial_steering(spatial_freq: np.ndarray, *, n_elements: int) -> np.ndarray:
    """a(vartheta): (..., N) complex, ``a_n = exp(j 2 pi vartheta n)``, unit-modulus entries."""
    th = np.asarray(spatial_freq, dtype=float)
    return np.exp(2j * np.pi * th[..., None] * np.arange(n_elements))


def temporal_steering(doppler: np.ndarray, *, n_pulses: int) -> np.ndarray:
    """b(omega): (..., M) complex, ``b_m = exp(j 2 pi omega m)`` (omega in cycles/pulse)."""
    om = np.asarray(doppler, dtype=float)
    return np.exp(2j * np.pi * om[..., None] * np.arange(n_pulses))


def steering_vector(
    spatial_freq: np.ndarray, doppler: np.ndarray, *, n_elements: int, n_pulses: int
) -> np.ndarray:
    """Space-time steering vector v = b(omega) kron a(vartheta) (DESIGN §3).

    spatial_freq : (...) float, vartheta = (d/lambda) cos(theta) sin(phi) (cycles/element)
    doppler : (...) float, omega = f_D / f_r (cycles/pulse); broadcast against spatial_freq
    Returns (..., N*M) complex, pulse-major (element index fastest), unnormalised:
    every entry has modulus 1 and ``||v||^2 = NM``.
    """
    th, om = np.broadcast_arrays(np.asarray(spatial_freq, float), np.asarray(doppler, float))
    a = spatial_steering(th, n_elements=n_elements)
    b = temporal_steering(om, n_pulses=n_pulses)
    return (b[..., :, None] * a[..., None, :]).reshape(*th.shape, n_pulses * n_elements)


def element_errors(array: ArrayConfig) -> np.ndarray:
    """(N,) complex per-element error factors 10**(g/20) exp(j phi); ones for an ideal array."""
    n = array.n_elements
    gain = np.zeros(n) if not array.gain_errors_db else np.asarray(array.gain_errors_db)
    phase = np.zeros(n) if not array.phase_errors_deg else np.asarray(array.phase_errors_deg)
    return 10.0 ** (gain / 20.0) * np.exp(1j * np.deg2rad(phase))


def element_voltage(array: ArrayConfig, azimuth_rad: np.ndarray) -> np.ndarray:
    """Element voltage pattern: |cos(phi)| in front, times the backlobe level behind.

    azimuth_rad : (...) float, from broadside. Returns (...) float, peak 1 (not including
    ``element_gain_db``, which enters the radar equation).
    """
    phi = np.asarray(azimuth_rad, dtype=float)
    back = 10.0 ** (array.backlobe_db / 20.0)
    return np.abs(np.cos(phi)) * np.where(np.cos(phi) >= 0.0, 1.0, back)


def spatial_frequency(
    scene: Scene, azimuth_rad: np.ndarray, elevation_rad: np.ndarray
) -> np.ndarray:
    """vartheta = (d/lambda) cos(theta) sin(phi) (cycles/element)."""
    return scene.array.spacing_wavelengths * np.cos(elevation_rad) * np.sin(azimuth_rad)


def clutter_doppler(scene: Scene, azimuth_rad: np.ndarray, elevation_rad: np.ndarray) -> np.ndarray:
    """Normalised Doppler of stationary ground at (phi, theta):
    omega = (2 v_p T_r / lambda) cos(theta) sin(phi + crab)  (cycles/pulse)."""
    wf, pf = scene.waveform, scene.platform
    scale = 2.0 * pf.velocity_mps / (wf.prf_hz * wf.wavelength_m)
    return scale * np.cos(elevation_rad) * np.sin(azimuth_rad + np.deg2rad(pf.crab_deg))


def radial_velocity_to_doppler(scene: Scene, radial_velocity_mps: np.ndarray) -> np.ndarray:
    """omega = 2 v_r / (lambda f_r) for a closing speed v_r relative to the platform (> 0
    approaching); not wrapped into [-1/2, 1/2)."""
    wf = scene.waveform
    return 2.0 * np.asarray(radial_velocity_mps, float) / (wf.wavelength_m * wf.prf_hz)


def beamwidth_rad(scene: Scene, look_rad) -> np.ndarray | float:
    """Half-power width 0.886 / (N_tx d cos(look)) (rad) of the transmit beam at array
    azimuth ``look_rad`` (uniform N_tx-element aperture, ``scene.n_tx``). Broadcasts."""
    d = scene.array.spacing_wavelengths
    out = 0.886 / (scene.n_tx * d * np.cos(np.asarray(look_rad, float)))
    return float(out) if np.ndim(out) == 0 else out


def main_lobe_halfwidth(scene: Scene) -> float:
    """1 / N_tx: the spatial-frequency offset of the transmit pattern's first null from the
    look; |vartheta - vartheta_L| below it is inside the main lobe."""
    return 1.0 / scene.n_tx
