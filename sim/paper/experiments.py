"""``mfrsim paper``: :func:`run_paper` computes every section of the paper's Sec. V
(:mod:`sim.paper.sections`, configured by :mod:`sim.paper.config`), draws them
(:mod:`sim.paper.plots`) and writes :data:`OUTPUTS`: PNGs, CSVs, the Markdown table and a
JSON summary.

Every figure and CSV row names the objective it uses ("objective" column). Summaries hold
results only (no times, no absolute paths), numbers rounded to DIGITS significant digits
and then written under the project's JSON policy (:mod:`sim.jsonio`): the same config
gives the same files.

The sections' names used elsewhere (the tests) are re-exported here.
"""

from __future__ import annotations

import csv
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from sim.analysis.checks import ResultWarning
from sim.jsonio import to_json, write_json
from sim.paper import plots as paper_plots
from sim.paper.config import COMPARISON_PLANS as COMPARISON_PLANS
from sim.paper.config import TABLE_FORMS as TABLE_FORMS
from sim.paper.config import PaperRunConfig, Tick, no_tick
from sim.paper.config import quick_config as quick_config
from sim.paper.sections import PRINTED_TABLE as PRINTED_TABLE
from sim.paper.sections import (
    comparison,
    fimvpert,
    masked_plan_table,
    state_action_sweep,
    transition_sweep,
)
from sim.paper.sections import comparison_plans as comparison_plans
from sim.paper.sections import printed_table_evaluation as printed_table_evaluation

#: Significant digits kept in the CSVs and the summary: multithreaded BLAS can change the
#: last bits of a solve, and the same seed must give the same files.
DIGITS = 12


def _round(x: float) -> float:
    return float(f"{x:.{DIGITS}g}")


def _rounded(x: Any) -> Any:
    """``x`` with every float (numpy floats and float arrays included) rounded to DIGITS
    significant digits; everything else is left to :func:`sim.jsonio.to_json`."""
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_rounded(v) for v in x]
    if isinstance(x, np.ndarray):
        return _rounded(x.tolist())
    if isinstance(x, float | np.floating):
        return _round(float(x))
    return x


def write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(_round(v)) if isinstance(v, float) else v) for k, v in r.items()})


OUTPUTS: tuple[str, ...] = (
    "fig_fimvpert.png",
    "fimvpert.csv",
    "table_masked_plan.csv",
    "table_masked_plan.md",
    "fig_state_action.png",
    "state_action.csv",
    "fig_transition.png",
    "transition.csv",
    "fig_comparison.png",
    "comparison.csv",
    "summary.json",
)


def run_paper(out: Path, cfg: PaperRunConfig, *, tick: Tick = no_tick) -> dict:
    """Compute every section, write :data:`OUTPUTS` into ``out`` and return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fim = fimvpert(cfg, tick)
    write_csv(out / "fimvpert.csv", fim)
    paper_plots.plot_fimvpert(fim, out / "fig_fimvpert.png")
    table_rows, table = masked_plan_table(cfg, tick)
    write_csv(out / "table_masked_plan.csv", table_rows)
    (out / "table_masked_plan.md").write_text(paper_plots.table_markdown(table_rows))
    sa = state_action_sweep(cfg, tick)
    write_csv(out / "state_action.csv", sa)
    paper_plots.plot_sweep(sa, out / "fig_state_action.png", kind="state_action")
    tr = transition_sweep(cfg, tick)
    write_csv(out / "transition.csv", tr)
    paper_plots.plot_sweep(tr, out / "fig_transition.png", kind="transition")
    cmp_rows, cmp_meta = comparison(cfg, tick)
    write_csv(out / "comparison.csv", cmp_rows)
    paper_plots.plot_comparison(cmp_rows, out / "fig_comparison.png")
    summary = {
        "config": asdict(cfg),
        "default_objective": "library: gamma * log det F (exact form); paper-literal values "
        "are reported beside in the CSVs (literal_* columns)",
        "fimvpert": {"rows": len(fim), "by_chi": _fim_summary(fim)},
        "table": table,
        "state_action": {
            "rows": sa,
            "all_monotone": all(r["monotone"] for r in sa),
            "all_converged": all(r["converged"] for r in sa),
        },
        "transition": {
            "rows": tr,
            "all_monotone": all(r["monotone"] for r in tr),
            "all_converged": all(r["converged"] for r in tr),
        },
        "comparison": {
            "plans": cmp_meta,
            "rows": cmp_rows,
            "unvisited_conventions": {
                "uniform": "an unvisited row (i,u) of P is scored as the uniform "
                "guess 1/|X|; every row enters the l1 sum",
                "exclude": "unvisited rows are left out of the sum (counted in "
                "mean_unvisited_rows_P)",
            },
            "metric": "sum over rows (u,i) of ||P_hat(u)[i] - P(u)[i]||_1 (the "
            "paper's plotted sum; total variation is half of it)",
        },
        "outputs": list(OUTPUTS),
    }
    warnings = paper_warnings(fim, table["plans"], sa, tr)
    summary["warnings"] = [w.to_dict() for w in warnings]
    summary = to_json(_rounded(summary))
    write_json(out / "summary.json", summary)
    return summary


def paper_warnings(
    fim: list[dict], table_plans: list[dict], sa: list[dict], tr: list[dict]
) -> list[ResultWarning]:
    """The sections' failed checks (sim.analysis.checks): our solvers (CCP, Algorithms 1
    and 2) not converged or not monotone fail the command; the SLSQP baseline not
    converging is reported only (it is the paper-style method under test)."""
    out: list[ResultWarning] = []

    def bad(rows, what, *, field="converged", fails=True, label=lambda r: ""):
        miss = [r for r in rows if not r[field]]
        if miss:
            shown = ", ".join(label(r) for r in miss[:5]) + (" ..." if len(miss) > 5 else "")
            out.append(
                ResultWarning(
                    f"{what}.{'not_' + field}",
                    f"{what}: {len(miss)} of {len(rows)} runs not {field} ({shown})",
                    fails=fails,
                )
            )

    bad(fim, "fimvpert", label=lambda r: f"chi {r['chi']:g}, {r['objective'][:24]}")
    ours = [r for r in table_plans if not r["method"].startswith("slsqp")]
    slsqp = [r for r in table_plans if r["method"].startswith("slsqp")]
    bad(ours, "table.ccp", label=lambda r: r["form"])
    bad(slsqp, "table.slsqp", fails=False, label=lambda r: f"{r['form']} {r['method']}")
    g = lambda r: f"gamma1 {r['gamma1']:g}, gamma2 {r['gamma2']:g}"  # noqa: E731
    for rows, name in ((sa, "algorithm1"), (tr, "algorithm2")):
        bad(rows, name, label=g)
        bad(rows, name, field="monotone", label=g)
    return out


def _fim_summary(rows: list[dict]) -> dict:
    out = {}
    for r in rows:
        key = f"chi={r['chi']:g}"
        d = out.setdefault(key, {})
        lst = d.setdefault(r["objective"], [])
        lst.append(
            {
                "cost_perturbation": r["cost_perturbation"],
                "cost_increase": r["cost_increase"],
                "logdet_exact": r["logdet_exact"],
                "logdet_paper": r["logdet_paper"],
                "n_randomised_states": r["n_randomised_states"],
                "converged": r["converged"],
            }
        )
    return out
