"""The questions a study asks (the ``[[questions]]`` tables of a study file; docs/studies.md,
"Questions and figures"): one figure per question, the question's measures against one
swept axis, with the paired first-last effect of that axis written on the figure.

::

    [[questions]]
    title = "Does the jammer's power lower the SINR?"
    name = "sinr"                        # the figure DIR/plots/sinr.png (default q1, q2, ...)
    axis = "environment.jammers.0.jnr_db"  # a swept key (any key of a linked group: the
                                         # group); needed when the study sweeps >1 axis
    measures = [["sinr_mean_db", "jammer_beam_sinr_db"], "entropy_rate"]
    x_scale = "auto"                     # "auto" (log where the sweep is geometric),
                                         # "linear" or "log"

``measures``: one panel per entry; a name is a panel of its own, a list of names shares one
panel (they must have the same unit). Every name must be in ``study.quantities`` (its
effects are computed only there). Without ``[[questions]]`` the study gets one figure per
swept axis with every quantity as a panel (:func:`default_questions`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.errors import study_file_error as _err
from sim.study.quantities import quantity

X_SCALES = ("auto", "linear", "log")
_KEYS = {"title", "name", "axis", "measures", "x_scale"}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
#: file names the report writes itself
_RESERVED = {"fit_parameters"}


@dataclass(frozen=True)
class Question:
    """name : the figure's file stem; title : the question; axis : the swept keys of its x
    axis (a key, or a linked group); panels : the measures, one tuple per panel;
    x_scale : "auto", "linear" or "log"; stated : written in the study file (False: the
    default figure of every quantity against an axis)."""

    name: str
    title: str
    axis: tuple[str, ...]
    panels: tuple[tuple[str, ...], ...]
    x_scale: str = "auto"
    stated: bool = True

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "title": self.title,
            "axis": list(self.axis),
            "panels": [list(p) for p in self.panels],
            "x_scale": self.x_scale,
            "stated": self.stated,
        }


def default_questions(axes: Sequence[Sequence[str]], quantities: Sequence[str]) -> list[Question]:
    """One figure per swept axis, every quantity a panel (the figure of a study file that
    states no questions): named ``vs_<first key>``."""
    return [
        Question(
            name="vs_" + ax[0].replace(".", "_"),
            title="every quantity against " + ax[0],
            axis=tuple(ax),
            panels=tuple((q,) for q in quantities),
            stated=False,
        )
        for ax in axes
    ]


def parse_questions(
    path: Path,
    tables: Any,
    quantities: Sequence[str],
    axes: Sequence[Sequence[str]],
    parameters: dict[str, tuple],
) -> tuple[Question, ...]:
    """The ``[[questions]]`` array of ``path``; errors name the table, the key and the value.

    axes : the sweep's axes (keys drawn as one axis); parameters : key -> swept values.
    """
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise _err(path, "questions", "must be an array of tables [[questions]]")
    swept = [tuple(a) for a in axes if len(parameters[a[0]]) >= 2]
    out: list[Question] = []
    for n, table in enumerate(tables):
        where = f"questions[{n}]"
        unknown = set(table) - _KEYS
        if unknown:
            raise _err(
                path, f"{where}.{sorted(unknown)[0]}", f"unknown key; expected {sorted(_KEYS)}"
            )
        title = table.get("title")
        if not isinstance(title, str) or not title.strip():
            raise _err(path, f"{where}.title", f"must be a non-empty string, got {title!r}")
        name = table.get("name", f"q{n + 1}")
        if not isinstance(name, str) or not _NAME.fullmatch(name) or name in _RESERVED:
            raise _err(
                path,
                f"{where}.name",
                f"must be a file stem of letters, digits, '_' and '-' (not "
                f"{sorted(_RESERVED)}), got {name!r}",
            )
        if name in {q.name for q in out}:
            raise _err(path, f"{where}.name", f"{name!r} names an earlier question too")
        axis = _axis(path, where, table.get("axis"), axes, swept, parameters)
        panels = _panels(path, where, table.get("measures"), quantities)
        x_scale = table.get("x_scale", "auto")
        if x_scale not in X_SCALES:
            raise _err(path, f"{where}.x_scale", f"{x_scale!r} is not one of {X_SCALES}")
        values = parameters[axis[0]]
        positive = all(
            isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in values
        )
        if x_scale == "log" and not positive:
            raise _err(
                path, f"{where}.x_scale", f"'log' needs positive numbers; {axis[0]} takes {values}"
            )
        out.append(Question(name, title.strip(), axis, panels, x_scale))
    return tuple(out)


def _axis(
    path: Path,
    where: str,
    key: Any,
    axes: Sequence[Sequence[str]],
    swept: list[tuple[str, ...]],
    parameters: dict[str, tuple],
) -> tuple[str, ...]:
    if key is None:
        if len(swept) == 1:
            return swept[0]
        names = [a[0] for a in swept]
        raise _err(path, f"{where}.axis", f"missing: the study sweeps {len(swept)} axes {names}")
    group = next((tuple(a) for a in axes if key in a), None)
    if group is None:
        keys = [k for a in axes for k in a]
        raise _err(path, f"{where}.axis", f"{key!r} is not a swept key; swept: {keys}")
    if group not in swept:  # only a --quick variant may leave an axis one value
        raise _err(
            path,
            f"{where}.axis",
            f"{key!r} takes one value {list(parameters[group[0]])} in the sweep: nothing to "
            "draw against; sweep it over two values or more",
        )
    return group


def _panels(
    path: Path, where: str, raw: Any, quantities: Sequence[str]
) -> tuple[tuple[str, ...], ...]:
    key = f"{where}.measures"
    if not isinstance(raw, list) or not raw:
        raise _err(path, key, f"must be a non-empty list of quantity names, got {raw!r}")
    panels, seen = [], set()
    for entry in raw:
        names = [entry] if isinstance(entry, str) else entry
        if not isinstance(names, list) or not names or not all(isinstance(s, str) for s in names):
            raise _err(path, key, f"an entry must be a name or a list of names, got {entry!r}")
        for s in names:
            if s not in quantities:
                raise _err(path, key, f"{s!r} is not in study.quantities {list(quantities)}")
            if s in seen:
                raise _err(path, key, f"{s!r} appears twice")
            seen.add(s)
        units = {quantity(s).unit for s in names}
        if len(units) > 1:
            raise _err(
                path, key, f"the panel {names} mixes units {sorted(units)}; give each its own panel"
            )
        panels.append(tuple(names))
    return tuple(panels)
