"""The Foxglove layout shipped with mfrsim (``sim/log/foxglove_layout.json``), written beside
each logged run as ``DIR/layout.json`` (README: open a run in Foxglove in two steps).

It opens the 3D scene (``/foxglove/scene``, following the platform), the angle-Doppler image
(``/foxglove/angle_doppler``), the log (``/foxglove/log``), Plot panels of
``/plot/epoch.sinr_db``, ``.next_state``, ``.action``, ``.resource_cost`` and
``/plot/adversary.tv_error_*``, and a State Transitions panel of ``/plot/epoch.mode`` and
``.phase``. :func:`layout_topics` lists every topic it names (tests check each is logged).
"""

from __future__ import annotations

import json
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any


def layout_bytes() -> bytes:
    """The shipped layout file, as is."""
    return (resources.files("sim.log") / "foxglove_layout.json").read_bytes()


def layout() -> dict[str, Any]:
    return json.loads(layout_bytes())


def layout_topics() -> set[str]:
    """Every topic the layout's panels name (message paths cut at the first '.')."""
    found = set()

    def walk(x: Any) -> None:
        if isinstance(x, dict):
            for v in x.values():
                walk(v)
            for k in x:
                walk(k)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, str) and re.match(r"^/(foxglove|plot)/[a-z_]+", x):
            found.add(re.match(r"^/[a-z_/]+?(?=\.|$)", x).group(0))

    walk(layout()["configById"])
    return found


def write_layout(path: str | os.PathLike[str]) -> Path:
    """Write the shipped layout to ``path`` (e.g. ``DIR/layout.json``)."""
    p = Path(path)
    p.write_bytes(layout_bytes())
    return p
