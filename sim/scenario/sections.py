"""The sections of a scenario file: frozen dataclasses with field specs (DESIGN §8).

Every key is declared once with :func:`sim.scenario.fields.spec` (unit, meaning, default,
allowed range); ``__post_init__`` validates it with :func:`sim.scenario.fields.check` and the
section's ``_consistency`` rules, and ``docs/scenarios.md`` is generated from the same
declarations. Where a layer owns a configuration dataclass the section builds it
(``to_config()``): :class:`PlatformSection` -> ``physical.PlatformConfig``,
:class:`ArraySection` -> ``physical.ArrayConfig``, :class:`WaveformSection` plus a mode
-> ``physical.WaveformConfig``, :class:`ClutterSection` -> ``physical.ClutterConfig``,
``[control.paper]`` -> ``control.PaperModelConfig``. Trajectories, jammer schedules,
radar modes and run settings have no layer dataclass and are defined here.

Frame: metres and seconds, a flat earth with z up. At t = 0 the platform is above the
origin and flies along +x (the array axis when the crab angle is 0); its side-looking
array looks towards +y. Azimuth is measured from broadside (+y), positive towards +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sim.scenario.fields import check, spec

C_MPS = 299_792_458.0

#: RCS classes of targets: mean RCS (dBsm) used unless a target sets ``rcs_dbsm``
#: (typical X-band values; Skolnik, *Radar Handbook*, 3rd ed., ch. 14).
RCS_CLASSES: dict[str, float] = {
    "uav": -15.0,
    "missile": -10.0,
    "fighter": 5.0,
    "helicopter": 10.0,
    "transport": 20.0,
}
MODE_NAMES: tuple[str, ...] = ("fine_scan", "coarse_scan", "fine_track", "coarse_track")
SCAN_MODES: tuple[str, ...] = ("fine_scan", "coarse_scan")


def _sorted_disjoint(intervals: list[tuple[float, float]]) -> str | None:
    for k, (a, b) in enumerate(intervals):
        if not a < b:
            return f"interval {k} must have start < end"
        if k and a < intervals[k - 1][1]:
            return f"interval {k} starts before interval {k - 1} ends (sorted, disjoint)"
    return None


# -- platform ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PlatformSection:
    """Airborne platform: altitude, speed along +x, crab angle of the array axis."""

    altitude_m: float = spec(6000.0, unit="m", doc="altitude above the flat earth", gt=0, le=30e3)
    velocity_mps: float = spec(100.0, unit="m/s", doc="platform speed v_p", ge=0, le=1000)
    crab_deg: float = spec(
        0.0,
        unit="deg",
        doc="angle between velocity and array axis (0 = side-looking)",
        ge=-90,
        le=90,
    )

    def __post_init__(self) -> None:
        check(self)

    def to_config(self) -> Any:
        """``physical.PlatformConfig``."""
        from physical import PlatformConfig

        return PlatformConfig(
            altitude_m=self.altitude_m, velocity_mps=self.velocity_mps, crab_deg=self.crab_deg
        )


# -- radar ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArraySection:
    """Uniform linear array along the platform's x axis."""

    n_elements: int = spec(8, doc="number of elements N", ge=2, le=64)
    spacing_wavelengths: float = spec(
        0.5, unit="wavelengths", doc="element spacing d / lambda", gt=0, le=2
    )
    element_gain_db: float = spec(5.0, unit="dBi", doc="peak gain of one element", ge=-10, le=30)
    backlobe_db: float = spec(
        -30.0, unit="dB", doc="element back-hemisphere level relative to the front", ge=-100, le=0
    )
    gain_errors_db: tuple[float, ...] = spec(
        (),
        unit="dB",
        doc="per-element gain errors (empty = ideal array, else N entries)",
        ge=-10,
        le=10,
    )
    phase_errors_deg: tuple[float, ...] = spec(
        (),
        unit="deg",
        doc="per-element phase errors (empty = ideal array, else N entries)",
        ge=-180,
        le=180,
    )
    _doc_rules = ("gain_errors_db and phase_errors_deg are empty or have n_elements entries",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        for name in ("gain_errors_db", "phase_errors_deg"):
            v = getattr(self, name)
            if v and len(v) != self.n_elements:
                out.append(
                    (name, list(v), f"must be empty or have n_elements = {self.n_elements} entries")
                )
        return out

    @property
    def beamwidth_deg(self) -> float:
        """Broadside 3 dB beamwidth 0.886 / (N d/lambda) rad, in degrees (uniform taper)."""
        return math.degrees(0.886 / (self.n_elements * self.spacing_wavelengths))

    def to_config(self) -> Any:
        """``physical.ArrayConfig``."""
        from physical import ArrayConfig

        return ArrayConfig(
            n_elements=self.n_elements,
            spacing_wavelengths=self.spacing_wavelengths,
            element_gain_db=self.element_gain_db,
            backlobe_db=self.backlobe_db,
            gain_errors_db=self.gain_errors_db,
            phase_errors_deg=self.phase_errors_deg,
        )


@dataclass(frozen=True)
class WaveformSection:
    """Carrier, PRF, bandwidth and pulse shared by all modes (the modes set pulses and power)."""

    carrier_hz: float = spec(
        3e9, unit="Hz", doc="carrier frequency f_0 (S band: 2-4 GHz)", ge=100e6, le=100e9
    )
    prf_hz: float = spec(3000.0, unit="Hz", doc="pulse repetition frequency f_r", ge=100, le=300e3)
    bandwidth_hz: float = spec(
        5e6, unit="Hz", doc="instantaneous bandwidth B; range bin c/(2B)", ge=100e3, le=2e9
    )
    pulse_width_s: float = spec(50e-6, unit="s", doc="uncompressed pulse length tau", gt=0, le=1e-3)
    noise_figure_db: float = spec(3.0, unit="dB", doc="receiver noise figure F", ge=0, le=20)
    system_losses_db: float = spec(4.0, unit="dB", doc="system losses L_s", ge=0, le=30)
    _doc_rules = (
        "duty cycle pulse_width_s * prf_hz <= 0.5",
        "time-bandwidth product pulse_width_s * bandwidth_hz >= 1",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        duty = self.pulse_width_s * self.prf_hz
        if duty > 0.5:
            out.append(
                (
                    "pulse_width_s",
                    self.pulse_width_s,
                    f"duty cycle pulse_width_s * prf_hz = {duty:.3g} must be <= 0.5",
                )
            )
        tb = self.pulse_width_s * self.bandwidth_hz
        if tb < 1:
            out.append(
                (
                    "pulse_width_s",
                    self.pulse_width_s,
                    f"time-bandwidth product pulse_width_s * bandwidth_hz = {tb:.3g} must be >= 1",
                )
            )
        return out

    @property
    def wavelength_m(self) -> float:
        return C_MPS / self.carrier_hz

    def to_config(self, mode: ModeSection) -> Any:
        """``physical.WaveformConfig`` of one CPI in ``mode`` (its pulses and peak power)."""
        from physical import WaveformConfig

        return WaveformConfig(
            n_pulses=mode.n_pulses,
            prf_hz=self.prf_hz,
            carrier_hz=self.carrier_hz,
            bandwidth_hz=self.bandwidth_hz,
            peak_power_w=mode.peak_power_w,
            pulse_width_s=self.pulse_width_s,
            noise_figure_db=self.noise_figure_db,
            system_losses_db=self.system_losses_db,
        )


@dataclass(frozen=True)
class ProcessingSection:
    """Adaptive processing and detection per range bin (DESIGN §3)."""

    adaptive: str = spec(
        "low_rank",
        doc="adaptive weights: low-rank (principal components), SMI, or diagonally loaded SMI",
        choices=("low_rank", "smi", "loaded_smi"),
    )
    detector: str = spec(
        "lr-anmf", doc="detection statistic", choices=("lr-anmf", "anmf", "amf", "kelly")
    )
    pfa: float = spec(1e-6, doc="false-alarm probability per cell", gt=0, le=0.1)
    training_cells: int = spec(256, doc="training cells K (guard cells excluded)", ge=2, le=100000)
    guard_cells: int = spec(2, doc="guard cells each side of the cell under test", ge=0, le=64)
    n_range_bins: int = spec(1024, doc="range bins B of a full CPI", ge=16, le=100000)
    rank: str = spec(
        "estimated",
        doc="clutter rank of the low-rank processor: from the "
        "measured eigen-spectrum, Brennan's rule, or fixed_rank",
        choices=("estimated", "brennan", "fixed"),
    )
    fixed_rank: int = spec(0, doc='clutter rank when rank = "fixed" (0 otherwise)', ge=0, le=4096)
    diagonal_loading: float = spec(
        0.0,
        unit="noise power",
        doc="loading added to the sample covariance (loaded_smi), relative to sigma^2",
        ge=0,
        le=1e6,
    )
    _doc_rules = (
        "training_cells + 2 guard_cells + 1 <= n_range_bins",
        'rank = "fixed" needs fixed_rank >= 1; other ranks need fixed_rank = 0',
        'adaptive = "loaded_smi" needs diagonal_loading > 0',
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        need = self.training_cells + 2 * self.guard_cells + 1
        if need > self.n_range_bins:
            out.append(
                (
                    "n_range_bins",
                    self.n_range_bins,
                    f"must be >= training_cells + 2 guard_cells + 1 = {need}",
                )
            )
        if self.rank == "fixed" and self.fixed_rank < 1:
            out.append(("fixed_rank", self.fixed_rank, 'must be >= 1 when rank = "fixed"'))
        if self.rank != "fixed" and self.fixed_rank != 0:
            out.append(
                (
                    "fixed_rank",
                    self.fixed_rank,
                    f'is only used with rank = "fixed" (rank is {self.rank!r}); set 0',
                )
            )
        if self.adaptive == "loaded_smi" and self.diagonal_loading <= 0:
            out.append(
                (
                    "diagonal_loading",
                    self.diagonal_loading,
                    'must be > 0 when adaptive = "loaded_smi"',
                )
            )
        return out


@dataclass(frozen=True)
class ModeSection:
    """One radar mode (= one control action): what a dwell of this mode spends.

    Scan modes step ``n_beams`` beams across the scan sector once per ``revisit_s``; track
    modes point ``n_beams`` beams at each confirmed track every ``revisit_s``.
    """

    n_pulses: int = spec(unit="pulses", doc="pulses per CPI, M", ge=2, le=256)
    n_beams: int = spec(
        unit="beams",
        doc="scan: beam positions across the sector; track: beams per track update",
        ge=1,
        le=1024,
    )
    peak_power_w: float = spec(unit="W", doc="transmit peak power", gt=0, le=10e6)
    dwell_s: float = spec(
        unit="s", doc="time on one beam position (>= one CPI, M / PRF)", gt=0, le=10
    )
    revisit_s: float = spec(
        unit="s", doc="scan: frame time; track: revisit interval per track", gt=0, le=3600
    )

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class ModesSection:
    """The four radar modes; their names are the control actions."""

    fine_scan: ModeSection = spec(
        doc="fine scanning: many narrow beams, long CPI",
        default_factory=lambda: ModeSection(16, 16, 50e3, 6e-3, 0.25),
    )
    coarse_scan: ModeSection = spec(
        doc="coarse scanning: fewer beams, short CPI",
        default_factory=lambda: ModeSection(8, 10, 50e3, 3e-3, 0.1),
    )
    fine_track: ModeSection = spec(
        doc="fine tracking: a beam cluster per track, long CPI",
        default_factory=lambda: ModeSection(16, 3, 50e3, 6e-3, 0.2),
    )
    coarse_track: ModeSection = spec(
        doc="coarse tracking: one beam per track, short CPI",
        default_factory=lambda: ModeSection(8, 1, 50e3, 3e-3, 0.5),
    )

    def __post_init__(self) -> None:
        check(self)

    def items(self) -> list[tuple[str, ModeSection]]:
        return [(n, getattr(self, n)) for n in MODE_NAMES]


@dataclass(frozen=True)
class RadarSection:
    """The multifunction radar: array, waveform, processing, modes, scan sector."""

    array: ArraySection = spec(doc="antenna array", default_factory=ArraySection)
    waveform: WaveformSection = spec(doc="waveform", default_factory=WaveformSection)
    processing: ProcessingSection = spec(
        doc="adaptive processing", default_factory=ProcessingSection
    )
    modes: ModesSection = spec(doc="radar modes", default_factory=ModesSection)
    scan_sector_deg: tuple[float, float] = spec(
        (-60.0, 60.0),
        unit="deg",
        doc="azimuth sector [start, end] covered by the scan modes",
        ge=-90,
        le=90,
    )
    _doc_rules = (
        "scan_sector_deg[0] < scan_sector_deg[1]",
        "each mode's dwell_s >= n_pulses / prf_hz (one CPI fits in a dwell)",
        "scan modes: n_beams * dwell_s <= revisit_s (a frame fits in the frame time)",
        "scan modes: beam spacing (sector / n_beams) <= the 3 dB beamwidth "
        "0.886 / (N d/lambda) rad (no gaps)",
        "fine_scan has at least as many beams as coarse_scan",
        'adaptive = "smi" or "loaded_smi": training_cells >= N * n_pulses of every mode',
        'rank = "fixed": fixed_rank < N * n_pulses of every mode',
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        lo, hi = self.scan_sector_deg
        if not lo < hi:
            out.append(("scan_sector_deg", list(self.scan_sector_deg), "must have start < end"))
            return out
        cpi_s = {n: m.n_pulses / self.waveform.prf_hz for n, m in self.modes.items()}
        bw = self.array.beamwidth_deg
        nm_min = None
        for name, m in self.modes.items():
            key = f"modes.{name}"
            if m.dwell_s < cpi_s[name] * (1 - 1e-12):
                out.append(
                    (
                        f"{key}.dwell_s",
                        m.dwell_s,
                        f"must be >= one CPI n_pulses / prf_hz = {cpi_s[name]:.4g} s",
                    )
                )
            if name in SCAN_MODES:
                frame = m.n_beams * m.dwell_s
                if frame > m.revisit_s * (1 + 1e-12):
                    out.append(
                        (
                            f"{key}.revisit_s",
                            m.revisit_s,
                            f"must be >= n_beams * dwell_s = {frame:.4g} s (one frame)",
                        )
                    )
                spacing = (hi - lo) / m.n_beams
                if spacing > bw:
                    out.append(
                        (
                            f"{key}.n_beams",
                            m.n_beams,
                            f"beam spacing {spacing:.3g} deg exceeds the 3 dB beamwidth "
                            f"{bw:.3g} deg: need >= {math.ceil((hi - lo) / bw)} beams",
                        )
                    )
            nm = self.array.n_elements * m.n_pulses
            nm_min = nm if nm_min is None else min(nm_min, nm)
            if self.processing.adaptive != "low_rank" and self.processing.training_cells < nm:
                out.append(
                    (
                        "processing.training_cells",
                        self.processing.training_cells,
                        f"SMI needs >= N * M = {nm} cells for mode {name} (sample "
                        "covariance singular otherwise)",
                    )
                )
        if (
            self.processing.rank == "fixed"
            and nm_min is not None
            and (self.processing.fixed_rank >= nm_min)
        ):
            out.append(
                (
                    "processing.fixed_rank",
                    self.processing.fixed_rank,
                    f"must be < N * M = {nm_min} (smallest mode)",
                )
            )
        if self.modes.fine_scan.n_beams < self.modes.coarse_scan.n_beams:
            out.append(
                (
                    "modes.fine_scan.n_beams",
                    self.modes.fine_scan.n_beams,
                    f"must be >= modes.coarse_scan.n_beams = {self.modes.coarse_scan.n_beams}"
                    " (fine = more, narrower beams)",
                )
            )
        return out


# -- environment ------------------------------------------------------------------------
@dataclass(frozen=True)
class ClutterSection:
    """Ward-model ground clutter (constant gamma) outside the clutter regions, and options."""

    enabled: bool = spec(True, doc="false: no clutter (noise and jammers only)")
    gamma_db: float = spec(
        -15.0,
        unit="dB",
        doc="background constant-gamma reflectivity (sigma0 = gamma sin psi) outside every region",
        ge=-60,
        le=10,
    )
    n_patches: int = spec(90, doc="azimuth patches per iso-range ring", ge=8, le=10000)
    n_ambiguities: int | None = spec(
        1,
        doc="range-ambiguous rings beyond the first (omitted: all up to max_range_m)",
        ge=0,
        le=100,
    )
    max_range_m: float | None = spec(
        None,
        unit="m",
        doc="farthest clutter ring (omitted: the 4/3-earth radar horizon)",
        gt=0,
        le=1e6,
    )
    icm: str = spec(
        "gaussian",
        doc="intrinsic clutter motion taper",
        choices=("none", "gaussian", "billingsley"),
    )
    icm_velocity_std_mps: float = spec(
        0.1, unit="m/s", doc="ICM velocity spread (gaussian)", ge=0, le=10
    )
    icm_dc_to_ac: float = spec(1.0, doc="Billingsley DC/AC power ratio", ge=0, le=1e6)
    icm_shape_per_mps: float = spec(
        10.0, unit="s/m", doc="Billingsley exponential shape", gt=0, le=1000
    )
    texture_shape: float | None = spec(
        None,
        doc="K-distribution shape nu of the clutter texture (omitted: Gaussian clutter)",
        gt=0,
        le=1000,
    )

    def __post_init__(self) -> None:
        check(self)

    def to_config(self, gamma_db: float | None = None) -> Any:
        """``physical.ClutterConfig`` with reflectivity ``gamma_db`` (default: background)."""
        from physical import ClutterConfig

        return ClutterConfig(
            gamma_db=self.gamma_db if gamma_db is None else gamma_db,
            n_patches=self.n_patches,
            n_ambiguities=self.n_ambiguities,
            max_range_m=self.max_range_m,
            icm=self.icm,
            icm_velocity_std_mps=self.icm_velocity_std_mps,
            icm_dc_to_ac=self.icm_dc_to_ac,
            icm_shape_per_mps=self.icm_shape_per_mps,
            texture_shape=self.texture_shape,
        )


@dataclass(frozen=True)
class ClutterRegion:
    """A terrain patch of constant gamma: a range interval times an azimuth interval."""

    name: str = spec(doc="label (unique)")
    gamma_db: float = spec(
        unit="dB", doc="constant-gamma reflectivity in the region", ge=-60, le=10
    )
    range_min_m: float = spec(
        0.0, unit="m", doc="near edge (ground range from the platform track)", ge=0, le=1e6
    )
    range_max_m: float = spec(1e6, unit="m", doc="far edge", gt=0, le=1e6)
    azimuth_min_deg: float = spec(-180.0, unit="deg", doc="azimuth start", ge=-180, le=180)
    azimuth_max_deg: float = spec(180.0, unit="deg", doc="azimuth end", ge=-180, le=180)
    _doc_rules = ("range_min_m < range_max_m and azimuth_min_deg < azimuth_max_deg",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        if not self.range_min_m < self.range_max_m:
            out.append(
                ("range_max_m", self.range_max_m, f"must be > range_min_m = {self.range_min_m:g}")
            )
        if not self.azimuth_min_deg < self.azimuth_max_deg:
            out.append(
                (
                    "azimuth_max_deg",
                    self.azimuth_max_deg,
                    f"must be > azimuth_min_deg = {self.azimuth_min_deg:g}",
                )
            )
        return out

    def overlaps(self, other: ClutterRegion) -> bool:
        return (
            self.range_min_m < other.range_max_m
            and other.range_min_m < self.range_max_m
            and self.azimuth_min_deg < other.azimuth_max_deg
            and other.azimuth_min_deg < self.azimuth_max_deg
        )


@dataclass(frozen=True)
class JammerSection:
    """A barrage noise jammer at a fixed ground position, with an on/off schedule."""

    name: str = spec(doc="label (unique)")
    position_m: tuple[float, float, float] = spec(
        unit="m", doc="position (x, y, z)", ge=-1e6, le=1e6
    )
    jnr_db: float = spec(
        unit="dB", doc="jammer-to-noise ratio per element per pulse", ge=-20, le=100
    )
    schedule: str = spec(
        "always",
        doc="always on; on during on_intervals_s; or a random "
        "telegraph process with mean on/off durations",
        choices=("always", "intervals", "telegraph"),
    )
    on_intervals_s: tuple[tuple[float, float], ...] = spec(
        (),
        unit="s",
        doc='[[start, end], ...] on-intervals (schedule = "intervals")',
        ge=0,
    )
    mean_on_s: float = spec(30.0, unit="s", doc="mean on duration (telegraph)", gt=0, le=1e6)
    mean_off_s: float = spec(30.0, unit="s", doc="mean off duration (telegraph)", gt=0, le=1e6)
    _doc_rules = (
        'schedule = "intervals" needs a non-empty on_intervals_s, sorted and disjoint, '
        "each start < end; other schedules need it empty",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        iv = [tuple(x) for x in self.on_intervals_s]
        if self.schedule == "intervals":
            if not iv:
                out.append(("on_intervals_s", [], 'must not be empty when schedule = "intervals"'))
            else:
                bad = _sorted_disjoint(iv)
                if bad:
                    out.append(("on_intervals_s", [list(x) for x in iv], bad))
        elif iv:
            out.append(
                (
                    "on_intervals_s",
                    [list(x) for x in iv],
                    f'is only used with schedule = "intervals" (schedule is {self.schedule!r})',
                )
            )
        return out

    def direction_deg(self, platform_position_m: tuple[float, float, float]) -> tuple[float, float]:
        """(azimuth, elevation) in degrees seen from the platform (frame of the module doc).

        Azimuth from broadside (+y), positive towards +x: atan2(dx, dy); elevation
        atan2(dz, horizontal distance), negative below the platform's horizon.
        """
        dx, dy, dz = (a - b for a, b in zip(self.position_m, platform_position_m, strict=True))
        return math.degrees(math.atan2(dx, dy)), math.degrees(math.atan2(dz, math.hypot(dx, dy)))

    def to_config(self, platform_position_m: tuple[float, float, float]) -> Any:
        """``physical.JammerConfig`` as seen from ``platform_position_m`` (m)."""
        from physical import JammerConfig

        az, el = self.direction_deg(platform_position_m)
        return JammerConfig(azimuth_deg=az, jnr_db=self.jnr_db, elevation_deg=el)

    def is_on(self, t_s: float) -> bool | None:
        """On at ``t_s`` for "always"/"intervals"; ``None`` for "telegraph" (random)."""
        if self.schedule == "always":
            return True
        if self.schedule == "intervals":
            return any(a <= t_s < b for a, b in self.on_intervals_s)
        return None


def _default_regions() -> tuple[ClutterRegion, ...]:
    return (
        ClutterRegion("sea", -30.0, 0.0, 20e3),
        ClutterRegion("farmland", -15.0, 20e3, 40e3),
        ClutterRegion("town", -5.0, 40e3, 60e3, -20.0, 20.0),
    )


def _default_jammers() -> tuple[JammerSection, ...]:
    # a stand-off jammer 2.5-5.5 deg off the package's bearing (docs/engine.md)
    return (JammerSection("escort", (12.2e3, 68.9e3, 8000.0), 35.0, "telegraph", (), 10.0, 20.0),)


@dataclass(frozen=True)
class EnvironmentSection:
    """Clutter (background and regions), jammers, and the surveillance region."""

    clutter: ClutterSection = spec(doc="clutter model", default_factory=ClutterSection)
    clutter_regions: tuple[ClutterRegion, ...] = spec(
        doc="terrain patches [[environment.clutter_regions]]", default_factory=_default_regions
    )
    jammers: tuple[JammerSection, ...] = spec(
        doc="jammers [[environment.jammers]]", default_factory=_default_jammers
    )
    surveillance_x_m: tuple[float, float] = spec(
        (-30e3, 30e3),
        unit="m",
        doc="along-track extent [min, max] of the surveillance region",
        ge=-1e6,
        le=1e6,
    )
    surveillance_y_m: tuple[float, float] = spec(
        (5e3, 60e3),
        unit="m",
        doc="cross-track extent [min, max] (look direction +y)",
        ge=0,
        le=1e6,
    )
    _doc_rules = (
        "clutter regions do not overlap; region and jammer names are unique",
        "surveillance extents have min < max",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        for key in ("surveillance_x_m", "surveillance_y_m"):
            v = getattr(self, key)
            if not v[0] < v[1]:
                out.append((key, list(v), "must have min < max"))
        regs = self.clutter_regions
        for k, r in enumerate(regs):
            for j in range(k):
                if r.overlaps(regs[j]):
                    out.append(
                        (
                            f"clutter_regions[{k}]",
                            r.name,
                            f"overlaps clutter_regions[{j}] ({regs[j].name!r}): gamma "
                            "would be ambiguous",
                        )
                    )
        for key, items in (("clutter_regions", regs), ("jammers", self.jammers)):
            seen: dict[str, int] = {}
            for k, it in enumerate(items):
                if it.name in seen:
                    out.append(
                        (f"{key}[{k}].name", it.name, f"duplicates {key}[{seen[it.name]}].name")
                    )
                seen.setdefault(it.name, k)
        return out

    def gamma_db_at(self, ground_range_m: float, azimuth_deg: float) -> float:
        """Constant-gamma reflectivity (dB) at a ground range and azimuth."""
        for r in self.clutter_regions:
            if (
                r.range_min_m <= ground_range_m < r.range_max_m
                and r.azimuth_min_deg <= azimuth_deg < r.azimuth_max_deg
            ):
                return r.gamma_db
        return self.clutter.gamma_db


# -- targets ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Manoeuvre:
    """A coordinated turn and/or along-track acceleration over [start_s, start_s+duration_s)."""

    start_s: float = spec(unit="s", doc="start time", ge=0, le=1e7)
    duration_s: float = spec(unit="s", doc="duration", gt=0, le=1e7)
    turn_rate_dps: float = spec(
        0.0, unit="deg/s", doc="horizontal turn rate (+ = left)", ge=-30, le=30
    )
    acceleration_mps2: float = spec(
        0.0, unit="m/s^2", doc="acceleration along the velocity", ge=-100, le=100
    )

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class TargetSection:
    """One target: initial state, manoeuvres, RCS class."""

    name: str = spec(doc="label (unique)")
    position_m: tuple[float, float, float] = spec(
        unit="m", doc="initial position (x, y, z), z = altitude", ge=-1e6, le=1e6
    )
    velocity_mps: tuple[float, float, float] = spec(
        unit="m/s", doc="initial velocity", ge=-2000, le=2000
    )
    rcs_class: str = spec(
        "fighter",
        doc="RCS class (mean RCS: uav -15, missile -10, fighter "
        "5, helicopter 10, transport 20 dBsm)",
        choices=tuple(RCS_CLASSES),
    )
    rcs_dbsm: float | None = spec(
        None, unit="dBsm", doc="mean RCS (omitted: the class value)", ge=-50, le=60
    )
    swerling: int = spec(1, doc="Swerling fluctuation model (0 = steady)", choices=(0, 1, 2, 3, 4))
    aspect_depth: float = spec(
        0.5, doc="aspect modulation a of sigma(alpha) = sigma (1 - a cos 2 alpha)", ge=0, lt=1
    )
    heading_rate_std_dps: float = spec(
        0.0,
        unit="deg/s",
        doc="random-walk heading-rate spread (0 = straight between manoeuvres)",
        ge=0,
        le=10,
    )
    on_exit: str = spec(
        "respawn",
        doc="leaving the surveillance region: respawn at a random "
        "point of it (stationary scene), or leave",
        choices=("respawn", "leave"),
    )
    manoeuvres: tuple[Manoeuvre, ...] = spec(
        (), doc="[[targets.manoeuvres]] sorted, disjoint in time"
    )
    _doc_rules = (
        "z >= 0; speed |velocity_mps| <= 2000 m/s; manoeuvres sorted and disjoint",
        "the initial position lies inside the surveillance region",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if self.position_m[2] < 0:
            out.append(("position_m[2]", self.position_m[2], "altitude must be >= 0"))
        speed = math.hypot(*self.velocity_mps)
        if speed > 2000:
            out.append(
                ("velocity_mps", list(self.velocity_mps), f"speed {speed:.4g} m/s must be <= 2000")
            )
        iv = [(m.start_s, m.start_s + m.duration_s) for m in self.manoeuvres]
        bad = _sorted_disjoint(iv)
        if bad:
            out.append(("manoeuvres", len(iv), bad.replace("interval", "manoeuvre")))
        return out

    @property
    def mean_rcs_dbsm(self) -> float:
        return RCS_CLASSES[self.rcs_class] if self.rcs_dbsm is None else self.rcs_dbsm


def _default_targets() -> tuple[TargetSection, ...]:
    # a package of six fighters holding station relative to the platform (its velocity,
    # no heading noise) at 13.5-16.5 km and 12.5-15.5 deg: the scene's only slow hidden
    # process is then the jammer, which the SINR state observes (docs/engine.md)
    pos = ((2920.0, 13180.0), (3200.0, 13730.0), (3480.0, 14280.0), (3780.0, 14830.0),
           (4090.0, 15370.0), (4410.0, 15900.0))
    return tuple(TargetSection(f"fighter-{i + 1}", (x, y, 6000.0), (100.0, 0.0, 0.0),
                               "fighter", heading_rate_std_dps=0.0)
                 for i, (x, y) in enumerate(pos))
