"""The study's figures (docs/studies.md, "Questions and figures"): one PNG per question of
the study file (:mod:`sim.study.questions`) — its measures against its swept axis, a panel
per measure (or per group of measures in one unit), the mean over seeds with its confidence
band clipped to the measure's range, one line per value of the other swept axes, and the
paired first-last effect of the axis on each measure ("Δ a → b: +x ± h" or "not resolved
at n seeds") with the study's physical checks in the panel's legend; and the fitted
parameters of the paper's model (``fit_parameters.png``).

Scales: log x where the question says so or, by default, where the sweep is more evenly
spaced in log than in linear (doubling training cells); log y for p-values (``Quantity.log``),
drawn with the geometric mean and its interval (the t-interval of log10 over seeds), and for
positive measures whose means span three decades or more, drawn with the arithmetic mean
and interval (the band's part at or below 0 left out).

Everything is drawn from the summary (``summary.json``), so a finished study can be
re-plotted without its points (``mfrsim study FILE --out DIR --replot``).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from difflib import SequenceMatcher
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import ticker, transforms
from matplotlib.figure import Figure

from sim.plotting import save, subplots
from sim.scenario import Scenario, units
from sim.study.effects import estimate_text
from sim.study.quantities import quantity
from sim.study.questions import default_questions
from sim.study.spec import sweep_groups

#: a positive measure whose means span at least this ratio is drawn on a log y axis
LOG_Y_SPAN = 1e3
#: which check of summary["checks"] belongs on the panel of which measures (a check with
#: ``axes`` only on the figures of those axes)
CHECK_MEASURES = {
    "rmb": ("smi_loss_mean", "smi_loss_rmb", "smi_loss_gap"),
    "jammer": ("jammer_beam_sinr_db",),
}
_WRAP = 62  # characters per legend line (a 4.9-inch panel at 7.5 pt)
#: units not repeated after an effect (pure numbers)
_BARE = ("", "1", "ratio", "relative", "fraction", "count")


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
    """The swept keys drawn as one x axis each (:func:`sim.study.spec.sweep_groups` of the
    summary's sweep): a key alone, or a linked group, or every key in ``list`` mode."""
    groups = sweep_groups(summary["sweep_mode"], summary.get("linked", []), summary["parameters"])
    return [list(g) for g in groups]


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


def _dimension_note(panel: Sequence[str], points: list[dict]) -> str:
    """For log det F: a warning in the title when the points' Fisher matrices have
    different numbers of states (the values are then not on one scale)."""
    if not any(q.startswith("logdet_") for q in panel):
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
    """One PNG per question (``summary["questions"]``; a summary without them gets the
    default: one per swept axis with every quantity), then ``fit_parameters.png``. A
    question whose axis has one value in this run (e.g. a --quick variant) gets no figure."""
    plot_dir.mkdir(parents=True, exist_ok=True)
    questions = summary.get("questions") or [
        q.to_dict() for q in default_questions(sweep_axes(summary), summary["quantities"])
    ]
    short = _short_names(list(summary["parameters"]))
    spec_units = units(Scenario)
    written = []
    for q in questions:
        path = plot_question(summary, q, plot_dir, short=short, spec_units=spec_units)
        if path is not None:
            written.append(path)
    fit = _fit_figure(summary, plot_dir, short)
    return written + ([fit] if fit is not None else [])


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, int | float) and not isinstance(v, bool) else str(v)


def effect_text(effect: dict | None, unit: str, ends: tuple[str, str] | None = None) -> str:
    """The first-last effect as written on a figure: ``\u0394 a \u2192 b: `` and the
    findings' wording (:func:`sim.study.effects.estimate_text`) with the measure's unit;
    ``ends``: how a and b are written (the axis' tick labels; default: the first key's
    values)."""
    if effect is None or effect["delta"] is None:
        return "\u0394: no seed ran at both ends"
    a, b = ends or (_fmt(effect["start"][0]), _fmt(effect["end"][0]))
    unit = "" if unit in _BARE or len(unit) > 12 else unit
    est = estimate_text(
        effect["delta"], effect["half_width"], effect["n"], effect["level"],
        effect["resolved"], unit,
    )  # fmt: skip
    return f"\u0394 {a} \u2192 {b}: {est}"


def _find_effect(summary: dict, axis: Sequence[str], q: str, params: dict) -> dict | None:
    """The first-last effect of ``axis`` on ``q`` with the other axes at ``params``."""
    for e in summary.get("effects", []):
        if (
            e["kind"] == "first-last"
            and e["quantity"] == q
            and list(e["axis"]) == list(axis)
            and all(params.get(k) == v for k, v in e["others"].items())
        ):
            return e
    return None


def _log_y(panel: Sequence[str], points: Sequence[dict]) -> bool:
    """Log y for p-values (Quantity.log), or positive measures spanning >= LOG_Y_SPAN."""
    if all(quantity(q).log for q in panel):
        return True
    means = [pt["quantities"][q]["mean"] for q in panel for pt in points]
    means = [m for m in means if m is not None]
    lo_ok = all(quantity(q).lo >= 0 for q in panel)
    return bool(means) and lo_ok and min(means) > 0 and max(means) / min(means) >= LOG_Y_SPAN


def _series(pts: list[dict], q: str, logy: bool) -> tuple[np.ndarray, ...]:
    """Mean, band low and high per point (geometric on a log axis where the summary has it);
    the band clipped to the measure's range (and to > 0 on a log axis)."""
    info = quantity(q)
    st = [pt["quantities"][q] for pt in pts]
    if logy:
        st = [s.get("geometric") or s for s in st]
    m = np.array([np.nan if s["mean"] is None else s["mean"] for s in st], dtype=float)
    lo = np.array([np.nan if s.get("ci95") is None else s["ci95"][0] for s in st], dtype=float)
    hi = np.array([np.nan if s.get("ci95") is None else s["ci95"][1] for s in st], dtype=float)
    lo, hi = np.clip(lo, info.lo, info.hi), np.clip(hi, info.lo, info.hi)
    if logy:
        lo = np.where(lo > 0, lo, np.nan)
    return m, lo, hi


def _y_label(panel: Sequence[str]) -> str:
    """One measure: its label and unit; several: the longest run of words their labels
    share ("error on μ" for the CRB-implied and the realised error), and the unit."""
    infos = [quantity(q) for q in panel]
    words = infos[0].label.split()
    for info in infos[1:]:
        other = info.label.split()
        m = SequenceMatcher(None, words, other, autojunk=False).find_longest_match(
            0, len(words), 0, len(other)
        )
        words = words[m.a : m.a + m.size]
    name = " ".join(words) if len(panel) == 1 or words else "see legend"
    unit = f"({infos[0].unit})"
    if len(name) + len(unit) < 36:
        return f"{name} {unit}"
    return textwrap.fill(name, 36) + "\n" + unit  # the unit in one piece


def _label(q: str, panel: Sequence[str], group: dict, short: dict, logy: bool) -> str:
    parts = [quantity(q).label] if len(panel) > 1 else []
    parts += [f"{short[k]} = {_fmt(v)}" for k, v in group.items()]
    if logy and quantity(q).log:
        parts.append("geometric mean")
    return ", ".join(parts)


def plot_question(
    summary: dict,
    question: dict,
    plot_dir: Path,
    *,
    short: dict[str, str] | None = None,
    spec_units: dict[str, str] | None = None,
) -> Path | None:
    """``plot_dir/<name>.png`` for one question (module doc); None when its axis has fewer
    than two values in this summary."""
    params = summary["parameters"]
    keys = list(question["axis"])
    key, values = keys[0], list(params[keys[0]])
    if len(values) < 2:
        return None
    short = short or _short_names(list(params))
    spec_units = spec_units if spec_units is not None else units(Scenario)
    points = summary["points"]
    others = [ks[0] for ks in sweep_axes(summary) if len(params[ks[0]]) >= 2 and ks[0] != key]
    groups: dict[tuple, list[dict]] = {}
    for pt in points:
        groups.setdefault(tuple(pt["params"][k] for k in others), []).append(pt)
    numeric = _numeric(values)
    positive = numeric and min(values) > 0
    scale = question.get("x_scale", "auto")
    logx = positive and (scale == "log" or (scale == "auto" and _geometric(values)))
    ticks, xlabel = _axis_labels(keys, params, short, spec_units)
    panels = [list(p) for p in question["panels"]]
    ncol = min(3, len(panels))
    nrow = math.ceil(len(panels) / ncol)
    ends = (ticks[0], ticks[-1])
    legends = [_legend_entries(summary, keys, p, groups, others, short, ends) for p in panels]
    rows = [max(_n_lines(e) for e in legends[r * ncol : (r + 1) * ncol]) for r in range(nrow)]
    ratios = [3.0 + 0.13 * r + 0.55 for r in rows]
    fig = Figure(figsize=(max(4.9 * ncol, 6.4), sum(ratios)), layout="constrained")
    # the legend (curves, effects, checks) hangs below the x label; tight_layout makes room
    drop = 0.34 + 0.13 * (xlabel.count("\n") + 1)  # inches below the axes' bottom
    below = transforms.ScaledTranslation(0.0, -drop, fig.dpi_scale_trans)
    for n, (panel, entries) in enumerate(zip(panels, legends, strict=True)):
        ax = fig.add_subplot(nrow, ncol, n + 1)
        ax.set_title(" + ".join(panel) + _dimension_note(panel, points), fontsize=9)
        defined = {
            q: [pt for pt in points if pt["quantities"][q]["mean"] is not None] for q in panel
        }
        if all(len({str(pt["params"][key]) for pt in d}) < 2 for d in defined.values()):
            _undefined_panel(ax, panel[0], defined[panel[0]], points, key, short[key])
            continue
        logy = _log_y(panel, points)
        handles = []
        for i, q in enumerate(panel):
            for pts in groups.values():
                pts = sorted(pts, key=lambda pt: values.index(pt["params"][key]))
                x = np.array(
                    [
                        pt["params"][key] if numeric else values.index(pt["params"][key])
                        for pt in pts
                    ],
                    dtype=float,
                )
                m, lo, hi = _series(pts, q, logy)
                (line,) = ax.plot(x, m, marker="os^"[i % 3], linestyle=("-", "--", ":")[i % 3])
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
                handles.append(line)
        ax.set_ylabel(_y_label(panel), fontsize=8)
        ax.set_xlabel(xlabel, fontsize=8)
        if logy and ax.has_data():
            ax.set_yscale("log")
        else:  # a constant measure (a cost ratio at its budget) reads 1.2, not 1e-12 + 1.2
            ax.ticklabel_format(axis="y", useOffset=False)
            lo, hi = ax.dataLim.intervaly
            if np.isfinite([lo, hi]).all() and hi - lo <= 1e-9 * max(1.0, abs(hi)):
                pad = 0.05 * abs(hi) or 1.0
                ax.set_ylim(lo - pad, hi + pad)
        if logx:
            ax.set_xscale("log")
            ax.xaxis.set_minor_locator(ticker.NullLocator())
        ax.set_xticks(values if numeric else range(len(values)), ticks, fontsize=7)
        ax.grid(alpha=0.3)
        texts = [t for t, _ in entries]
        blanks = [ax.plot([], [], " ")[0] for _ in texts[len(handles) :]]  # check lines
        ax.legend(
            handles + blanks, texts, loc="upper left", fontsize=7.5, frameon=False,
            borderaxespad=0.0, handlelength=2.6, bbox_to_anchor=(0.0, 0.0),
            bbox_transform=ax.transAxes + below,
        )  # fmt: skip
    n_seeds = summary["seeds_per_point"]
    level = summary.get("replication", {}).get("level", 0.95)
    pairing = (
        "common random numbers" if summary.get("common_random_numbers") else "independent seeds"
    )
    width = int(fig.get_figwidth() * 12)  # characters of 10 pt per line
    title = textwrap.wrap(f"{summary['study']}: {question['title']}", width) + textwrap.wrap(
        f"mean and {100 * level:g} % CI over {n_seeds} seed(s) per point"
        + (" (one seed: no band)" if n_seeds < 2 else "")
        + f"; \u0394: paired first-last effect ({pairing})",
        width,
    )
    fig.set_figheight(sum(ratios) + 0.1 + 0.19 * len(title))
    fig.suptitle("\n".join(title), fontsize=10)
    return save(fig, plot_dir / f"{question['name']}.png", tight=False)


def _legend_entries(
    summary: dict,
    axis: list[str],
    panel: list[str],
    groups: dict,
    others: list,
    short: dict,
    ends: tuple[str, str],
) -> list[tuple[str, int]]:
    """(text, lines) per curve of the panel (measure x other values) and per check."""
    points = summary["points"]
    logy = _log_y(panel, points)
    out = []
    for q in panel:
        for g, pts in groups.items():
            group = dict(zip(others, g, strict=True))
            eff = _find_effect(summary, axis, q, pts[0]["params"])
            head = _label(q, panel, group, short, logy)
            text = effect_text(eff, quantity(q).unit, ends)
            lines = textwrap.wrap(head, _WRAP) + textwrap.wrap(text, _WRAP)
            out.append(("\n".join(lines), len(lines)))
    for name, measures in CHECK_MEASURES.items():
        check = summary.get("checks", {}).get(name)
        if check is None or not any(q in measures for q in panel):
            continue
        if "axes" in check and list(axis) not in [list(a) for a in check["axes"]]:
            continue  # the check ran along another axis (the jammer's JNR)
        lines = textwrap.wrap(check.get("short_text", check["text"]), _WRAP)
        out.append(("\n".join(lines), len(lines)))
    return out


def _n_lines(entries: list[tuple[str, int]]) -> int:
    return sum(n for _, n in entries) + len(entries) // 2


def _fit_figure(summary: dict, plot_dir: Path, short: dict[str, str]) -> Path | None:
    """The fitted K_i, t_u and C_u of every point (at most 24), if any point has a fit."""
    fitted = [pt for pt in summary["points"] if pt.get("fit")][:24]
    if not fitted:
        return None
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
    return save(fig, plot_dir / "fit_parameters.png", rect=(0, bottom, 1, 0.93))
