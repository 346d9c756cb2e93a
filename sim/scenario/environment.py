"""The environment sections of a scenario: clutter, terrain regions, jammers (DESIGN §8).

:class:`ClutterSection` builds ``physical.ClutterConfig`` (with the reflectivity of a
region), :class:`JammerSection` ``physical.JammerConfig`` as seen from the platform; the
terrain regions, jammer schedules and the surveillance region have no layer dataclass and
are defined here. Frame as in :mod:`sim.scenario.radar`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from physical import ClutterConfig, JammerConfig
from sim.scenario.fields import check, sorted_disjoint, spec


@dataclass(frozen=True)
class ClutterSection:
    """Ward-model ground clutter (constant gamma) outside the clutter regions, and options."""

    enabled: bool = spec(True, doc="false: no clutter (noise and jammers only)")
    gamma_db: float = spec(
        -15.0,
        unit="dB",
        doc="background constant-gamma reflectivity (sigma0 = gamma sin psi) outside every region",
        ge=-60,
        le=10,
    )
    n_patches: int = spec(90, doc="azimuth patches per iso-range ring", ge=8, le=10000)
    n_ambiguities: int | None = spec(
        1,
        doc="range-ambiguous rings beyond the first (omitted: all up to max_range_m)",
        ge=0,
        le=100,
    )
    max_range_m: float | None = spec(
        None,
        unit="m",
        doc="farthest clutter ring (omitted: the 4/3-earth radar horizon)",
        gt=0,
        le=1e6,
    )
    icm: str = spec(
        "gaussian",
        doc="intrinsic clutter motion taper",
        choices=("none", "gaussian", "billingsley"),
    )
    icm_velocity_std_mps: float = spec(
        0.1, unit="m/s", doc="ICM velocity spread (gaussian)", ge=0, le=10
    )
    icm_dc_to_ac: float = spec(1.0, doc="Billingsley DC/AC power ratio", ge=0, le=1e6)
    icm_shape_per_mps: float = spec(
        10.0, unit="s/m", doc="Billingsley exponential shape", gt=0, le=1000
    )
    texture_shape: float | None = spec(
        None,
        doc="K-distribution shape nu of the clutter texture (omitted: Gaussian clutter)",
        gt=0,
        le=1000,
    )

    def __post_init__(self) -> None:
        check(self)

    def to_config(self, gamma_db: float | None = None) -> ClutterConfig:
        """``physical.ClutterConfig`` with reflectivity ``gamma_db`` (default: background)."""
        return ClutterConfig(
            gamma_db=self.gamma_db if gamma_db is None else gamma_db,
            n_patches=self.n_patches,
            n_ambiguities=self.n_ambiguities,
            max_range_m=self.max_range_m,
            icm=self.icm,
            icm_velocity_std_mps=self.icm_velocity_std_mps,
            icm_dc_to_ac=self.icm_dc_to_ac,
            icm_shape_per_mps=self.icm_shape_per_mps,
            texture_shape=self.texture_shape,
        )


@dataclass(frozen=True)
class ClutterRegion:
    """A terrain patch of constant gamma: a range interval times an azimuth interval."""

    name: str = spec(doc="label (unique)")
    gamma_db: float = spec(
        unit="dB", doc="constant-gamma reflectivity in the region", ge=-60, le=10
    )
    range_min_m: float = spec(
        0.0, unit="m", doc="near edge (ground range from the platform track)", ge=0, le=1e6
    )
    range_max_m: float = spec(1e6, unit="m", doc="far edge", gt=0, le=1e6)
    azimuth_min_deg: float = spec(-180.0, unit="deg", doc="azimuth start", ge=-180, le=180)
    azimuth_max_deg: float = spec(180.0, unit="deg", doc="azimuth end", ge=-180, le=180)
    _doc_rules = ("range_min_m < range_max_m and azimuth_min_deg < azimuth_max_deg",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        if not self.range_min_m < self.range_max_m:
            out.append(
                ("range_max_m", self.range_max_m, f"must be > range_min_m = {self.range_min_m:g}")
            )
        if not self.azimuth_min_deg < self.azimuth_max_deg:
            out.append(
                (
                    "azimuth_max_deg",
                    self.azimuth_max_deg,
                    f"must be > azimuth_min_deg = {self.azimuth_min_deg:g}",
                )
            )
        return out

    def overlaps(self, other: ClutterRegion) -> bool:
        return (
            self.range_min_m < other.range_max_m
            and other.range_min_m < self.range_max_m
            and self.azimuth_min_deg < other.azimuth_max_deg
            and other.azimuth_min_deg < self.azimuth_max_deg
        )


@dataclass(frozen=True)
class JammerSection:
    """A barrage noise jammer at a fixed ground position, with an on/off schedule."""

    name: str = spec(doc="label (unique)")
    position_m: tuple[float, float, float] = spec(
        unit="m", doc="position (x, y, z)", ge=-1e6, le=1e6
    )
    jnr_db: float = spec(
        unit="dB", doc="jammer-to-noise ratio per element per pulse", ge=-20, le=100
    )
    schedule: str = spec(
        "always",
        doc="always on; on during on_intervals_s; or a random "
        "telegraph process with mean on/off durations",
        choices=("always", "intervals", "telegraph"),
    )
    on_intervals_s: tuple[tuple[float, float], ...] = spec(
        (),
        unit="s",
        doc='[[start, end], ...] on-intervals (schedule = "intervals")',
        ge=0,
    )
    mean_on_s: float = spec(30.0, unit="s", doc="mean on duration (telegraph)", gt=0, le=1e6)
    mean_off_s: float = spec(30.0, unit="s", doc="mean off duration (telegraph)", gt=0, le=1e6)
    _doc_rules = (
        'schedule = "intervals" needs a non-empty on_intervals_s, sorted and disjoint, '
        "each start < end; other schedules need it empty",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out = []
        iv = [tuple(x) for x in self.on_intervals_s]
        if self.schedule == "intervals":
            if not iv:
                out.append(("on_intervals_s", [], 'must not be empty when schedule = "intervals"'))
            else:
                bad = sorted_disjoint(iv)
                if bad:
                    out.append(("on_intervals_s", [list(x) for x in iv], bad))
        elif iv:
            out.append(
                (
                    "on_intervals_s",
                    [list(x) for x in iv],
                    f'is only used with schedule = "intervals" (schedule is {self.schedule!r})',
                )
            )
        return out

    def direction_deg(self, platform_position_m: tuple[float, float, float]) -> tuple[float, float]:
        """(azimuth, elevation) in degrees seen from the platform (frame of the module doc).

        Azimuth from broadside (+y), positive towards +x: atan2(dx, dy); elevation
        atan2(dz, horizontal distance), negative below the platform's horizon.
        """
        dx, dy, dz = (a - b for a, b in zip(self.position_m, platform_position_m, strict=True))
        return math.degrees(math.atan2(dx, dy)), math.degrees(math.atan2(dz, math.hypot(dx, dy)))

    def to_config(self, platform_position_m: tuple[float, float, float]) -> JammerConfig:
        """``physical.JammerConfig`` as seen from ``platform_position_m`` (m)."""
        az, el = self.direction_deg(platform_position_m)
        return JammerConfig(azimuth_deg=az, jnr_db=self.jnr_db, elevation_deg=el)

    def is_on(self, t_s: float) -> bool | None:
        """On at ``t_s`` for "always"/"intervals"; ``None`` for "telegraph" (random)."""
        if self.schedule == "always":
            return True
        if self.schedule == "intervals":
            return any(a <= t_s < b for a, b in self.on_intervals_s)
        return None


def _default_regions() -> tuple[ClutterRegion, ...]:
    return (
        ClutterRegion("sea", -30.0, 0.0, 20e3),
        ClutterRegion("farmland", -15.0, 20e3, 40e3),
        ClutterRegion("town", -5.0, 40e3, 60e3, -20.0, 20.0),
    )


def _default_jammers() -> tuple[JammerSection, ...]:
    # a stand-off jammer 2.5-5.5 deg off the package's bearing (docs/engine.md)
    return (JammerSection("escort", (12.2e3, 68.9e3, 8000.0), 35.0, "telegraph", (), 10.0, 20.0),)


@dataclass(frozen=True)
class EnvironmentSection:
    """Clutter (background and regions), jammers, and the surveillance region."""

    clutter: ClutterSection = spec(doc="clutter model", default_factory=ClutterSection)
    clutter_regions: tuple[ClutterRegion, ...] = spec(
        doc="terrain patches [[environment.clutter_regions]]", default_factory=_default_regions
    )
    jammers: tuple[JammerSection, ...] = spec(
        doc="jammers [[environment.jammers]]", default_factory=_default_jammers
    )
    surveillance_x_m: tuple[float, float] = spec(
        (-30e3, 30e3),
        unit="m",
        doc="along-track extent [min, max] of the surveillance region",
        ge=-1e6,
        le=1e6,
    )
    surveillance_y_m: tuple[float, float] = spec(
        (5e3, 60e3),
        unit="m",
        doc="cross-track extent [min, max] (look direction +y)",
        ge=0,
        le=1e6,
    )
    _doc_rules = (
        "clutter regions do not overlap; region and jammer names are unique",
        "surveillance extents have min < max",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        for key in ("surveillance_x_m", "surveillance_y_m"):
            v = getattr(self, key)
            if not v[0] < v[1]:
                out.append((key, list(v), "must have min < max"))
        regs = self.clutter_regions
        for k, r in enumerate(regs):
            for j in range(k):
                if r.overlaps(regs[j]):
                    out.append(
                        (
                            f"clutter_regions[{k}]",
                            r.name,
                            f"overlaps clutter_regions[{j}] ({regs[j].name!r}): gamma "
                            "would be ambiguous",
                        )
                    )
        for key, items in (("clutter_regions", regs), ("jammers", self.jammers)):
            seen: dict[str, int] = {}
            for k, it in enumerate(items):
                if it.name in seen:
                    out.append(
                        (f"{key}[{k}].name", it.name, f"duplicates {key}[{seen[it.name]}].name")
                    )
                seen.setdefault(it.name, k)
        return out

    def gamma_db_at(self, ground_range_m: float, azimuth_deg: float) -> float:
        """Constant-gamma reflectivity (dB) at a ground range and azimuth."""
        for r in self.clutter_regions:
            if (
                r.range_min_m <= ground_range_m < r.range_max_m
                and r.azimuth_min_deg <= azimuth_deg < r.azimuth_max_deg
            ):
                return r.gamma_db
        return self.clutter.gamma_db
