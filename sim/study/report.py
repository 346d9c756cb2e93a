"""Aggregating a study: per-replicate CSV, per-point JSON summary with confidence bands,
plots against each swept parameter (DESIGN §8).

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
from matplotlib import ticker
from scipy import stats

from sim.analysis.checks import ResultWarning
from sim.jsonio import write_json
from sim.plotting import save, subplots
from sim.scenario import Scenario, units
from sim.study.checks import jammer_check, rmb_check
from sim.study.effects import paired_effects, record_values
from sim.study.points import POINT_FUNCTIONS
from sim.study.quantities import quantity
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
            q: _stats([r["result"]["quantities"].get(q) for r in recs]) for q in spec.quantities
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
        # the code versions that computed the points (more than one: the study was resumed
        # after the code changed, and its points may differ in their last digits)
        "code_fingerprints": sorted(
            {records[t.key]["result"].get("code", "?") for t in tasks if t.key in records}
        ),
        "n_tasks": len(tasks),
        "n_done": sum(t.key in records for t in tasks),
        "n_failed": sum(t.key in failed for t in tasks),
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
) -> dict:
    """Write DIR/results.csv, DIR/summary.json and DIR/plots/*.png; return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = aggregate(spec, tasks, records, failed)
    (out_dir / "results.csv").write_text(results_csv(spec, tasks, records))
    write_json(out_dir / "summary.json", summary)
    if plots:
        plot_summary(summary, out_dir / "plots")
    return summary


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _short_names(keys: Sequence[str]) -> dict[str, str]:
    """The shortest dotted suffix of each key that no other key shares (legend labels)."""
    out = {}
    for k in keys:
        parts = k.split(".")
        for n in range(1, len(parts) + 1):
            suffix = ".".join(parts[-n:])
            if parts[-n].isdigit() and n < len(parts):  # an index names nothing alone
                continue
            if not any(o == suffix or o.endswith("." + suffix) for o in keys if o != k):
                break
        out[k] = suffix
    return out


def sweep_axes(summary: dict) -> list[list[str]]:
    """The swept keys drawn as one x axis each: a key alone, or a linked group (its keys
    move together), or every key in ``list`` mode; in the order of ``parameters``."""
    params = list(summary["parameters"])
    if summary["sweep_mode"] == "list":
        return [params]
    linked = [list(g) for g in summary.get("linked", [])]
    axes, seen = [], set()
    for k in params:
        if k in seen:
            continue
        group = next((g for g in linked if k in g), [k])
        axes.append(group)
        seen.update(group)
    return axes


def _param_unit(key: str, values: Sequence[Any], spec_units: dict[str, str]) -> str:
    """Unit of a swept scenario key from its field spec (``spec_units``: sim.scenario.units;
    list indices dropped)."""
    bare = ".".join(p for p in key.split(".") if not p.isdigit())
    if bare in spec_units:
        return spec_units[bare]
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "count"
    return "as in the scenario"


def _axis_labels(
    keys: Sequence[str], params: dict, short: dict[str, str], spec_units: dict[str, str]
) -> tuple[list[str], str]:
    """Tick labels and x label of one axis. Linked keys that take the same values in the
    same unit (e.g. nine jammers' JNR) are written once, as "first ... last (n keys)"."""
    classes: dict[tuple, list[str]] = {}
    for k in keys:
        unit = _param_unit(k, params[k], spec_units)
        classes.setdefault((tuple(params[k]), unit), []).append(k)
    fmt = lambda v: f"{v:g}" if _numeric([v]) else str(v)  # noqa: E731
    ticks = ["/".join(fmt(vals[i]) for vals, _ in classes) for i in range(len(params[keys[0]]))]
    names = [
        short[ks[0]] if len(ks) == 1 else f"{short[ks[0]]} ... {short[ks[-1]]} ({len(ks)} keys)"
        for ks in classes.values()
    ]
    parts = [f"{n} ({unit})" for n, (_, unit) in zip(names, classes, strict=True)]
    # one line per key when they would overflow the panel
    return ticks, (" / " if sum(map(len, parts)) <= 60 else " /\n").join(parts)


def _geometric(values: Sequence[float]) -> bool:
    """True for positive sweeps more evenly spaced in log than in linear (e.g. doubling)."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size < 3 or v[0] <= 0:
        return bool(v.size == 2 and v[0] > 0 and v[1] / v[0] >= 4)
    lin, log = np.diff(v), np.diff(np.log(v))
    return bool(np.std(log) / np.mean(log) < np.std(lin) / np.mean(lin))


def _undefined_panel(
    ax, q: str, defined: list[dict], points: list[dict], key: str, name: str
) -> None:
    """A quantity defined at fewer than two values of the axis: no curve, but a note of
    where it is defined and its value there (e.g. a fit that needs two reachable states)."""
    lines = [f"defined at {len(defined)} of {len(points)} points"]
    for pt in defined[:4]:
        lines.append(f"{name} = {pt['params'][key]}: mean {pt['quantities'][q]['mean']:.4g}")
    lines = list(dict.fromkeys(lines))
    ax.text(
        0.5, 0.5, "\n".join(lines), ha="center", va="center", fontsize=8, transform=ax.transAxes
    )
    ax.set_axis_off()


def _dimension_note(q: str, points: list[dict]) -> str:
    """For log det F: a warning in the title when the points' Fisher matrices have
    different numbers of states (the values are then not on one scale)."""
    if not q.startswith("logdet_"):
        return ""
    means = [
        pt["fisher_states"]["mean"]
        for pt in points
        if pt.get("fisher_states", {}).get("mean") is not None
    ]
    if not means or max(means) - min(means) < 1e-9:
        return ""
    return f"\n(dim F differs: {min(means):.1f}-{max(means):.1f} states; not one scale)"


def plot_summary(summary: dict, plot_dir: Path) -> list[Path]:
    """One PNG per swept axis with >= 2 values (a key, or a linked group drawn as one axis):
    a panel per quantity, mean against the parameter with its 95 % confidence band across
    seeds clipped to the quantity's range (:mod:`sim.study.quantities`), one line per
    combination of the other swept values; log x for geometric sweeps, log y for p-values.
    An axis with one value is no sweep and gets no figure."""

    plot_dir.mkdir(parents=True, exist_ok=True)
    params = summary["parameters"]
    quantities = summary["quantities"]
    short = _short_names(list(params))
    written = []
    swept = [ks for ks in sweep_axes(summary) if len(params[ks[0]]) >= 2]
    spec_units = units(Scenario)
    for keys in swept:
        key, values = keys[0], params[keys[0]]
        # one line per value of the other swept axes (a linked group counts as one)
        others = [ks[0] for ks in swept if ks is not keys]
        groups: dict[tuple, list[dict]] = {}
        for pt in summary["points"]:
            g = tuple(pt["params"][k] for k in others)
            groups.setdefault(g, []).append(pt)
        ncol = min(3, len(quantities))
        nrow = math.ceil(len(quantities) / ncol)
        fig, axes = subplots(nrow, ncol, figsize=(4.4 * ncol, 3.3 * nrow), squeeze=False)
        numeric = _numeric(values)
        logx = numeric and _geometric(values)
        ticks, xlabel = _axis_labels(keys, params, short, spec_units)
        for ax, q in zip(axes.ravel(), quantities, strict=False):
            info = quantity(q)
            ax.set_title(q + _dimension_note(q, summary["points"]), fontsize=9)
            defined = [pt for pt in summary["points"] if pt["quantities"][q]["mean"] is not None]
            if len({str(pt["params"][key]) for pt in defined}) < 2:
                _undefined_panel(ax, q, defined, summary["points"], key, short[key])
                continue
            for g, pts in groups.items():
                pts = sorted(pts, key=lambda pt: values.index(pt["params"][key]))
                x = np.array(
                    [
                        pt["params"][key] if numeric else values.index(pt["params"][key])
                        for pt in pts
                    ],
                    dtype=float,
                )
                st = [pt["quantities"][q] for pt in pts]
                m = np.array([np.nan if s["mean"] is None else s["mean"] for s in st])
                lo = np.array([np.nan if s["ci95"] is None else s["ci95"][0] for s in st])
                hi = np.array([np.nan if s["ci95"] is None else s["ci95"][1] for s in st])
                lo, hi = np.clip(lo, info.lo, info.hi), np.clip(hi, info.lo, info.hi)
                label = ", ".join(f"{short[k]} = {v}" for k, v in zip(others, g, strict=True))
                (line,) = ax.plot(x, m, marker="o", label=label or None)
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
            ax.set_ylabel(info.axis_label, fontsize=8)
            ax.set_xlabel(xlabel, fontsize=8)
            if info.log and ax.has_data():
                ax.set_yscale("log")
            if logx:
                ax.set_xscale("log")  # geometric sweeps (doubling cells, budgets, sizes)
                ax.xaxis.set_minor_locator(ticker.NullLocator())
            ax.set_xticks(list(values) if numeric else range(len(values)), ticks, fontsize=7)
            ax.grid(alpha=0.3)
        for ax in axes.ravel()[len(quantities) :]:
            ax.set_visible(False)
        if others and len(groups) > 1:
            axes.ravel()[0].legend(fontsize=7)
        n_seeds = summary["seeds_per_point"]
        fig.suptitle(
            f"{summary['study']}: mean and 95 % confidence band over {n_seeds} seed(s)"
            + (" (one seed: no band)" if n_seeds < 2 else ""),
            fontsize=10,
        )
        path = plot_dir / f"vs_{key.replace('.', '_')}.png"
        written.append(save(fig, path, rect=(0, 0, 1, 0.97)))
    fitted = [pt for pt in summary["points"] if pt.get("fit")][:24]
    if fitted:
        legend_rows = math.ceil(len(fitted) / 2) if len(fitted) > 1 else 0
        height = 3.4 + 0.18 * legend_rows
        fig, axes = subplots(1, 3, figsize=(13.0, height))
        for pt in fitted:
            label = ", ".join(f"{short[k]}={v}" for k, v in pt["params"].items())
            for ax, name in zip(axes, ("K", "t", "C_u"), strict=True):
                m = np.array([np.nan if v is None else v for v in pt["fit"][name]["mean"]])
                ax.plot(np.arange(m.size), m, marker=".", label=label or None)
        for ax, name, xl, yl in zip(
            axes,
            ("K_i", "t_u", "C_u"),
            ("state i (SINR bin index)", "action u (index)", "action u (index)"),
            ("K_i (1/dB, with t_u)", "t_u (relative, max t_max)", "C_u (cost weight, 1)"),
            strict=True,
        ):
            ax.set_title(f"fitted {name} (mean over seeds)", fontsize=9)
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
            ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
        bottom = 0.0
        handles, labels = axes[0].get_legend_handles_labels()
        if legend_rows and labels:
            bottom = 0.18 * legend_rows / height + 0.02
            fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)
        fig.suptitle(
            f"{summary['study']}: the paper's model fitted to each point "
            f"(max t_u = {fitted[0]['fit']['t_max']:g})",
            fontsize=10,
        )
        written.append(save(fig, plot_dir / "fit_parameters.png", rect=(0, bottom, 1, 0.93)))
    return written
