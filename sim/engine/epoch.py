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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

import tracking

from sim.engine.dwell import DwellPhysics, TargetGeometry, TargetReturn, target_geometry
from sim.engine.scene import MovingScene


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
            raise ValueError(f"EpochConfig: track_maintenance = {self.track_maintenance!r} "
                             "not 'action' or 'background'")
        if self.track_maintenance == "background" and self.background_mode is None:
            raise ValueError("EpochConfig: track_maintenance = 'background' needs a "
                             "background_mode (the raster that maintains the tracks)")
        if self.state_task not in ("mean", "random"):
            raise ValueError(f"EpochConfig: state_task = {self.state_task!r} not 'mean' or "
                             "'random'")
        if self.frames not in ("one", "revisit"):
            raise ValueError(f"EpochConfig: frames = {self.frames!r} not 'one' or 'revisit'")
        if not self.epoch_s > 0:
            raise ValueError(f"EpochConfig: epoch_s = {self.epoch_s!r} must be > 0")
        if min(self.weight_time, self.weight_energy) < 0 or \
                not math.isclose(self.weight_time + self.weight_energy, 1.0):
            raise ValueError(f"EpochConfig: weight_time = {self.weight_time!r} and "
                             f"weight_energy = {self.weight_energy!r} must be >= 0 and sum to 1")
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


@dataclass(frozen=True)
class EpochResult:
    """What one epoch produced (see the module doc for the definitions)."""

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


def _db(x: float) -> float:
    return 10.0 * math.log10(max(x, 1e-30))


class EpochRunner:
    """Runs one epoch of a given action on the scene, the physics and the tracker."""

    def __init__(self, physics: DwellPhysics, config: EpochConfig,
                 tracker: tracking.Tracker) -> None:
        self.physics, self.config, self.tracker = physics, config, tracker
        env = physics.env
        h = physics.radar.scene.platform.altitude_m
        far = math.hypot(max(abs(x) for x in env.surveillance_x_m), env.surveillance_y_m[1])
        self._fa_range = (math.hypot(env.surveillance_y_m[0], h), math.hypot(far, h))
        self._p_max = max(m.peak_power_w for m in physics.modes)

    def _track_plan(self, mode: int, t_s: float, plat: np.ndarray):
        """[(look, range window, track id)] of this frame's track dwells, oldest first."""
        phys = self.physics
        h = phys.radar.scene.platform.altitude_m
        conf = [tr for tr in self.tracker.tracks if tr.status == "confirmed"]
        conf.sort(key=lambda tr: (tr.last_update_s, tr.track_id))
        plan = []
        for tr in conf:
            pos = tr.position_m + tr.velocity_mps * (t_s - tr.time_s)
            rel = pos - plat[:2]
            az = math.atan2(rel[0], rel[1])                # array azimuth
            if not phys.in_sector(az, margin_rad=math.radians(5.0)):
                continue                                    # outside the steerable sector
            r = math.hypot(float(np.hypot(*rel)), h)
            gate = phys.radar.track_gate_m
            for look in phys.track_cluster(mode, az):
                plan.append((look, (r - gate, r + gate), tr.track_id))
        return plan

    def run(self, scene: MovingScene, action: int, rng: np.random.Generator,
            scene_rng: np.random.Generator) -> EpochResult:
        """The epoch of ``action`` starting at the scene's current time; the scene is
        advanced by ``epoch_s`` (frame by frame, module doc)."""
        phys, cfg = self.physics, self.config
        radar, m = phys.radar, phys.modes[action]
        t0 = scene.t_s
        if cfg.frames == "one":
            n_frames, frame_dt = 1, cfg.epoch_s
        else:
            n_frames = max(1, int(math.floor(cfg.epoch_s / m.revisit_s + 1e-9)))
            frame_dt = cfg.epoch_s / n_frames
        dwells: list[DwellLog] = []
        dets: list[Detection] = []
        track_sinrs: list[float] = []
        n_dwells = 0
        n_true = 0
        plat0: tuple[float, float, float] | None = None
        for f in range(n_frames):
            state = scene.state()
            if plat0 is None:
                plat0 = tuple(float(v) for v in state.platform_pos_m)
            n_true = max(n_true, int(state.target_id.size))
            t = state.t_s
            geom = target_geometry(state, radar)
            if m.kind == "scan":
                plan = [(float(lk), None, -1) for lk in phys.beam_grid(action)]
            else:
                plan = self._track_plan(action, t, state.platform_pos_m)
            fit = int(math.floor(m.revisit_s / m.dwell_s + 1e-9))
            plan = plan[:fit]
            n_dwells += len(plan)
            best: dict[int, tuple[float, TargetReturn, float, int]] = {}
            meas: list[tracking.Measurement] = []
            per_track: dict[int, float] = {}
            frame_rets, frame_fa = phys.frame(
                state, geom, mode=action, looks_rad=[p[0] for p in plan],
                windows_m=[p[1] for p in plan], fidelity=cfg.fidelity, rng=rng)
            for (look, window, track_id), rets, n_fa in zip(plan, frame_rets, frame_fa,
                                                            strict=True):
                for r_ in rets:
                    if r_.detected and (r_.target_id not in best
                                        or r_.sinr > best[r_.target_id][0]):
                        best[r_.target_id] = (r_.sinr, r_, look, len(dwells))
                for _ in range(int(n_fa)):
                    det, mz = self._false_alarm(action, look, window, len(dwells), t, state, rng)
                    dets.append(det)
                    meas.append(mz)
                if m.kind == "track":
                    val = max((_db(r_.sinr) for r_ in rets), default=cfg.sinr_floor_db)
                    per_track[track_id] = max(per_track.get(track_id, -np.inf), val)
                dwells.append(DwellLog(
                    frame=f, look_rad=look, n_pulses=m.n_pulses, track_id=track_id,
                    target_ids=tuple(r_.target_id for r_ in rets),
                    snr_db=tuple(_db(r_.snr) for r_ in rets),
                    sinr_opt_db=tuple(_db(r_.sinr_opt) for r_ in rets),
                    sinr_db=tuple(_db(r_.sinr) for r_ in rets),
                    detected=tuple(r_.detected for r_ in rets), n_false_alarms=n_fa))
            for tid in sorted(best):
                sinr, r_, look, d_idx = best[tid]
                det, mz = self._measure(geom, r_, sinr, action, look, d_idx, t,
                                        state, rng)
                dets.append(det)
                meas.append(mz)
            track_sinrs.extend(per_track[k] for k in sorted(per_track))
            visited = None if m.kind == "scan" else sorted(per_track)
            if cfg.track_maintenance == "background":
                meas = []                         # the action's measurements are not used
            if cfg.background_mode is not None:
                bg_dets, bg_meas = self._background(state, geom, f, t, dwells, rng)
                dets.extend(bg_dets)
                meas.extend(bg_meas)
                visited = None                    # the raster covers every track
            tracks = self.tracker.step(meas, t, visited=visited)
            scene.advance(frame_dt, scene_rng)
        if m.kind == "scan":
            vals = [d.sinr_db for d in dets if d.target_id >= 0 and not d.background]
        else:
            vals = track_sinrs
        if vals and cfg.state_task == "random":
            vals = [vals[int(rng.integers(len(vals)))]]
        sinr_db = float(np.mean(vals)) if vals else cfg.sinr_floor_db
        n_p = n_dwells * m.n_pulses
        time_used = n_dwells * m.dwell_s
        energy = n_p * m.peak_power_w * radar.pulse_width_s
        t_ref = n_frames * m.revisit_s
        e_max = self._p_max * radar.pulse_width_s * radar.prf_hz * t_ref
        cost_u = cfg.weight_time * time_used / t_ref + cfg.weight_energy * energy / e_max
        return EpochResult(t_s=t0, action=action, sinr_db=sinr_db, time_used_s=time_used,
                           energy_j=energy, resource_cost=cost_u, dwells=tuple(dwells),
                           detections=tuple(dets), tracks=tracks, n_true_targets=n_true,
                           platform_position_m=plat0)

    def _background(self, state, geom: TargetGeometry, f: int, t: float,
                    dwells: list[DwellLog], rng: np.random.Generator):
        """The background search raster of every epoch (module doc): the scan mode
        ``background_mode`` once over its beam grid; its detections feed the tracker only."""
        phys, b = self.physics, self.config.background_mode
        mb = phys.modes[b]
        looks = [float(lk) for lk in phys.beam_grid(b)]
        rets_all, fa_all = phys.frame(state, geom, mode=b, looks_rad=looks,
                                      windows_m=[None] * len(looks),
                                      fidelity=self.config.fidelity, rng=rng)
        best: dict[int, tuple[float, TargetReturn, float, int]] = {}
        dets, meas = [], []
        for look, rets, n_fa in zip(looks, rets_all, fa_all, strict=True):
            for r_ in rets:
                if r_.detected and (r_.target_id not in best or r_.sinr > best[r_.target_id][0]):
                    best[r_.target_id] = (r_.sinr, r_, look, len(dwells))
            for _ in range(int(n_fa)):
                det, mz = self._false_alarm(b, look, None, len(dwells), t, state, rng)
                dets.append(dataclasses.replace(det, background=True))
                meas.append(mz)
            dwells.append(DwellLog(
                frame=f, look_rad=look, n_pulses=mb.n_pulses, track_id=-1,
                target_ids=tuple(r_.target_id for r_ in rets),
                snr_db=tuple(_db(r_.snr) for r_ in rets),
                sinr_opt_db=tuple(_db(r_.sinr_opt) for r_ in rets),
                sinr_db=tuple(_db(r_.sinr) for r_ in rets),
                detected=tuple(r_.detected for r_ in rets), n_false_alarms=int(n_fa),
                background=True))
        for tid in sorted(best):
            sinr, r_, look, d_idx = best[tid]
            det, mz = self._measure(geom, r_, sinr, b, look, d_idx, t, state, rng)
            dets.append(dataclasses.replace(det, background=True))
            meas.append(mz)
        return dets, meas

    def _sensor(self, state) -> tuple[tuple[float, float], tuple[float, float]]:
        p, v = state.platform_pos_m, state.platform_vel_mps
        return (float(p[0]), float(p[1])), (float(v[0]), float(v[1]))

    def _measure(self, geom: TargetGeometry, ret: TargetReturn, sinr: float, mode: int,
                 look: float, d_idx: int, t: float, state, rng: np.random.Generator):
        """Measurement of a detected target. Its accuracy follows the SNR of this CPI's echo
        (rho g), never below the detection threshold's -ln(Pfa) - 1: a crossing is measured
        at least that well (the radar estimates accuracy from the measured SNR)."""
        radar = self.physics.radar
        k, target_id = ret.index, ret.target_id
        acc = max(ret.sinr_cpi, -math.log(radar.pfa) - 1.0)
        bw = self.physics.beamwidth_rad(mode, look)
        cpi = self.physics.modes[mode].n_pulses / radar.prf_hz
        s_r = tracking.range_sigma_m(bandwidth_hz=radar.bandwidth_hz, sinr_linear=acc)
        s_a = tracking.azimuth_sigma_rad(beamwidth_rad=bw, sinr_linear=acc)
        s_v = tracking.range_rate_sigma_mps(wavelength_m=radar.wavelength_m, cpi_s=cpi,
                                            sinr_linear=acc)
        # the tracker is 2-D: the measured range is the ground range (the altitude is known
        # to the radar from its elevation beam; DESIGN §4 tracks in the plane)
        ground = math.sqrt(max(geom.range_m[k] ** 2
                               - (state.target_pos_m[k, 2] - state.platform_pos_m[2]) ** 2, 1.0))
        r_m = ground + s_r * rng.standard_normal()
        az = float(geom.global_azimuth_rad[k]) + s_a * rng.standard_normal()
        # ground-plane range-rate (targets and platform fly level): d|r_g|/dt = rdot R / r_g
        rdot = float(geom.range_rate_mps[k] * geom.range_m[k] / ground) \
            + s_v * rng.standard_normal()
        pos, vel = self._sensor(state)
        mz = tracking.measurement_from_detection(
            range_m=max(r_m, 1.0), azimuth_rad=az, time_s=t, sinr_linear=acc,
            bandwidth_hz=radar.bandwidth_hz, beamwidth_rad=bw, wavelength_m=radar.wavelength_m,
            cpi_s=cpi, range_rate_mps=rdot, sensor_position_m=pos, sensor_velocity_mps=vel)
        return Detection(d_idx, target_id, r_m, az, rdot, _db(sinr)), mz

    def _false_alarm(self, mode: int, look: float, window, d_idx: int, t: float, state,
                     rng: np.random.Generator):
        """A noise crossing: uniform range in the processed window, uniform angle in the
        transmit main lobe, output SNR -ln(Pfa) + Exp(1) - 1 (exponential tail)."""
        radar = self.physics.radar
        lo, hi = window if window is not None else self._fa_range
        r_m = rng.uniform(lo, hi)
        d = radar.spacing_wavelengths
        n_tx = self.physics.modes[mode].tx_elements
        u = d * math.sin(look) + rng.uniform(-1.0, 1.0) / n_tx
        az_arr = math.asin(max(-1.0, min(1.0, u / d)))
        az = math.pi / 2 - az_arr                                     # array -> global frame
        sinr = max(-math.log(radar.pfa) + rng.exponential() - 1.0, 1.0)
        bw = self.physics.beamwidth_rad(mode, look)
        cpi = self.physics.modes[mode].n_pulses / radar.prf_hz
        rdot = rng.uniform(-0.25, 0.25) * radar.wavelength_m * radar.prf_hz
        pos, vel = self._sensor(state)
        mz = tracking.measurement_from_detection(
            range_m=r_m, azimuth_rad=az, time_s=t, sinr_linear=sinr,
            bandwidth_hz=radar.bandwidth_hz, beamwidth_rad=bw, wavelength_m=radar.wavelength_m,
            cpi_s=cpi, range_rate_mps=rdot, sensor_position_m=pos, sensor_velocity_mps=vel)
        return Detection(d_idx, -1, r_m, az, rdot, _db(sinr)), mz
