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
    # a moving engagement (issue 17): eight targets of five classes crossing the
    # surveillance region at their own speeds and headings, with heading noise and one
    # manoeuvre each for the fighters; on leaving the region each is reborn at a random
    # point with a random heading (targets entering, crossing and leaving). Range, angle,
    # Doppler and aspect (hence RCS) all change; the scene "station" (scenarios/station.toml)
    # is the station-keeping package this replaced.
    def t(name, x, y, z, vx, vy, cls, rate, manoeuvres=()):
        return TargetSection(
            name,
            (x, y, z),
            (vx, vy, 0.0),
            cls,
            heading_rate_std_dps=rate,
            manoeuvres=tuple(Manoeuvre(*m) for m in manoeuvres),
        )

    return (
        t("fighter-1", -20e3, 12e3, 6000.0, 220.0, 60.0, "fighter", 2.0, ((600.0, 60.0, 3.0),)),
        t("fighter-2", 15e3, 40e3, 7000.0, -180.0, -120.0, "fighter", 2.0, ((1500.0, 45.0, -4.0),)),
        t("fighter-3", 0.0, 25e3, 4000.0, 120.0, 200.0, "fighter", 2.0),
        t("transport-1", 10e3, 50e3, 9000.0, -160.0, 0.0, "transport", 0.5),
        t("helicopter-1", -5e3, 8e3, 500.0, 50.0, 30.0, "helicopter", 4.0),
        t("missile-1", 25e3, 35e3, 3000.0, -250.0, -220.0, "missile", 1.0),
        t("uav-1", -10e3, 18e3, 2000.0, 40.0, -25.0, "uav", 3.0),
        t("transport-2", -25e3, 30e3, 8000.0, 150.0, 40.0, "transport", 0.5),
    )
