"""Known physical laws checked on a study's own output (docs/studies.md, "Physical sanity
inside studies"); the quantities come from :mod:`sim.study.physics`.

* ``rmb``: at every point the mean measured SMI loss minus the Reed-Mallett-Brennan
  prediction (K + 2 - NM)/(K + 1), with its Student-t interval over seeds; the law agrees
  where the interval covers 0.
* ``jammer``: along every swept axis of a jammer's ``jnr_db``, the paired step effects of
  ``jammer_beam_sinr_db`` (:mod:`sim.study.effects`); a step that resolves a *rise* of the
  SINR of targets inside the jammer's beam violates the law.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sim.study.effects import paired_effects, paired_interval


def rmb_check(
    points: Sequence[Mapping[str, Any]],
    values: Mapping[int, Mapping[int, float | None]],
    measured: Mapping[int, Mapping[int, float | None]],
    predicted: Mapping[int, Mapping[int, float | None]],
    level: float,
) -> dict | None:
    """values / measured / predicted : point -> replicate -> smi_loss_gap / _mean / _rmb."""
    rows = []
    for p, params in enumerate(points):
        gaps = [v for v in values.get(p, {}).values() if v is not None]
        if not gaps:
            continue
        mean, half = paired_interval(gaps, level)
        meas = [v for v in measured.get(p, {}).values() if v is not None]
        pred = [v for v in predicted.get(p, {}).values() if v is not None]
        rows.append(
            {
                "index": p,
                "params": dict(params),
                "n": len(gaps),
                "measured_loss": sum(meas) / len(meas),
                "rmb_loss": sum(pred) / len(pred),
                "gap": mean,
                "gap_half_width": half,
                "agrees": half is not None and abs(mean) <= half,
            }
        )
    if not rows:
        return None
    ok = sum(r["agrees"] for r in rows)
    worst = max(rows, key=lambda r: abs(r["gap"]))
    short = (
        f"RMB check: the measured mean SMI loss agrees with (K+2-NM)/(K+1) within its "
        f"{100 * level:g} % CI at {ok} of {len(rows)} points"
    )
    return {
        "law": "mean SMI loss = (K + 2 - NM) / (K + 1) (Reed-Mallett-Brennan)",
        "level": level,
        "points": rows,
        "all_agree": ok == len(rows),
        # the figures' legend line; "text" adds the largest gap (the findings, the CLI)
        "short_text": short,
        "text": (
            f"{short} (largest gap {worst['gap']:+.2e} at point {worst['index']}, measured "
            f"{worst['measured_loss']:.4f} vs {worst['rmb_loss']:.4f})"
        ),
    }


def jammer_check(
    points: Sequence[Mapping[str, Any]],
    axes: Sequence[Sequence[str]],
    values: Mapping[int, Mapping[int, float | None]],
    level: float,
) -> dict | None:
    """values : point -> replicate -> jammer_beam_sinr_db."""
    jnr_axes = [a for a in axes if any(k.endswith("jnr_db") for k in a)]
    if not jnr_axes or not values:
        return None
    effects = paired_effects(points, jnr_axes, {"jammer_beam_sinr_db": values}, level=level)
    # neighbouring JNR values; with two values the one step is the first-last effect
    steps = [e for e in effects if e.kind == "step"] or effects
    steps = [e for e in steps if e.delta is not None]
    if not steps:
        return None
    rises = [e for e in steps if e.resolved and e.delta > 0]
    highest = max(steps, key=lambda e: e.delta + (e.half_width or 0.0))
    short = (
        f"jammer check: {len(rises)} of {len(steps)} paired JNR steps resolve a rise of the "
        f"in-beam SINR ({100 * level:g} %)"
    )
    return {
        "law": "more jammer power never raises the SINR of a target inside the jammer's beam",
        "level": level,
        # the axes the check ran along: its line goes on those figures only
        "axes": [list(a) for a in jnr_axes],
        "steps": [e.to_dict() for e in steps],
        "violations": len(rises),
        "holds": not rises,
        "short_text": short,
        "text": (
            f"{short} (largest step {highest.delta:+.3g} \u00b1 "
            f"{highest.half_width or float('nan'):.3g} dB)"
        ),
    }
