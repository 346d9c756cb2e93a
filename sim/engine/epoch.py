r"""One decision epoch k of the slow timescale (DESIGN §2): the action's dwells, the
detections, the tracker update, the measured SINR and the resources spent.

What each mode (action u) does in its epoch
-------------------------------------------
An epoch is one decision period of ``epoch_s`` seconds. With ``frames = "one"`` (the
default) the action's dwells form one *frame* at the start of the epoch, and the scene then
flies on for the rest of it; with ``frames = "revisit"`` the epoch is cut into
floor(epoch_s / revisit_s) frames (at least one), one every ``revisit_s``. In each frame the
scene is sampled, the frame's dwells run on it, the tracker steps once, and the scene flies
on to the next frame.

* **scan** modes raster over their ``n_beams`` beam positions (uniform in spatial frequency
  across the scan sector), one CPI of M pulses per position, all range bins processed.
  A target seen in several overlapping beams of a frame gives one detection (the strongest;
  beam-to-beam centroiding).
* **track** modes put a cluster of ``n_beams`` beams (half a beamwidth apart) on each
  confirmed track, least recently updated first, processing the range gate
  +-track_gate_m around its predicted range.

Background search (``background_mode``; the scenario's ``run.background_search``, fine scan
by default):
every frame also runs that scan mode's raster; its detections feed the tracker (so tracks
are created whatever the plan) but not the measured SINR, and its resources are not in
C_u (they are the same for every action).

Two options examined for the Markov property (docs/engine.md gives the numbers; scenario
keys ``run.track_maintenance``, default "background", and ``run.state_task``, default
"mean"): ``track_maintenance = "background"`` updates the tracker
from the background raster only (the action's measurements are not fed to it), so the
track table's law does not depend on the plan; ``state_task = "random"`` makes rho_k the
SINR of one detection / revisited track drawn uniformly (the scheduler's task of the
epoch) instead of the mean over all of them.

Fine modes transmit on the whole array (N_tx = N), coarse modes on half of it (a spoiled
beam twice as wide). A frame's dwells must fit in the mode's ``revisit_s`` (each dwell
costs ``dwell_s``): dwells that do not fit are dropped (oldest tracks are served first).

Measured SINR (the state)
-------------------------
rho_k (dB) is the adaptive output SINR (DESIGN §3: sigma_t^2 |w^H v|^2 / (w^H R_u w), with
the target's mean RCS at its current aspect) averaged in dB
* scan modes: over the targets detected in the epoch (false alarms carry no target and are
  left out);
* track modes: over the revisited tracks, each contributing the highest adaptive SINR of
  the targets its dwell illuminates, or ``sinr_floor_db`` when it illuminates none (a lost
  or false track);
and rho_k = ``sinr_floor_db`` when the epoch has no detection (scan) or no confirmed track
(track). The state is rho_k binned on the scenario's grid (values outside are clipped to
the first / last bin).

Resource use and C_u (eq:Cost)
------------------------------
C_u,k = w_time T_k / T_ref + w_energy E_k / (P_max tau f_r T_ref), with T_k the sum of the
epoch's dwell times (radar time used), E_k = sum of M P_mode tau (energy radiated), P_max
the largest mode power and T_ref = n_frames * revisit_s the radar time the mode's frames
are entitled to: the first term is the mode's share of the radar timeline when its frames
repeat every ``revisit_s``, the second its share of the largest energy the transmitter can
radiate in that time. C_u is measured, not typed in (track modes spend in proportion to
the number of confirmed tracks); c(i,u) uses its mean over the epochs with (x_k, u_k) =
(i, u).

The configuration and the logged results (:class:`EpochConfig`, :class:`EpochResult`,
:class:`DwellLog`, :class:`Detection`) are in :mod:`sim.engine.epoch_types`; how a detection
or a false alarm is measured for the tracker, in :mod:`sim.engine.measurement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import tracking
from sim.engine.dwell import DwellPhysics
from sim.engine.epoch_types import Detection, DwellLog, EpochConfig, EpochResult, Truth
from sim.engine.measurement import db, false_alarm, measure_target
from sim.engine.scene import MovingScene
from sim.engine.targets import TargetGeometry, TargetReturn, target_geometry


@dataclass(frozen=True)
class PlannedDwell:
    """One dwell of a frame's plan: where it looks, the slant ranges it processes (None: all
    range bins) and the track it revisits (-1 for a scan dwell)."""

    look_rad: float
    window_m: tuple[float, float] | None = None
    track_id: int = -1


@dataclass(frozen=True)
class _Strongest:
    """A target's strongest detection in a frame so far: its return, look and dwell index."""

    ret: TargetReturn
    look_rad: float
    dwell: int


@dataclass(frozen=True)
class FrameDwells:
    """What the dwells of one mode in one frame produced: their logs, the detections and
    the tracker's measurements (one per false alarm in dwell order, then one per detected
    target in target-id order), and per dwell the targets it illuminated."""

    dwells: tuple[DwellLog, ...]
    detections: tuple[Detection, ...]
    measurements: tuple[tracking.Measurement, ...]
    returns: tuple[tuple[TargetReturn, ...], ...]


@dataclass(frozen=True)
class ResourceUse:
    """Radar time and energy an epoch's action spent, and its C_u (module doc)."""

    time_used_s: float
    energy_j: float
    cost: float


class EpochRunner:
    """Runs one epoch of a given action on the scene, the physics and the tracker."""

    def __init__(
        self, physics: DwellPhysics, config: EpochConfig, tracker: tracking.Tracker
    ) -> None:
        self.physics, self.config, self.tracker = physics, config, tracker
        env = physics.env
        h = physics.radar.scene.platform.altitude_m
        far = math.hypot(max(abs(x) for x in env.surveillance_x_m), env.surveillance_y_m[1])
        self._fa_range = (math.hypot(env.surveillance_y_m[0], h), math.hypot(far, h))
        self._p_max = max(m.peak_power_w for m in physics.modes)

    def run(
        self,
        scene: MovingScene,
        action: int,
        rng: np.random.Generator,
        scene_rng: np.random.Generator,
    ) -> EpochResult:
        """The epoch of ``action`` starting at the scene's current time; the scene is
        advanced by ``epoch_s`` (frame by frame, module doc)."""
        cfg, m = self.config, self.physics.modes[action]
        t0 = scene.t_s
        n_frames, frame_dt = self._frames(action)
        dwells: list[DwellLog] = []
        dets: list[Detection] = []
        track_sinrs: list[float] = []
        n_dwells = 0
        n_true = 0
        plat0: tuple[float, float, float] | None = None
        states = []
        for f in range(n_frames):
            state = scene.state()
            states.append(state)
            if plat0 is None:
                plat0 = tuple(float(v) for v in state.platform_pos_m)
            n_true = max(n_true, int(state.target_id.size))
            geom = target_geometry(state, self.physics.radar)
            plan = self._action_plan(action, state)
            n_dwells += len(plan)
            own = self._dwells(
                state,
                geom,
                action,
                plan,
                frame=f,
                first_dwell=len(dwells),
                background=False,
                rng=rng,
            )
            dwells += own.dwells
            dets += own.detections
            revisited = self._revisited(plan, own.returns) if m.kind == "track" else {}
            track_sinrs.extend(revisited[k] for k in sorted(revisited))
            meas = list(own.measurements) if cfg.track_maintenance == "action" else []
            visited = None if m.kind == "scan" else sorted(revisited)
            if cfg.background_mode is not None:
                bg = self._dwells(
                    state,
                    geom,
                    cfg.background_mode,
                    self._raster(cfg.background_mode),
                    frame=f,
                    first_dwell=len(dwells),
                    background=True,
                    rng=rng,
                )
                dwells += bg.dwells
                dets += bg.detections
                meas += bg.measurements
                visited = None  # the raster covers every track
            tracks = self.tracker.step(meas, state.t_s, visited=visited)
            truth = Truth.of(state)
            scene.advance(frame_dt, scene_rng)
        use = self._resource_use(action, n_dwells, n_frames)
        return EpochResult(
            t_s=t0,
            action=action,
            sinr_db=self._measured_sinr(m.kind, dets, track_sinrs, rng),
            time_used_s=use.time_used_s,
            energy_j=use.energy_j,
            resource_cost=use.cost,
            dwells=tuple(dwells),
            detections=tuple(dets),
            tracks=tracks,
            n_true_targets=n_true,
            platform_position_m=plat0,
            truth=truth,
            scene_states=tuple(states),
        )

    # ---------------------------------------------------------------------- the steps
    def _frames(self, mode: int) -> tuple[int, float]:
        """(number of frames, time between frames in s) of an epoch of ``mode``."""
        cfg = self.config
        if cfg.frames == "one":
            return 1, cfg.epoch_s
        n_frames = max(1, int(math.floor(cfg.epoch_s / self.physics.modes[mode].revisit_s + 1e-9)))
        return n_frames, cfg.epoch_s / n_frames

    def _raster(self, mode: int) -> list[PlannedDwell]:
        """A scan mode's dwells: its beam grid, all range bins."""
        return [PlannedDwell(float(lk)) for lk in self.physics.beam_grid(mode)]

    def _action_plan(self, mode: int, state) -> list[PlannedDwell]:
        """This frame's dwells of the action: the raster (scan) or the track plan, cut to
        the dwells that fit in ``revisit_s``."""
        m = self.physics.modes[mode]
        if m.kind == "scan":
            plan = self._raster(mode)
        else:
            plan = self._track_plan(mode, state.t_s, state.platform_pos_m)
        return plan[: int(math.floor(m.revisit_s / m.dwell_s + 1e-9))]

    def _track_plan(self, mode: int, t_s: float, plat: np.ndarray) -> list[PlannedDwell]:
        """The track dwells of this frame (a beam cluster per confirmed track inside the
        steerable sector, its range gate around the predicted range), oldest first."""
        phys = self.physics
        h = phys.radar.scene.platform.altitude_m
        conf = [tr for tr in self.tracker.tracks if tr.status == "confirmed"]
        conf.sort(key=lambda tr: (tr.last_update_s, tr.track_id))
        plan = []
        for tr in conf:
            pos = tr.position_m + tr.velocity_mps * (t_s - tr.time_s)
            rel = pos - plat[:2]
            az = math.atan2(rel[0], rel[1])  # array azimuth
            if not phys.in_sector(az, margin_rad=math.radians(5.0)):
                continue  # outside the steerable sector
            r = math.hypot(float(np.hypot(*rel)), h)
            gate = phys.radar.track_gate_m
            for look in phys.track_cluster(mode, az):
                plan.append(PlannedDwell(look, (r - gate, r + gate), tr.track_id))
        return plan

    def _dwells(
        self,
        state,
        geom: TargetGeometry,
        mode: int,
        plan: list[PlannedDwell],
        *,
        frame: int,
        first_dwell: int,
        background: bool,
        rng: np.random.Generator,
    ) -> FrameDwells:
        """The dwells of ``plan`` on one scene snapshot (one CPI each): their logs, a
        detection per false alarm, and one detection per target seen, measured in its
        strongest dwell of the frame (beam-to-beam centroiding). Dwell indices start at
        ``first_dwell`` (the epoch's dwells so far)."""
        phys, m, t = self.physics, self.physics.modes[mode], state.t_s
        rets_all, fa_all = phys.frame(
            state,
            geom,
            mode=mode,
            looks_rad=[p.look_rad for p in plan],
            windows_m=[p.window_m for p in plan],
            fidelity=self.config.fidelity,
            rng=rng,
        )
        strongest: dict[int, _Strongest] = {}
        logs: list[DwellLog] = []
        dets: list[Detection] = []
        meas: list[tracking.Measurement] = []
        for k, (p, rets, n_fa) in enumerate(zip(plan, rets_all, fa_all, strict=True)):
            d_idx = first_dwell + k
            for r_ in rets:
                if r_.detected and (
                    r_.target_id not in strongest or r_.sinr > strongest[r_.target_id].ret.sinr
                ):
                    strongest[r_.target_id] = _Strongest(r_, p.look_rad, d_idx)
            for _ in range(int(n_fa)):
                det, mz = false_alarm(
                    phys,
                    self._fa_range,
                    mode,
                    p.look_rad,
                    p.window_m,
                    d_idx,
                    t,
                    state,
                    background,
                    rng,
                )
                dets.append(det)
                meas.append(mz)
            logs.append(
                DwellLog(
                    frame=frame,
                    look_rad=p.look_rad,
                    n_pulses=m.n_pulses,
                    track_id=p.track_id,
                    target_ids=tuple(r_.target_id for r_ in rets),
                    snr_db=tuple(db(r_.snr) for r_ in rets),
                    sinr_opt_db=tuple(db(r_.sinr_opt) for r_ in rets),
                    sinr_db=tuple(db(r_.sinr) for r_ in rets),
                    detected=tuple(r_.detected for r_ in rets),
                    n_false_alarms=int(n_fa),
                    background=background,
                    cpi=tuple(
                        (r_.target_id, r_.cpi_first_bin, r_.cpi)
                        for r_ in rets
                        if r_.cpi is not None
                    ),
                )
            )
        for tid in sorted(strongest):
            s = strongest[tid]
            det, mz = measure_target(
                phys, geom, s.ret, mode, s.look_rad, s.dwell, t, state, background, rng
            )
            dets.append(det)
            meas.append(mz)
        return FrameDwells(tuple(logs), tuple(dets), tuple(meas), tuple(tuple(r) for r in rets_all))

    def _revisited(
        self, plan: list[PlannedDwell], returns: tuple[tuple[TargetReturn, ...], ...]
    ) -> dict[int, float]:
        """Track id -> SINR (dB) of its revisit: the highest adaptive SINR of the targets its
        dwells illuminate, ``sinr_floor_db`` when they illuminate none."""
        out: dict[int, float] = {}
        for p, rets in zip(plan, returns, strict=True):
            val = max((db(r_.sinr) for r_ in rets), default=self.config.sinr_floor_db)
            out[p.track_id] = max(out.get(p.track_id, -np.inf), val)
        return out

    def _measured_sinr(
        self, kind: str, dets: list[Detection], track_sinrs: list[float], rng: np.random.Generator
    ) -> float:
        """rho_k (dB): the mean, or one drawn at random (``state_task``), over the action's
        detected targets (scan) or revisited tracks (track); ``sinr_floor_db`` if none."""
        if kind == "scan":
            vals = [d.sinr_db for d in dets if d.target_id >= 0 and not d.background]
        else:
            vals = track_sinrs
        if vals and self.config.state_task == "random":
            vals = [vals[int(rng.integers(len(vals)))]]
        return float(np.mean(vals)) if vals else self.config.sinr_floor_db

    def _resource_use(self, mode: int, n_dwells: int, n_frames: int) -> ResourceUse:
        """T_k, E_k and C_u,k of the action's ``n_dwells`` dwells (module doc, eq:Cost)."""
        cfg, radar, m = self.config, self.physics.radar, self.physics.modes[mode]
        n_p = n_dwells * m.n_pulses
        time_used = n_dwells * m.dwell_s
        energy = n_p * m.peak_power_w * radar.pulse_width_s
        t_ref = n_frames * m.revisit_s
        e_max = self._p_max * radar.pulse_width_s * radar.prf_hz * t_ref
        cost_u = cfg.weight_time * time_used / t_ref + cfg.weight_energy * energy / e_max
        return ResourceUse(time_used, energy, cost_u)
