r"""Tracks against truth in the ground plane: the one scoring step of ``mfrsim run`` and
``mfrsim replay`` (docs/replay.md, "Truth scoring").

:class:`GroundHistory` holds, per epoch, the true scene at the epoch's last track update
(:class:`sim.engine.Truth`, logged as ``/truth/targets``) and the track table of that
update (``/tracking/tracks``), in the tracker's frame: the ground plane (x, y) of the
global frame, in m. It is built from a run's in-memory records (:meth:`from_records`) or
from a log (:meth:`from_messages`); both give the same arrays (JSON round-trips floats
exactly), so the run and its replay score the same numbers.

:func:`score_tracks` compares, every epoch, the positions of the confirmed tracks with the
true targets' positions: OSPA (``tracking.ospa``, Schuhmacher et al. 2008, eq. 3) and GOSPA
with alpha = 2 (``tracking.gospa``; Rahmathullah et al. 2017, eq. 1) with its localisation,
missed and false parts (``tracking.gospa_decomposition``, ibid. Prop. 1), at cut-off c and
order p; over the run, completeness and the false-track rate (``tracking.track_quality``)
and track breaks (``tracking.track_breaks``), both with the threshold c (a pair closer
than c is GOSPA's assignment). Every true target counts, also one outside the radar's scan
sector or beyond its range (it is missed): the score is of the radar, not of the tracker
alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

import tracking

#: default cut-off c of OSPA/GOSPA (m): a confirmed track farther than this from every
#: true target counts as false, a target farther from every track as missed
OSPA_CUTOFF_M = 2000.0
#: default order p of OSPA/GOSPA
OSPA_ORDER = 2.0


@dataclass(frozen=True, eq=False)
class GroundHistory:
    """Truth and tracks per epoch in the ground plane (m), epochs in order.

    epoch, t_s, phase : (E,) the epochs with both a truth and a track table; platform_xy
        (E, 2) the platform at the truth's time.
    truth_row (N,) index into the epochs; truth_id (N,) target id (a reborn target gets a
        new one); truth_xy (N, 2); truth_velocity (N, 2) m/s.
    trk_row (M,) index into the epochs; trk_id (M,); trk_xy (M, 2); trk_cov (M, 2, 2) the
        position covariance (m^2); trk_confirmed (M,) bool.
    cov_full : False when the log held only the covariance's diagonal (older logs), whose
        ellipses then ignore the x-y correlation.
    """

    epoch: np.ndarray
    t_s: np.ndarray
    phase: np.ndarray
    platform_xy: np.ndarray
    truth_row: np.ndarray
    truth_id: np.ndarray
    truth_xy: np.ndarray
    truth_velocity: np.ndarray
    trk_row: np.ndarray
    trk_id: np.ndarray
    trk_xy: np.ndarray
    trk_cov: np.ndarray
    trk_confirmed: np.ndarray
    cov_full: bool = True

    @property
    def n_epochs(self) -> int:
        return int(self.epoch.size)

    def truth_at(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids (n,), positions (n, 2)) of the true targets at epoch row ``e``."""
        s = self.truth_row == e
        return self.truth_id[s], self.truth_xy[s]

    def confirmed_at(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids (m,), positions (m, 2)) of the confirmed tracks at epoch row ``e``."""
        s = (self.trk_row == e) & self.trk_confirmed
        return self.trk_id[s], self.trk_xy[s]

    @classmethod
    def from_records(cls, records) -> GroundHistory:
        """From ``mfrsim run``'s :class:`sim.engine.EpochRecord` list (epochs whose result
        carries no truth are left out)."""
        rows = [r for r in records if r.result.truth is not None]
        b = _Builder()
        for r in rows:
            tr = r.result.truth
            b.epoch(r.k, tr.t_s, r.phase, tr.platform_position_m[:2])
            for i in range(tr.target_id.size):
                b.truth(int(tr.target_id[i]), tr.position_m[i, :2], tr.velocity_mps[i, :2])
            for t in r.result.tracks:
                b.track(t.track_id, t.position_m, t.position_cov, t.status == "confirmed")
        return b.build(True)

    @classmethod
    def from_messages(
        cls, truth: list[dict[str, Any]], tracks: list[dict[str, Any]], phases: dict[int, str]
    ) -> GroundHistory:
        """From the ``/truth/targets`` and ``/tracking/tracks`` messages of a log (epochs
        with both), ``phases`` mapping an epoch to its phase (from ``/control/epoch``)."""
        by_epoch = {int(m["epoch"]): m for m in tracks}
        b = _Builder()
        full = True
        for m in sorted(truth, key=lambda m: int(m["epoch"])):
            k = int(m["epoch"])
            trk = by_epoch.get(k)
            if trk is None:
                continue
            b.epoch(k, float(m["t_s"]), phases.get(k, "?"), m["platform"]["position_m"][:2])
            for t in m["targets"]:
                b.truth(int(t["id"]), t["position_m"][:2], t["velocity_mps"][:2])
            for t in trk["tracks"]:
                s = t["state"]
                half = len(s) // 2  # CV [x, vx, y, vy]; NCA [x, vx, ax, y, vy, ay]
                cov = t.get("position_covariance_m2")
                if cov is None:
                    full = False
                    d = t.get("covariance_diag") or [math.nan] * len(s)
                    cov = [[d[0], 0.0], [0.0, d[half]]]
                b.track(int(t["id"]), (s[0], s[half]), cov, t["status"] == "confirmed")
        return b.build(full)


class _Builder:
    def __init__(self) -> None:
        self.e: list[tuple[int, float, str, Any]] = []
        self.tr: list[tuple[int, int, Any, Any]] = []
        self.tk: list[tuple[int, int, Any, Any, bool]] = []

    def epoch(self, k: int, t: float, phase: str, xy) -> None:
        self.e.append((int(k), float(t), str(phase), xy))

    def truth(self, tid: int, xy, v) -> None:
        self.tr.append((len(self.e) - 1, tid, xy, v))

    def track(self, tid: int, xy, cov, confirmed: bool) -> None:
        self.tk.append((len(self.e) - 1, int(tid), xy, cov, bool(confirmed)))

    def build(self, full: bool) -> GroundHistory:
        def col(rows, i, dtype, shape=()):
            if not rows:
                return np.zeros((0, *shape), dtype=dtype)
            return np.array([r[i] for r in rows], dtype=dtype).reshape(-1, *shape)

        return GroundHistory(
            epoch=col(self.e, 0, np.int64),
            t_s=col(self.e, 1, float),
            phase=np.array([r[2] for r in self.e], dtype=object),
            platform_xy=col(self.e, 3, float, (2,)),
            truth_row=col(self.tr, 0, np.int64),
            truth_id=col(self.tr, 1, np.int64),
            truth_xy=col(self.tr, 2, float, (2,)),
            truth_velocity=col(self.tr, 3, float, (2,)),
            trk_row=col(self.tk, 0, np.int64),
            trk_id=col(self.tk, 1, np.int64),
            trk_xy=col(self.tk, 2, float, (2,)),
            trk_cov=col(self.tk, 3, float, (2, 2)),
            trk_confirmed=col(self.tk, 4, bool),
            cov_full=full,
        )


@dataclass(frozen=True, eq=False)
class TruthScoring:
    """Per-epoch OSPA/GOSPA of the confirmed tracks against truth (:func:`score_tracks`).

    All (E,): ospa_m, gospa_m (m); localisation, missed, false: GOSPA^p's parts (m^p,
    alpha = 2: localisation = sum of d^p over the assigned pairs closer than c, missed =
    c^p/2 per missed target, false = c^p/2 per false track); n_truth, n_tracks, n_missed,
    n_false (counts). quality : tracking.TrackQuality; breaks : number of track breaks.
    """

    cutoff_m: float
    order: float
    epoch: np.ndarray
    t_s: np.ndarray
    phase: np.ndarray
    ospa_m: np.ndarray
    gospa_m: np.ndarray
    localisation: np.ndarray
    missed: np.ndarray
    false: np.ndarray
    n_truth: np.ndarray
    n_tracks: np.ndarray
    n_missed: np.ndarray
    n_false: np.ndarray
    quality: tracking.TrackQuality
    breaks: int

    def stats(self) -> dict[str, Any]:
        """Summary statistics over the epochs (JSON-ready): mean, median and max of OSPA and
        GOSPA, the mean of each GOSPA^p part, the means per phase, completeness, false-track
        rate and breaks."""

        def st(x: np.ndarray) -> dict[str, float | None]:
            if not x.size:
                return {"mean": None, "median": None, "max": None}
            return {"mean": float(np.mean(x)), "median": float(np.median(x)), "max": float(x.max())}

        q = self.quality
        return {
            "n_epochs": int(self.epoch.size),
            "ospa_m": st(self.ospa_m),
            "gospa_m": st(self.gospa_m),
            "mean_localisation": float(np.mean(self.localisation)) if self.epoch.size else None,
            "mean_missed": float(np.mean(self.missed)) if self.epoch.size else None,
            "mean_false": float(np.mean(self.false)) if self.epoch.size else None,
            "ospa_m_mean_per_phase": {
                str(ph): float(np.mean(self.ospa_m[self.phase == ph]))
                for ph in dict.fromkeys(self.phase.tolist())
            },
            "completeness": q.completeness,
            "false_tracks_per_epoch": q.false_track_rate,
            "track_breaks": self.breaks,
        }

    def to_dict(self) -> dict[str, Any]:
        """Settings, the series and :meth:`stats` (JSON-ready with :func:`sim.jsonio.to_json`)."""
        return {
            "available": True,
            "cutoff_m": self.cutoff_m,
            "order": self.order,
            "alpha": 2.0,
            "frame": "ground plane (x, y) of the global frame, as the tracker's state (m)",
            "tracks": "confirmed tracks only",
            "parts_unit": f"m^{self.order:g}",
            "series": {
                "epoch": self.epoch,
                "t_s": self.t_s,
                "ospa_m": self.ospa_m,
                "gospa_m": self.gospa_m,
                "localisation": self.localisation,
                "missed": self.missed,
                "false": self.false,
                "n_truth": self.n_truth,
                "n_tracks": self.n_tracks,
                "n_missed": self.n_missed,
                "n_false": self.n_false,
            },
            "stats": self.stats(),
        }


def check_ospa_settings(cutoff_m: float, order: float) -> None:
    """Raise ValueError naming the bad cut-off or order (c finite > 0, p finite >= 1)."""
    if isinstance(cutoff_m, bool) or not (math.isfinite(cutoff_m) and cutoff_m > 0):
        raise ValueError(f"ospa_cutoff_m {cutoff_m!r} must be a finite number > 0 (m)")
    if isinstance(order, bool) or not (math.isfinite(order) and order >= 1):
        raise ValueError(f"ospa_order {order!r} must be a finite number >= 1")


def score_tracks(
    h: GroundHistory, *, cutoff_m: float = OSPA_CUTOFF_M, order: float = OSPA_ORDER
) -> TruthScoring:
    """OSPA, GOSPA and its parts per epoch of ``h`` (module doc), with the run's track
    quality and breaks at threshold ``cutoff_m``."""
    check_ospa_settings(cutoff_m, order)
    E = h.n_epochs
    out = {k: np.zeros(E) for k in ("ospa", "gospa", "loc", "miss", "false")}
    n = {k: np.zeros(E, dtype=np.int64) for k in ("truth", "tracks", "missed", "false")}
    truths, trks, trk_ids, truth_ids = [], [], [], []
    for e in range(E):
        tid, X = h.truth_at(e)
        kid, Y = h.confirmed_at(e)
        out["ospa"][e] = tracking.ospa(X, Y, cutoff_m, order)
        out["gospa"][e] = tracking.gospa(X, Y, cutoff_m, order)
        g = tracking.gospa_decomposition(X, Y, cutoff_m, order)
        out["loc"][e], out["miss"][e], out["false"][e] = g.localisation, g.missed, g.false
        n["truth"][e], n["tracks"][e] = len(X), len(Y)
        n["missed"][e], n["false"][e] = g.n_missed, g.n_false
        truths.append(X)
        trks.append(Y)
        trk_ids.append(kid)
        truth_ids.append(tid)
    return TruthScoring(
        cutoff_m=float(cutoff_m),
        order=float(order),
        epoch=h.epoch,
        t_s=h.t_s,
        phase=h.phase,
        ospa_m=out["ospa"],
        gospa_m=out["gospa"],
        localisation=out["loc"],
        missed=out["miss"],
        false=out["false"],
        n_truth=n["truth"],
        n_tracks=n["tracks"],
        n_missed=n["missed"],
        n_false=n["false"],
        quality=tracking.track_quality(truths, trks, threshold_m=cutoff_m),
        breaks=tracking.track_breaks(
            truths, trks, trk_ids, threshold_m=cutoff_m, truth_ids=truth_ids
        ),
    )
