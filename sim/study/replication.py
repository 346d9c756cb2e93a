"""Sequential replication of a study (the [replication] table, docs/studies.md): keep adding
seeds until every reported effect is measured to a target precision, or a stated maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim.errors import StudyFileError

_REPLICATION_KEYS = {"target_half_width", "max_seeds", "seed_step", "level"}


def _err(path: Path, key: str, msg: str) -> StudyFileError:
    return StudyFileError(f"study {path.name}: {key}: {msg}")


def _positive_int(path: Path, key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise _err(path, key, f"must be an integer >= 1, got {v!r}")
    return v


@dataclass(frozen=True)
class Replication:
    """Sequential replication ([replication], docs/studies.md): seeds are added, ``seed_step``
    at a time, until the confidence interval (level ``level``) of every first-to-last
    effect of each swept axis on each quantity of ``target_half_width`` has at most that
    half-width, or until ``max_seeds`` seeds per point. Without targets: no seeds added."""

    target_half_width: dict[str, float] = field(default_factory=dict)
    max_seeds: int | None = None
    seed_step: int | None = None
    level: float = 0.95


def parse_replication(path: Path, table: Any, quantities: list[str], spp: int) -> Replication:
    if not isinstance(table, dict):
        raise _err(path, "[replication]", "must be a table")
    unknown = set(table) - _REPLICATION_KEYS
    if unknown:
        raise _err(
            path,
            f"replication.{sorted(unknown)[0]}",
            f"unknown key; expected {sorted(_REPLICATION_KEYS)}",
        )
    targets = table.get("target_half_width", {})
    if not isinstance(targets, dict):
        raise _err(path, "replication.target_half_width", "must be a table quantity = width")
    for name, hw in targets.items():
        if name not in quantities:
            raise _err(
                path,
                f"replication.target_half_width.{name}",
                f"is not in study.quantities {quantities}",
            )
        ok = isinstance(hw, int | float) and not isinstance(hw, bool) and math.isfinite(hw)
        if not ok or hw <= 0:
            raise _err(
                path, f"replication.target_half_width.{name}", f"must be a number > 0, got {hw!r}"
            )
    max_seeds = table.get("max_seeds")
    if max_seeds is not None:
        max_seeds = _positive_int(path, "replication.max_seeds", max_seeds)
        if max_seeds < spp:
            raise _err(
                path,
                "replication.max_seeds",
                f"must be >= study.seeds_per_point = {spp}, got {max_seeds}",
            )
    if targets and max_seeds is None:
        raise _err(path, "replication.max_seeds", "missing (needed with target_half_width)")
    step = table.get("seed_step")
    if step is not None:
        step = _positive_int(path, "replication.seed_step", step)
    level = table.get("level", 0.95)
    if isinstance(level, bool) or not isinstance(level, int | float) or not 0 < level < 1:
        raise _err(path, "replication.level", f"must be in (0, 1), got {level!r}")
    return Replication(
        target_half_width={k: float(v) for k, v in targets.items()},
        max_seeds=max_seeds,
        seed_step=step,
        level=float(level),
    )
