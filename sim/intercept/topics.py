"""The listening adversary's MCAP topics (docs/intercept.md, docs/runlog.md).

* ``/adversary/intercepts`` — per closed-loop epoch, per dwell: its mode, pulses emitted and
  received, receiver range, transmit gain towards the receiver, true SNR, and the means of
  the received pulses' measured amplitude, PRI and AOA;
* ``/adversary/classified`` — per closed-loop epoch: the features, the classified mode
  (U = not intercepted), the state view and the inferred state;
* ``/adversary/listener`` — once: the trained classifier and state view, both
  confusions, the EM estimate and its errors beside the label adversary's.

Replay (:func:`sim.intercept.replay_listener`) recomputes the classification and the EM
estimate from these messages alone.
"""

from __future__ import annotations

import math

import numpy as np

from sim.jsonio import to_json
from sim.log.schemas import SchemaRegistry, TopicSchema

#: the topics of the listening adversary (written only with [adversary.receiver] enabled)
LISTENER_TOPICS = ("/adversary/intercepts", "/adversary/classified", "/adversary/listener")

_NUM = {"type": ["number", "null"]}
_INT = {"type": "integer"}


def _arr(items):
    return {"type": "array", "items": items}


def _obj(props, required=None):
    return {
        "type": "object",
        "properties": props,
        "required": list(props) if required is None else required,
        "additionalProperties": False,
    }


def register_listener_topics(reg: SchemaRegistry) -> None:
    """Add the three topics' JSON schemas to ``reg``."""
    dwell = _obj(
        {
            "mode": _INT,
            "emitted": _INT,
            "received": _INT,
            "range_m": _NUM,
            "gain_db": _NUM,
            "snr_db": _NUM,
            "amplitude_dbm": _NUM,
            "pri_us": _NUM,
            "aoa_deg": _NUM,
        }
    )
    reg.register(
        TopicSchema(
            "/adversary/intercepts",
            1,
            _obj({"epoch": {"type": "integer", "minimum": 0}, "dwells": _arr(dwell)}),
            "the intercept receiver's view of every dwell of a closed-loop epoch",
        )
    )
    reg.register(
        TopicSchema(
            "/adversary/classified",
            1,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "features": _arr(_NUM),
                    "classified": _INT,
                    "view": _INT,
                    "inferred_state": _INT,
                }
            ),
            "per closed-loop epoch: intercept features, classified mode (U = not "
            "intercepted), state view and inferred state",
        )
    )
    reg.register(
        TopicSchema(
            "/adversary/listener",
            1,
            {"type": "object", "required": ["training", "estimate", "error"]},
            "the listening adversary: classifier, confusions, EM estimate and its errors "
            "beside the label adversary's (summary.json's listening_adversary)",
        )
    )


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def intercepts_message(epoch: int, ic) -> dict:
    """/adversary/intercepts of one epoch (an EpochIntercepts)."""
    return {
        "epoch": int(epoch),
        "dwells": [
            {
                "mode": int(ic.mode[k]),
                "emitted": int(ic.emitted[k]),
                "received": int(ic.received[k]),
                "range_m": _f(ic.range_m[k]),
                "gain_db": _f(ic.gain_db[k]),
                "snr_db": _f(ic.snr_db[k]),
                "amplitude_dbm": _f(ic.amplitude_dbm[k]),
                "pri_us": _f(ic.pri_us[k]),
                "aoa_deg": _f(ic.aoa_deg[k]),
            }
            for k in range(ic.mode.size)
        ],
    }


def classified_messages(items, states: np.ndarray, modes: np.ndarray, views) -> list[dict]:
    """/adversary/classified of every listened epoch."""
    return [
        {
            "epoch": int(rec.k),
            "features": [_f(v) for v in ic.features],
            "classified": int(modes[k]),
            "view": int(views[k]),
            "inferred_state": int(states[k]),
        }
        for k, (rec, ic) in enumerate(items)
    ]


def listener_message(block: dict) -> dict:
    return to_json(block)
