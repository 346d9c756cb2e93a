"""The radar the engine simulates: its hardware and processor (:class:`RadarConfig`, from
``[radar]``) and its modes, the actions u of the MDP (:class:`ModeConfig`, from
``[radar.modes.<name>]``). The physics of a dwell with them is :mod:`sim.engine.dwell`.
"""

from __future__ import annotations

from dataclasses import dataclass

from physical import Scene

#: ring-covariance cache: ranges are rounded to this grid (m), looks to 1/(4N) in
#: spatial frequency (see the :mod:`sim.engine.dwell` module doc); entries kept per
#: (mode, gamma, jammers)
RING_SPACING_M = 4000.0


@dataclass(frozen=True)
class RadarConfig:
    """The radar hardware and processor shared by all modes (from ``[radar]``).

    detector : "lr-anmf", "anmf", "kelly" or "amf"; adaptive : "low-rank", "smi" or
    "loaded"; rank_rule : "estimated", "brennan" or "fixed" (with ``fixed_rank``); loading :
    diagonal load of the loaded weights (noise powers); guard_cells : G each side;
    cpi_margin_bins : bins either side of a target's bin the full CPI also tests.
    """

    scene: Scene  # physical.Scene at full power, one pulse (reference)
    training_cells: int
    pfa: float
    n_range_bins: int
    scan_sector_deg: tuple[float, float]
    detector: str = "lr-anmf"
    adaptive: str = "low-rank"
    rank_rule: str = "estimated"
    fixed_rank: int = 0
    loading: float = 0.0
    guard_cells: int = 2
    cpi_margin_bins: int = 1
    track_gate_m: float = 1500.0
    ring_spacing_m: float = RING_SPACING_M
    cache_size: int = 1024

    @property
    def n_elements(self) -> int:
        return self.scene.array.n_elements

    @property
    def spacing_wavelengths(self) -> float:
        return self.scene.array.spacing_wavelengths

    @property
    def wavelength_m(self) -> float:
        return self.scene.waveform.wavelength_m

    @property
    def prf_hz(self) -> float:
        return self.scene.waveform.prf_hz

    @property
    def bandwidth_hz(self) -> float:
        return self.scene.waveform.bandwidth_hz

    @property
    def pulse_width_s(self) -> float:
        return self.scene.waveform.pulse_width_s


@dataclass(frozen=True)
class ModeConfig:
    """A radar mode (an action u of the MDP), from ``[radar.modes.<name>]``.

    kind : "scan" (``n_beams`` positions across the sector per frame, one frame every
        ``revisit_s``) or "track" (a cluster of ``n_beams`` beams on each revisited
        confirmed track every ``revisit_s``).
    n_pulses : M; dwell_s : time on one beam position; peak_power_w : transmit power.
    tx_elements : N_tx transmit elements: N for fine modes, N/2 for coarse modes (a spoiled
        beam, twice as wide, half the peak gain).
    """

    name: str
    kind: str
    n_pulses: int
    n_beams: int
    tx_elements: int
    peak_power_w: float
    dwell_s: float
    revisit_s: float

    def __post_init__(self) -> None:
        if self.kind not in ("scan", "track"):
            raise ValueError(f"ModeConfig {self.name!r}: kind = {self.kind!r} not scan/track")
        if self.n_pulses < 1 or self.tx_elements < 1 or self.n_beams < 1:
            raise ValueError(
                f"ModeConfig {self.name!r}: n_pulses = {self.n_pulses!r}, "
                f"n_beams = {self.n_beams!r} and tx_elements = "
                f"{self.tx_elements!r} must be >= 1"
            )
