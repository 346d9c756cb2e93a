"""PNG plots of a run (matplotlib, Agg): SINR over time, empirical P per action, the plans,
predicted vs realised occupation. Input: the run's summary dict
(:func:`sim.analysis.run.run_scenario`). Conventions: :mod:`sim.plotting`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.analysis.ground_plots import tracks_over_truth_figure, truth_scoring_figure
from sim.analysis.truth import GroundHistory, score_tracks
from sim.plotting import bin_labels, save, subplots


def plot_run(summary: dict, out_dir: str | Path) -> list[Path]:
    """Write sinr.png, transitions.png, plans.png, occupation.png (and listener.png for a
    run with a listening adversary) into ``out_dir``."""

    out = Path(out_dir)
    emp = summary["empirical_mdp"]
    names = bin_labels(summary["state_grid"], emp["bins"], emp.get("bin_map"))
    if len(set(emp["bins"])) < len(names):  # a state with features: several per bin
        names = [f"x{i}: {n}" for i, n in enumerate(names)]
    files = [
        _sinr(summary, out / "sinr.png"),
        _transitions(summary, names, out / "transitions.png"),
        _plans(summary, names, out / "plans.png"),
        _occupation(summary, names, out / "occupation.png"),
    ]
    if "listening_adversary" in summary:  # [adversary.receiver] (docs/intercept.md)
        from sim.intercept.plots import plot_listener

        block = summary["listening_adversary"]
        files.append(plot_listener(block, summary["action_labels"], out / "listener.png"))
    return files


def _sinr(summary: dict, path: Path) -> Path:
    fig, ax = subplots(figsize=(9, 3.5))
    k0 = 0
    for phase in ("warmup", "exploration", "closed_loop"):
        s = summary["series"]["sinr_db"][phase]
        ax.plot(np.arange(k0, k0 + len(s)), s, lw=0.5, label=f"{phase} ({len(s)} epochs)")
        k0 += len(s)
    grid = summary["state_grid"]
    for e in np.linspace(grid["lo_db"], grid["hi_db"], grid["n_bins"] + 1)[1:-1]:
        ax.axhline(e, color="0.85", lw=0.5, zorder=0)
    ax.set_xlabel("decision epoch k (epochs)")
    ax.set_ylabel("measured SINR \u03c1_k (dB)")
    ax.set_title("measured SINR per epoch; grey lines: state bin edges", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def _transitions(summary: dict, names: list[str], path: Path) -> Path:
    """One equal-size heat map of P_ij(u) per action, one shared, labelled colour bar."""
    labels = summary["action_labels"]
    P = np.array(summary["empirical_mdp"]["P"])
    U, X = P.shape[0], P.shape[1]
    fig, axes = subplots(1, U, figsize=(3.0 * U + 1.2, 3.6), squeeze=False, layout="constrained")
    for u, ax in enumerate(axes[0]):
        im = ax.imshow(P[u], vmin=0, vmax=1, cmap="viridis", aspect="auto")
        ax.set_title(f"u = {labels[u]}", fontsize=9)
        ax.set_xlabel("next SINR bin j (dB)")
        ax.set_xticks(range(X), names, fontsize=7, rotation=45)
        ax.set_yticks(range(X), names if u == 0 else [""] * X, fontsize=7)
    axes[0, 0].set_ylabel("SINR bin i (dB)")
    fig.suptitle("empirical transition probabilities P_ij(u) (posterior mean)", fontsize=10)
    cb = fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, fraction=0.03)
    cb.set_label("P_ij(u) (probability)", fontsize=8)
    return save(fig, path, tight=False)


def _plans(summary: dict, names: list[str], path: Path) -> Path:
    labels = summary["action_labels"]
    fig, axes = subplots(1, 2, figsize=(9, 3.8))
    for ax, kind in zip(axes, ("unmasked", "masked"), strict=True):
        pol = np.array(summary["plans"][kind]["policy"])
        im = ax.imshow(pol, vmin=0, vmax=1, cmap="magma", aspect="auto")
        for (i, u), v in np.ndenumerate(pol):
            ax.text(
                u,
                i,
                f"{v:.2f}",
                ha="center",
                va="center",
                fontsize=7,
                color="w" if v < 0.5 else "k",
            )
        ax.set_title(f"{kind} plan, cost {summary['plans'][kind]['cost']:.4f}", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=7)
        ax.set_xlabel("action u")
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_ylabel("SINR bin i (dB)")
        fig.colorbar(im, ax=ax, fraction=0.05).set_label("\u03bc(u|i) (probability)", fontsize=8)
    return save(fig, path)


def _occupation(summary: dict, names: list[str], path: Path) -> Path:
    """Grouped by state, one bar colour per action: predicted occupation of the masked plan
    with its predictive interval, and the realised closed-loop occupation."""
    labels = summary["action_labels"]
    pred = summary["predicted"]
    mean = np.array(pred["occupation_mean"])
    lo, hi = np.array(pred["occupation_lower"]), np.array(pred["occupation_upper"])
    real = np.array(summary["realised"]["occupation"])
    X, U = mean.shape
    width = 0.8 / U
    fig, ax = subplots(figsize=(max(6.0, 1.1 * X * U / 2 + 3), 3.8))
    for u in range(U):
        x = np.arange(X) + (u - (U - 1) / 2) * width
        ax.bar(x, mean[:, u], width * 0.95, color=f"C{u}", alpha=0.45, label=labels[u])
        ax.errorbar(
            x,
            mean[:, u],
            yerr=[np.maximum(mean[:, u] - lo[:, u], 0), np.maximum(hi[:, u] - mean[:, u], 0)],
            fmt="none",
            ecolor="k",
            lw=0.8,
        )
        ax.plot(x, real[:, u], "r.", ms=6, label="realised" if u == 0 else None)
    ax.set_xticks(range(X), names, fontsize=8)
    ax.set_xlabel("SINR bin i (dB)")
    ax.set_ylabel("occupation \u03c0(i,u) (fraction of epochs)")
    ax.set_title(
        f"masked plan: predicted mean (bars) with {100 * pred['level']:.0f} % predictive "
        "interval, and the closed loop (red)",
        fontsize=9,
    )
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path)


def plot_ground(h: GroundHistory, out_dir: str | Path) -> list[Path]:
    """Write tracks_truth.png and ospa.png (:mod:`sim.analysis.ground_plots`, at the default
    cut-off and order) into ``out_dir``; nothing when ``h`` holds no epoch."""
    if h.n_epochs == 0:
        return []
    out = Path(out_dir)
    return [
        save(tracks_over_truth_figure(h), out / "tracks_truth.png"),
        save(truth_scoring_figure(score_tracks(h)), out / "ospa.png"),
    ]
