r"""The true, moving scene the radar looks at (DESIGN §2, "What makes the empirical MDP
meaningful"), built from a scenario's ``[platform]``, ``[environment]`` and ``[[targets]]``.

Geometry (right-handed, metres, seconds): the platform flies along +x at constant altitude;
its side-looking linear array lies along x and looks towards +y; ground is z = 0.

* **Targets** start where the scenario puts them and fly their velocity; manoeuvres turn
  them (``turn_rate_dps``) and accelerate them along their velocity during their time
  windows; ``heading_rate_std_dps`` adds a random walk of the heading (std
  heading_rate_std * sqrt(dt) per step, in degrees). A target that leaves the surveillance
  region is reborn (``on_exit = "respawn"``) at a uniformly random point of the region with
  its speed and altitude and a random heading, so the scene is a stationary process and the
  empirical MDP estimates a time-invariant law; with ``on_exit = "leave"`` it is removed.
  Mean RCS depends on the aspect angle alpha between heading and line of sight:
  sigma(alpha) = sigma_mean (1 - a cos 2 alpha) (broadside flash at alpha = 90 deg).
* The **surveillance region** and the **jammers** are given in the frame that moves with
  the platform (along-track x relative to the platform, cross-track y): a long run keeps
  the same geometry, stand-off jammers pace the platform, and the clutter regions (ground
  range from the track x azimuth) are invariant along-track, so a ring's clutter covariance
  does not change as the platform moves (the covariance cache is exact).
* **Jammers** follow their schedule: always on, on during ``on_intervals_s``, or a random
  telegraph process with mean on/off durations (switch probability 1 - exp(-dt/mean)).

All randomness comes through the ``rng`` arguments (the scene generator of the run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SceneState:
    """Snapshot of the true scene at time ``t_s``.

    platform_pos_m (3,), platform_vel_mps (3,); target_pos_m (T, 3) in the ground frame,
    target_vel_mps (T, 3), target_rcs_m2 (T,) mean RCS at the current aspect, target_id (T,)
    int (a reborn target gets a new id), target_swerling (T,) int; jammer_azimuth_deg (J,),
    jammer_jnr_db (J,), jammer_on (J,) bool; target_slot (T,) int (the target's [[targets]] index).
    """

    t_s: float
    platform_pos_m: np.ndarray
    platform_vel_mps: np.ndarray
    target_pos_m: np.ndarray
    target_vel_mps: np.ndarray
    target_rcs_m2: np.ndarray
    target_id: np.ndarray
    target_swerling: np.ndarray
    jammer_azimuth_deg: np.ndarray
    jammer_jnr_db: np.ndarray
    jammer_on: np.ndarray
    #: (T,) int, each live target's slot in the scenario's [[targets]] (a reborn target
    #: keeps its slot, gets a new id)
    target_slot: np.ndarray | None = None


class MovingScene:
    """The moving scene of a :class:`sim.Scenario`; one verb: :meth:`advance`."""

    def __init__(self, scenario, rng: np.random.Generator) -> None:
        self.platform = scenario.platform
        self.env = scenario.environment
        self.targets = scenario.targets
        self._t = 0.0
        T = len(self.targets)
        self._pos = np.array([t.position_m for t in self.targets], dtype=float).reshape(T, 3)
        self._vel = np.array([t.velocity_mps for t in self.targets], dtype=float).reshape(T, 3)
        self._rcs = np.array([10.0 ** (t.mean_rcs_dbsm / 10.0) for t in self.targets])
        self._alive = np.ones(T, dtype=bool)
        self._ids = np.arange(T)
        self._next_id = T
        self._plat = np.array([0.0, 0.0, self.platform.altitude_m])
        self._jam_on = np.array(
            [self._initial_jammer(j, rng) for j in self.env.jammers], dtype=bool
        )

    @staticmethod
    def _initial_jammer(j, rng: np.random.Generator) -> bool:
        on = j.is_on(0.0)
        if on is None:  # telegraph: start in its stationary law
            return bool(rng.random() < j.mean_on_s / (j.mean_on_s + j.mean_off_s))
        return bool(on)

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def jammer_on(self) -> tuple[bool, ...]:
        """Each jammer's current on/off state (what :meth:`state` reports, without the rest)."""
        return tuple(bool(x) for x in self._jam_on)

    def _respawn(self, k: int, rng: np.random.Generator) -> None:
        e = self.env
        speed = float(np.hypot(*self._vel[k, :2]))
        head = rng.uniform(-math.pi, math.pi)
        self._pos[k, 0] = self._plat[0] + rng.uniform(*e.surveillance_x_m)
        self._pos[k, 1] = rng.uniform(*e.surveillance_y_m)
        self._vel[k, :2] = speed * math.cos(head), speed * math.sin(head)
        self._ids[k] = self._next_id
        self._next_id += 1

    def advance(self, dt_s: float, rng: np.random.Generator) -> None:
        """Fly everything for ``dt_s`` seconds (see the module doc)."""
        if not dt_s >= 0:
            raise ValueError(f"MovingScene.advance: dt_s = {dt_s!r} must be >= 0")
        t0 = self._t
        for k, tgt in enumerate(self.targets):
            if not self._alive[k]:
                continue
            turn, acc = 0.0, 0.0
            for m in tgt.manoeuvres:
                if m.start_s <= t0 < m.start_s + m.duration_s:
                    turn, acc = math.radians(m.turn_rate_dps), m.acceleration_mps2
            dpsi = turn * dt_s
            if tgt.heading_rate_std_dps > 0:
                dpsi += (
                    math.radians(tgt.heading_rate_std_dps) * math.sqrt(dt_s) * rng.standard_normal()
                )
            vx, vy = self._vel[k, :2]
            c, s = math.cos(dpsi), math.sin(dpsi)
            vx, vy = c * vx - s * vy, s * vx + c * vy
            speed = math.hypot(vx, vy)
            if acc and speed > 0:
                scale = max(speed + acc * dt_s, 1.0) / speed
                vx, vy = vx * scale, vy * scale
            self._vel[k, :2] = vx, vy
            self._pos[k] += self._vel[k] * dt_s
        self._plat = self._plat + np.array([self.platform.velocity_mps * dt_s, 0.0, 0.0])
        e = self.env
        x_rel = self._pos[:, 0] - self._plat[0]
        out = (
            (x_rel < e.surveillance_x_m[0])
            | (x_rel > e.surveillance_x_m[1])
            | (self._pos[:, 1] < e.surveillance_y_m[0])
            | (self._pos[:, 1] > e.surveillance_y_m[1])
        ) & self._alive
        for k in np.flatnonzero(out):
            if self.targets[k].on_exit == "respawn":
                self._respawn(int(k), rng)
            else:
                self._alive[k] = False
        self._t = t0 + dt_s
        for b, j in enumerate(self.env.jammers):
            on = j.is_on(self._t)
            if on is None:
                stay = j.mean_on_s if self._jam_on[b] else j.mean_off_s
                if rng.random() < -math.expm1(-dt_s / stay):
                    self._jam_on[b] = not self._jam_on[b]
            else:
                self._jam_on[b] = on

    def state(self) -> SceneState:
        """The current snapshot (copies; only live targets)."""
        a = self._alive
        pos, vel = self._pos[a], self._vel[a]
        los = pos[:, :2] - self._plat[:2]
        los /= np.maximum(np.linalg.norm(los, axis=1, keepdims=True), 1e-9)
        sp = np.maximum(np.linalg.norm(vel[:, :2], axis=1, keepdims=True), 1e-9)
        cos_alpha = np.sum(los * vel[:, :2] / sp, axis=1)
        depth = np.array([t.aspect_depth for t in self.targets])[a]
        rcs = self._rcs[a] * (1.0 - depth * (2.0 * cos_alpha**2 - 1.0))
        jams = self.env.jammers
        jaz = np.array([math.degrees(math.atan2(j.position_m[0], j.position_m[1])) for j in jams])
        return SceneState(
            t_s=self._t,
            platform_pos_m=self._plat.copy(),
            platform_vel_mps=np.array([self.platform.velocity_mps, 0.0, 0.0]),
            target_pos_m=pos.copy(),
            target_vel_mps=vel.copy(),
            target_rcs_m2=rcs,
            target_id=self._ids[a].copy(),
            target_swerling=np.array([t.swerling for t in self.targets], dtype=int)[a],
            jammer_azimuth_deg=jaz,
            jammer_jnr_db=np.array([j.jnr_db for j in jams]),
            jammer_on=self._jam_on.copy(),
            target_slot=np.flatnonzero(a),
        )
