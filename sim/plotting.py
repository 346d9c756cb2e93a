"""Figures without pyplot: no global figure state and no GUI backend, so plots are safe in
worker processes and headless runs (``Figure.savefig`` renders with Agg)."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


def subplots(*args: Any, figsize: tuple[float, float], **kwargs: Any) -> tuple[Figure, Any]:
    """``(fig, axes)`` as ``pyplot.subplots`` returns them, on a detached Figure."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)
