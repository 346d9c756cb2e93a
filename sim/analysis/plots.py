"""PNG plots of a run (matplotlib, Agg): SINR over time, empirical P per action, the plans,
predicted vs realised occupation. Input: the run's summary dict
(:func:`sim.analysis.run.run_scenario`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.plotting import subplots


def plot_run(summary: dict, out_dir: str | Path) -> list[Path]:
    """Write sinr.png, transitions.png, plans.png, occupation.png into ``out_dir``."""

    out = Path(out_dir)
    labels = summary["action_labels"]
    emp = summary["empirical_mdp"]
    bins = emp["bins"]
    files = []

    fig, ax = subplots(figsize=(9, 3.5))
    k0 = 0
    for phase in ("warmup", "exploration", "closed_loop"):
        s = summary["series"]["sinr_db"][phase]
        ax.plot(np.arange(k0, k0 + len(s)), s, lw=0.5, label=phase)
        k0 += len(s)
    ax.set_xlabel("epoch k")
    ax.set_ylabel("measured SINR (dB)")
    ax.legend(loc="upper right", fontsize=8)
    files.append(_save(fig, out / "sinr.png"))

    P = np.array(emp["P"])
    U = P.shape[0]
    fig, axes = subplots(1, U, figsize=(3.2 * U, 3.2), squeeze=False)
    for u in range(U):
        im = axes[0, u].imshow(P[u], vmin=0, vmax=1, cmap="viridis")
        axes[0, u].set_title(f"P(u={labels[u]})", fontsize=9)
        axes[0, u].set_xlabel("next bin j")
        axes[0, u].set_ylabel("bin i")
        axes[0, u].set_xticks(range(len(bins)), bins, fontsize=7)
        axes[0, u].set_yticks(range(len(bins)), bins, fontsize=7)
    fig.colorbar(im, ax=axes[0, -1])
    files.append(_save(fig, out / "transitions.png"))

    fig, axes = subplots(1, 2, figsize=(8, 3.5))
    for ax, kind in zip(axes, ("unmasked", "masked"), strict=True):
        pol = np.array(summary["plans"][kind]["policy"])
        ax.imshow(pol, vmin=0, vmax=1, cmap="magma", aspect="auto")
        ax.set_title(f"{kind} plan mu(u|i), cost {summary['plans'][kind]['cost']:.4f}", fontsize=9)
        ax.set_xticks(range(U), labels, rotation=30, fontsize=7)
        ax.set_yticks(range(len(bins)), bins, fontsize=7)
        ax.set_ylabel("SINR bin")
    files.append(_save(fig, out / "plans.png"))

    pred = summary["predicted"]
    real = np.array(summary["realised"]["occupation"]).ravel()
    mean = np.array(pred["occupation_mean"]).ravel()
    lo = np.array(pred["occupation_lower"]).ravel()
    hi = np.array(pred["occupation_upper"]).ravel()
    x = np.arange(mean.size)
    fig, ax = subplots(figsize=(9, 3.5))
    ax.bar(x, mean, color="0.8", label="predicted mean")
    yerr = [np.maximum(mean - lo, 0), np.maximum(hi - mean, 0)]
    ax.errorbar(
        x,
        mean,
        yerr=yerr,
        fmt="none",
        ecolor="k",
        lw=0.8,
        label=f"{100 * pred['level']:.0f} % predictive interval",
    )
    ax.plot(x, real, "r.", label="realised")
    ax.set_xlabel("(state, action) index i*U + u")
    ax.set_ylabel("occupation pi(i,u)")
    ax.legend(fontsize=8)
    files.append(_save(fig, out / "occupation.png"))
    return files


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)

    return path
