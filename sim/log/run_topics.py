r"""The topics of a run log and the messages ``mfrsim run`` writes (DESIGN §7, docs/runlog.md).

:func:`run_registry` is the default layer topics plus the engine's (new topics v1, extended
ones v2). :class:`EpochLogger` is an engine observer (``Engine(observers=...)``) that turns
each epoch into /physical/dwells, /physical/detections, /tracking/tracks, /control/epoch
and /truth/targets messages; :func:`write_analysis` writes the empirical MDP, the plans and
the adversary's estimate.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import numpy as np

from sim.jsonio import to_json
from sim.log.foxglove_topics import COMPANION_TOPICS, companion_schemas
from sim.log.recorder import Recorder
from sim.log.schemas import SchemaRegistry, TopicSchema, default_registry


def _num():
    return {"type": "number"}


def _nnum():
    return {"type": ["number", "null"]}


def _arr(items):
    return {"type": "array", "items": items}


def _obj(props, required=None, extra=False):
    return {
        "type": "object",
        "properties": props,
        "required": list(props) if required is None else required,
        "additionalProperties": extra,
    }


_LOGDETS = {"type": "object", "additionalProperties": {"type": ["number", "string"]}}


#: the topics ``mfrsim run`` writes (``run.log_topics`` selects among them)
RUN_TOPICS = (
    "/physical/dwells",
    "/physical/detections",
    "/physical/cpi",  # written in the full-CPI fidelity only
    "/tracking/tracks",
    "/control/epoch",
    "/truth/targets",
    "/control/mdp",
    "/control/plan",
    "/adversary/estimate",
    "/run/summary",
)


class TopicSelection:
    """A :class:`Recorder` that writes only the ``topics`` selected (``run.log_topics``,
    resolved by :func:`resolve_log_topics`); every other attribute is the recorder's."""

    def __init__(self, recorder: Recorder, topics: tuple[str, ...] = ()) -> None:
        issues = log_topics_issues(topics)
        if issues:
            raise ValueError("log_topics: " + "; ".join(f"{k} = {v!r} {w}" for k, v, w in issues))
        self.recorder = recorder
        self.topics = resolve_log_topics(topics)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.recorder, name)

    def write(self, topic: str, message: Any, **kw: Any) -> None:
        if topic in self.topics:
            self.recorder.write(topic, message, **kw)

    def write_encoded(self, topic: str, data: bytes, **kw: Any) -> None:
        if topic in self.topics:
            self.recorder.write_encoded(topic, data, **kw)


def topic_groups() -> dict[str, tuple[str, ...]]:
    """The groups ``run.log_topics`` may name: ``mfrsim``, every mfrsim topic (replay's
    source, with the listener's ``sim.intercept.LISTENER_TOPICS``), and ``foxglove``, the
    companion topics in Foxglove's types (``sim.log.foxglove_topics``)."""
    from sim.intercept.topics import LISTENER_TOPICS  # here: sim.intercept imports sim.log

    return {"mfrsim": RUN_TOPICS + LISTENER_TOPICS, "foxglove": COMPANION_TOPICS}


def all_topics() -> tuple[str, ...]:
    """Every topic a run can write (both groups)."""
    g = topic_groups()
    return g["mfrsim"] + g["foxglove"]


def _expand(entry: str) -> tuple[str, ...] | None:
    name = entry[1:] if entry.startswith("-") else entry
    groups = topic_groups()
    if name in groups:
        return groups[name]
    return (name,) if name in all_topics() else None


def log_topics_issues(entries) -> list[tuple[str, Any, str]]:
    """(key, value, why) for every bad ``run.log_topics`` entry (see :func:`resolve_log_topics`)."""
    out = []
    for k, t in enumerate(entries):
        if not isinstance(t, str) or _expand(t) is None:
            out.append(
                (
                    f"log_topics[{k}]",
                    t,
                    f"is not a topic of a run (one of {list(all_topics())}), a group "
                    f"{sorted(topic_groups())}, or one of these after '-' (drop it)",
                )
            )
    if len(set(entries)) != len(entries):
        out.append(("log_topics", list(entries), "must not repeat a topic"))
    return out


def resolve_log_topics(entries) -> frozenset[str]:
    """The topics ``run.log_topics`` selects: the union of its topics and groups
    (``"mfrsim"``, ``"foxglove"``), minus those given with a leading ``-``; with no topic or
    group selected (empty, or only drops), every topic minus the drops."""
    keep = [t for t in entries if not t.startswith("-")]
    drop = [t for t in entries if t.startswith("-")]
    sel = {x for t in keep for x in _expand(t)} if keep else set(all_topics())
    for t in drop:
        sel -= set(_expand(t))
    return frozenset(sel)


def run_registry() -> SchemaRegistry:
    """The default layer topics plus the engine's (new topics v1, extended ones v2) and
    the companion topics (:func:`sim.log.foxglove_topics.companion_schemas`); a fresh copy
    of one registry built once per process (checking 17 schemas against the 2020-12
    meta-schema takes ~0.3 s)."""
    return _run_registry().copy()


@functools.cache
def _run_registry() -> SchemaRegistry:
    reg = default_registry().copy()
    reg.register(
        TopicSchema(
            "/physical/dwells",
            1,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "phase": {"type": "string"},
                    "mode": {"type": "string"},
                    "dwells": _arr(
                        _obj(
                            {
                                "frame": {"type": "integer", "minimum": 0},
                                "look_deg": _num(),
                                "n_pulses": {"type": "integer", "minimum": 1},
                                "track_id": {"type": "integer"},
                                "targets": _arr({"type": "integer"}),
                                "snr_db": _arr(_num()),
                                "sinr_opt_db": _arr(_num()),
                                "sinr_db": _arr(_num()),
                                "detected": _arr({"type": "boolean"}),
                                "n_false_alarms": {"type": "integer", "minimum": 0},
                                "background": {"type": "boolean"},
                            }
                        )
                    ),
                }
            ),
            "every CPI of one epoch: look, pulses, illuminated targets and their SINRs",
        )
    )
    reg.register(
        TopicSchema(
            "/physical/cpi",
            2,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "cells": _arr(
                        _obj(
                            {
                                "dwell": {"type": "integer", "minimum": 0},
                                "target": {"type": "integer"},
                                "detector": {"type": "string"},
                                "range_bins": _arr({"type": "integer"}),
                                "statistics": _arr(_num()),
                                "thresholds": _arr(_num()),
                                "ranks": _arr({"type": "integer"}),
                                "detected": {"type": "boolean"},
                                "sinr_db": _num(),
                            }
                        )
                    ),
                }
            ),
            "full CPI only: per illuminated target the detector's statistic in each range bin "
            "under test (physical.process_cpi), its threshold, the LR-ANMF rank",
        ),
        replace=True,
    )
    reg.register(
        TopicSchema(
            "/physical/detections",
            2,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "detections": _arr(
                        _obj(
                            {
                                "dwell": {"type": "integer", "minimum": 0},
                                "target": {"type": ["integer", "null"]},
                                "range_m": _num(),
                                "azimuth_deg": _num(),
                                "range_rate_mps": _num(),
                                "sinr_db": _num(),
                                "background": {"type": "boolean"},
                            }
                        )
                    ),
                }
            ),
            "the epoch's detections (global azimuth, ground range); target null = false alarm",
        ),
        replace=True,
    )
    reg.register(
        TopicSchema(
            "/control/epoch",
            2,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "phase": {"enum": ["warmup", "exploration", "closed_loop"]},
                    "t_s": _num(),
                    "state": {"type": "integer", "minimum": -1},
                    "action": {"type": "integer", "minimum": 0},
                    "action_label": {"type": "string"},
                    "sinr_db": _num(),
                    "next_state": {"type": "integer", "minimum": 0},
                    "resource_cost": _num(),
                    "time_used_s": _num(),
                    "energy_j": _num(),
                    "n_detections": {"type": "integer", "minimum": 0},
                    "platform_position_m": _arr(_num()),
                },
                required=[
                    "epoch",
                    "phase",
                    "t_s",
                    "state",
                    "action",
                    "action_label",
                    "sinr_db",
                    "next_state",
                    "resource_cost",
                    "time_used_s",
                    "energy_j",
                    "n_detections",
                ],
            ),
            "one decision epoch: SINR bin x_k (-1 before the first), u_k, rho_k, C_u,k, x_{k+1}",
        ),
        replace=True,
    )
    reg.register(
        TopicSchema(
            "/control/mdp",
            1,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "mdp": {"type": "object"},
                    "markov_test": {"type": "object"},
                    "markov_test_previous_action": {"type": "object"},
                }
            ),
            "the empirical MDP: P, intervals, c, counts (control.EmpiricalMDP.to_dict)",
        )
    )
    reg.register(
        TopicSchema(
            "/control/plan",
            2,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "kind": {"type": "string"},
                    "bins": _arr({"type": "integer"}),
                    "policy": _arr(_arr(_num())),
                    "occupation": _arr(_arr(_num())),
                    "average_cost": _num(),
                    "logdet": _LOGDETS,
                    "info": {"type": "object"},
                }
            ),
            "a sensing plan mu(u|i) (X, U), occupation pi, cost and log det F in every form",
        ),
        replace=True,
    )
    reg.register(
        TopicSchema(
            "/adversary/estimate",
            2,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "estimator": {"type": "string"},
                    "n_samples": {"type": "integer", "minimum": 0},
                    "policy": _arr(_arr(_num())),
                    "P": _arr(_arr(_arr(_num()))),
                    "tv_error_policy": _num(),
                    "tv_error_P": _num(),
                    "unvisited_rows": {"type": "integer", "minimum": 0},
                }
            ),
            "the adversary's count MLE from the closed-loop (x_k, u_k) and its TV errors",
        ),
        replace=True,
    )
    vec3 = {"type": "array", "items": _num(), "minItems": 3, "maxItems": 3}
    reg.register(
        TopicSchema(
            "/truth/targets",
            1,
            _obj(
                {
                    "epoch": {"type": "integer", "minimum": 0},
                    "t_s": _num(),
                    "platform": _obj({"position_m": vec3, "velocity_mps": vec3}),
                    "targets": _arr(
                        _obj(
                            {
                                "id": {"type": "integer"},
                                "position_m": vec3,
                                "velocity_mps": vec3,
                                "rcs_m2": {"type": "number", "minimum": 0},
                                "swerling": {"type": "integer"},
                            }
                        )
                    ),
                }
            ),
            "ground truth (never measured): platform and targets at the epoch's last track "
            "update, ground frame, mean RCS at the aspect towards the platform",
        )
    )
    for ts in companion_schemas():
        reg.register(ts)
    reg.register(
        TopicSchema(
            "/run/summary",
            1,
            _obj({"summary": {"type": "object"}}),
            "the run's summary.json content, for replay comparison",
        )
    )
    from sim.intercept.topics import register_listener_topics  # sim.intercept imports sim.log

    register_listener_topics(reg)
    return reg


class EpochLogger:
    """Engine observer: each epoch's messages (nothing when ``rec`` is None); ``seconds``
    is the wall time spent writing (console only)."""

    def __init__(self, rec: Recorder | None, labels: tuple[str, ...]) -> None:
        self.rec, self.labels = rec, labels
        self.seconds = 0.0

    def __call__(self, r) -> None:
        """Write epoch record ``r`` (:class:`sim.engine.EpochRecord`)."""
        if self.rec is None:
            return
        t0 = time.perf_counter()
        rec, res, k = self.rec, r.result, r.k
        t = res.t_s
        rec.write(
            "/physical/dwells",
            {
                "epoch": k,
                "phase": r.phase,
                "mode": self.labels[r.action],
                "dwells": [
                    {
                        "frame": d.frame,
                        "look_deg": math.degrees(d.look_rad),
                        "n_pulses": d.n_pulses,
                        "track_id": d.track_id,
                        "targets": d.target_ids,  # tuples: JSON arrays as they are
                        "snr_db": d.snr_db,
                        "sinr_opt_db": d.sinr_opt_db,
                        "sinr_db": d.sinr_db,
                        "detected": d.detected,
                        "n_false_alarms": d.n_false_alarms,
                        "background": d.background,
                    }
                    for d in res.dwells
                ],
            },
            time_s=t,
        )
        cells = [
            {
                "dwell": i,
                "target": tid,
                "detector": o.detector,
                "range_bins": [first + int(b) for b in o.bins],
                "statistics": [float(x) for x in o.statistics],
                "thresholds": [float(x) for x in o.thresholds],
                "ranks": [int(x) for x in o.ranks],
                "detected": o.detected,
                "sinr_db": 10.0 * math.log10(max(o.sinr, 1e-30)),
            }
            for i, d in enumerate(res.dwells)
            for tid, first, o in d.cpi
        ]
        if cells:
            rec.write("/physical/cpi", {"epoch": k, "cells": cells}, time_s=t)
        rec.write(
            "/physical/detections",
            {
                "epoch": k,
                "detections": [
                    {
                        "dwell": d.dwell,
                        "target": None if d.target_id < 0 else d.target_id,
                        "range_m": d.range_m,
                        "azimuth_deg": math.degrees(d.azimuth_rad),
                        "range_rate_mps": d.range_rate_mps,
                        "sinr_db": d.sinr_db,
                        "background": d.background,
                    }
                    for d in res.detections
                ],
            },
            time_s=t,
        )
        rec.write(
            "/tracking/tracks",
            {
                "epoch": k,
                "tracks": [
                    {
                        "id": tr.track_id,
                        "status": tr.status,
                        "state": tr.x.tolist(),
                        "covariance_diag": np.diag(tr.P).tolist(),
                        "position_covariance_m2": tr.position_cov.tolist(),
                        "class": tr.most_likely_class,
                        "nis": tr.nis,
                    }
                    for tr in res.tracks
                ],
            },
            time_s=t,
        )
        rec.write(
            "/control/epoch",
            {
                "epoch": k,
                "phase": r.phase,
                "t_s": t,
                "state": r.state_bin,
                "action": r.action,
                "action_label": self.labels[r.action],
                "sinr_db": r.sinr_db,
                "next_state": r.next_bin,
                "resource_cost": r.resource_cost,
                "time_used_s": res.time_used_s,
                "energy_j": res.energy_j,
                "n_detections": len(res.detections),
                "platform_position_m": [float(v) for v in res.platform_position_m],
            },
            time_s=t,
        )
        if res.truth is not None:
            rec.write("/truth/targets", truth_message(k, res.truth), time_s=t)
        self.seconds += time.perf_counter() - t0


def truth_message(k: int, truth) -> dict[str, Any]:
    """The /truth/targets message of epoch ``k`` (:class:`sim.engine.Truth`)."""
    return {
        "epoch": k,
        "t_s": truth.t_s,
        "platform": {
            "position_m": truth.platform_position_m.tolist(),
            "velocity_mps": truth.platform_velocity_mps.tolist(),
        },
        "targets": [
            {
                "id": int(truth.target_id[i]),
                "position_m": truth.position_m[i].tolist(),
                "velocity_mps": truth.velocity_mps[i].tolist(),
                "rcs_m2": float(truth.rcs_m2[i]),
                "swerling": int(truth.swerling[i]),
            }
            for i in range(truth.target_id.size)
        ],
    }


def write_mdp(
    rec: Recorder,
    *,
    epoch: int,
    t_s: float,
    emp,
    tests: dict[str, Any],
    plans: dict[str, Any],
    logdets: dict[str, dict[str, float]],
) -> None:
    """/control/mdp (the empirical MDP and its Markov tests) and one /control/plan per
    plan (policy, occupation, cost, log det F in every form, solver info)."""
    rec.write(
        "/control/mdp",
        {
            "epoch": epoch,
            "mdp": to_json(emp.to_dict()),
            "markov_test": to_json(tests["order"].to_dict()),
            "markov_test_previous_action": to_json(tests["previous_action"].to_dict()),
        },
        time_s=t_s,
    )
    for kind, p in plans.items():
        rec.write(
            "/control/plan",
            {
                "epoch": epoch,
                "kind": kind,
                "bins": emp.bins.tolist(),
                "policy": p.policy.tolist(),
                "occupation": p.pi.tolist(),
                "average_cost": p.cost,
                "logdet": to_json(logdets[kind]),
                "info": to_json(p.info),
            },
            time_s=t_s,
        )


def write_estimate(
    rec: Recorder, *, epoch: int, t_s: float, view, tv_policy: float, tv_P: float
) -> None:
    """/adversary/estimate: the adversary's count MLE from the closed loop and its errors."""
    est = view.estimate
    rec.write(
        "/adversary/estimate",
        {
            "epoch": epoch,
            "estimator": "mle",
            "n_samples": view.n_samples,
            "policy": est.policy.tolist(),
            "P": est.P.tolist(),
            "tv_error_policy": tv_policy,
            "tv_error_P": tv_P,
            "unvisited_rows": int(np.sum(est.A_row_counts == 0)),
        },
        time_s=t_s,
    )
