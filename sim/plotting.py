"""Figures without pyplot: no global figure state and no GUI backend, so plots are safe in
worker processes and headless runs (``Figure.savefig`` renders with Agg).

House conventions for every PNG the commands write: axis labels carry their unit in
parentheses (categorical axes name their categories in the tick labels), a colour that
encodes a value has a labelled colour bar, no text is smaller than :data:`MIN_FONT_PT` at
:data:`DPI`, and the SINR state bins are labelled by their dB edges (:func:`bin_labels`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

#: saved resolution of every figure (dots per inch)
DPI = 100
#: smallest font (points at :data:`DPI`) on any figure: 7 pt at 100 dpi is ~10 px high
MIN_FONT_PT = 7.0


def subplots(
    *args: Any, figsize: tuple[float, float], layout: str | None = None, **kwargs: Any
) -> tuple[Figure, Any]:
    """``(fig, axes)`` as ``pyplot.subplots`` returns them, on a detached Figure
    (``layout="constrained"`` for figures with shared colour bars; save with ``tight=False``)."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*args, **kwargs)


def save(
    fig: Figure,
    path: Path,
    *,
    rect: tuple[float, float, float, float] | None = None,
    tight: bool = True,
) -> Path:
    """Write ``fig`` at :data:`DPI`, laid out by ``tight_layout`` inside ``rect`` unless
    ``tight`` is False (a figure with hand-placed axes, e.g. a shared colour bar)."""
    if tight:
        fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=DPI)
    return path


def bin_labels(
    grid: Mapping[str, Any], bins: Sequence[int], bin_map: Sequence[int] | None = None
) -> list[str]:
    """dB ranges of SINR states (``grid``: the summary's ``state_grid``, uniform bins over
    [lo_db, hi_db], the outer two open as :class:`control.StateGrid` clips them):
    e.g. ``"<7"``, ``"7-14"``, ``">=28"`` (all in dB). ``bins``: each state's SINR bin;
    ``bin_map`` (the MDP's bin -> state): a state then spans every grid bin that maps to a
    state of its SINR bin (rarer bins merged into it), not only its own bin."""
    n = int(grid["n_bins"])
    e = np.linspace(float(grid["lo_db"]), float(grid["hi_db"]), n + 1)
    out = []
    for b in bins:
        b = int(b)
        lo = hi = b
        if bin_map is not None:
            group = [k for k in range(n) if int(bins[int(bin_map[k])]) == b] or [b]
            lo, hi = min(group), max(group)
        if lo == 0 and hi == n - 1:
            out.append("all")
        elif lo == 0:
            out.append(f"<{e[hi + 1]:g}")
        elif hi == n - 1:
            out.append(f"\u2265{e[lo]:g}")
        else:
            out.append(f"{e[lo]:g}\u2013{e[hi + 1]:g}")
    return out
