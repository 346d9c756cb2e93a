"""PNG plots of a replay (matplotlib, Agg). Every figure carries the recovered span in its
footer ("complete run log: t <= 935 s" or "TRUNCATED log ...: holds t <= ... s"), so a plot
of a cut file says up to which simulation time it holds.

Files: sinr.png (measured SINR against simulation time, per phase, with the state bins),
scene.png (detections and tracks in the platform frame: all, and the last 50 epochs),
plan.png (each logged plan mu(u|i) and its occupation as heat maps), adversary_error.png
(the adversary's summed TV error against N: Monte Carlo mean, the first-N-epochs
realisation, and the first-order prediction from the inverse Fisher information — an
asymptotic approximation, not a bound: it is drawn solid only where every row the prediction
sums over has enough expected visits, and capped at the largest possible summed TV),
transitions.png (the empirical P_ij(u) with its credible intervals and counts),
listener.png (the listening adversary, recomputed from the file: docs/intercept.md),
tracks_truth.png and ospa.png (tracks over truth in the ground plane, OSPA / GOSPA over
time: :mod:`sim.analysis.ground_plots`, the figures of ``mfrsim run``; only when the log
holds /truth/targets).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.analysis.ground_plots import tracks_over_truth_figure, truth_scoring_figure
from sim.plotting import DPI, MIN_FONT_PT, bin_labels, subplots
from sim.replay.replay import ReplayResult
from sim.replay.tables import PHASES


def plot_replay(result: ReplayResult, out_dir: str | Path) -> list[Path]:
    """Write the module's PNGs into ``out_dir``; figures without data are skipped."""

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [_sinr(result, out / "sinr.png"), _scene(result, out / "scene.png")]
    if result.plans:
        files.append(_plans(result, out / "plan.png"))
    if result.curves or result.observed_error is not None:
        files.append(_adversary(result, out / "adversary_error.png"))
    if result.mdp is not None:
        files.append(_transitions(result, out / "transitions.png"))
    if "listening_adversary" in result.summary:  # docs/intercept.md
        from sim.intercept.plots import plot_listener

        block = result.summary["listening_adversary"]
        path = out / "listener.png"
        files.append(plot_listener(block, list(result.action_labels), path, result.span.describe()))
    if result.ground is not None and result.scoring is not None:
        files.append(
            _save(tracks_over_truth_figure(result.ground), result, out / "tracks_truth.png")
        )
        files.append(_save(truth_scoring_figure(result.scoring), result, out / "ospa.png"))
    return files


def _footer(fig, result: ReplayResult) -> None:
    sp = result.span
    fig.text(
        0.005,
        0.005,
        sp.describe(),
        fontsize=MIN_FONT_PT,
        ha="left",
        va="bottom",
        color="k" if sp.complete else "firebrick",
    )


def _save(fig, result: ReplayResult, path: Path) -> Path:

    fig.tight_layout(rect=(0, 0.04, 1, 1))
    _footer(fig, result)
    fig.savefig(path, dpi=DPI)
    return path


def _sinr(result: ReplayResult, path: Path) -> Path:

    fig, ax = subplots(figsize=(9, 3.6))
    for ph in PHASES:
        c = result.epochs[ph]
        if c["t_s"].size:
            ax.plot(c["t_s"], c["sinr_db"], ".-", ms=2, lw=0.5, label=f"{ph} ({c['t_s'].size})")
    grid = result.summary.get("state_grid")
    if grid is not None:
        for e in np.linspace(grid["lo_db"], grid["hi_db"], grid["n_bins"] + 1):
            ax.axhline(e, color="0.85", lw=0.5, zorder=0)
    ax.set_xlabel("simulation time t (s)")
    ax.set_ylabel("measured SINR rho_k (dB)")
    ax.set_title("measured SINR per decision epoch", fontsize=9)
    if ax.has_data():
        ax.legend(loc="upper right", fontsize=7)
    return _save(fig, result, path)


#: epochs shown in the right panel of scene.png
SCENE_RECENT_EPOCHS = 50


def _scene(result: ReplayResult, path: Path) -> Path:

    s = result.scene
    times = np.unique(np.concatenate([s.det_t_s, s.trk_t_s]))
    t_recent = times[-SCENE_RECENT_EPOCHS] if times.size > SCENE_RECENT_EPOCHS else -np.inf
    fig, axes = subplots(1, 2, figsize=(12, 5.6))
    for ax, t0, what in (
        (axes[0], -np.inf, "whole log"),
        (axes[1], t_recent, f"last {min(times.size, SCENE_RECENT_EPOCHS)} epochs"),
    ):
        d = s.det_t_s >= t0
        fa, tr = d & (s.det_target < 0), d & (s.det_target >= 0)
        ax.scatter(
            s.det_x_m[fa] / 1e3,
            s.det_y_m[fa] / 1e3,
            marker="x",
            s=8,
            c="0.6",
            lw=0.5,
            label=f"false alarms ({int(fa.sum())})",
        )
        if tr.any():
            ax.scatter(
                s.det_x_m[tr] / 1e3,
                s.det_y_m[tr] / 1e3,
                c=s.det_target[tr] % 10,
                s=6,
                cmap="tab10",
                vmin=0,
                vmax=9,
                label=f"target detections ({int(tr.sum())})",
            )
        first = True
        for tid in np.unique(s.trk_id):
            sel = (s.trk_id == tid) & s.trk_confirmed & (s.trk_t_s >= t0)
            if sel.any():
                ax.plot(
                    s.trk_x_m[sel] / 1e3,
                    s.trk_y_m[sel] / 1e3,
                    "-",
                    lw=0.7,
                    color="k",
                    alpha=0.6,
                    label="confirmed tracks" if first else None,
                )
                first = False
        ax.plot([0], [0], "r^", ms=8, label="platform")
        frame = "platform frame" if s.platform_velocity_mps is not None else "global frame"
        ax.set_xlabel(f"x (km, {frame}, along track)")
        ax.set_ylabel("y (km)")
        ax.set_title(f"detections and tracks, {what}", fontsize=9)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7, loc="best")
    return _save(fig, result, path)


def _plans(result: ReplayResult, path: Path) -> Path:

    kinds = sorted(result.plans, key=lambda k: (k != "unmasked", k))
    labels = result.action_labels
    fig, axes = subplots(2, len(kinds), figsize=(4.2 * len(kinds), 6.4), squeeze=False)
    for c, kind in enumerate(kinds):
        p = result.plans[kind]
        info = result.summary["plans"][kind]
        ld = (info.get("logdet") or info.get("logdet_logged") or {}).get("exact")
        for r, (name, arr, vmax) in enumerate(
            (("mu(u|i)", p["policy"], 1.0), ("pi(i,u)", p["occupation"], None))
        ):
            ax = axes[r, c]
            im = ax.imshow(
                arr,
                vmin=0,
                vmax=vmax if vmax else max(arr.max(), 1e-12),
                cmap="magma",
                aspect="auto",
            )
            for (i, u), v in np.ndenumerate(arr):
                ax.text(
                    u,
                    i,
                    f"{v:.2f}",
                    ha="center",
                    va="center",
                    fontsize=MIN_FONT_PT,
                    color="w" if v < 0.5 * (vmax or arr.max()) else "k",
                )
            title = f"{kind} plan {name}"
            if r == 0 and ld is not None:
                title += f"\nlog det F (exact) = {ld if isinstance(ld, str) else f'{ld:.2f}'}"
            ax.set_title(title, fontsize=8)
            ax.set_xticks(range(len(labels)), labels, rotation=25, fontsize=7)
            ax.set_yticks(range(arr.shape[0]), _state_names(result, arr.shape[0]), fontsize=7)
            ax.set_ylabel("SINR bin i (dB)")
            ax.set_xlabel("action u")
            fig.colorbar(im, ax=ax, fraction=0.046).set_label(f"{name} (probability)", fontsize=7)
    return _save(fig, result, path)


#: share of the first-order prediction that must come from well-visited rows to draw it solid
PREDICTION_VALID_SHARE = 0.9


def _state_names(result: ReplayResult, n: int) -> list[str]:
    """dB ranges of the ``n`` states of the logged MDP, or their indices without a grid."""
    grid = result.summary.get("state_grid")
    bins = result.mdp["bins"] if result.mdp is not None else range(n)
    if grid is None or len(bins) != n:
        return [str(b) for b in range(n)]
    return bin_labels(grid, bins, None if result.mdp is None else result.mdp.get("bin_map"))


def _adversary(result: ReplayResult, path: Path) -> Path:
    """Monte Carlo error of the adversary's MLE against N, the first-N-epochs realisation,
    and the first-order prediction 1/2 sqrt(2/(pi N)) sum_e s_e (:func:`adversary.error_curve`):
    an asymptotic approximation from F^-1, not a lower bound. At small N rows with few visits
    saturate (a row's TV is at most 1) and the prediction overshoots, so every row's term is
    capped at 1, and the line is solid only where rows expecting >=
    ``adversary.PREDICTION_MIN_VISITS`` visits carry :data:`PREDICTION_VALID_SHARE` of it."""

    fig, axes = subplots(1, 2, figsize=(10.5, 4.2))
    for ax, comp, name in zip(
        axes, ("policy", "P"), ("plan μ(u|j)", "transitions P_ij(u)"), strict=True
    ):
        cv = result.curves.get(comp)
        if cv is not None:
            n = cv.n_steps
            ax.errorbar(
                n,
                cv.tv_sum_mean,
                yerr=cv.tv_sum_se,
                fmt="o-",
                ms=4,
                lw=1,
                label=f"Monte Carlo mean ± s.e. ({cv.n_runs} runs)",
            )
            if cv.crb_available:
                pred = cv.tv_sum_crb_capped
                ok = cv.valid_fraction >= PREDICTION_VALID_SHARE
                ax.plot(
                    n,
                    pred,
                    "k:",
                    lw=1,
                    label="first-order prediction from F\u207b\u00b9, rows capped at 1 "
                    "(dashed where valid)",
                )
                ax.plot(np.where(ok, n, np.nan), np.where(ok, pred, np.nan), "k--", lw=1.2)
            else:
                ax.text(
                    0.02,
                    0.02,
                    "no first-order prediction: " + cv.crb_reason[:50],
                    transform=ax.transAxes,
                    fontsize=MIN_FONT_PT,
                )
        ob = result.observed_error
        if ob is not None:
            ax.plot(ob["n"], ob[comp], "rs", ms=5, label="observed (first N epochs)")
        ax.set_xscale("log")
        if ax.has_data():
            ys = [ln.get_ydata() for ln in ax.get_lines()]
            if all(np.all(np.asarray(y, dtype=float)[np.isfinite(y)] > 0) for y in ys if len(y)):
                ax.set_yscale("log")
            ax.legend(fontsize=MIN_FONT_PT)
        ax.set_xlabel("adversary sample size N (epochs)")
        ax.set_ylabel("summed TV error (sum over rows, 0..rows)")
        ax.set_title(f"adversary's error on the {name}", fontsize=9)
    return _save(fig, result, path)


def _transitions(result: ReplayResult, path: Path) -> Path:

    m = result.mdp
    P, lo, hi, N = m["P"], m["P_lower"], m["P_upper"], m["counts"]
    U, X, _ = P.shape
    names = _state_names(result, X)
    fig, axes = subplots(U, X, figsize=(2.1 * X + 1, 1.9 * U + 1.0), squeeze=False, sharey=True)
    j = np.arange(X)
    for u in range(U):
        for i in range(X):
            ax = axes[u, i]
            ax.bar(j, P[u, i], color="0.75")
            ax.errorbar(
                j,
                P[u, i],
                yerr=[np.maximum(P[u, i] - lo[u, i], 0), np.maximum(hi[u, i] - P[u, i], 0)],
                fmt="none",
                ecolor="k",
                lw=0.7,
            )
            ax.set_title(
                f"{result.action_labels[u]}, i = {names[i]} dB: n = {int(N[u, i].sum())}",
                fontsize=MIN_FONT_PT,
            )
            ax.set_xticks(j, names if u == U - 1 else [""] * X, fontsize=MIN_FONT_PT, rotation=90)
            ax.tick_params(axis="y", labelsize=MIN_FONT_PT)
            ax.set_ylim(0, 1)
            if i == 0:
                ax.set_ylabel("P_ij(u) (probability)", fontsize=MIN_FONT_PT)
            if u == U - 1:
                ax.set_xlabel("next SINR bin j (dB)", fontsize=MIN_FONT_PT)
    fig.suptitle(
        f"empirical P_ij(u) (posterior mean, bars) with {100 * m['level']:.0f} % credible "
        "intervals; rows: action u, columns: SINR bin i",
        fontsize=9,
    )
    return _save(fig, result, path)
