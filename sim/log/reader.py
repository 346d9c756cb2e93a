"""The run-log loader: metadata, topics and decoded messages of an MCAP, damaged or not.

>>> log = load_log("run.mcap")                      # doctest: +SKIP
>>> log.recovery.summary()                          # doctest: +SKIP
'complete: 4000 messages in 12 chunks (1.2 MB of 1.2 MB)'
>>> epochs = log.arrays("/control/epoch")           # {"epoch": int array, "sinr_db": ...}

How a damaged file is read (DESIGN §7, docs/runlog.md): :func:`sim.log.scan.scan_mcap`
parses every record with ``mcap``'s record classes, checks every chunk's CRC, and
resynchronises on the next intact record or chunk after a damaged one, so every intact chunk
and record around a damaged byte range is kept (the stock ``StreamReader`` stops at the first
bad record; the seeking reader needs the summary, which a killed writer never wrote). Channels
and schemas come from the data section or, when the chunk that held them was lost, from the
summary's copies. :mod:`sim.log.loss` says what each damaged range held (which topics, how
many messages, which time span, which metadata records), from the file's own indexes where
they survived. The summary section's CRC and the data section's CRC (when the writer
recorded one) are checked. A chunk is all or nothing: the open chunk of a killed writer is
lost, every closed chunk is recovered. The loader never raises on a damaged file; only a
missing file or one that is not MCAP at all is an error.
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema

from sim.log.loss import Damage, Loss, Recovery, damage_of, indexes_of, total_loss
from sim.log.recorder import META_END, META_RUN, META_SCENARIO
from sim.log.scan import MAGIC, Record, Scan, salvage, scan_mcap
from sim.scenario.io import parse_toml_text, scenario_from_dict, with_legacy_defaults


@dataclass(frozen=True)
class TopicInfo:
    """One topic of the log: its schema (name, version, JSON document) and message count."""

    topic: str
    schema_name: str
    schema_version: int | None
    schema: dict[str, Any] | None
    message_encoding: str
    count: int


@dataclass(frozen=True)
class LogMessage:
    """One decoded message: topic, simulation time (ns), per-topic sequence, payload."""

    topic: str
    log_time_ns: int
    sequence: int
    data: dict[str, Any]


@dataclass(frozen=True)
class RunLog:
    """What :func:`load_log` recovered from one run's MCAP.

    metadata : ``{record name: {key: value}}`` (``mfrsim``, ``scenario``, ``run_end``, ...).
    topics : ``{topic: TopicInfo}`` for every topic with a registered channel.
    messages : all recovered messages in file order.
    recovery : how much was read and where it stopped.
    """

    metadata: dict[str, dict[str, str]]
    topics: dict[str, TopicInfo]
    messages: tuple[LogMessage, ...]
    recovery: Recovery
    _by_topic: dict[str, list[LogMessage]] = field(default_factory=dict, repr=False)

    @property
    def seed(self) -> int | None:
        s = self.metadata.get(META_RUN, {}).get("seed")
        return int(s) if s is not None and s.lstrip("-").isdigit() else None

    @property
    def format_version(self) -> str | None:
        """The ``mfrsim`` record's ``log_format_version`` (text, as stored), None if absent."""
        return self.metadata.get(META_RUN, {}).get("log_format_version")

    @property
    def package_version(self) -> str | None:
        return self.metadata.get(META_RUN, {}).get("package_version")

    @property
    def scenario_toml(self) -> str | None:
        return self.metadata.get(META_SCENARIO, {}).get("toml")

    def scenario(self) -> Any:
        """The run's :class:`sim.Scenario`, parsed from the ``scenario`` metadata (or None)."""
        text = self.scenario_toml
        if text is None:
            return None

        bg = self.metadata.get("run_settings", {}).get("background")
        return scenario_from_dict(
            with_legacy_defaults(parse_toml_text(text, "<log>"), logged_background=bg),
            source="<log>",
        )

    def records(self, topic: str) -> list[dict[str, Any]]:
        """The decoded messages of ``topic`` (dicts, file order); [] for an unknown topic."""
        return [m.data for m in self._by_topic.get(topic, [])]

    def log_time_ns(self, topic: str) -> np.ndarray:
        """(n,) int64 simulation times (ns) of ``topic``'s messages."""
        return np.array([m.log_time_ns for m in self._by_topic.get(topic, [])], dtype=np.int64)

    def arrays(self, topic: str) -> dict[str, np.ndarray]:
        """Column arrays of ``topic``: one entry per top-level key, length n.

        Numbers become float/int arrays (``null`` -> NaN in float columns); equal-length
        numeric lists stack into (n, ...) arrays; anything else (strings, ragged lists,
        nested objects) is a (n,) object array. A key missing from some messages gives
        ``None`` (object) or NaN there. ``log_time_ns`` is added as a column.
        """
        rows = self.records(topic)
        out: dict[str, np.ndarray] = {"log_time_ns": self.log_time_ns(topic)}
        keys: list[str] = []
        for r in rows:
            keys.extend(k for k in r if k not in keys)
        for k in keys:
            out[k] = _column([r.get(k) for r in rows])
        return out

    def iter_messages(self, topic: str | None = None) -> Iterator[LogMessage]:
        return iter(self.messages if topic is None else self._by_topic.get(topic, []))


def _column(values: list[Any]) -> np.ndarray:
    def is_num(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    if values and all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if (
        values
        and all(v is None or is_num(v) for v in values)
        and any(v is not None for v in values)
    ):
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    if values and all(isinstance(v, list) for v in values):
        try:
            arr = np.array(
                [[np.nan if x is None else x for x in v] if _flat_nums(v) else v for v in values]
            )
        except ValueError:
            arr = None
        if arr is not None and arr.dtype.kind in "biuf":
            return arr
    col = np.empty(len(values), dtype=object)
    col[:] = values
    return col


def _flat_nums(v: list[Any]) -> bool:
    return all(x is None or (isinstance(x, int | float) and not isinstance(x, bool)) for x in v)


def _looks_like_mcap(data: bytes, scan: Scan) -> bool:
    """A damaged leading magic is tolerated when the rest is clearly MCAP."""
    if scan.magic_ok:
        return True
    return scan.trailing_magic or any(
        isinstance(r.record, Header | Chunk | Footer) for r in scan.records
    )


def load_log(path: str | os.PathLike[str]) -> RunLog:
    """Read a run's MCAP, complete or damaged (see the module docstring).

    Raises FileNotFoundError for a missing file and ValueError for a file that is not MCAP
    (neither its magic bytes nor any MCAP record found); any damage is recovered around and
    described in ``RunLog.recovery``.
    """
    path = Path(path)
    data = path.read_bytes()
    n = len(data)
    if n < len(MAGIC):
        if data != MAGIC[:n]:
            raise ValueError(f"{path.name}: not an MCAP file (magic bytes {data!r})")
        rec = Recovery(False, 0, 0, 0, n, 0, "file ends inside the magic bytes", truncated=True)
        return RunLog({}, {}, (), rec, {})
    scan = scan_mcap(data)
    if not _looks_like_mcap(data, scan):
        raise ValueError(f"{path.name}: not an MCAP file (magic bytes {data[:8]!r})")
    salvage(data, scan)
    metadata: dict[str, dict[str, str]] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    raw: list[tuple[int, Message]] = []
    n_chunks = n_meta = 0
    footer: Record | None = None
    data_end: Record | None = None
    for r in scan.records:
        inner = r.inner if isinstance(r.record, Chunk) else (r.record,)
        n_chunks += isinstance(r.record, Chunk)
        for x in inner:
            if isinstance(x, Schema):
                schemas.setdefault(x.id, x)  # the data section's copy first, the summary's next
            elif isinstance(x, Channel):
                channels.setdefault(x.id, x)
            elif isinstance(x, Message):
                raw.append((r.start, x))
            elif isinstance(x, Metadata):
                metadata[x.name] = dict(x.metadata)
                n_meta += 1
            elif isinstance(x, Footer):
                footer = r
            elif isinstance(x, DataEnd) and data_end is None:
                data_end = r
    messages: list[LogMessage] = []
    bad_json: dict[str, int] = {}
    recovered: dict[int, int] = {}
    where: list[tuple[int, int]] = []
    for pos, m in raw:
        ch = channels.get(m.channel_id)
        topic = ch.topic if ch is not None else f"<channel {m.channel_id}: topic unknown>"
        try:
            payload = json.loads(m.data)
            if ch is None or not isinstance(payload, dict):
                raise ValueError("no channel or not an object")
        except (ValueError, RecursionError):  # not JSON, not an object, or nested too deep
            bad_json[topic] = bad_json.get(topic, 0) + 1
            continue
        recovered[m.channel_id] = recovered.get(m.channel_id, 0) + 1
        where.append((pos, m.log_time))
        messages.append(LogMessage(ch.topic, m.log_time, m.sequence, payload))
    by_topic: dict[str, list[LogMessage]] = {}
    for lm in messages:
        by_topic.setdefault(lm.topic, []).append(lm)
    ix = indexes_of(scan, channels, where)
    damage = tuple(damage_of(b, ix) for b in scan.damaged)
    loss = total_loss(list(damage), ix, recovered, n_chunks, n_meta)
    return RunLog(
        metadata,
        _topics(channels, schemas, by_topic),
        tuple(messages),
        _recovery(
            data,
            scan,
            damage,
            loss,
            footer,
            data_end,
            len(messages),
            n_chunks,
            bad_json,
            metadata.get(META_END, {}).get("status"),
        ),
        by_topic,
    )


def _topics(
    channels: dict[int, Channel], schemas: dict[int, Schema], by_topic: dict[str, list]
) -> dict[str, TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for ch in channels.values():
        sc = schemas.get(ch.schema_id)
        doc = None
        if sc is not None and sc.encoding == "jsonschema":
            try:
                doc = json.loads(sc.data)
            except ValueError:
                doc = None
        version = ch.metadata.get("schema_version")
        topics[ch.topic] = TopicInfo(
            topic=ch.topic,
            schema_name=sc.name if sc is not None else "",
            schema_version=int(version) if version and version.isdigit() else None,
            schema=doc,
            message_encoding=ch.message_encoding,
            count=len(by_topic.get(ch.topic, [])),
        )
    return topics


def _recovery(
    data: bytes,
    scan: Scan,
    damage: tuple[Damage, ...],
    loss: Loss,
    footer: Record | None,
    data_end: Record | None,
    n_messages: int,
    n_chunks: int,
    bad_json: dict[str, int],
    status: str | None,
) -> Recovery:
    n = len(data)
    data_crc = None
    if data_end is not None and data_end.record.data_section_crc != 0:
        data_crc = zlib.crc32(data[: data_end.start]) == data_end.record.data_section_crc
    summary = "missing"
    if footer is not None:
        f = footer.record
        if f.summary_crc == 0:
            summary = "not checked (no CRC)"
        else:
            start = f.summary_start or footer.start
            ok = zlib.crc32(data[start : footer.start + 25]) == f.summary_crc
            summary = "intact" if ok else "damaged (summary CRC mismatch)"
        if f.summary_start == 0:
            summary = "missing"
    tail = scan.damaged[-1] if scan.damaged and scan.damaged[-1].end == n else None
    if footer is None and data_end is not None:
        cut = tail is not None and tail.truncated
        summary = "cut short (file truncated)" if cut else "damaged (no intact footer)"
    last_good = max((r.end for r in scan.records), default=min(8, n))
    complete = (
        footer is not None
        and scan.trailing_magic
        and not damage
        and not summary.startswith("damaged")
        and data_crc is not False
    )
    if complete:
        error = None
    elif tail is not None and tail.truncated:
        error = f"record cut short at byte {tail.start} (file truncated)"
    elif damage:
        error = f"{len(damage)} damaged byte range(s): " + "; ".join(d.describe() for d in damage)
    elif summary.startswith("damaged"):
        error = f"summary section {summary}"
    elif data_crc is False:
        error = "data section CRC mismatch (a record without a CRC of its own is damaged)"
    else:
        error = "file ends without a footer (the writer did not finish)"
    stopped = None
    if not (footer is not None and scan.trailing_magic):
        stopped = tail.start if tail is not None else last_good
    return Recovery(
        complete=complete,
        n_messages=n_messages,
        n_chunks=n_chunks,
        bytes_read=stopped if stopped is not None else last_good,
        file_size=n,
        stopped_at=stopped,
        error=error,
        status=status,
        undecodable=sum(bad_json.values()),
        truncated=tail is not None and tail.truncated,
        damage=damage,
        loss=loss,
        undecodable_per_topic=dict(sorted(bad_json.items())),
        summary_section=summary,
        data_crc_ok=data_crc,
    )
