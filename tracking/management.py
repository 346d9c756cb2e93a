r"""Track initiation and the M-of-N confirmation and deletion rules (DESIGN §4).

:class:`MeasurementInitiator` starts a track from one measurement; :class:`TrackManagement`
holds the rules that confirm a tentative track and delete a track. Both are parts passed to
:class:`tracking.Tracker`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .filters import MeasurementArrays
from .measurement import Measurement
from .models import MotionModel

Status = Literal["tentative", "confirmed"]


@dataclass(frozen=True)
class MeasurementInitiator:
    """Start a track from one measurement.

    Position and its covariance: the unbiased converted measurement. Velocity: the radial
    component (relative to the ground) from range-rate when measured, with variance
    sigma_rdot^2; the unknown components have mean 0 and std ``speed_std_mps``.
    exclude_gated_by_confirmed : do not start tracks on measurements inside the gate of a
        confirmed track (they are most likely split or extra detections of that target).
    max_speed_mps : the fastest target expected [m/s]; a track with only its initiating
        hit may take a measurement only within the distance such a target covers (plus
        both position errors at the gate probability), :func:`tracking.gating.speed_gate`.
        inf (default) disables it.
    """

    speed_std_mps: float = 300.0
    exclude_gated_by_confirmed: bool = True
    max_speed_mps: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_std_mps) and self.speed_std_mps > 0):
            raise ValueError(f"speed_std_mps must be finite and > 0, got {self.speed_std_mps!r}")
        if not self.max_speed_mps > 0:
            raise ValueError(f"max_speed_mps must be > 0, got {self.max_speed_mps!r}")

    def initiate(self, meas: Measurement, motion: MotionModel) -> tuple[np.ndarray, np.ndarray]:
        """State (dx,) and covariance (dx, dx) of a track started on one measurement."""
        X, P = self.initiate_batch(MeasurementArrays.from_measurements([meas]), motion)
        return X[0], P[0]

    def initiate_batch(
        self, ma: MeasurementArrays, motion: MotionModel
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (k, dx) and covariances (k, dx, dx) for k stacked measurements."""
        zc, Rc = ma.cartesian()
        az = ma.z[:, 1]
        u = np.stack([np.cos(az), np.sin(az)], -1)
        w = np.stack([-u[:, 1], u[:, 0]], -1)
        s2 = self.speed_std_mps**2
        has = ma.has_rr
        # radial ground velocity = rdot + u . v_sensor (measured), cross-range unknown
        vr = np.where(has, ma.z[:, 2] + np.einsum("ki,ki->k", u, ma.sensor_vel), 0.0)
        vel = vr[:, None] * u
        uu, ww = u[:, :, None] * u[:, None, :], w[:, :, None] * w[:, None, :]
        Pv = np.where(
            has[:, None, None], ma.R[:, 2, 2][:, None, None] * uu + s2 * ww, s2 * np.eye(2)[None]
        )
        return motion.initial_state(zc, Rc, vel, Pv)


@dataclass(frozen=True)
class TrackManagement:
    """M-of-N confirmation and deletion rules.

    confirm_m, confirm_n : a tentative track is confirmed with confirm_m hits in its first
        confirm_n opportunities (its initiating detection counts as hit and opportunity 1),
        and deleted as soon as that can no longer happen; 1 <= confirm_m <= confirm_n.
    max_misses : a confirmed track is deleted after this many consecutive misses (>= 1).
    max_position_std_m : delete a track not updated in a step whose predicted position
        std (sqrt of the largest eigenvalue of its position covariance at t) exceeds this
        [m]; inf (default) disables the rule.
    """

    confirm_m: int = 2
    confirm_n: int = 3
    max_misses: int = 3
    max_position_std_m: float = math.inf

    def __post_init__(self) -> None:
        m, n = self.confirm_m, self.confirm_n
        if int(m) != m or int(n) != n or not (1 <= m <= n):
            raise ValueError(f"need integers 1 <= confirm_m <= confirm_n, got {m!r}, {n!r}")
        if int(self.max_misses) != self.max_misses or self.max_misses < 1:
            raise ValueError(f"max_misses must be an integer >= 1, got {self.max_misses!r}")
        if not self.max_position_std_m > 0:
            raise ValueError(f"max_position_std_m must be > 0, got {self.max_position_std_m!r}")

    @property
    def initial_status(self) -> Status:
        """Status of a new track: confirmed at once under 1-of-N, else tentative."""
        return "confirmed" if self.confirm_m == 1 else "tentative"

    def status(self, status: Status, hits: int, opportunities: int) -> Status:
        """Status after a step: a tentative track with M hits in its first N is confirmed."""
        if status == "tentative" and opportunities <= self.confirm_n and hits >= self.confirm_m:
            return "confirmed"
        return status

    def deletes(self, status: Status, hits: int, opportunities: int, misses: int) -> bool:
        """A tentative track that can no longer reach M of N, or a confirmed one after
        ``max_misses`` consecutive misses."""
        if status == "tentative":
            return hits + max(self.confirm_n - opportunities, 0) < self.confirm_m
        return misses >= self.max_misses

    def deletes_spread(self, P: np.ndarray, position_index: tuple[int, int]) -> bool:
        """Whether the position block of a predicted covariance P (dx, dx) is wider than
        max_position_std_m (its largest eigenvalue above max_position_std_m^2)."""
        if not math.isfinite(self.max_position_std_m):
            return False
        Ppos = P[np.ix_(position_index, position_index)]
        return float(np.linalg.eigvalsh(Ppos)[-1]) > self.max_position_std_m**2
