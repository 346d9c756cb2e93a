r"""Effects of the swept parameters as paired differences between points (docs/studies.md,
"Effects, common random numbers and sequential replication").

For a swept axis X (a key, or a linked group) with values x_0 .. x_m, every combination of
the other axes' values, and a quantity Y, the effect of X from x_a to x_b on Y is estimated
from the replicates r present at both points:

    d_r = Y(x_b, r) - Y(x_a, r),   delta = mean(d_r),
    half-width h = t_{(1+level)/2, n-1} sd(d_r) / sqrt(n),

a Student-t interval for the mean paired difference. With common random numbers the two
points of a pair share replicate r's scene, targets and jammer schedule, so d_r carries
only what X changes (and the noise of the streams X perturbs). "first-last" effects compare
x_0 with x_m (what the study reports, and what sequential replication resolves); "step"
effects compare neighbouring values (the jammer study's monotonicity check).

An effect is **resolved** when its interval excludes zero (the sign of the effect is known at
the stated level); otherwise the report says "not resolved at n seeds".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

#: kinds of effect: first to last value of an axis, or neighbouring values
KINDS = ("first-last", "step")


@dataclass(frozen=True)
class Effect:
    """The paired effect of axis ``axis`` from ``start`` to ``end`` on ``quantity``, with
    the other axes at ``others``; n pairs; delta and half_width None when undefined."""

    axis: tuple[str, ...]
    kind: str
    start: tuple
    end: tuple
    others: tuple[tuple[str, Any], ...]
    quantity: str
    n: int
    delta: float | None
    half_width: float | None
    level: float
    target: float | None = None

    @property
    def resolved(self) -> bool:
        """The interval excludes 0."""
        return self.half_width is not None and abs(self.delta) > self.half_width

    @property
    def target_reached(self) -> bool:
        """No target, or the half-width is at most the target."""
        if self.target is None:
            return True
        return self.half_width is not None and self.half_width <= self.target

    def text(self) -> str:
        """``effect of X (a -> b) on Y: ``, then :func:`estimate_text`."""
        name = "/".join(self.axis)
        span = "/".join(f"{v:g}" if isinstance(v, float) else str(v) for v in self.start)
        span += " -> " + "/".join(f"{v:g}" if isinstance(v, float) else str(v) for v in self.end)
        at = "".join(f", {k} = {v}" for k, v in self.others)
        est = estimate_text(self.delta, self.half_width, self.n, self.level, self.resolved)
        return f"effect of {name} ({span}{at}) on {self.quantity}: {est}"

    def to_dict(self) -> dict:
        return {
            "axis": list(self.axis),
            "kind": self.kind,
            "start": list(self.start),
            "end": list(self.end),
            "others": dict(self.others),
            "quantity": self.quantity,
            "n": self.n,
            "delta": self.delta,
            "half_width": self.half_width,
            "ci": None
            if self.half_width is None
            else [self.delta - self.half_width, self.delta + self.half_width],
            "level": self.level,
            "resolved": self.resolved,
            "target_half_width": self.target,
            "target_reached": self.target_reached,
            "text": self.text(),
        }


def plus_minus(delta: float, half: float) -> str:
    """``+5.10 \u00b1 0.43``: the estimate to the half-width's second significant digit."""
    if half == 0:
        return f"{delta:+.3g} \u00b1 0"
    if half < 1e-4 or abs(delta) >= 1e5:
        return f"{delta:+.2e} \u00b1 {half:.2e}"
    digits = max(0, 1 - math.floor(math.log10(half)))
    return f"{delta:+.{digits}f} \u00b1 {half:.{digits}f}"


def estimate_text(
    delta: float | None,
    half_width: float | None,
    n: int,
    level: float,
    resolved: bool,
    unit: str = "",
) -> str:
    """An effect's estimate in words, the one wording of the findings and the figures:
    ``+5.10 \u00b1 0.43 dB (6 seeds, 95 %)`` when resolved, else ``not resolved at 6 seeds
    (+0.0020 \u00b1 0.0052, 95 %)``; one pair: ``not resolved at 1 seed (+0.002 dB, no
    interval)``; no pair: ``no seed ran at both ends``."""
    if delta is None:
        return "no seed ran at both ends"
    seeds = f"{n} seed{'' if n == 1 else 's'}"
    u = f" {unit}" if unit else ""
    if half_width is None:
        return f"not resolved at {seeds} ({delta:+.3g}{u}, no interval)"
    est = f"{plus_minus(delta, half_width)}{u}"
    lvl = f"{100 * level:g} %"
    if resolved:
        return f"{est} ({seeds}, {lvl})"
    return f"not resolved at {seeds} ({est}, {lvl})"


def paired_interval(d: Sequence[float], level: float) -> tuple[float | None, float | None]:
    """(mean, Student-t half-width) of the paired differences ``d``; None where undefined
    (no pair; one pair has a mean but no interval)."""
    x = np.asarray(d, dtype=float)
    if x.size == 0:
        return None, None
    if x.size == 1:
        return float(x[0]), None
    half = float(stats.t.ppf(0.5 + level / 2.0, x.size - 1)) * float(x.std(ddof=1))
    return float(x.mean()), half / math.sqrt(x.size)


def paired_effects(
    points: Sequence[Mapping[str, Any]],
    axes: Sequence[Sequence[str]],
    values: Mapping[str, Mapping[int, Mapping[int, float | None]]],
    *,
    level: float = 0.95,
    targets: Mapping[str, float] | None = None,
) -> list[Effect]:
    """Every first-last and step effect of every axis with >= 2 values on every quantity.

    points : the sweep's points in order (their swept values, :func:`point_parameters`).
    axes : groups of keys drawn as one axis (a key, or a linked group).
    values : quantity -> point index -> replicate -> value (None: undefined there).
    targets : quantity -> target half-width of its first-last effects.
    """
    targets = targets or {}
    out: list[Effect] = []
    for axis in axes:
        axis = tuple(axis)
        levels = list(dict.fromkeys(tuple(pt[k] for k in axis) for pt in points))
        if len(levels) < 2:
            continue
        others = [k for k in (points[0] if points else {}) if k not in axis]
        groups: dict[tuple, dict[tuple, int]] = {}
        for p, pt in enumerate(points):
            g = tuple((k, pt[k]) for k in others)
            groups.setdefault(g, {})[tuple(pt[k] for k in axis)] = p
        pairs = [("first-last", levels[0], levels[-1])]
        pairs += [("step", a, b) for a, b in zip(levels[:-1], levels[1:], strict=True)]
        for g, idx in groups.items():
            for kind, a, b in pairs:
                if kind == "step" and len(levels) == 2:
                    continue  # the one step is the first-last effect
                if a not in idx or b not in idx:
                    continue
                for q, by_point in values.items():
                    ya, yb = by_point.get(idx[a], {}), by_point.get(idx[b], {})
                    d = [
                        yb[r] - ya[r]
                        for r in sorted(set(ya) & set(yb))
                        if ya[r] is not None and yb[r] is not None
                    ]
                    delta, half = paired_interval(d, level)
                    out.append(
                        Effect(
                            axis=axis,
                            kind=kind,
                            start=a,
                            end=b,
                            others=g,
                            quantity=q,
                            n=len(d),
                            delta=delta,
                            half_width=half,
                            level=level,
                            target=targets.get(q) if kind == "first-last" else None,
                        )
                    )
    return out


def record_values(
    tasks: Sequence, records: Mapping[str, dict], quantities: Sequence[str]
) -> dict[str, dict[int, dict[int, float | None]]]:
    """quantity -> point -> replicate -> value, from the finished tasks' records."""
    out: dict[str, dict[int, dict[int, float | None]]] = {q: {} for q in quantities}
    for t in tasks:
        rec = records.get(t.key)
        if rec is None:
            continue
        qs = rec["result"]["quantities"]
        for q in quantities:
            out[q].setdefault(t.point_index, {})[t.replicate] = qs.get(q)
    return out


def unresolved_targets(effects: Sequence[Effect]) -> list[Effect]:
    """The first-last effects whose interval is still wider than their target."""
    return [e for e in effects if e.kind == "first-last" and not e.target_reached]
