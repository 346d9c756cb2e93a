"""Figures and the Markdown table of `mfrsim paper` (matplotlib, Agg). Each figure's title
names the objective it plots (library log det F or the paper-literal equation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure  # no pyplot: no global figure state, no GUI backend


def _y(v) -> float:
    return float(v) if np.isfinite(v) else np.nan


def plot_fimvpert(rows: list[dict], path: Path) -> None:
    """(a) exact log det F vs cost perturbation, budget front per chi; (b) the paper's form
    eq:detFIM1 along its front (lines) and at eq:ECCMLog1-as-printed gamma points (marks)."""
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    chis = sorted({r["chi"] for r in rows})
    colours = colormaps["viridis"](np.linspace(0, 0.85, len(chis)))
    for chi, col in zip(chis, colours, strict=True):
        for ax, obj, key in (
            (axes[0], "library exact log det F (budget, CCP)", "logdet_exact"),
            (axes[1], "library paper-form eq:detFIM1 (budget, CCP)", "logdet_paper"),
        ):
            sel = [r for r in rows if r["chi"] == chi and r["objective"] == obj]
            ax.plot(
                [100 * r["cost_perturbation"] for r in sel],
                [_y(r[key]) for r in sel],
                "-o",
                ms=3,
                color=col,
                label=f"chi = {chi:g}",
            )
        sel = [r for r in rows if r["chi"] == chi and r["objective"].startswith("literal")]
        axes[1].plot(
            [100 * r["cost_perturbation"] for r in sel],
            [_y(r["logdet_paper"]) for r in sel],
            "x",
            ms=7,
            color=col,
            label=f"chi = {chi:g}: eq:ECCMLog1 as printed, gamma sweep",
        )
    axes[0].set_title("(a) library: exact log det F, min at cost budget")
    axes[1].set_title("(b) paper's eq:detFIM1 form; x: eq:ECCMLog1 literal")
    for ax in axes:
        ax.set_xlabel("total cost perturbation [%]")
        ax.set_ylabel("log det F (nats)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. FIMvPert: Fisher information vs cost perturbation (paper model)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_sweep(rows: list[dict], path: Path, *, kind: str) -> None:
    """Three panels over the gamma1 x gamma2 grid of Algorithm 1 ("state_action") or
    Algorithm 2 ("transition"): log det F (exact) vs gamma2, the perturbation vs gamma2,
    the total cost perturbation vs gamma2; one line per gamma1."""
    pert_key, pert_label = {
        "state_action": ("cost_change", "state-action perturbation sum (c - c0)^2"),
        "transition": (
            "transition_perturbation_l1",
            "transition perturbation sum |P - P0| (probability)",
        ),
    }[kind]
    fig = Figure(figsize=(14, 4.2))
    axes = fig.subplots(1, 3)
    g1s = sorted({r["gamma1"] for r in rows})
    colours = colormaps["plasma"](np.linspace(0, 0.85, len(g1s)))
    for g1, col in zip(g1s, colours, strict=True):
        sel = sorted((r for r in rows if r["gamma1"] == g1), key=lambda r: r["gamma2"])
        g2 = [r["gamma2"] for r in sel]
        for ax, key, scale in (
            (axes[0], "logdet_exact", 1.0),
            (axes[1], pert_key, 1.0),
            (axes[2], "cost_perturbation", 100.0),
        ):
            ax.semilogx(
                g2,
                [scale * _y(r[key]) for r in sel],
                "-o",
                ms=3,
                color=col,
                label=f"gamma1 = {g1:g}",
            )
    labels = ("log det F, exact form (nats)", pert_label, "total cost perturbation [%]")
    for ax, lab in zip(axes, labels, strict=True):
        ax.set_xlabel("gamma2 (Fisher weight)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    obj = rows[0]["objective"] if rows else ""
    name = "StateAction (Algorithm 1)" if kind == "state_action" else "TransMat (Algorithm 2)"
    fig.suptitle(f"Fig. {name}: {obj}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_comparison(rows: list[dict], path: Path) -> None:
    """The adversary's l1 error on P vs observed transitions, per plan, mean +- 1 std over
    the repetitions; (a) unvisited rows scored uniform, (b) excluded."""
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    plans = list(dict.fromkeys(r["plan"] for r in rows))
    for conv, ax in zip(("uniform", "exclude"), axes, strict=True):
        for name in plans:
            sel = [r for r in rows if r["plan"] == name]
            n = np.array([r["n"] for r in sel])
            m = np.array([r[f"l1_P_{conv}_mean"] for r in sel])
            s = np.array([r[f"l1_P_{conv}_std"] for r in sel])
            pert = 100 * sel[0]["cost_perturbation"]
            ax.errorbar(
                n, m, yerr=s, marker="o", ms=3, capsize=2, label=f"{name} ({pert:.1f} % cost)"
            )
        ax.set_xscale("log")
        ax.set_xlabel("observed transitions N")
        ax.set_ylabel("sum of l1 row errors of P_hat (MLE)")
        ax.set_title(f"unvisited rows: {conv}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. Comparison: adversary's error on P, Fisher-masked vs maximum entropy")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table_markdown(rows: list[dict]) -> str:
    """The Table "Masked Sensing Plan" rows (:func:`~sim.paper.sections.masked_plan_table`)
    as Markdown."""
    actions = [
        k
        for k in rows[0]
        if k not in ("form", "method", "state", "cost_perturbation", "logdet_exact")
    ]
    out = ['# Table "Masked Sensing Plan" (chi = 10, cost budget 20 %)', ""]
    groups = list(dict.fromkeys((r["form"], r["method"]) for r in rows))
    for form, method in groups:
        sel = [r for r in rows if r["form"] == form and r["method"] == method]
        out.append(
            f"## {form} / {method}: cost perturbation "
            f"{100 * sel[0]['cost_perturbation']:.2f} %, exact log det F "
            f"{sel[0]['logdet_exact']:.2f}"
        )
        out.append("")
        out.append("| SINR bin | " + " | ".join(actions) + " |")
        out.append("|---" * (len(actions) + 1) + "|")
        for r in sel:
            out.append(f"| {r['state']} | " + " | ".join(f"{r[a]:.4f}" for a in actions) + " |")
        out.append("")
    return "\n".join(out)
