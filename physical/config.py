"""Configuration of the radar, its platform and its environment (DESIGN §3).

Frozen dataclasses with units in the field names, validated in ``__post_init__``.
Geometry conventions (Ward, MIT LL TR-1015, §2):

* a uniform linear array along the platform's x axis; azimuth ``phi`` is measured from
  broadside (``phi = 0``), positive towards +x (the direction of flight when the crab
  angle is zero); elevation ``theta`` is negative below the horizon (depression);
* spatial frequency  ``vartheta = (d / lambda) cos(theta) sin(phi)``;
* normalised Doppler ``omega = (2 v_p T_r / lambda) cos(theta) sin(phi + crab)``, so for a
  side-looking array (crab 0) ``omega = beta * vartheta`` with ``beta = 2 v_p T_r / d``.

All powers in the covariances are normalised to the thermal noise power per element per
pulse (sigma^2 = 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import scipy.constants

#: speed of light in vacuum (m/s), 299 792 458 exactly (SI); the one definition the project uses
C_MPS: float = scipy.constants.c
#: Boltzmann's constant (J/K)
K_BOLTZMANN = 1.380649e-23
#: reference noise temperature T0 (K)
T0_K = 290.0
#: effective (4/3) earth radius for the radar horizon (m)
EFFECTIVE_EARTH_RADIUS_M = 4.0 / 3.0 * 6_371_000.0


def _positive(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")


def _finite(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise ValueError(f"{owner}: {name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class ArrayConfig:
    """Uniform linear array of ``n_elements`` identical elements.

    n_elements : N >= 1.
    spacing_wavelengths : d / lambda (0.5 = half-wavelength spacing).
    element_gain_db : peak power gain of one element (dBi), used in the radar equation.
    backlobe_db : power level of the element's back hemisphere relative to its front
        (e.g. -30 dB); the voltage pattern is ``|cos(phi)|`` in front, times
        ``10**(backlobe_db/20)`` behind (|phi| > 90 deg).
    gain_errors_db, phase_errors_deg : optional per-element errors (length N, or empty for
        an ideal array); they multiply every physical response (clutter, jammer, target)
        but not the steering vectors the processor assumes.
    """

    n_elements: int = 16
    spacing_wavelengths: float = 0.5
    element_gain_db: float = 5.0
    backlobe_db: float = -30.0
    gain_errors_db: tuple[float, ...] = field(default=())
    phase_errors_deg: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        if not isinstance(self.n_elements, int) or self.n_elements < 1:
            raise ValueError(
                f"ArrayConfig: n_elements must be an int >= 1, got {self.n_elements!r}"
            )
        _positive("ArrayConfig", "spacing_wavelengths", self.spacing_wavelengths)
        _finite("ArrayConfig", "element_gain_db", self.element_gain_db)
        _finite("ArrayConfig", "backlobe_db", self.backlobe_db)
        if self.backlobe_db > 0:
            raise ValueError(f"ArrayConfig: backlobe_db must be <= 0, got {self.backlobe_db!r}")
        for name in ("gain_errors_db", "phase_errors_deg"):
            errs = tuple(float(e) for e in getattr(self, name))
            if errs and len(errs) != self.n_elements:
                raise ValueError(
                    f"ArrayConfig: {name} has {len(errs)} entries, expected 0 or "
                    f"n_elements = {self.n_elements}"
                )
            for e in errs:
                _finite("ArrayConfig", name, e)
            object.__setattr__(self, name, errs)


@dataclass(frozen=True)
class WaveformConfig:
    """Coherent processing interval: M pulses at a PRF, carrier, bandwidth and power.

    n_pulses : M >= 1 pulses per CPI.
    prf_hz : pulse repetition frequency f_r (T_r = 1/f_r).
    carrier_hz : carrier frequency f_0 (lambda = c / f_0).
    bandwidth_hz : instantaneous bandwidth B; range-bin size c / (2B).
    peak_power_w : transmit peak power P_t.
    pulse_width_s : uncompressed pulse length tau; the matched-filter SNR uses E = P_t tau.
    noise_figure_db, system_losses_db : F and L_s of the radar equation.
    """

    n_pulses: int = 16
    prf_hz: float = 300.0
    carrier_hz: float = 450e6
    bandwidth_hz: float = 4e6
    peak_power_w: float = 200e3
    pulse_width_s: float = 20e-6
    noise_figure_db: float = 3.0
    system_losses_db: float = 4.0

    def __post_init__(self) -> None:
        if not isinstance(self.n_pulses, int) or self.n_pulses < 1:
            raise ValueError(f"WaveformConfig: n_pulses must be an int >= 1, got {self.n_pulses!r}")
        for name in ("prf_hz", "carrier_hz", "bandwidth_hz", "peak_power_w", "pulse_width_s"):
            _positive("WaveformConfig", name, getattr(self, name))
        _finite("WaveformConfig", "noise_figure_db", self.noise_figure_db)
        _finite("WaveformConfig", "system_losses_db", self.system_losses_db)

    @property
    def wavelength_m(self) -> float:
        """lambda = c / f_0 (m)."""
        return C_MPS / self.carrier_hz

    @property
    def range_resolution_m(self) -> float:
        """Range-bin size c / (2B) (m)."""
        return C_MPS / (2.0 * self.bandwidth_hz)

    @property
    def unambiguous_range_m(self) -> float:
        """R_u = c / (2 f_r) (m)."""
        return C_MPS / (2.0 * self.prf_hz)


@dataclass(frozen=True)
class PlatformConfig:
    """Airborne platform: altitude, speed, and crab angle of the array axis.

    altitude_m : h > 0 above a flat earth.
    velocity_mps : platform speed v_p >= 0.
    crab_deg : angle between the velocity vector and the array axis (0 = side-looking).
    """

    altitude_m: float = 9000.0
    velocity_mps: float = 50.0
    crab_deg: float = 0.0

    def __post_init__(self) -> None:
        _positive("PlatformConfig", "altitude_m", self.altitude_m)
        _finite("PlatformConfig", "velocity_mps", self.velocity_mps)
        if self.velocity_mps < 0:
            raise ValueError(
                f"PlatformConfig: velocity_mps must be >= 0, got {self.velocity_mps!r}"
            )
        _finite("PlatformConfig", "crab_deg", self.crab_deg)


ICM_MODELS = ("none", "gaussian", "billingsley")


@dataclass(frozen=True)
class ClutterConfig:
    """Ward-model ground clutter (constant-gamma) and its options.

    gamma_db : constant-gamma reflectivity, sigma0 = gamma sin(psi) (psi grazing angle).
    n_patches : azimuth patches per iso-range ring, uniformly over 360 deg.
    n_ambiguities : range-ambiguous rings R + k R_u, k = 1..n_ambiguities, beyond the
        first (only those below ``max_range_m`` contribute); ``None`` = all up to it.
    max_range_m : farthest clutter ring (m); ``None`` = the 4/3-earth radar horizon.
    icm : intrinsic clutter motion taper: "none", "gaussian" (Ward eq. 100:
        Gaussian velocity spectrum with std ``icm_velocity_std_mps``) or "billingsley"
        (exponential velocity spectrum: DC/AC ratio ``icm_dc_to_ac`` and shape
        ``icm_shape_per_mps``, Billingsley 2002 §6).
    texture_shape : shape nu of the K-distributed texture used by the *data* (compound-
        Gaussian clutter: per range bin a Gamma(nu, 1/nu) power, mean 1); ``None`` =
        Gaussian clutter. The covariance is the mean (texture-averaged) covariance.
    """

    gamma_db: float = -3.0
    n_patches: int = 360
    n_ambiguities: int | None = None
    max_range_m: float | None = None
    icm: str = "none"
    icm_velocity_std_mps: float = 0.0
    icm_dc_to_ac: float = 1.0
    icm_shape_per_mps: float = 10.0
    texture_shape: float | None = None

    def __post_init__(self) -> None:
        _finite("ClutterConfig", "gamma_db", self.gamma_db)
        if not isinstance(self.n_patches, int) or self.n_patches < 1:
            raise ValueError(
                f"ClutterConfig: n_patches must be an int >= 1, got {self.n_patches!r}"
            )
        if self.n_ambiguities is not None and (
            not isinstance(self.n_ambiguities, int) or self.n_ambiguities < 0
        ):
            raise ValueError(
                f"ClutterConfig: n_ambiguities must be None or an int >= 0, "
                f"got {self.n_ambiguities!r}"
            )
        if self.max_range_m is not None:
            _positive("ClutterConfig", "max_range_m", self.max_range_m)
        if self.icm not in ICM_MODELS:
            raise ValueError(f"ClutterConfig: icm must be one of {ICM_MODELS}, got {self.icm!r}")
        _finite("ClutterConfig", "icm_velocity_std_mps", self.icm_velocity_std_mps)
        if self.icm_velocity_std_mps < 0:
            raise ValueError(
                "ClutterConfig: icm_velocity_std_mps must be >= 0, "
                f"got {self.icm_velocity_std_mps!r}"
            )
        _finite("ClutterConfig", "icm_dc_to_ac", self.icm_dc_to_ac)
        if self.icm_dc_to_ac < 0:
            raise ValueError(f"ClutterConfig: icm_dc_to_ac must be >= 0, got {self.icm_dc_to_ac!r}")
        _positive("ClutterConfig", "icm_shape_per_mps", self.icm_shape_per_mps)
        if self.texture_shape is not None:
            _positive("ClutterConfig", "texture_shape", self.texture_shape)


@dataclass(frozen=True)
class JammerConfig:
    """Barrage noise jammer: white in time, a point source in angle.

    azimuth_deg, elevation_deg : direction of arrival.
    jnr_db : jammer-to-noise ratio per element per pulse (after the element pattern).
    """

    azimuth_deg: float
    jnr_db: float
    elevation_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("azimuth_deg", "jnr_db", "elevation_deg"):
            _finite("JammerConfig", name, getattr(self, name))


@dataclass(frozen=True)
class Scene:
    """Everything the covariances need: array, waveform, platform, clutter, jammers, and
    the transmit aperture.

    ``clutter=None`` means no clutter (noise and jammers only). ``tx_elements`` : N_tx
    contiguous elements transmit (None = all N; a mode's setting). A spoiled beam
    (N_tx < N) is 1/N_tx wide in spatial frequency (first null) and has N_tx, not N, times
    the element's peak transmit gain; receive always uses all N elements.
    """

    array: ArrayConfig = field(default_factory=ArrayConfig)
    waveform: WaveformConfig = field(default_factory=WaveformConfig)
    platform: PlatformConfig = field(default_factory=PlatformConfig)
    clutter: ClutterConfig | None = field(default_factory=ClutterConfig)
    jammers: tuple[JammerConfig, ...] = field(default=())
    tx_elements: int | None = None

    def __post_init__(self) -> None:
        if self.tx_elements is not None and not (
            isinstance(self.tx_elements, int)
            and isinstance(self.array, ArrayConfig)
            and 1 <= self.tx_elements <= self.array.n_elements
        ):
            raise ValueError(
                f"Scene: tx_elements must be None or an int in [1, n_elements], "
                f"got {self.tx_elements!r}"
            )
        for name, cls in (
            ("array", ArrayConfig),
            ("waveform", WaveformConfig),
            ("platform", PlatformConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(
                    f"Scene: {name} must be a {cls.__name__}, got {getattr(self, name)!r}"
                )
        if self.clutter is not None and not isinstance(self.clutter, ClutterConfig):
            raise ValueError(
                f"Scene: clutter must be a ClutterConfig or None, got {self.clutter!r}"
            )
        jammers = tuple(self.jammers)
        for j in jammers:
            if not isinstance(j, JammerConfig):
                raise ValueError(f"Scene: jammers must be JammerConfig, got {j!r}")
        object.__setattr__(self, "jammers", jammers)

    @property
    def n_elements(self) -> int:
        return self.array.n_elements

    @property
    def n_tx(self) -> int:
        """N_tx, the number of transmit elements (``tx_elements``, default all N)."""
        return self.array.n_elements if self.tx_elements is None else self.tx_elements

    @property
    def n_pulses(self) -> int:
        return self.waveform.n_pulses

    @property
    def dimension(self) -> int:
        """NM, the length of a space-time snapshot."""
        return self.array.n_elements * self.waveform.n_pulses

    @property
    def beta(self) -> float:
        """Clutter-ridge slope beta = 2 v_p T_r / d (Ward eq. 31)."""
        d_m = self.array.spacing_wavelengths * self.waveform.wavelength_m
        return 2.0 * self.platform.velocity_mps / (self.waveform.prf_hz * d_m)

    @property
    def horizon_m(self) -> float:
        """Radar horizon sqrt(2 a_e h) over a 4/3 earth (m)."""
        return math.sqrt(2.0 * EFFECTIVE_EARTH_RADIUS_M * self.platform.altitude_m)
