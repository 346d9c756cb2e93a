"""Results of the fits as JSON-ready values (the project's JSON policy, sim/jsonio.py).

Arrays keep their full shape (nested lists, never flattened); NaN becomes None (undefined:
an unvisited row, a test with no degrees of freedom) and +-inf the strings "inf" / "-inf".
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np


def json_value(x: Any) -> Any:
    """``x`` (a float, bool, int, or an array of any shape) as plain JSON types."""
    if isinstance(x, bool | int | np.bool_ | np.integer):
        return x.item() if isinstance(x, np.generic) else x
    arr = np.asarray(x)
    if arr.dtype == bool or np.issubdtype(arr.dtype, np.integer):
        return arr.tolist()
    if arr.ndim > 0:
        return [json_value(v) for v in arr]
    v = float(arr)
    if math.isnan(v):
        return None
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def fields_to_json(result: Any) -> dict[str, Any]:
    """Every field of the frozen dataclass ``result``, arrays with their shapes."""
    return {f.name: json_value(getattr(result, f.name)) for f in fields(result)}
