"""Replay's guard against malformed messages: drop the ones that break their topic's schema."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import jsonschema

from sim.log.reader import RunLog
from sim.log.run_topics import run_registry
from sim.replay.tables import PROJECT_TOPICS


def drop_malformed(log: RunLog) -> RunLog:
    """``log`` without the messages of :data:`PROJECT_TOPICS` that break their topic's schema.

    A message is checked against this mfrsim's schema of the topic when the file's channel
    has the same schema version, else against the schema document stored in the file (a
    topic with neither is left as it is). The counts skipped per topic go into
    ``recovery.malformed_per_topic`` (a loss). jsonschema costs 0.2-4 ms a message, so
    replay calls this only when the log's messages did not fit its tables.
    """
    reg = run_registry()
    bad: dict[str, int] = {}
    keep: list = []
    validators: dict[str, Any] = {}
    for t in PROJECT_TOPICS:
        info = log.topics.get(t)
        if info is None:
            continue
        if t in reg and reg[t].version == info.schema_version:
            validators[t] = reg[t].validator()
        elif info.schema is not None:
            try:
                validators[t] = jsonschema.Draft202012Validator(info.schema)
            except Exception:  # noqa: BLE001 - a damaged stored schema: nothing to check with
                continue
    for m in log.messages:
        v = validators.get(m.topic)
        if v is not None and not v.is_valid(m.data):
            bad[m.topic] = bad.get(m.topic, 0) + 1
        else:
            keep.append(m)
    by_topic: dict[str, list] = {}
    for m in keep:
        by_topic.setdefault(m.topic, []).append(m)
    rec = replace(log.recovery, malformed_per_topic=dict(sorted(bad.items())))
    return RunLog(log.metadata, log.topics, tuple(keep), rec, by_topic)
