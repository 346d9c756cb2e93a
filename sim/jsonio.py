"""The one JSON policy of every result file (summary.json, replay.json, study points and
summaries, paper and mask summaries) and of the results carried in MCAP messages.

- finite floats are numbers; ``+inf`` and ``-inf`` are the strings ``"inf"`` and ``"-inf"``
  (a log det F of a deterministic plan is +inf, and that is a result, not a gap); NaN is
  ``null`` (undefined);
- numpy arrays become nested lists of their full shape (never flattened), numpy scalars
  the Python scalar; tuples lists; dict keys strings;
- complex numbers are refused (log real and imaginary parts separately).

The MCAP recorder's own encoder (:func:`sim.log.recorder.encode_message`, the fast C path
for the per-epoch messages) refuses non-finite numbers outright, because the topic schemas
type those fields as numbers; messages that carry results (plans, the MDP) are passed
through :func:`to_json` first (:mod:`sim.log.run_topics`).

:func:`to_json` applies it, :func:`dumps` / :func:`write_json` write it (sorted keys,
``allow_nan=False``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def _float(x: float) -> float | str | None:
    if math.isfinite(x):
        return x
    if math.isnan(x):
        return None
    return "inf" if x > 0 else "-inf"


def to_json(x: Any) -> Any:
    """``x`` in plain JSON types under the policy of the module doc."""
    if isinstance(x, dict):
        return {str(k): to_json(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_json(v) for v in x]
    if isinstance(x, np.ndarray):
        if np.iscomplexobj(x):
            raise TypeError("complex arrays are not JSON; log real and imaginary parts")
        return to_json(x.tolist())
    if isinstance(x, np.generic):
        return to_json(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, int | str):
        return x
    if isinstance(x, float):
        return _float(x)
    if isinstance(x, complex):
        raise TypeError("complex numbers are not JSON; log real and imaginary parts")
    raise TypeError(f"object of type {type(x).__name__} is not JSON serialisable")


def dumps(x: Any, *, indent: int | None = 1) -> str:
    """``to_json(x)`` as text: sorted keys, ``allow_nan=False``, a final newline when
    indented (compact, no newline, for ``indent=None``)."""
    if indent is None:
        return json.dumps(to_json(x), sort_keys=True, allow_nan=False, separators=(",", ":"))
    return json.dumps(to_json(x), indent=indent, sort_keys=True, allow_nan=False) + "\n"


def write_json(path: str | Path, x: Any) -> Path:
    """Write ``dumps(x)`` to ``path`` (same content -> same bytes)."""
    p = Path(path)
    p.write_text(dumps(x))
    return p
