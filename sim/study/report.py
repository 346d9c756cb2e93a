"""Aggregating a study: per-replicate CSV, per-point JSON summary with confidence bands,
one figure per question (:mod:`sim.study.figures`; DESIGN §8).

Across the seeds of a point, each quantity gets its mean, sample standard deviation, standard
error and a 95 % confidence interval for the mean, mean +- t_{0.975, n-1} * sem (Student t;
no interval with one seed). Missing values (a quantity that is undefined at a point, e.g.
an infinite log det) are left out and counted in ``n``. Summaries hold results only (no
wall-clock times, no absolute paths): the same study file and seed give the same bytes.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sim.analysis.checks import ResultWarning
from sim.jsonio import write_json
from sim.study.checks import jammer_check, rmb_check
from sim.study.effects import paired_effects, record_values
from sim.study.figures import plot_summary, sweep_axes
from sim.study.points import POINT_FUNCTIONS
from sim.study.quantities import quantity
from sim.study.questions import default_questions
from sim.study.spec import StudySpec, Task, point_parameters


def _stats(values: Sequence[float | None]) -> dict[str, Any]:
    x = np.array([v for v in values if v is not None], dtype=float)
    n = int(x.size)
    out: dict[str, Any] = {"n": n, "n_missing": len(values) - n}
    if n == 0:
        return {**out, "mean": None, "std": None, "sem": None, "ci95": None}
    mean = float(x.mean())
    if n == 1:
        return {**out, "mean": mean, "std": None, "sem": None, "ci95": None}
    std = float(x.std(ddof=1))
    sem = std / math.sqrt(n)
    half = float(stats.t.ppf(0.975, n - 1)) * sem
    return {**out, "mean": mean, "std": std, "sem": sem, "ci95": [mean - half, mean + half]}


def _geometric_stats(values: Sequence[float | None]) -> dict[str, Any]:
    """For a measure drawn on a log axis (p-values): the geometric mean over the positive
    values and the t-interval of their log10 mapped back (``n_nonpositive``: left out, e.g.
    a p-value that underflowed to 0)."""
    x = np.array([v for v in values if v is not None], dtype=float)
    pos = x[x > 0]
    st = _stats(list(np.log10(pos)))
    out = {"n": st["n"], "n_nonpositive": int(x.size - pos.size)}
    out["mean"] = None if st["mean"] is None else float(10.0 ** st["mean"])
    out["ci95"] = None if st["ci95"] is None else [float(10.0**v) for v in st["ci95"]]
    return out


def _point_stats(q: str, values: Sequence[float | None]) -> dict[str, Any]:
    st = _stats(values)
    if quantity(q).log:
        st["geometric"] = _geometric_stats(values)
    return st


def _fit_stats(recs: Sequence[dict]) -> dict[str, Any] | None:
    """Mean and std across seeds of the fitted K_i (per SINR bin; engine points fit only
    their reachable bins), t_u, C_u and chi (eq:TransProb, eq:Cost; max t_u = t_max)."""
    fits = [(r["result"]["details"].get("fit", {}), r["result"]["details"]) for r in recs]
    fits = [(f, d) for f, d in fits if "K" in f]
    if not fits:
        return None
    n_bins = max(len(d.get("bin_visits", f["K"])) for f, d in fits)
    K = np.full((len(fits), n_bins), np.nan)
    for n, (f, d) in enumerate(fits):
        bins = d.get("bins", list(range(len(f["K"]))))
        K[n, bins] = [np.nan if v is None else v for v in f["K"]]

    def col(name: str) -> np.ndarray:
        return np.array([[np.nan if v is None else v for v in f[name]] for f, _ in fits])

    def ms(a: np.ndarray) -> dict[str, list]:
        with warnings.catch_warnings():  # all-NaN columns (unreachable bins) -> None
            warnings.simplefilter("ignore", RuntimeWarning)
            m, sd = np.nanmean(a, axis=0), np.nanstd(a, axis=0, ddof=1) if len(a) > 1 else None
        out = {"mean": [None if not np.isfinite(v) else float(v) for v in m]}
        out["std"] = None if sd is None else [None if not np.isfinite(v) else float(v) for v in sd]
        return out

    chi = np.array([f["chi_db"] for f, _ in fits], dtype=float)
    return {
        "t_max": fits[0][0]["t_max"],
        "K": ms(K),
        "t": ms(col("t")),
        "C_u": ms(col("C_u")),
        "chi_db": {
            "mean": float(chi.mean()),
            "std": float(chi.std(ddof=1)) if chi.size > 1 else None,
        },
        "positive": [bool(f["positive"]) for f, _ in fits],
        # per seed: parameters at a bound of the fit are not estimates (measures.fit_bounds)
        "chi_at_bound": [bool(f.get("chi_at_bound", False)) for f, _ in fits],
        "K_at_bound": [list(f.get("K_at_bound", [])) for f, _ in fits],
    }


def fit_warnings(points: Sequence[dict]) -> list[ResultWarning]:
    """Points whose fitted chi or K_i sit at a bound (shown as numbers, they are not
    estimates: the data do not identify them)."""
    chi, K = [], []
    for pt in points:
        f = pt.get("fit")
        if not f:
            continue
        if any(f.get("chi_at_bound", [])):
            chi.append(pt["index"])
        if any(f.get("K_at_bound", [])):
            K.append(pt["index"])
    out = []
    if chi:
        out.append(
            ResultWarning(
                "fit_at_bound.chi",
                f"fitted chi at a bound of its search interval (not identified) at "
                f"{len(chi)} of {len(points)} points (indices {_short_list(chi)})",
            )
        )
    if K:
        out.append(
            ResultWarning(
                "fit_at_bound.K",
                f"fitted K_i at the edge of the parameter space (a degenerate row: the "
                f"likelihood rises as |K_i| -> inf) at {len(K)} of {len(points)} points "
                f"(indices {_short_list(K)})",
            )
        )
    return out


def _short_list(xs: Sequence[int], n: int = 8) -> str:
    return ", ".join(map(str, xs[:n])) + (" ..." if len(xs) > n else "")


def aggregate(
    spec: StudySpec,
    tasks: Sequence[Task],
    records: dict[str, dict],
    failed: dict[str, str] | None = None,
) -> dict:
    """The study summary (JSON-ready) from the finished records."""

    failed = failed or {}
    points = []
    by_point: dict[int, list[Task]] = {}
    for t in sorted(tasks, key=lambda t: (t.point_index, t.replicate)):
        by_point.setdefault(t.point_index, []).append(t)
    for p, params in enumerate(point_parameters(spec)):
        ts = by_point.get(p, [])
        recs = [records[t.key] for t in ts if t.key in records]
        qstats = {
            q: _point_stats(q, [r["result"]["quantities"].get(q) for r in recs])
            for q in spec.quantities
        }
        points.append(
            {
                "index": p,
                "params": params,
                "seeds": [t.seed for t in ts],
                "done": len(recs),
                "failed": sum(t.key in failed for t in ts),
                "quantities": qstats,
                # the Fisher matrix's number of states: log det F of different points is
                # on one scale only where this agrees (sim.study.measures, step 4)
                "fisher_states": _stats(
                    [r["result"]["quantities"].get("fisher_states") for r in recs]
                ),
                "fit": _fit_stats(recs),
            }
        )
    return {
        "study": spec.name,
        "description": spec.description,
        "point_function": spec.point,
        "base_scenario": spec.base_scenario.name,
        "study_seed": spec.seed,
        "seeds_per_point": spec.seeds_per_point,
        "sweep_mode": spec.sweep_mode,
        "linked": [list(g) for g in spec.linked],
        "parameters": {k: list(v) for k, v in spec.parameters.items()},
        "overrides": spec.overrides,
        "analysis": POINT_FUNCTIONS[spec.point].settings(spec.analysis),
        "quantities": list(spec.quantities),
        # one figure each (sim.study.figures); the default: every quantity per swept axis
        "questions": [
            q.to_dict()
            for q in spec.questions or default_questions(study_axes(spec), spec.quantities)
        ],
        # the code versions that computed the points (more than one: the study was resumed
        # after the code changed, and its points may differ in their last digits)
        "code_fingerprints": sorted(
            {records[t.key]["result"].get("code", "?") for t in tasks if t.key in records}
        ),
        "n_tasks": len(tasks),
        "n_done": sum(t.key in records for t in tasks),
        "n_failed": sum(t.key in failed for t in tasks),
        # their keys, so a --replot keeps them failed (their tracebacks went to stderr)
        "failed_tasks": sorted(t.key for t in tasks if t.key in failed),
        "points": points,
        "warnings": [w.to_dict() for w in fit_warnings(points)],
        **effects_summary(spec, tasks, records),
    }


def study_axes(spec: StudySpec) -> list[list[str]]:
    return sweep_axes(
        {
            "parameters": spec.parameters,
            "sweep_mode": spec.sweep_mode,
            "linked": [list(g) for g in spec.linked],
        }
    )


def effects_summary(spec: StudySpec, tasks: Sequence[Task], records: dict) -> dict:
    """The paired effects of every axis on every quantity (sim.study.effects), the findings
    (the first-last effects as text), the replication settings and the physical checks."""
    rep = spec.replication
    points = point_parameters(spec)
    axes = study_axes(spec)
    extra = ("smi_loss_gap", "smi_loss_mean", "smi_loss_rmb", "jammer_beam_sinr_db")
    known = POINT_FUNCTIONS[spec.point].quantities
    names = list(dict.fromkeys([*spec.quantities, *(q for q in extra if q in known)]))
    values = record_values(tasks, records, names)
    effects = paired_effects(
        points,
        axes,
        {q: values[q] for q in spec.quantities},
        level=rep.level,
        targets=rep.target_half_width,
    )
    checks = {}
    if "smi_loss_gap" in values:
        rmb = rmb_check(
            points,
            values["smi_loss_gap"],
            values["smi_loss_mean"],
            values["smi_loss_rmb"],
            rep.level,
        )
        if rmb is not None:
            checks["rmb"] = rmb
    if "jammer_beam_sinr_db" in values:
        jam = jammer_check(points, axes, values["jammer_beam_sinr_db"], rep.level)
        if jam is not None:
            checks["jammer"] = jam
    return {
        "common_random_numbers": spec.common_random_numbers,
        "replication": {
            "target_half_width": rep.target_half_width,
            "max_seeds": rep.max_seeds,
            "seed_step": rep.seed_step,
            "level": rep.level,
            "seeds_per_point": spec.seeds_per_point,
            "targets_reached": all(e.target_reached for e in effects),
        },
        "effects": [e.to_dict() for e in effects],
        "findings": [e.text() for e in effects if e.kind == "first-last"],
        "checks": checks,
    }


def results_csv(spec: StudySpec, tasks: Sequence[Task], records: dict[str, dict]) -> str:
    """One row per finished (point, replicate): point, replicate, seed, swept values,
    quantities (empty cell = undefined)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = list(spec.parameters)
    w.writerow(["point", "replicate", "seed", *keys, *spec.quantities])
    for t in sorted(tasks, key=lambda t: (t.point_index, t.replicate)):
        rec = records.get(t.key)
        if rec is None:
            continue
        params = dict(t.params)
        q = rec["result"]["quantities"]
        w.writerow(
            [
                t.point_index,
                t.replicate,
                t.seed,
                *(params[k] for k in keys),
                *("" if q.get(n) is None else repr(float(q[n])) for n in spec.quantities),
            ]
        )
    return buf.getvalue()


def write_outputs(
    out_dir: Path,
    spec: StudySpec,
    tasks: Sequence[Task],
    records: dict,
    failed: dict[str, str] | None = None,
    *,
    plots: bool = True,
    extra_warnings: Sequence[ResultWarning] = (),
) -> dict:
    """Write DIR/results.csv, DIR/summary.json and DIR/plots/*.png (replacing the PNGs
    there); return the summary. ``extra_warnings``: the caller's (e.g. --replot's), recorded in
    ``summary["warnings"]`` after the report's own."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = aggregate(spec, tasks, records, failed)
    summary["warnings"] += [w.to_dict() for w in extra_warnings]
    (out_dir / "results.csv").write_text(results_csv(spec, tasks, records))
    write_json(out_dir / "summary.json", summary)
    if plots:
        # the folder holds this report's figures only (a question renamed or dropped since
        # the last run must not leave its old figure behind)
        for old in (out_dir / "plots").glob("*.png"):
            old.unlink()
        plot_summary(summary, out_dir / "plots")
    return summary
