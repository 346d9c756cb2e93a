r"""The intercept receiver on the engine's epochs: where it is in each frame, what each dwell
sends towards it (:mod:`physical.intercept`), and the features of an epoch's intercepted
pulse train (docs/intercept.md).

Geometry. ``host = "fixed"``: at ``position_m`` = (x, y, z) in the frame that paces the
platform (along-track x relative to the platform, cross-track y, altitude z), like the
stand-off jammers; ``host = "target"``: at the target of slot ``host_target`` (a reborn
target in that slot carries it on; while the slot is empty nothing is received). Seen from
the array the receiver has range R, array azimuth phi and spatial frequency
vartheta = (d/lambda) x / R (:func:`sim.engine.targets.target_geometry`'s convention), and
a dwell looking at phi_L has vartheta_L = :func:`physical.look_spatial_frequency` at R (the
convention by which the engine decides that a target is illuminated).

Timing. A frame starts at its scene time; its dwells (the action's, then the background
raster's, in the order the engine ran them) follow each other, each ``dwell_s`` long;
pulse m of a dwell is sent at start + m / f_r.

Features of an epoch (from the descriptor words only; the receiver groups pulses into dwells
by their TOA gaps, which this model takes as given: the radar is the only emitter):
``FEATURES`` below. An epoch with no detected pulse is "not intercepted".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import physical

#: the features of an epoch's intercepted pulse train, in order (units in the names)
FEATURES = (
    "n_dwells",  # dwells with at least one detected pulse
    "pulses_per_dwell",  # mean detected pulses per intercepted dwell
    "pri_us",  # median measured PRI
    "amplitude_mean_dbm",  # mean pulse amplitude
    "amplitude_max_dbm",  # largest pulse amplitude
    "amplitude_spread_db",  # std of the intercepted dwells' mean amplitudes (scan pattern)
    "span_ms",  # first to last detected TOA (revisit pattern)
    "gap_ms",  # mean time between successive intercepted dwells
    "aoa_spread_deg",  # std of the pulses' measured AOA (its noise falls with the SNR)
)


@dataclass(frozen=True)
class EpochIntercepts:
    """What the receiver got from one epoch's dwells (D dwells).

    mode (D,) int, the mode of each dwell; emitted (D,) and received (D,) pulses; range_m
    (D,) receiver range (NaN when there is no host); gain_db (D,) transmit gain towards it;
    snr_db (D,) true per-pulse SNR; amplitude_dbm, pri_us, aoa_deg (D,) means of the
    received pulses' measured words (NaN for a dwell with none); features (F,) the
    epoch's features (NaN when nothing was received); view : the host's own range class.
    """

    mode: np.ndarray
    emitted: np.ndarray
    received: np.ndarray
    range_m: np.ndarray
    gain_db: np.ndarray
    snr_db: np.ndarray
    amplitude_dbm: np.ndarray
    pri_us: np.ndarray
    aoa_deg: np.ndarray
    features: np.ndarray
    range_class: int

    @property
    def intercepted(self) -> bool:
        return bool(self.received.sum() > 0)


def receiver_position(section, state) -> np.ndarray | None:
    """(3,) receiver position in a frame (module doc), None when the host slot is empty."""
    if section.host == "fixed":
        x, y, z = section.position_m
        return np.array([state.platform_pos_m[0] + x, y, z], dtype=float)
    hit = np.flatnonzero(state.target_slot == section.host_target)
    return None if hit.size == 0 else np.asarray(state.target_pos_m[hit[0]], dtype=float)


def range_class(section, range_m: float) -> int:
    """Index of ``range_m`` among the ``range_classes_km`` edges (0..len(edges));
    len(edges) + 1 for no host."""
    edges = np.asarray(section.range_classes_km, dtype=float) * 1e3
    if not math.isfinite(range_m):
        return int(edges.size + 1)
    return int(np.searchsorted(edges, range_m, side="right"))


class Interceptor:
    """The receiver of a scenario on an engine's physics; one verb: :meth:`epoch`."""

    def __init__(self, section, physics, background_mode: int | None) -> None:
        self.section, self.physics = section, physics
        self.config = section.to_config()
        self.background_mode = background_mode
        wf = physics.radar.scene.waveform
        self.pri_s, self.tau_s = 1.0 / wf.prf_hz, wf.pulse_width_s
        self.carrier_hz = wf.carrier_hz
        self.n_range_classes = len(section.range_classes_km) + 2

    def epoch(self, rec, rng: np.random.Generator) -> EpochIntercepts:
        """The receiver's view of the epoch of record ``rec`` (an EpochRecord)."""
        res, phys = rec.result, self.physics
        dwells = res.dwells
        D = len(dwells)
        mode = np.array(
            [self.background_mode if d.background else rec.action for d in dwells], dtype=int
        )
        emitted = np.array([d.n_pulses for d in dwells], dtype=np.int64)
        start = np.zeros(D)
        rng_m = np.full(D, np.nan)
        az = np.zeros(D)
        u = np.zeros(D)
        frame_end: dict[int, float] = {}
        d_ratio = phys.radar.spacing_wavelengths
        for k, d in enumerate(dwells):
            st = res.scene_states[d.frame]
            t = frame_end.get(d.frame, float(st.t_s))
            start[k] = t
            frame_end[d.frame] = t + phys.modes[mode[k]].dwell_s
            pos = receiver_position(self.section, st)
            if pos is None:
                continue
            rel = pos - st.platform_pos_m
            rng_m[k] = float(np.linalg.norm(rel))
            az[k] = math.atan2(rel[0], rel[1])
            u[k] = d_ratio * rel[0] / rng_m[k]
        looks = np.array([d.look_rad for d in dwells])
        gain = np.zeros(D)
        power = np.zeros(D)
        present = np.isfinite(rng_m)
        for m in np.unique(mode):
            sel = (mode == m) & present
            if not sel.any():
                continue
            scene = phys.scenes[int(m)]
            look_u = physical.look_spatial_frequency(scene, rng_m[sel], np.degrees(looks[sel]))
            gain[sel] = physical.transmit_gain(scene, az[sel], u[sel], look_u)
            power[sel] = physical.intercepted_power_w(scene, self.config, rng_m[sel], gain[sel])
        pdw = physical.intercept_pulses(
            self.config,
            power_w=power,
            n_pulses=np.where(present, emitted, 0),
            start_s=start,
            pri_s=self.pri_s,
            pulse_width_s=self.tau_s,
            carrier_hz=self.carrier_hz,
            aoa_rad=az,
            range_m=np.where(present, rng_m, 0.0),
            rng=rng,
        )
        received = pdw.received_per_dwell(D)
        noise = physical.receiver_noise_w(self.config)
        with np.errstate(divide="ignore"):
            gain_db = 10 * np.log10(gain)
            snr_db = 10 * np.log10(power / noise)
        st0 = res.scene_states[0]
        p0 = receiver_position(self.section, st0)  # the host's range, with or without dwells
        r0 = math.nan if p0 is None else float(np.linalg.norm(p0 - st0.platform_pos_m))
        return EpochIntercepts(
            mode=mode,
            emitted=emitted,
            received=received,
            range_m=rng_m,
            gain_db=gain_db,
            snr_db=snr_db,
            amplitude_dbm=_dwell_mean(pdw, pdw.amplitude_dbm, D),
            pri_us=_dwell_mean(pdw, pdw.pri_s * 1e6, D),
            aoa_deg=np.degrees(_dwell_mean(pdw, pdw.aoa_rad, D)),
            features=epoch_features(pdw, D),
            range_class=range_class(self.section, r0),
        )


def _dwell_mean(pdw: physical.PulseDescriptors, values: np.ndarray, D: int) -> np.ndarray:
    """(D,) mean of ``values`` over each dwell's detected pulses where finite; NaN if none."""
    ok = pdw.detected & np.isfinite(values)
    s = np.bincount(pdw.dwell[ok], weights=values[ok], minlength=D)
    n = np.bincount(pdw.dwell[ok], minlength=D)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def epoch_features(pdw: physical.PulseDescriptors, D: int) -> np.ndarray:
    """(F,) the :data:`FEATURES` of the detected pulses of D dwells; all NaN if none."""
    det = pdw.detected
    if not det.any():
        return np.full(len(FEATURES), np.nan)
    n_rx = pdw.received_per_dwell(D)
    hit = n_rx > 0
    amp = _dwell_mean(pdw, pdw.amplitude_dbm, D)[hit]
    toa = pdw.toa_s[det]
    first = np.full(D, np.inf)
    np.minimum.at(first, pdw.dwell[det], pdw.toa_s[det])
    first = first[hit]
    pri = pdw.pri_s[det & np.isfinite(pdw.pri_s)]
    return np.array(
        [
            float(hit.sum()),
            float(n_rx[hit].mean()),
            float(np.median(pri)) * 1e6 if pri.size else 0.0,
            float(pdw.amplitude_dbm[det].mean()),
            float(pdw.amplitude_dbm[det].max()),
            float(amp.std()),
            float(toa.max() - toa.min()) * 1e3,
            float(np.diff(np.sort(first)).mean()) * 1e3 if first.size > 1 else 0.0,
            float(np.degrees(pdw.aoa_rad[det].std())),
        ]
    )
