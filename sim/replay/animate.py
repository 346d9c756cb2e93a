"""An animated view of a run from its log (``mfrsim replay LOG --animate``): ``run.gif``
(Pillow, which matplotlib installs) or ``run.mp4`` when matplotlib finds ffmpeg.

Each frame is one epoch in the ground plane (km, equal aspect, the global frame of the
tracker): the platform and its path, the true targets (/truth/targets) with their
velocity and a short trail, the epoch's beams (/physical/dwells: a wedge of the transmit
beam's half-power width, ``physical.beamwidth_rad`` through the engine's
:class:`~sim.engine.dwell.DwellPhysics`, coloured by mode; rays when the scenario metadata
is missing), the confirmed tracks with their 1-sigma position ellipse and trail, the
tentative tracks dotted, and a time stamp. It stays cheap: at most ``max_frames`` frames
(default :data:`MAX_FRAMES`), every ``stride``-th epoch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse, Patch, Wedge

from sim.analysis.truth import GroundHistory
from sim.log.reader import RunLog
from sim.plotting import DPI, MIN_FONT_PT, subplots
from sim.replay.replay import ReplayResult

#: default largest number of frames of an animation
MAX_FRAMES = 100
#: frames per second of the file
FPS = 6
#: epochs of trail behind each target and track
TRAIL_EPOCHS = 8
#: the velocity line of a true target shows where it will be in this many seconds
VELOCITY_LEAD_S = 30.0


def movie_format() -> str:
    """ "mp4" when matplotlib's ffmpeg writer is available, else "gif"."""
    return "mp4" if animation.FFMpegWriter.isAvailable() else "gif"


def frame_rows(n_epochs: int, *, stride: int | None = None, max_frames: int = MAX_FRAMES):
    """The epoch rows shown: every ``stride``-th (default 1), thinned further so that no
    more than ``max_frames`` remain; the last epoch always ends the film."""
    if stride is not None and (isinstance(stride, bool) or int(stride) != stride or stride < 1):
        raise ValueError(f"animate: stride {stride!r} must be an int >= 1")
    if isinstance(max_frames, bool) or int(max_frames) != max_frames or max_frames < 1:
        raise ValueError(f"animate: max_frames {max_frames!r} must be an int >= 1")
    if n_epochs == 0:
        return np.zeros(0, dtype=int)
    step = max(int(stride or 1), math.ceil(n_epochs / max_frames))
    rows = np.arange(n_epochs - 1, -1, -step)[::-1]
    return rows[-max_frames:]


def animation_history(log: RunLog, result: ReplayResult) -> GroundHistory:
    """The replay's ground history, or (no truth in the log) one from the tracks and the
    platform positions of /control/epoch, with no true target."""
    if result.ground is not None:
        return result.ground
    phases, stand_in = {}, []
    for r in log.records("/control/epoch"):
        phases[int(r["epoch"])] = r["phase"]
        pos = r.get("platform_position_m") or [math.nan, math.nan, 0.0]
        stand_in.append({"epoch": r["epoch"], "t_s": r["t_s"], "platform": {"position_m": pos},
                         "targets": []})  # fmt: skip
    return GroundHistory.from_messages(stand_in, log.records("/tracking/tracks"), phases)


def _beams(log: RunLog, result: ReplayResult, labels: tuple[str, ...]):
    """{epoch: [(mode index, look rad, half width rad or 0)]} of the logged dwells."""
    scn = result_scenario(log)
    width = None
    if scn is not None:
        from sim.engine.dwell import DwellPhysics
        from sim.engine.engine import radar_from_scenario

        radar, modes = radar_from_scenario(scn)
        phys = DwellPhysics(radar, modes, scn.environment)
        width = phys.beamwidth_rad
    bg = None if scn is None else scn.run.background_search
    out: dict[int, list[tuple[int, float, float]]] = {}
    for r in log.records("/physical/dwells"):
        seen = set()
        for d in r.get("dwells", []):
            name = bg if d.get("background") and bg in labels else r.get("mode")
            u = labels.index(name) if name in labels else 0
            look = math.radians(float(d["look_deg"]))
            if (u, round(look, 6)) in seen:
                continue
            seen.add((u, round(look, 6)))
            half = 0.0 if width is None else 0.5 * float(width(u, look))
            out.setdefault(int(r["epoch"]), []).append((u, look, half))
    return out


def result_scenario(log: RunLog):
    try:
        return log.scenario() if log.scenario_toml is not None else None
    except Exception:  # noqa: BLE001 - as replay: a scenario that does not parse is missing
        return None


def animate_replay(
    log: RunLog,
    result: ReplayResult,
    out_dir: str | Path,
    *,
    stride: int | None = None,
    max_frames: int = MAX_FRAMES,
    fps: int = FPS,
    tick: Callable[[], None] | None = None,
    fmt: str | None = None,
) -> Path:
    """Write ``out_dir/run.gif`` (or ``run.mp4``, ``fmt`` default :func:`movie_format`) and
    return its path; ``tick()`` after every frame (a progress bar)."""
    h = animation_history(log, result)
    rows = frame_rows(h.n_epochs, stride=stride, max_frames=max_frames)
    if rows.size == 0:
        raise ValueError("animate: the log holds no epoch with a track table to show")
    labels = tuple(result.action_labels)
    beams = _beams(log, result, labels)
    fmt = fmt or movie_format()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"run.{fmt}"
    writer = animation.FFMpegWriter(fps=fps) if fmt == "mp4" else animation.PillowWriter(fps=fps)
    modes = {int(r["epoch"]): r.get("mode", "?") for r in log.records("/physical/dwells")}
    film = _Film(
        h, beams, modes, labels, result.span.describe(), has_truth=result.ground is not None
    )
    with writer.saving(film.fig, str(path), dpi=DPI):
        for e in rows:
            film.draw(int(e))
            writer.grab_frame()
            if tick is not None:
                tick()
    return path


def _extent(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(lower-left, upper-right) in km of the finite points of ``parts`` ((n, 2) m each)."""
    pts = np.concatenate([p for p in parts if len(p)] or [np.zeros((1, 2))]) / 1e3
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    return pts.min(axis=0), pts.max(axis=0)


class _Film:
    """One figure, redrawn per frame (fixed limits, so the view does not jump)."""

    def __init__(self, h: GroundHistory, beams, modes, labels, footer: str, *, has_truth: bool):
        self.h, self.beams, self.labels, self.has_truth = h, beams, labels, has_truth
        self.modes = modes
        conf = h.trk_confirmed
        glob = _extent([h.platform_xy, h.truth_xy, h.trk_xy[conf]])
        rel = _extent(
            [
                np.zeros((1, 2)),
                h.truth_xy - h.platform_xy[h.truth_row],
                h.trk_xy[conf] - h.platform_xy[h.trk_row[conf]],
            ]
        )
        # a fixed view, unless a window that moves with the platform is smaller (a scene
        # that flies with the platform: the fixed view would span the whole flight)
        area = lambda e: (e[1][0] - e[0][0]) * (e[1][1] - e[0][1])  # noqa: E731
        self.follow = bool(np.all(np.isfinite(h.platform_xy))) and area(rel) < 0.5 * area(glob)
        lo, hi = rel if self.follow else glob
        pad = 0.05 * max(hi - lo) + 1.0
        self.box = (lo - pad, hi + pad)
        w, ht = hi - lo + 2 * pad
        self.fig, self.ax = subplots(figsize=(10.0, float(np.clip(6.2 * ht / w + 1.2, 4.0, 9.0))))
        self.reach_km = float(np.hypot(w, ht))
        self.footer = footer
        self.dynamic: list = []
        ax = self.ax
        self._limits(np.zeros(2))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(
            "x (km, ground plane, global frame"
            + ("; the view follows the platform)" if self.follow else ")")
        )
        ax.set_ylabel("y (km)")
        handles = [Patch(color=f"C{u}", alpha=0.35, label=f"beam: {lab}")
                   for u, lab in enumerate(labels)]  # fmt: skip
        handles += [
            Line2D([], [], color="firebrick", marker="^", lw=1.5, label="platform and path"),
            Line2D([], [], color="C2", marker="o", ls="", ms=4,
                   label="true targets (line: 30 s of velocity)" if has_truth
                   else "true targets: not in this log"),
            Line2D([], [], color="k", marker="+", lw=0.8,
                   label="confirmed tracks, 1-σ position ellipse, trail"),
            Line2D([], [], color="0.5", ls=":", lw=0.8, label="tentative tracks (1-σ)"),
        ]  # fmt: skip
        ax.legend(handles=handles, fontsize=MIN_FONT_PT, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # fmt: skip
        self.fig.text(0.005, 0.005, footer, fontsize=MIN_FONT_PT, ha="left", va="bottom")
        # fixed margins: the title changes every frame, the legend sits right of the axes
        self.fig.subplots_adjust(left=0.08, right=0.70, top=0.93, bottom=0.11)

    def _limits(self, p_km: np.ndarray) -> None:
        """The view: fixed, or the moving window around the platform at ``p_km``."""
        lo, hi = self.box
        off = p_km if self.follow else np.zeros(2)
        self.ax.set_xlim(off[0] + lo[0], off[0] + hi[0])
        self.ax.set_ylim(off[1] + lo[1], off[1] + hi[1])

    def _trail(self, ids, rows, xy, e, sel):
        segs = []
        for i in np.unique(ids[sel]):
            s = sel & (ids == i) & (rows > e - TRAIL_EPOCHS) & (rows <= e)
            if s.sum() >= 2:
                segs.append(xy[s] / 1e3)
        return segs

    def draw(self, e: int) -> None:
        h, ax = self.h, self.ax
        for a in self.dynamic:
            a.remove()
        self.dynamic = []
        add = self.dynamic.append
        p = h.platform_xy[e] / 1e3
        if self.follow:
            self._limits(p)
        wedges, colours = [], []
        for u, look, half in self.beams.get(int(h.epoch[e]), []):
            az = 90.0 - math.degrees(look)  # array azimuth from +y (to +x) -> CCW from +x
            w = max(math.degrees(half), 0.15)
            wedges.append(Wedge(tuple(p), self.reach_km, az - w, az + w))
            colours.append(f"C{u}")
        if wedges:
            add(ax.add_collection(PatchCollection(wedges, facecolors=colours, alpha=0.12,
                                                  edgecolors="none")))  # fmt: skip
        path = h.platform_xy[: e + 1] / 1e3
        add(ax.plot(path[:, 0], path[:, 1], "-", color="firebrick", lw=1.5)[0])
        add(ax.plot([p[0]], [p[1]], "^", color="firebrick", ms=9)[0])
        s = h.truth_row == e
        if s.any():
            xy, v = h.truth_xy[s] / 1e3, h.truth_velocity[s] / 1e3 * VELOCITY_LEAD_S
            add(ax.plot(xy[:, 0], xy[:, 1], "o", color="C2", ms=4)[0])
            add(ax.add_collection(LineCollection(np.stack([xy, xy + v], axis=1),
                                                 colors="C2", lw=1.0)))  # fmt: skip
            trail = self._trail(h.truth_id, h.truth_row, h.truth_xy, e, h.truth_row >= 0)
            add(ax.add_collection(LineCollection(trail, colors="C2", lw=0.8, alpha=0.5)))
        now = h.trk_row == e
        ells, styles = [], []
        for j in np.flatnonzero(now):
            vals, vecs = np.linalg.eigh(h.trk_cov[j])
            if not np.all(np.isfinite(vals)):
                continue
            ang = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
            wd, ht = 2 * np.sqrt(np.maximum(vals[::-1], 0.0)) / 1e3
            ells.append(Ellipse(tuple(h.trk_xy[j] / 1e3), wd, ht, angle=ang))
            styles.append(bool(h.trk_confirmed[j]))
        if ells:
            conf = [el for el, c in zip(ells, styles, strict=True) if c]
            tent = [el for el, c in zip(ells, styles, strict=True) if not c]
            add(ax.add_collection(PatchCollection(conf, facecolors="none", edgecolors="k",
                                                  lw=1.0)))  # fmt: skip
            add(ax.add_collection(PatchCollection(tent, facecolors="none", edgecolors="0.5",
                                                  lw=0.8, linestyles=":")))  # fmt: skip
        c = now & h.trk_confirmed
        if c.any():
            add(ax.plot(h.trk_xy[c, 0] / 1e3, h.trk_xy[c, 1] / 1e3, "k+", ms=7)[0])
        trail = self._trail(h.trk_id, h.trk_row, h.trk_xy, e, h.trk_confirmed)
        add(ax.add_collection(LineCollection(trail, colors="k", lw=0.8)))
        n_conf = int(c.sum())
        ax.set_title(
            f"t = {h.t_s[e]:7.1f} s   epoch {int(h.epoch[e])} ({h.phase[e]}, "
            f"{self.modes.get(int(h.epoch[e]), '?')})   {int(s.sum())} true targets, "
            f"{n_conf} confirmed tracks",
            fontsize=9,
        )
