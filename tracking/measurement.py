r"""Measurements: one detection (range, azimuth, range-rate) with SINR-driven accuracy.

Geometry is 2-D (x, y in metres, global frame). The azimuth of a measurement is the
direction of the line of sight from the sensor to the target in the *global* frame,
counter-clockwise from +x:  x_t = x_s + r cos(az),  y_t = y_s + r sin(az). The engine
(``sim``) turns array-frame cone angles into this azimuth with the platform heading.
Range-rate is dr/dt > 0 for an opening target (the sign of a receding Doppler shift is
negative: f_D = -2 rdot / lambda).

Accuracies (thermal-noise-limited estimators; "resolution / sqrt(2 rho)", Skolnik,
*Introduction to Radar Systems*, 3rd ed., Sec. 6.3; Curry, *Radar System Performance
Modeling*, 2nd ed., Ch. 8), rho the linear output SINR of the detection:

    sigma_R    = c / (2 B sqrt(2 rho))                range, B the waveform bandwidth
    sigma_az   = theta_3dB / sqrt(2 rho)             azimuth, theta_3dB the beamwidth
    sigma_rdot = lambda / (2 T_cpi sqrt(2 rho))      range-rate, T_cpi the CPI length

(DESIGN §4). For a uniform linear array of N elements with spacing d the half-power
beamwidth is theta_3dB = 0.886 lambda / (N d cos(theta_scan)) (uniform taper; Mailloux,
*Phased Array Antenna Handbook*, 2nd ed., Sec. 1.3). SINR is **linear** everywhere in this
package (``sinr_linear``); :attr:`Measurement.sinr_db` is derived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.constants

#: Speed of light in vacuum [m/s] (``scipy.constants.c``; the name is kept for callers).
SPEED_OF_LIGHT_MPS = scipy.constants.c

#: Half-power beamwidth of a uniformly weighted line array in units of lambda / (N d).
UNIFORM_ARRAY_BEAMWIDTH_FACTOR = 0.886


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def _pair(name: str, value) -> tuple[float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(arr[0]), float(arr[1])


def range_sigma_m(*, bandwidth_hz: float, sinr_linear: float) -> float:
    """Range standard deviation c / (2 B sqrt(2 rho)) in metres."""
    b = _positive("bandwidth_hz", bandwidth_hz)
    rho = _positive("sinr_linear", sinr_linear)
    return SPEED_OF_LIGHT_MPS / (2.0 * b * math.sqrt(2.0 * rho))


def azimuth_sigma_rad(*, beamwidth_rad: float, sinr_linear: float) -> float:
    """Azimuth standard deviation theta_3dB / sqrt(2 rho) in radians."""
    bw = _positive("beamwidth_rad", beamwidth_rad)
    rho = _positive("sinr_linear", sinr_linear)
    return bw / math.sqrt(2.0 * rho)


def range_rate_sigma_mps(*, wavelength_m: float, cpi_s: float, sinr_linear: float) -> float:
    """Range-rate standard deviation lambda / (2 T_cpi sqrt(2 rho)) in m/s."""
    lam = _positive("wavelength_m", wavelength_m)
    T = _positive("cpi_s", cpi_s)
    rho = _positive("sinr_linear", sinr_linear)
    return lam / (2.0 * T * math.sqrt(2.0 * rho))


def array_beamwidth_rad(
    *, n_elements: int, spacing_m: float, wavelength_m: float, scan_angle_rad: float = 0.0
) -> float:
    """Half-power beamwidth 0.886 lambda / (N d cos(scan)) of a uniform line array (rad)."""
    if int(n_elements) != n_elements or n_elements < 2:
        raise ValueError(f"n_elements must be an integer >= 2, got {n_elements!r}")
    d = _positive("spacing_m", spacing_m)
    lam = _positive("wavelength_m", wavelength_m)
    scan = _finite("scan_angle_rad", scan_angle_rad)
    if abs(scan) >= math.pi / 2:
        raise ValueError(f"scan_angle_rad must lie in (-pi/2, pi/2), got {scan_angle_rad!r}")
    return UNIFORM_ARRAY_BEAMWIDTH_FACTOR * lam / (n_elements * d * math.cos(scan))


@dataclass(frozen=True)
class Measurement:
    """One detection as the tracker sees it.

    range_m : slant range from the sensor (m), > 0
    azimuth_rad : global-frame line-of-sight angle, counter-clockwise from +x (rad)
    time_s : time of the detection (s)
    sigma_range_m, sigma_azimuth_rad : standard deviations (> 0)
    range_rate_mps : dr/dt (m/s) or None when the dwell measured no Doppler
    sigma_range_rate_mps : its standard deviation; required iff range_rate_mps is given
    covariance : optional (2, 2) or (3, 3) polar covariance over (r, az[, rdot]); when
        given it replaces the sigmas (e.g. an LFM waveform's range-Doppler coupling). It
        must be symmetric positive definite.
    sinr_linear : linear output SINR of the detection (None if unknown)
    rcs_m2 : radar-cross-section estimate (m^2) for classification, or None
    sensor_position_m, sensor_velocity_mps : sensor state (x, y) at time_s in the global
        frame; the platform may move between measurements.
    detection_id : optional identifier carried through for the caller's bookkeeping.
    """

    range_m: float
    azimuth_rad: float
    time_s: float
    sigma_range_m: float
    sigma_azimuth_rad: float
    range_rate_mps: float | None = None
    sigma_range_rate_mps: float | None = None
    covariance: np.ndarray | None = field(default=None, compare=False)
    sinr_linear: float | None = None
    rcs_m2: float | None = None
    sensor_position_m: tuple[float, float] = (0.0, 0.0)
    sensor_velocity_mps: tuple[float, float] = (0.0, 0.0)
    detection_id: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "range_m", _positive("range_m", self.range_m))
        set_(self, "azimuth_rad", _finite("azimuth_rad", self.azimuth_rad))
        set_(self, "time_s", _finite("time_s", self.time_s))
        set_(self, "sigma_range_m", _positive("sigma_range_m", self.sigma_range_m))
        set_(self, "sigma_azimuth_rad", _positive("sigma_azimuth_rad", self.sigma_azimuth_rad))
        if (self.range_rate_mps is None) != (self.sigma_range_rate_mps is None):
            raise ValueError(
                "range_rate_mps and sigma_range_rate_mps must be given together, got "
                f"{self.range_rate_mps!r} and {self.sigma_range_rate_mps!r}"
            )
        if self.range_rate_mps is not None:
            set_(self, "range_rate_mps", _finite("range_rate_mps", self.range_rate_mps))
            set_(
                self,
                "sigma_range_rate_mps",
                _positive("sigma_range_rate_mps", self.sigma_range_rate_mps),
            )
        if self.sinr_linear is not None:
            set_(self, "sinr_linear", _positive("sinr_linear", self.sinr_linear))
        if self.rcs_m2 is not None:
            set_(self, "rcs_m2", _positive("rcs_m2", self.rcs_m2))
        set_(self, "sensor_position_m", _pair("sensor_position_m", self.sensor_position_m))
        set_(self, "sensor_velocity_mps", _pair("sensor_velocity_mps", self.sensor_velocity_mps))
        if self.covariance is not None:
            C = np.array(self.covariance, dtype=float)
            dim = 3 if self.has_range_rate else 2
            if C.shape != (dim, dim):
                raise ValueError(f"covariance must have shape ({dim}, {dim}), got {C.shape}")
            check_covariance("covariance", C, strict=True)
            C.setflags(write=False)
            set_(self, "covariance", C)

    @property
    def has_range_rate(self) -> bool:
        return self.range_rate_mps is not None

    @property
    def sinr_db(self) -> float | None:
        return None if self.sinr_linear is None else 10.0 * math.log10(self.sinr_linear)

    @property
    def z(self) -> np.ndarray:
        """(2,) or (3,) polar measurement vector (r, az[, rdot])."""
        if self.has_range_rate:
            return np.array([self.range_m, self.azimuth_rad, self.range_rate_mps])
        return np.array([self.range_m, self.azimuth_rad])

    @property
    def R(self) -> np.ndarray:
        """(2, 2) or (3, 3) polar noise covariance over (r, az[, rdot])."""
        if self.covariance is not None:
            return np.array(self.covariance)
        if self.has_range_rate:
            sig = (self.sigma_range_m, self.sigma_azimuth_rad, self.sigma_range_rate_mps)
        else:
            sig = (self.sigma_range_m, self.sigma_azimuth_rad)
        return np.diag(np.square(sig))

    @property
    def position_m(self) -> np.ndarray:
        """(2,) Cartesian position of the detection, sensor + r (cos az, sin az)."""
        s = np.asarray(self.sensor_position_m)
        return s + self.range_m * np.array([math.cos(self.azimuth_rad), math.sin(self.azimuth_rad)])


def check_covariance(name: str, C: np.ndarray, *, strict: bool = False, rtol: float = 1e-9):
    """Raise ValueError unless C is a finite symmetric positive (semi-)definite matrix.

    strict=True demands positive definiteness (Cholesky succeeds).
    """
    C = np.asarray(C, dtype=float)
    if C.ndim < 2 or C.shape[-1] != C.shape[-2]:
        raise ValueError(f"{name} must be square, got shape {C.shape}")
    if not np.all(np.isfinite(C)):
        raise ValueError(f"{name} must be finite, got {C!r}")
    scale = max(float(np.max(np.abs(C))), 1e-300)
    if not np.allclose(C, np.swapaxes(C, -1, -2), rtol=0.0, atol=rtol * scale):
        raise ValueError(f"{name} must be symmetric, got {C!r}")
    w = np.linalg.eigvalsh(0.5 * (C + np.swapaxes(C, -1, -2)))
    lo = np.min(w)
    if strict and lo <= 0.0:
        raise ValueError(f"{name} must be positive definite, smallest eigenvalue {lo:.3g}")
    if lo < -rtol * scale:
        raise ValueError(f"{name} must be positive semi-definite, smallest eigenvalue {lo:.3g}")
    return C


def measurement_from_detection(
    *,
    range_m: float,
    azimuth_rad: float,
    time_s: float,
    sinr_linear: float,
    bandwidth_hz: float,
    beamwidth_rad: float | None = None,
    n_elements: int | None = None,
    element_spacing_m: float | None = None,
    scan_angle_rad: float = 0.0,
    wavelength_m: float | None = None,
    cpi_s: float | None = None,
    range_rate_mps: float | None = None,
    rcs_m2: float | None = None,
    sensor_position_m=(0.0, 0.0),
    sensor_velocity_mps=(0.0, 0.0),
    detection_id: int | None = None,
) -> Measurement:
    """A :class:`Measurement` whose accuracies follow from SINR, waveform and array.

    range_m, azimuth_rad, time_s : the detection (see :class:`Measurement`)
    sinr_linear : linear (not dB) output SINR of the detection.
    bandwidth_hz : waveform bandwidth B (sets sigma_R).
    beamwidth_rad : half-power beamwidth; or give n_elements, element_spacing_m and
        wavelength_m (and optionally scan_angle_rad off broadside) to derive it.
    range_rate_mps : measured range-rate; needs wavelength_m and cpi_s (CPI length) for
        its accuracy. Leave None for a dwell without Doppler.
    rcs_m2, sensor_position_m, sensor_velocity_mps, detection_id : passed to
        :class:`Measurement` unchanged.
    """
    if beamwidth_rad is None:
        if n_elements is None or element_spacing_m is None or wavelength_m is None:
            raise ValueError(
                "give beamwidth_rad, or n_elements, element_spacing_m and wavelength_m; got "
                f"beamwidth_rad=None, n_elements={n_elements!r}, "
                f"element_spacing_m={element_spacing_m!r}, wavelength_m={wavelength_m!r}"
            )
        beamwidth_rad = array_beamwidth_rad(
            n_elements=n_elements,
            spacing_m=element_spacing_m,
            wavelength_m=wavelength_m,
            scan_angle_rad=scan_angle_rad,
        )
    sig_rr = None
    if range_rate_mps is not None:
        if wavelength_m is None or cpi_s is None:
            raise ValueError(
                "range_rate_mps needs wavelength_m and cpi_s for its accuracy, got "
                f"wavelength_m={wavelength_m!r}, cpi_s={cpi_s!r}"
            )
        sig_rr = range_rate_sigma_mps(
            wavelength_m=wavelength_m, cpi_s=cpi_s, sinr_linear=sinr_linear
        )
    return Measurement(
        range_m=range_m,
        azimuth_rad=azimuth_rad,
        time_s=time_s,
        sigma_range_m=range_sigma_m(bandwidth_hz=bandwidth_hz, sinr_linear=sinr_linear),
        sigma_azimuth_rad=azimuth_sigma_rad(beamwidth_rad=beamwidth_rad, sinr_linear=sinr_linear),
        range_rate_mps=range_rate_mps,
        sigma_range_rate_mps=sig_rr,
        sinr_linear=sinr_linear,
        rcs_m2=rcs_m2,
        sensor_position_m=sensor_position_m,
        sensor_velocity_mps=sensor_velocity_mps,
        detection_id=detection_id,
    )
