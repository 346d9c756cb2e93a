"""The run-log loader: metadata, topics and decoded messages of an MCAP, damaged or not.

>>> log = load_log("run.mcap")                      # doctest: +SKIP
>>> log.recovery.summary()                          # doctest: +SKIP
'complete: 4000 messages in 12 chunks (1.2 MB of 1.2 MB)'
>>> epochs = log.arrays("/control/epoch")           # {"epoch": int array, "sinr_db": ...}

How a damaged file is read (DESIGN §7): the seeking and time-ordered readers of ``mcap``
need the summary at the end of the file, which a killed writer never wrote. The loader
walks the records once, front to back, and decodes each chunk as a whole with its CRC
checked (``mcap.stream_reader.breakup_chunk``); it stops at the first record that is cut
short, has an unknown opcode, or does not parse to exactly its declared length. (It walks
the records itself rather than through ``StreamReader``, which skips unknown opcodes
silently: a damaged opcode byte would drop a whole chunk without a word.) Everything
before that point is kept; :class:`Recovery` says how many messages and chunks that is,
at which byte the reading stopped and why. A chunk is all or nothing: the open chunk of
a killed writer is lost, every closed (flushed) chunk is recovered. The loader never
raises on a damaged file; only a missing file or one that is not MCAP at all (wrong
magic bytes) is an error.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import MCAP0_MAGIC

from sim.log.recorder import META_END, META_RUN, META_SCENARIO
from sim.scenario.io import parse_toml_text, scenario_from_dict, with_legacy_defaults


@dataclass(frozen=True)
class Recovery:
    """How much of a log was read.

    complete : the footer was reached (the writer finished the file).
    n_messages, n_chunks : messages and chunks recovered.
    bytes_read : offset just past the last record kept (bytes).
    file_size : size of the file (bytes).
    stopped_at : offset of the record at which reading stopped, ``None`` if complete.
    error : why reading stopped (``None`` if complete), e.g. "record cut short".
    status : the writer's ``run_end`` status (complete/interrupted/error) or ``None`` if the
        file has no ``run_end`` record (the writer was killed).
    undecodable : messages whose bytes were not valid JSON (skipped).
    """

    complete: bool
    n_messages: int
    n_chunks: int
    bytes_read: int
    file_size: int
    stopped_at: int | None = None
    error: str | None = None
    status: str | None = None
    undecodable: int = 0

    def summary(self) -> str:
        """One line for the console (no paths)."""
        head = "complete" if self.complete else "incomplete"
        s = (
            f"{head}: {self.n_messages} messages in {self.n_chunks} chunks "
            f"({self.bytes_read} of {self.file_size} bytes)"
        )
        if self.status is not None:
            s += f"; writer status {self.status}"
        if not self.complete:
            s += f"; stopped at byte {self.stopped_at}: {self.error}"
        if self.undecodable:
            s += f"; {self.undecodable} undecodable messages skipped"
        return s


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
        return None if s is None else int(s)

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


def load_log(path: str | os.PathLike[str]) -> RunLog:
    """Read a run's MCAP, complete or damaged (see the module docstring).

    Raises FileNotFoundError for a missing file and ValueError for a file whose first
    bytes are not the MCAP magic; any damage after that ends the reading quietly and is
    described in ``RunLog.recovery``.
    """
    path = Path(path)
    file_size = path.stat().st_size
    metadata: dict[str, dict[str, str]] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[LogMessage] = []
    n_chunks = 0
    undecodable = 0
    complete = False
    error: str | None = None
    with open(path, "rb") as f:
        magic = f.read(len(MCAP0_MAGIC))
        if magic != MCAP0_MAGIC[: len(magic)]:
            raise ValueError(f"{path.name}: not an MCAP file (magic bytes {magic[:8]!r})")
        good = f.tell()
        if len(magic) < len(MCAP0_MAGIC):
            error = "file ends inside the magic bytes"
        else:
            for kind, record, end in _walk(f, good, file_size):
                if kind == "error":
                    error = record
                    break
                if kind == "skip":
                    good = end
                    continue
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001 - any damage ends reading
                        error = f"chunk at byte {good} does not decode ({_describe(exc)})"
                        break
                    n_chunks += 1
                else:
                    inner = [record]
                for r in inner:
                    if isinstance(r, Schema):
                        schemas[r.id] = r
                    elif isinstance(r, Channel):
                        channels[r.id] = r
                    elif isinstance(r, Message):
                        ch = channels.get(r.channel_id)
                        try:
                            data = json.loads(r.data)
                            if ch is None or not isinstance(data, dict):
                                raise ValueError("no channel or not an object")
                        except ValueError:
                            undecodable += 1
                            continue
                        messages.append(LogMessage(ch.topic, r.log_time, r.sequence, data))
                    elif isinstance(r, Metadata):
                        metadata[r.name] = dict(r.metadata)
                    elif isinstance(r, Footer):
                        complete = True
                good = end
                if complete:
                    break
            if not complete and error is None:
                error = "file ends without a footer (the writer did not finish)"
    by_topic: dict[str, list[LogMessage]] = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m)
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
    recovery = Recovery(
        complete=complete,
        n_messages=len(messages),
        n_chunks=n_chunks,
        bytes_read=good,
        file_size=file_size,
        stopped_at=None if complete else good,
        error=None if complete else error,
        status=metadata.get(META_END, {}).get("status"),
        undecodable=undecodable,
    )
    return RunLog(metadata, topics, tuple(messages), recovery, by_topic)


#: Records the loader parses (the others our writer emits are indexes, skipped after a
#: length check). Anything else means damage: mcap's own readers skip unknown opcodes
#: silently, which would drop a chunk whose opcode byte was hit without a word.
_PARSED = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
}
_SKIPPED = {
    Opcode.MESSAGE_INDEX,
    Opcode.CHUNK_INDEX,
    Opcode.METADATA_INDEX,
    Opcode.STATISTICS,
    Opcode.SUMMARY_OFFSET,
    Opcode.ATTACHMENT,
    Opcode.ATTACHMENT_INDEX,
    Opcode.MESSAGE,
}


def _walk(f: Any, start: int, file_size: int) -> Iterator[tuple[str, Any, int]]:
    """Yield ("record", record, end) or ("skip", None, end) front to back, ("error", text, pos)
    at the first damage.

    Each record is opcode (1 byte), length (8 bytes little-endian), body; the body must be
    complete and must parse to exactly its declared length.
    """
    pos = start
    while True:
        head = f.read(9)
        if not head:
            return  # clean end at a record boundary (no footer: caller reports it)
        if len(head) < 9:
            yield "error", f"record cut short at byte {pos} (file truncated)", pos
            return
        opcode, length = head[0], int.from_bytes(head[1:], "little")
        if opcode not in _PARSED and opcode not in _SKIPPED and opcode != Opcode.MESSAGE:
            yield "error", f"unknown record opcode 0x{opcode:02x} at byte {pos} (damaged)", pos
            return
        if length > file_size - pos - 9:
            yield "error", f"record cut short at byte {pos} (file truncated)", pos
            return
        body = f.read(length)
        end = pos + 9 + length
        if opcode in _PARSED or opcode == Opcode.MESSAGE:
            stream = ReadDataStream(io.BytesIO(body))
            try:
                if opcode == Opcode.MESSAGE:  # unchunked files
                    record = Message.read(stream, length)
                else:
                    record = _PARSED[opcode].read(stream)
            except Exception as exc:  # noqa: BLE001 - any damage ends reading
                yield "error", f"record at byte {pos} does not parse ({_describe(exc)})", pos
                return
            if stream.count != length:
                yield "error", f"record at byte {pos} has a wrong length (damaged)", pos
                return
            yield "record", record, end
        else:
            yield "skip", None, end
        pos = end


def _describe(exc: BaseException) -> str:
    name = type(exc).__name__
    if name in ("EndOfFile", "error", "EOFError") or "unpack requires" in str(exc):
        return "record cut short (file truncated)"
    if name == "CRCValidationError":
        return f"chunk CRC mismatch ({exc})"
    if name == "RecordLengthLimitExceeded":
        return "record length runs past the end of the file"
    return f"undecodable record ({name}: {exc})"
