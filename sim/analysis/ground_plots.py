"""Figures of the tracks against truth (:mod:`sim.analysis.truth`), the same for ``mfrsim
run`` and ``mfrsim replay`` (each saves them its own way: replay adds the span footer).

- :func:`tracks_over_truth_figure`: the ground plane (km, equal aspect) with the true
  trajectories, the confirmed track histories and the platform's path;
- :func:`truth_scoring_figure`: OSPA and GOSPA over time (m), GOSPA^p split into its
  localisation / missed / false parts, and the counts behind them.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from sim.analysis.truth import GroundHistory, TruthScoring
from sim.plotting import MIN_FONT_PT, subplots


def _breaks(rows: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """``xy`` (n, 2) with a NaN row inserted where ``rows`` skips an epoch (a gap in a
    history is not drawn as a straight line)."""
    if rows.size < 2:
        return xy
    gap = np.flatnonzero(np.diff(rows) > 1) + 1
    return np.insert(xy, gap, np.nan, axis=0)


def tracks_over_truth_figure(h: GroundHistory) -> Figure:
    """True trajectories (one colour per target), confirmed track histories (black,
    broken where the track was not confirmed), the platform's path; axes in km. Left: the
    ground plane of the global frame; right: the same relative to the platform (x - x_p,
    y - y_p at each epoch), where a scene that flies with the platform stays readable."""
    fig, axes = subplots(1, 2, figsize=(13.0, 6.4))
    rel_truth = h.truth_xy - h.platform_xy[h.truth_row] if h.truth_row.size else h.truth_xy
    rel_trk = h.trk_xy - h.platform_xy[h.trk_row] if h.trk_row.size else h.trk_xy
    n_truth, n_trk = 0, 0
    origin = np.zeros((min(h.n_epochs, 1), 2))
    for ax, truth_xy, trk_xy, plat, frame in (
        (axes[0], h.truth_xy, h.trk_xy, h.platform_xy, "ground plane, global frame"),
        (axes[1], rel_truth, rel_trk, origin, "relative to the platform"),
    ):
        n_truth, n_trk = _draw_ground(ax, h, truth_xy, trk_xy, plat)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"x (km, {frame})")
        ax.set_ylabel("y (km)")
    handles = [
        Line2D([], [], color="C0", lw=1.6, marker="o", ms=4,
               label=f"true trajectories ({n_truth} target ids; dot: last position)"),
        Line2D([], [], color="k", lw=0.8, label=f"confirmed track histories ({n_trk} ids)"),
        Line2D([], [], color="firebrick", lw=2.0, marker=">", label="platform path (now)"),
    ]  # fmt: skip
    axes[0].legend(handles=handles, fontsize=MIN_FONT_PT + 1, loc="best")  # one for both
    t0, t1 = (h.t_s[0], h.t_s[-1]) if h.n_epochs else (0.0, 0.0)
    axes[0].set_title(
        f"tracks over truth, t = {t0:.0f}-{t1:.0f} s ({h.n_epochs} epochs)", fontsize=9
    )
    axes[1].set_title("the same in the frame moving with the platform (at the origin)", fontsize=9)
    return fig


def _draw_ground(ax, h: GroundHistory, truth_xy, trk_xy, plat) -> tuple[int, int]:
    n_truth = 0
    for i, tid in enumerate(np.unique(h.truth_id)):
        s = h.truth_id == tid
        xy = _breaks(h.truth_row[s], truth_xy[s]) / 1e3
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=1.6, color=f"C{i % 10}", alpha=0.7)
        ax.plot(xy[-1, 0], xy[-1, 1], "o", ms=4, color=f"C{i % 10}")
        n_truth += 1
    conf = h.trk_confirmed
    n_trk = 0
    for tid in np.unique(h.trk_id[conf]):
        s = conf & (h.trk_id == tid)
        xy = _breaks(h.trk_row[s], trk_xy[s]) / 1e3
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.8, color="k")
        n_trk += 1
    p = plat / 1e3
    ax.plot(p[:, 0], p[:, 1], "-", color="firebrick", lw=2.0)
    if len(p):
        ax.plot(p[-1, 0], p[-1, 1], ">", color="firebrick", ms=8)
    return n_truth, n_trk


def truth_scoring_figure(sc: TruthScoring) -> Figure:
    """OSPA and GOSPA (m) against time with the cut-off c; GOSPA^p's parts stacked
    (km^p); the true targets, confirmed tracks, missed targets and false tracks."""
    fig, axes = subplots(3, 1, figsize=(9.0, 7.6), sharex=True)
    t, p, c = sc.t_s, sc.order, sc.cutoff_m
    ax = axes[0]
    ax.plot(t, sc.ospa_m, "-", lw=1.0, label=f"OSPA (mean {np.mean(sc.ospa_m):.0f} m)")
    ax.plot(t, sc.gospa_m, "-", lw=1.0, label=f"GOSPA, α = 2 (mean {np.mean(sc.gospa_m):.0f} m)")
    ax.axhline(c, color="0.5", ls="--", lw=0.8, label=f"cut-off c = {c:g} m")
    ax.set_ylabel("distance (m)")
    ax.set_title(
        f"confirmed tracks against truth in the ground plane: OSPA / GOSPA over time "
        f"(c = {c:g} m, p = {p:g})",
        fontsize=9,
    )
    ax.legend(fontsize=MIN_FONT_PT, loc="upper right")
    ax = axes[1]
    scale = 1e3**p
    ax.stackplot(
        t,
        sc.localisation / scale,
        sc.missed / scale,
        sc.false / scale,
        labels=("localisation", f"missed (c^p/2 each, mean {np.mean(sc.n_missed):.2f})",
                f"false (c^p/2 each, mean {np.mean(sc.n_false):.2f})"),
        colors=("C2", "C3", "C1"),
        alpha=0.8,
    )  # fmt: skip
    ax.set_ylabel(f"GOSPA^p parts (km^{p:g})")
    ax.set_title("GOSPA^p = localisation + missed + false", fontsize=9)
    ax.legend(fontsize=MIN_FONT_PT, loc="upper right")
    ax = axes[2]
    for y, name, st in (
        (sc.n_truth, "true targets", "-"),
        (sc.n_tracks, "confirmed tracks", "-"),
        (sc.n_missed, "missed targets", ":"),
        (sc.n_false, "false tracks", ":"),
    ):
        ax.step(t, y, st, where="post", lw=1.0, label=name)
    ax.set_ylabel("count (targets or tracks)")
    ax.set_xlabel("simulation time t (s)")
    q = sc.quality
    ax.set_title(
        f"completeness {q.completeness:.2f}, false tracks {q.false_track_rate:.2f} per epoch, "
        f"{sc.breaks} track breaks (pairs closer than c)",
        fontsize=9,
    )
    ax.legend(fontsize=MIN_FONT_PT, loc="upper right", ncol=2)
    return fig
