"""What one decision epoch is configured with and what it produces: :class:`EpochConfig`
(the slow-timescale settings), and the logged :class:`EpochResult` with its
:class:`DwellLog` per CPI, :class:`Detection` per detection and the :class:`Truth` it ran
on. The definitions (frames, measured SINR rho_k, resource use C_u) are in the
:mod:`sim.engine.epoch` module doc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import tracking


@dataclass(frozen=True)
class EpochConfig:
    """Slow-timescale settings. Units in the field names."""

    epoch_s: float = 1.0
    sinr_floor_db: float = 0.0
    weight_time: float = 0.5
    weight_energy: float = 0.5
    fidelity: str = "cheap"
    frames: str = "one"
    background_mode: int | None = None
    state_task: str = "mean"
    track_maintenance: str = "action"

    def __post_init__(self) -> None:
        if self.track_maintenance not in ("action", "background"):
            raise ValueError(
                f"EpochConfig: track_maintenance = {self.track_maintenance!r} "
                "not 'action' or 'background'"
            )
        if self.track_maintenance == "background" and self.background_mode is None:
            raise ValueError(
                "EpochConfig: track_maintenance = 'background' needs a "
                "background_mode (the raster that maintains the tracks)"
            )
        if self.state_task not in ("mean", "random"):
            raise ValueError(
                f"EpochConfig: state_task = {self.state_task!r} not 'mean' or 'random'"
            )
        if self.frames not in ("one", "revisit"):
            raise ValueError(f"EpochConfig: frames = {self.frames!r} not 'one' or 'revisit'")
        if not self.epoch_s > 0:
            raise ValueError(f"EpochConfig: epoch_s = {self.epoch_s!r} must be > 0")
        if min(self.weight_time, self.weight_energy) < 0 or not math.isclose(
            self.weight_time + self.weight_energy, 1.0
        ):
            raise ValueError(
                f"EpochConfig: weight_time = {self.weight_time!r} and "
                f"weight_energy = {self.weight_energy!r} must be >= 0 and sum to 1"
            )
        if self.fidelity not in ("cheap", "full"):
            raise ValueError(f"EpochConfig: fidelity = {self.fidelity!r} not 'cheap' or 'full'")


@dataclass(frozen=True)
class Detection:
    """A detection as logged: true target id (-1 for a false alarm) and what was measured;
    ``background`` marks detections of the background search raster."""

    dwell: int
    target_id: int
    range_m: float
    azimuth_rad: float
    range_rate_mps: float
    sinr_db: float
    background: bool = False


@dataclass(frozen=True)
class DwellLog:
    """One CPI: frame, look direction, pulses, the illuminated targets and SINRs (dB)."""

    frame: int
    look_rad: float
    n_pulses: int
    track_id: int
    target_ids: tuple[int, ...]
    snr_db: tuple[float, ...]
    sinr_opt_db: tuple[float, ...]
    sinr_db: tuple[float, ...]
    detected: tuple[bool, ...]
    n_false_alarms: int
    background: bool = False
    #: full CPI: per illuminated target (target id, first range bin of its window, its
    #: physical.WindowOutcome: bins under test, statistics, thresholds, ranks); else empty
    cpi: tuple = ()


@dataclass(frozen=True)
class Truth:
    """The true scene when the epoch's tracks were last updated (its last frame), kept
    apart from anything the radar measured: platform and targets in the ground frame [m,
    m/s], each target's id (a reborn target gets a new one), mean RCS at its current aspect
    towards the platform [m^2] and Swerling case. Target arrays are (T, 3) and (T,)."""

    t_s: float
    platform_position_m: np.ndarray
    platform_velocity_mps: np.ndarray
    target_id: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    rcs_m2: np.ndarray
    swerling: np.ndarray

    @classmethod
    def of(cls, state) -> Truth:
        """From a :class:`sim.engine.scene.SceneState` (copied: the scene moves on)."""
        return cls(
            t_s=float(state.t_s),
            platform_position_m=np.array(state.platform_pos_m, float),
            platform_velocity_mps=np.array(state.platform_vel_mps, float),
            target_id=np.array(state.target_id, int),
            position_m=np.array(state.target_pos_m, float),
            velocity_mps=np.array(state.target_vel_mps, float),
            rcs_m2=np.array(state.target_rcs_m2, float),
            swerling=np.array(state.target_swerling, int),
        )


@dataclass(frozen=True)
class EpochResult:
    """What one epoch produced (see the :mod:`sim.engine.epoch` module doc)."""

    t_s: float
    action: int
    sinr_db: float
    time_used_s: float
    energy_j: float
    resource_cost: float
    dwells: tuple[DwellLog, ...]
    detections: tuple[Detection, ...]
    tracks: tuple[tracking.Track, ...] = field(repr=False)
    n_true_targets: int = 0
    #: platform position (x, y, z) at the start of the epoch [m]
    platform_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the true scene at the epoch's last tracker update (None only for hand-built results)
    truth: Truth | None = field(default=None, repr=False, compare=False)
    #: the scene snapshot of each frame (sim.engine.scene.SceneState), for observers that
    #: need the truth of a frame (the intercept receiver, docs/intercept.md)
    scene_states: tuple = field(default=(), repr=False, compare=False)
