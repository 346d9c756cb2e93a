"""listener.png: the listening adversary of a run or a replay (docs/intercept.md) — the
mode classifier's cross-validated confusion (true mode x classified, with "not
intercepted") and the summed TV error of its EM estimate against N beside the label
adversary's, for the plan mu and for P."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.plotting import MIN_FONT_PT, save, subplots


def plot_listener(block: dict, labels: list[str], path: Path, footer: str | None = None) -> Path:
    """The figure of a ``listening_adversary`` block (summary.json or replay.json)."""
    C = np.asarray(block["training"]["confusion_actions"], dtype=float)
    curve = block["error_curve"]
    fig, axes = subplots(1, 3, figsize=(13.5, 4.2))
    ax = axes[0]
    im = ax.imshow(C, vmin=0, vmax=1, cmap="viridis", aspect="auto")
    U = C.shape[0]
    for i in range(U):
        for j in range(C.shape[1]):
            ax.text(j, i, f"{C[i, j]:.2f}", ha="center", va="center", fontsize=MIN_FONT_PT,
                    color="w" if C[i, j] < 0.5 else "k")  # fmt: skip
    ax.set_xticks(range(U + 1), [*labels, "not\nintercepted"], fontsize=7, rotation=30)
    ax.set_yticks(range(U), labels, fontsize=7)
    ax.set_xlabel("classified mode")
    ax.set_ylabel("true mode")
    ax.set_title(
        f"mode classifier, 2-fold cross-validated on {block['training']['n_epochs']} "
        "training epochs",
        fontsize=8,
    )
    fig.colorbar(im, ax=ax, shrink=0.8, label="P(classified | true)")
    n = np.asarray(curve["n"], dtype=float)
    for ax, comp, name in zip(axes[1:], ("policy", "P"), ("plan μ(u|j)", "P_ij(u)"), strict=True):
        ax.plot(n, curve[f"listener_tv_{comp}"], "o-", label="listening adversary (EM)")
        ax.plot(n, curve[f"label_tv_{comp}"], "s--", label="label adversary (count MLE)")
        ax.set_xscale("log")
        ax.set_xticks(n, [str(int(v)) for v in n])
        ax.minorticks_off()
        ax.set_xlabel("closed-loop transitions N (transitions)")
        ax.set_ylabel("summed TV error (sum over rows)")
        ax.set_title(f"error on {name} against N, same closed loop", fontsize=9)
        ax.legend(fontsize=MIN_FONT_PT)
    if footer:
        fig.text(0.005, 0.005, footer, fontsize=MIN_FONT_PT, ha="left", va="bottom")
    return save(fig, path, rect=(0, 0.04, 1, 1) if footer else None)
