"""Versioned JSON Schemas for the run log's topics (DESIGN §7).

Each topic of an MCAP run log carries one JSON Schema (``jsonschema`` schema encoding,
``json`` message encoding, so Foxglove can open the file). A schema has a version: the
MCAP schema name is ``mfrsim<topic with dots>.v<version>`` (``/control/epoch`` version 1
-> ``mfrsim.control.epoch.v1``) and the JSON document carries the same ``$id`` and a
``version`` annotation. Changing a topic's message layout means a new version.

:class:`SchemaRegistry` maps topic -> :class:`TopicSchema`. :func:`default_registry`
returns a fresh registry holding the layer topics below; the engine registers its own
topics (or newer versions) on its copy with :meth:`SchemaRegistry.register`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import jsonschema

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
_TOPIC_RE = re.compile(r"^(/[a-z][a-z0-9_]*)+$")


def schema_name(topic: str, version: int) -> str:
    """MCAP schema name of ``topic`` at ``version``: ``/a/b`` v2 -> ``mfrsim.a.b.v2``."""
    return "mfrsim" + topic.replace("/", ".") + f".v{version}"


@dataclass(frozen=True)
class TopicSchema:
    """One topic's message schema.

    topic : str, e.g. ``/control/epoch`` (lower-case path segments).
    version : int >= 1, bumped whenever the message layout changes.
    schema : JSON Schema (draft 2020-12) of one message, a JSON object.
    description : one line, shown in the MCAP channel metadata.
    """

    topic: str
    version: int
    schema: Mapping[str, Any]
    description: str = ""
    _encoded: bytes = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.topic, str) or not _TOPIC_RE.match(self.topic):
            raise ValueError(
                f"TopicSchema: topic {self.topic!r} must look like '/layer/name' "
                "(lower-case letters, digits, underscores)"
            )
        if isinstance(self.version, bool) or not isinstance(self.version, int) or self.version < 1:
            raise ValueError(
                f"TopicSchema {self.topic}: version {self.version!r} must be an int >= 1"
            )
        if not isinstance(self.schema, Mapping) or self.schema.get("type") != "object":
            raise ValueError(
                f"TopicSchema {self.topic}: schema must be a JSON Schema with type 'object'"
            )
        doc = {
            "$schema": JSON_SCHEMA_DIALECT,
            "$id": self.name,
            "title": self.name,
            "version": self.version,
            **({"description": self.description} if self.description else {}),
            **{k: v for k, v in self.schema.items() if k not in ("$schema", "$id", "title")},
        }
        try:
            jsonschema.Draft202012Validator.check_schema(doc)
        except jsonschema.SchemaError as exc:
            raise ValueError(
                f"TopicSchema {self.topic}: invalid JSON Schema: {exc.message}"
            ) from None
        object.__setattr__(self, "schema", doc)
        object.__setattr__(self, "_encoded", json.dumps(doc, sort_keys=True).encode())

    @property
    def name(self) -> str:
        """MCAP schema name, ``mfrsim.<layer>.<name>.v<version>``."""
        return schema_name(self.topic, self.version)

    def encoded(self) -> bytes:
        """The schema document as UTF-8 JSON bytes (what goes into the MCAP Schema record)."""
        return self._encoded

    def validator(self) -> Any:
        """A ``jsonschema.Draft202012Validator`` for messages of this topic."""
        return jsonschema.Draft202012Validator(self.schema)


class SchemaRegistry:
    """Topic -> :class:`TopicSchema`. Not shared between runs: take a copy per recorder."""

    def __init__(self, schemas: Mapping[str, TopicSchema] | None = None) -> None:
        self._schemas: dict[str, TopicSchema] = dict(schemas or {})

    def register(self, topic_schema: TopicSchema, *, replace: bool = False) -> TopicSchema:
        """Add ``topic_schema``; an existing topic needs ``replace=True`` and a higher version."""
        old = self._schemas.get(topic_schema.topic)
        if old is not None:
            if not replace:
                raise ValueError(
                    f"SchemaRegistry: topic {topic_schema.topic} already has "
                    f"{old.name}; pass replace=True to register {topic_schema.name}"
                )
            if topic_schema.version <= old.version:
                raise ValueError(
                    f"SchemaRegistry: replacing {old.name} needs a higher version, "
                    f"got {topic_schema.version}"
                )
        self._schemas[topic_schema.topic] = topic_schema
        return topic_schema

    def __getitem__(self, topic: str) -> TopicSchema:
        try:
            return self._schemas[topic]
        except KeyError:
            raise KeyError(
                f"no schema registered for topic {topic!r}; known: {sorted(self._schemas)}"
            ) from None

    def __contains__(self, topic: object) -> bool:
        return topic in self._schemas

    def __iter__(self) -> Iterator[str]:
        return iter(self._schemas)

    def __len__(self) -> int:
        return len(self._schemas)

    def copy(self) -> SchemaRegistry:
        return SchemaRegistry(self._schemas)


# ---------------------------------------------------------------------------------------
# The layer topics. Nullable numbers use {"type": ["number", "null"]}: JSON has no NaN/inf,
# so "no value" (e.g. the SINR of an epoch without detections) is null.
_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_INT0 = {"type": "integer", "minimum": 0}


def _arr(items: Mapping[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": dict(items)}


def _obj(properties: Mapping[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": dict(properties),
        "required": list(properties) if required is None else required,
        "additionalProperties": False,
    }


def _layer_topics() -> list[TopicSchema]:
    return [
        TopicSchema(
            "/physical/cpi",
            1,
            _obj(
                {
                    "epoch": _INT0,
                    "dwell": _INT0,
                    "mode": {"type": "string"},
                    "beam_azimuth_deg": _NUM,
                    "n_pulses": {"type": "integer", "minimum": 1},
                    "n_range_bins": {"type": "integer", "minimum": 1},
                    "training_cells": _INT0,
                    "clutter_rank": _INT0,
                    "peak_power_w": _NUM,
                    "range_m": _arr(_NUM),
                    "sinr_db": _arr(_NUM_OR_NULL),
                    "statistic": _arr(_NUM_OR_NULL),
                },
                required=["epoch", "dwell", "mode", "beam_azimuth_deg", "n_pulses"],
            ),
            "one coherent processing interval of one beam (fast timescale l)",
        ),
        TopicSchema(
            "/physical/detections",
            1,
            _obj(
                {
                    "epoch": _INT0,
                    "dwell": _INT0,
                    "detections": _arr(
                        _obj(
                            {
                                "range_m": _NUM,
                                "azimuth_deg": _NUM,
                                "range_rate_mps": _NUM,
                                "sinr_db": _NUM,
                                "statistic": _NUM,
                                "target": {"type": ["integer", "null"]},
                            },
                            required=["range_m", "azimuth_deg", "sinr_db"],
                        )
                    ),
                }
            ),
            "detections of one dwell (LR-ANMF threshold crossings)",
        ),
        TopicSchema(
            "/tracking/tracks",
            2,
            _obj(
                {
                    "epoch": _INT0,
                    "tracks": _arr(
                        _obj(
                            {
                                "id": _INT0,
                                "status": {"enum": ["tentative", "confirmed", "deleted"]},
                                "state": _arr(_NUM),
                                "covariance_diag": _arr(_NUM),
                                # v2: the (x, y) block of P, for 1-sigma ellipses
                                "position_covariance_m2": _arr(_arr(_NUM)),
                                "class": {"type": ["string", "null"]},
                                "nis": _NUM_OR_NULL,
                            },
                            required=["id", "status", "state"],
                        )
                    ),
                }
            ),
            "track table after the epoch's updates (intermediate timescale q)",
        ),
        TopicSchema(
            "/control/epoch",
            1,
            _obj(
                {
                    "epoch": _INT0,
                    "phase": {"enum": ["exploration", "closed_loop"]},
                    "state": _INT0,
                    "action": _INT0,
                    "action_label": {"type": "string"},
                    "sinr_db": _NUM_OR_NULL,
                    "cost": _NUM,
                    "next_state": {"type": ["integer", "null"], "minimum": 0},
                },
                required=["epoch", "phase", "state", "action", "sinr_db", "cost"],
            ),
            "one decision epoch: SINR-bin state, action, measured SINR, cost (slow timescale k)",
        ),
        TopicSchema(
            "/control/plan",
            1,
            _obj(
                {
                    "epoch": _INT0,
                    "kind": {"type": "string"},
                    "policy": _arr(_arr(_NUM)),
                    "occupation": _arr(_arr(_NUM)),
                    "average_cost": _NUM,
                    "logdet_fisher": _NUM_OR_NULL,
                    "fisher_form": {"type": "string"},
                },
                required=["epoch", "kind", "policy"],
            ),
            "a sensing plan mu(u|i) (X, U) and its occupation measure pi (X, U)",
        ),
        TopicSchema(
            "/adversary/estimate",
            1,
            _obj(
                {
                    "epoch": _INT0,
                    "estimator": {"type": "string"},
                    "n_samples": _INT0,
                    "policy": _arr(_arr(_NUM)),
                    "tv_error": _NUM_OR_NULL,
                    "unvisited_rows": _INT0,
                },
                required=["epoch", "estimator", "n_samples"],
            ),
            "the adversary's estimate of the plan from the observed (x_k, u_k)",
        ),
    ]


def default_registry() -> SchemaRegistry:
    """A new registry holding the layer topics (``/physical/cpi`` ... ``/adversary/estimate``)."""
    return SchemaRegistry({ts.topic: ts for ts in _layer_topics()})
