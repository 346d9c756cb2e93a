"""The target sections of a scenario: trajectories (initial state, manoeuvres) and RCS.

Frame as in :mod:`sim.scenario.radar`; the engine (:mod:`sim.engine.scene`) flies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sim.scenario.fields import check, sorted_disjoint, spec

#: RCS classes of targets: mean RCS (dBsm) used unless a target sets ``rcs_dbsm``
#: (typical X-band values; Skolnik, *Radar Handbook*, 3rd ed., ch. 14).
RCS_CLASSES: dict[str, float] = {
    "uav": -15.0,
    "missile": -10.0,
    "fighter": 5.0,
    "helicopter": 10.0,
    "transport": 20.0,
}


@dataclass(frozen=True)
class Manoeuvre:
    """A coordinated turn and/or along-track acceleration over [start_s, start_s+duration_s)."""

    start_s: float = spec(unit="s", doc="start time", ge=0, le=1e7)
    duration_s: float = spec(unit="s", doc="duration", gt=0, le=1e7)
    turn_rate_dps: float = spec(
        0.0, unit="deg/s", doc="horizontal turn rate (+ = left)", ge=-30, le=30
    )
    acceleration_mps2: float = spec(
        0.0, unit="m/s^2", doc="acceleration along the velocity", ge=-100, le=100
    )

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class TargetSection:
    """One target: initial state, manoeuvres, RCS class."""

    name: str = spec(doc="label (unique)")
    position_m: tuple[float, float, float] = spec(
        unit="m", doc="initial position (x, y, z), z = altitude", ge=-1e6, le=1e6
    )
    velocity_mps: tuple[float, float, float] = spec(
        unit="m/s", doc="initial velocity", ge=-2000, le=2000
    )
    rcs_class: str = spec(
        "fighter",
        doc="RCS class (mean RCS: uav -15, missile -10, fighter "
        "5, helicopter 10, transport 20 dBsm)",
        choices=tuple(RCS_CLASSES),
    )
    rcs_dbsm: float | None = spec(
        None, unit="dBsm", doc="mean RCS (omitted: the class value)", ge=-50, le=60
    )
    swerling: int = spec(1, doc="Swerling fluctuation model (0 = steady)", choices=(0, 1, 2, 3, 4))
    aspect_depth: float = spec(
        0.5, doc="aspect modulation a of sigma(alpha) = sigma (1 - a cos 2 alpha)", ge=0, lt=1
    )
    heading_rate_std_dps: float = spec(
        0.0,
        unit="deg/s",
        doc="random-walk heading-rate spread (0 = straight between manoeuvres)",
        ge=0,
        le=10,
    )
    on_exit: str = spec(
        "respawn",
        doc="leaving the surveillance region: respawn at a random "
        "point of it (stationary scene), or leave",
        choices=("respawn", "leave"),
    )
    manoeuvres: tuple[Manoeuvre, ...] = spec(
        (), doc="[[targets.manoeuvres]] sorted, disjoint in time"
    )
    _doc_rules = (
        "z >= 0; speed |velocity_mps| <= 2000 m/s; manoeuvres sorted and disjoint",
        "the initial position lies inside the surveillance region",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if self.position_m[2] < 0:
            out.append(("position_m[2]", self.position_m[2], "altitude must be >= 0"))
        speed = math.hypot(*self.velocity_mps)
        if speed > 2000:
            out.append(
                ("velocity_mps", list(self.velocity_mps), f"speed {speed:.4g} m/s must be <= 2000")
            )
        iv = [(m.start_s, m.start_s + m.duration_s) for m in self.manoeuvres]
        bad = sorted_disjoint(iv)
        if bad:
            out.append(("manoeuvres", len(iv), bad.replace("interval", "manoeuvre")))
        return out

    @property
    def mean_rcs_dbsm(self) -> float:
        return RCS_CLASSES[self.rcs_class] if self.rcs_dbsm is None else self.rcs_dbsm


def default_targets() -> tuple[TargetSection, ...]:
    # a package of six fighters holding station relative to the platform (its velocity,
    # no heading noise) at 13.5-16.5 km and 12.5-15.5 deg: the scene's only slow hidden
    # process is then the jammer, which the SINR state observes (docs/engine.md)
    pos = (
        (2920.0, 13180.0),
        (3200.0, 13730.0),
        (3480.0, 14280.0),
        (3780.0, 14830.0),
        (4090.0, 15370.0),
        (4410.0, 15900.0),
    )
    return tuple(
        TargetSection(
            f"fighter-{i + 1}",
            (x, y, 6000.0),
            (100.0, 0.0, 0.0),
            "fighter",
            heading_rate_std_dps=0.0,
        )
        for i, (x, y) in enumerate(pos)
    )
