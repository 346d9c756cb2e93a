"""The radar sections of a scenario: platform, array, waveform, processing, modes (DESIGN §8).

Each section builds the physical layer's own dataclass (``to_config()``):
:class:`PlatformSection` -> ``physical.PlatformConfig``, :class:`ArraySection` ->
``physical.ArrayConfig``, :class:`WaveformSection` plus a mode -> ``physical.WaveformConfig``.
The radar modes (the control actions) have no layer dataclass and are defined here.

Frame: metres and seconds, a flat earth with z up. At t = 0 the platform is above the
origin and flies along +x (the array axis when the crab angle is 0); its side-looking
array looks towards +y. Azimuth is measured from broadside (+y), positive towards +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from physical import C_MPS, ArrayConfig, PlatformConfig, Scene, WaveformConfig, beamwidth_rad
from sim.scenario.fields import check, spec

MODE_NAMES: tuple[str, ...] = ("fine_scan", "coarse_scan", "fine_track", "coarse_track")
SCAN_MODES: tuple[str, ...] = ("fine_scan", "coarse_scan")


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

    def to_config(self) -> PlatformConfig:
        """``physical.PlatformConfig``."""
        return PlatformConfig(
            altitude_m=self.altitude_m, velocity_mps=self.velocity_mps, crab_deg=self.crab_deg
        )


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
        """Broadside 3 dB beamwidth of the full aperture (:func:`physical.beamwidth_rad`,
        0.886 / (N d/lambda) rad for the uniform taper), in degrees."""
        return math.degrees(beamwidth_rad(Scene(array=self.to_config()), 0.0))

    def to_config(self) -> ArrayConfig:
        """``physical.ArrayConfig``."""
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

    def to_config(self, mode: ModeSection) -> WaveformConfig:
        """``physical.WaveformConfig`` of one CPI in ``mode`` (its pulses and peak power)."""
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
        "training_cells >= N * n_pulses + 1 of every mode (the engine's sample covariance "
        "of the training cells must be non-singular, whatever the adaptive method)",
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
            if self.processing.training_cells < nm + 1:
                out.append(
                    (
                        "processing.training_cells",
                        self.processing.training_cells,
                        f"must be >= N * M + 1 = {nm + 1} for mode {name} (N = "
                        f"{self.array.n_elements} elements, M = {m.n_pulses} pulses): the sample "
                        "covariance of the training cells is singular otherwise",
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
