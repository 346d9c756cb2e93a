"""Foxglove's well-known message types in the run log: their official schemas and builders.

The companion topics of a run (docs/runlog.md, :mod:`sim.log.foxglove_topics`) use
Foxglove's own JSON Schemas, stored byte for byte in ``sim/log/foxglove_schemas/`` (from
the npm package ``@foxglove/schemas`` 2.1.0; ``SOURCE.md`` there says how they were
extracted). :class:`WellKnownTopic` puts one on a topic: the MCAP schema record carries
the official name (``foxglove.SceneUpdate``), encoding ``jsonschema`` and the official
document, so Foxglove's 3D, Image and Log panels read the messages.

The builders below return plain dicts in Foxglove's JSON encoding: ``Time`` and
``Duration`` as ``{"sec", "nsec"}``, ``bytes`` fields base64, enums as integers.
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import jsonschema
import numpy as np

#: where the official schemas come from (also in each companion channel's metadata)
SCHEMA_SOURCE = "@foxglove/schemas 2.1.0 (npm), dist/jsonschema/index.js"
#: the well-known types the run log uses (file sim/log/foxglove_schemas/<type>.json)
WELL_KNOWN = ("FrameTransforms", "SceneUpdate", "RawImage", "Log")
#: foxglove.LogLevel and foxglove.LineType values
LOG_LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2


@cache
def official_schema_bytes(type_name: str) -> bytes:
    """The official JSON Schema of ``foxglove.<type_name>``, as published (bytes)."""
    if type_name not in WELL_KNOWN:
        raise ValueError(f"official_schema_bytes: {type_name!r} not one of {WELL_KNOWN}")
    return (resources.files("sim.log") / "foxglove_schemas" / f"{type_name}.json").read_bytes()


@dataclass(frozen=True)
class WellKnownTopic:
    """A topic carrying Foxglove's well-known type ``type_name`` (duck-types
    :class:`~sim.log.schemas.TopicSchema` for the registry and the recorder).

    topic : e.g. ``/foxglove/scene``; type_name : e.g. ``SceneUpdate``; description : one line.
    """

    topic: str
    type_name: str
    description: str = ""
    version: int = 1
    _doc: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_doc", json.loads(official_schema_bytes(self.type_name)))

    @property
    def name(self) -> str:
        """The MCAP schema name, Foxglove's: ``foxglove.<type_name>``."""
        return f"foxglove.{self.type_name}"

    @property
    def schema(self) -> dict:
        return self._doc

    def encoded(self) -> bytes:
        """The official schema document, byte for byte."""
        return official_schema_bytes(self.type_name)

    def channel_metadata(self) -> dict[str, str]:
        return {"schema_source": SCHEMA_SOURCE, "description": self.description}

    def validator(self) -> Any:
        """A validator of the official schema (its own draft; no ``$schema``: the latest)."""
        cls = jsonschema.validators.validator_for(self._doc)
        return cls(self._doc)


# ----------------------------------------------------------------------------- builders
def stamp(t_s: float) -> dict[str, int]:
    """foxglove Time / Duration of ``t_s`` seconds (>= 0), exact to the ns."""
    ns = int(round(float(t_s) * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def vec3(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def quat_z(angle_rad: float) -> dict[str, float]:
    """The unit quaternion of a rotation by ``angle_rad`` about +z."""
    h = 0.5 * float(angle_rad)
    return {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}


def quat_towards(v) -> dict[str, float]:
    """The unit quaternion turning +x towards direction ``v`` (3,) without roll: a yaw
    psi = atan2(v_y, v_x) about +z after a pitch theta = -atan2(v_z, |v_xy|) about +y,
    q = q_z(psi) q_y(theta). Closed form (no numpy: called per target and epoch)."""
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    yaw, pitch = math.atan2(vy, vx), -math.atan2(vz, math.hypot(vx, vy))
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return {"x": -sy * sp, "y": cy * sp, "z": sy * cp, "w": cy * cp}


def pose(position: dict[str, float] | None = None, orientation: dict | None = None) -> dict:
    return {
        "position": position or vec3(0.0, 0.0, 0.0),
        "orientation": orientation or {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


def rgba(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def ellipse_2d(cov) -> tuple[float, float, float]:
    """(1-sigma semi-axis major, minor, angle of the major axis from +x [rad]) of a 2x2
    position covariance [[a, b], [b, c]] (symmetrised): the square roots of its eigenvalues
    (a + c)/2 +- sqrt(((a - c)/2)^2 + b^2) and the major axis at atan2(2b, a - c)/2."""
    a, c = float(cov[0][0]), float(cov[1][1])
    b = 0.5 * (float(cov[0][1]) + float(cov[1][0]))
    m, d = 0.5 * (a + c), math.hypot(0.5 * (a - c), b)
    return math.sqrt(max(m + d, 0.0)), math.sqrt(max(m - d, 0.0)), 0.5 * math.atan2(2 * b, a - c)


def entity(
    entity_id: str,
    t_s: float,
    frame_id: str,
    *,
    lifetime_s: float = 0.0,
    frame_locked: bool = False,
    metadata: dict[str, str] | None = None,
    **primitives: list,
) -> dict[str, Any]:
    """A foxglove.SceneEntity: every primitive list present (empty unless given)."""
    out = {
        "timestamp": stamp(t_s),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": stamp(lifetime_s),
        "frame_locked": frame_locked,
        "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        out[kind] = primitives.pop(kind, [])
    out["models"] = primitives.pop("models", [])
    if primitives:
        raise ValueError(f"entity {entity_id}: unknown primitives {sorted(primitives)}")
    return out


def line(points: list[dict], color: dict, *, kind: int = LINE_STRIP, thickness: float = 2.0):
    """A foxglove.LinePrimitive in pixels (scale-invariant thickness)."""
    return {
        "type": kind,
        "pose": pose(),
        "thickness": thickness,
        "scale_invariant": True,
        "points": points,
        "color": color,
        "colors": [],
        "indices": [],
    }


def triangles(points: list[dict], color: dict) -> dict[str, Any]:
    """A foxglove.TriangleListPrimitive of one colour (3 points per triangle)."""
    return {"pose": pose(), "points": points, "color": color, "colors": [], "indices": []}


def raw_image_32fc1(t_s: float, frame_id: str, values: np.ndarray) -> dict[str, Any]:
    """A foxglove.RawImage, encoding ``32FC1`` (brightness 0 black .. 1 white), of a 2-D
    array whose row 0 is the top of the image."""
    v = np.ascontiguousarray(values, dtype="<f4")
    h, w = v.shape
    return {
        "timestamp": stamp(t_s),
        "frame_id": frame_id,
        "width": int(w),
        "height": int(h),
        "encoding": "32FC1",
        "step": 4 * int(w),
        "data": base64.b64encode(v.tobytes()).decode("ascii"),
    }


def log_message(t_s: float, level: str, message: str, name: str) -> dict[str, Any]:
    """A foxglove.Log (``file`` names the mfrsim stage, ``line`` 0)."""
    return {
        "timestamp": stamp(t_s),
        "level": LOG_LEVEL[level],
        "message": message,
        "name": name,
        "file": "mfrsim run",
        "line": 0,
    }


__all__ = [
    "LOG_LEVEL",
    "SCHEMA_SOURCE",
    "WELL_KNOWN",
    "WellKnownTopic",
    "ellipse_2d",
    "entity",
    "line",
    "log_message",
    "official_schema_bytes",
    "pose",
    "quat_towards",
    "quat_z",
    "raw_image_32fc1",
    "rgba",
    "stamp",
    "triangles",
    "vec3",
]
