r"""Angle–Doppler power spectra of a space-time covariance (Ward 1994, Sec. 2.6 and Fig. 14).

Two estimators on a grid of spatial frequencies vartheta (cycles/element) and normalised
Dopplers omega = f_D / f_r (cycles/pulse), with the steering vectors of
:func:`physical.steering_vector` (``v = b(omega) kron a(vartheta)``, ``||v||^2 = NM``):

* ``"mvdr"`` (Capon): P(vartheta, omega) = 1 / (v^H R^{-1} v) — the minimum-variance
  distortionless spectrum, whose resolution exceeds the array's and which shows the clutter
  ridge as a thin line (Ward's Fig. 14); its level for white noise of power sigma^2 is
  sigma^2 / NM.
* ``"fourier"`` (the periodogram of R): P = v^H R v / (NM)^2, the power a conventional
  (non-adaptive) space-time beam collects, normalised so that white noise of power sigma^2
  gives sigma^2 / NM as well; its sidelobes smear the ridge.

Powers are in the covariance's units (thermal noise per element per pulse = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .steering import steering_vector

SPECTRUM_METHODS = ("mvdr", "fourier")


@dataclass(frozen=True)
class AngleDopplerSpectrum:
    """A spectrum on a grid: ``power[i, j]`` at ``doppler[i]``, ``spatial_freq[j]``."""

    spatial_freq: np.ndarray
    doppler: np.ndarray
    power: np.ndarray
    method: str

    @property
    def power_db(self) -> np.ndarray:
        """10 log10 of the power (floored at 1e-30)."""
        return 10.0 * np.log10(np.maximum(self.power, 1e-30))


def angle_doppler_spectrum(
    R: np.ndarray,
    *,
    n_elements: int,
    n_pulses: int,
    n_spatial: int = 121,
    n_doppler: int = 121,
    method: str = "mvdr",
    spatial_range: tuple[float, float] = (-0.5, 0.5),
    doppler_range: tuple[float, float] = (-0.5, 0.5),
) -> AngleDopplerSpectrum:
    """The angle–Doppler spectrum of the (NM, NM) covariance ``R`` (module doc).

    The grid is ``n_spatial`` x ``n_doppler`` points spanning the ranges (both ends
    included). ``mvdr`` needs ``R`` positive definite (e.g. with thermal noise).
    """
    if method not in SPECTRUM_METHODS:
        raise ValueError(f"angle_doppler_spectrum: method = {method!r} not in {SPECTRUM_METHODS}")
    nm = n_elements * n_pulses
    R = np.asarray(R, complex)
    if R.shape != (nm, nm):
        raise ValueError(f"angle_doppler_spectrum: R is {R.shape}, expected ({nm}, {nm})")
    th = np.linspace(*spatial_range, n_spatial)
    om = np.linspace(*doppler_range, n_doppler)
    V = steering_vector(th[None, :], om[:, None], n_elements=n_elements, n_pulses=n_pulses)
    V = V.reshape(-1, nm)  # (n_doppler * n_spatial, NM)
    if method == "mvdr":
        c = scipy.linalg.cho_factor(R, lower=True)
        q = np.real(np.sum(V.conj() * scipy.linalg.cho_solve(c, V.T).T, axis=1))
        power = 1.0 / q
    else:
        power = np.real(np.sum(V.conj() * (V @ R.T), axis=1)) / nm**2
    return AngleDopplerSpectrum(th, om, power.reshape(n_doppler, n_spatial), method)
