"""What a damaged log lost: per damaged byte range and in total (docs/runlog.md).

The file's own indexes say what was there. The summary section (if it survived) holds a
ChunkIndex per chunk (offset, time span, channels), a MetadataIndex per metadata record
(offset, name) and the Statistics (messages per channel, chunks, metadata records); every
chunk is followed in the data section by one MessageIndex per channel (the log time of each
of its messages). :func:`account` matches them against the damaged ranges of
:func:`sim.log.scan.scan_mcap`: a lost chunk's topics, message counts and time span are
exact where its indexes survived, and bounded by the neighbouring recovered messages where
they did not (``exact_span`` False); totals come from the Statistics when they survived.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Statistics,
)

from sim.log.scan import Bad, Scan


def _t(ns: int | None) -> str:
    return "?" if ns is None else f"{ns / 1e9:g}"


@dataclass(frozen=True)
class Damage:
    """One damaged byte range and what it held.

    start, end : bytes [start, end) of the file; reason : why its first record was rejected.
    part : what the range held ("chunk", "metadata 'scenario'", "header", "summary section",
        "index records", "end of file", ...). truncated : the file was cut inside it.
    chunks : chunks lost in it. messages : messages lost (None: unknown, no index survived).
    topics : {topic: messages lost or None if unknown}.
    t_first_ns, t_last_ns : simulation times (ns) of the lost messages: exact when
        ``exact_span``, else the recovered messages just before and after the range (bounds).
    metadata : names of the metadata records lost in it.
    """

    start: int
    end: int
    reason: str
    part: str
    truncated: bool = False
    chunks: int = 0
    messages: int | None = None
    topics: dict[str, int | None] = field(default_factory=dict)
    t_first_ns: int | None = None
    t_last_ns: int | None = None
    exact_span: bool = False
    metadata: tuple[str, ...] = ()

    @property
    def n_bytes(self) -> int:
        return self.end - self.start

    def describe(self) -> str:
        s = f"bytes {self.start}-{self.end} ({self.n_bytes} bytes, {self.part}: {self.reason})"
        if self.chunks:
            s += f": {self.chunks} chunk{'s' if self.chunks > 1 else ''} lost"
        if self.topics:
            s += ", " + ", ".join(
                f"{'?' if n is None else n} on {t}" for t, n in sorted(self.topics.items())
            )
        if self.chunks or self.topics:
            word = "t" if self.exact_span else "between t"
            s += f" ({word} {_t(self.t_first_ns)}-{_t(self.t_last_ns)} s)"
        if self.metadata:
            s += "; metadata lost: " + ", ".join(self.metadata)
        return s

    def to_dict(self) -> dict[str, Any]:
        return {
            "start_byte": self.start,
            "end_byte": self.end,
            "bytes": self.n_bytes,
            "part": self.part,
            "reason": self.reason,
            "truncated": self.truncated,
            "chunks_lost": self.chunks,
            "messages_lost": self.messages,
            "topics": dict(sorted(self.topics.items())),
            "t_first_s": None if self.t_first_ns is None else self.t_first_ns / 1e9,
            "t_last_s": None if self.t_last_ns is None else self.t_last_ns / 1e9,
            "exact_span": self.exact_span,
            "metadata_lost": list(self.metadata),
            "description": self.describe(),
        }


@dataclass(frozen=True)
class Indexes:
    """The file's own indexes (whatever survived) and where the recovered messages sit."""

    statistics: Statistics | None
    chunk_indexes: list[ChunkIndex]
    metadata_indexes: list[MetadataIndex]
    message_indexes: dict[int, MessageIndex]  # offset -> record
    channels: dict[int, Channel]
    data_end: int | None  # offset of the DataEnd record (start of the summary)
    chunk_starts: list[int]  # offsets of the recovered chunks, sorted
    meta_starts: set[int]  # offsets of the recovered metadata records
    msg_pos: list[int]  # offset of the chunk (or record) of each recovered message, sorted
    msg_time: list[int]  # its log time (ns), same order


def indexes_of(scan: Scan, channels: dict[int, Channel], msgs: list[tuple[int, int]]) -> Indexes:
    """Collect the index records of ``scan``; ``msgs`` = (offset, log_time_ns) per message."""
    stats, cidx, midx, mi, data_end = None, [], [], {}, None
    starts = []
    meta_starts: set[int] = set()
    for r in scan.records:
        rec = r.record
        if isinstance(rec, Statistics):
            stats = rec
        elif isinstance(rec, ChunkIndex):
            cidx.append(rec)
        elif isinstance(rec, MetadataIndex):
            midx.append(rec)
        elif isinstance(rec, MessageIndex):
            mi[r.start] = rec
        elif isinstance(rec, Chunk):
            starts.append(r.start)
        elif isinstance(rec, Metadata):
            meta_starts.add(r.start)
        elif isinstance(rec, DataEnd) and data_end is None:
            data_end = r.start
    msgs = sorted(msgs)
    return Indexes(
        stats,
        cidx,
        midx,
        mi,
        channels,
        data_end,
        sorted(starts),
        meta_starts,
        [p for p, _ in msgs],
        [t for _, t in msgs],
    )


def _topic(ix: Indexes, cid: int) -> str:
    ch = ix.channels.get(cid)
    return ch.topic if ch is not None else f"<channel {cid}: topic unknown>"


def _part(bad: Bad, ix: Indexes, lost_chunks: list[ChunkIndex], meta: list[str]) -> str:
    if bad.start < 8:
        return "magic bytes"
    if ix.data_end is not None and bad.start > ix.data_end:
        return "summary section"
    if bad.start == 8:
        return "header"
    if meta:
        return ", ".join(f"metadata {m!r}" for m in meta)
    if lost_chunks or bad.opcode == Opcode.CHUNK:
        return "chunk"
    if bad.truncated:
        return "end of file"
    return "index records"


def damage_of(bad: Bad, ix: Indexes) -> Damage:
    """What the damaged range ``bad`` held (module docstring)."""
    have = set(ix.chunk_starts)
    lost = [
        c
        for c in ix.chunk_indexes
        if bad.start <= c.chunk_start_offset < bad.end and c.chunk_start_offset not in have
    ]
    meta = tuple(
        m.name
        for m in ix.metadata_indexes
        if bad.start <= m.offset < bad.end and m.offset not in ix.meta_starts
    )
    salvaged = bad.start in have or bad.start in ix.meta_starts
    if not salvaged and not meta and bad.opcode == Opcode.METADATA and not ix.metadata_indexes:
        meta = ("(name unknown: no metadata index survived)",)
    topics: dict[str, int | None] = {}
    times: list[int] = []
    exact = bool(lost)
    n_chunks = len(lost)
    for c in lost:
        times += [c.message_start_time, c.message_end_time]
        for cid, off in c.message_index_offsets.items():
            m = ix.message_indexes.get(off)
            t = _topic(ix, cid)
            if m is None:
                topics[t] = None
            elif topics.get(t, 0) is not None:
                topics[t] = topics.get(t, 0) + len(m.records)
    if not lost and bad.opcode == Opcode.CHUNK and not salvaged:
        n_chunks = 1
        if not bad.truncated:  # no chunk index: the message indexes after it are its own
            nxt = bisect.bisect_left(ix.chunk_starts, bad.end)
            stop = ix.chunk_starts[nxt] if nxt < len(ix.chunk_starts) else ix.data_end or 1 << 62
            follow = [m for off, m in ix.message_indexes.items() if bad.end <= off < stop]
            for m in follow:
                topics[_topic(ix, m.channel_id)] = len(m.records)
                times += [t for t, _ in m.records]
            exact = bool(follow)
    if not exact:
        i = bisect.bisect_left(ix.msg_pos, bad.start)
        first = max(ix.msg_time[:i], default=None)  # the recovered messages around it
        last = min(ix.msg_time[i:], default=None)
    else:
        first, last = min(times), max(times)
    known = list(topics.values())
    messages = None if None in known else sum(known)  # type: ignore[arg-type]
    if n_chunks and not topics:
        messages = None  # a chunk whose indexes were lost with it
    if not n_chunks and not topics:
        first = last = None
    return Damage(
        start=bad.start,
        end=bad.end,
        reason=bad.reason,
        part="record prefix (opcode/length)" if salvaged else _part(bad, ix, lost, list(meta)),
        truncated=bad.truncated,
        chunks=n_chunks,
        messages=messages,
        topics=topics,
        t_first_ns=first,
        t_last_ns=last,
        exact_span=exact,
        metadata=meta,
    )


@dataclass(frozen=True)
class Loss:
    """The total loss of a log (all damaged ranges, the file's Statistics, bad messages).

    expected_messages : messages the writer recorded (Statistics; None if it was lost or
        never written). messages_lost : expected - recovered, else the sum over the damaged
        ranges where every count is known, else None. topics : {topic: messages lost or
        None}. chunks_lost, metadata_lost (names), bytes_damaged; t_first_s, t_last_s : the
        simulation-time span that lost messages fall in (None if none lost or unknown).
    """

    expected_messages: int | None
    messages_lost: int | None
    topics: dict[str, int | None]
    chunks_lost: int
    metadata_lost: tuple[str, ...]
    bytes_damaged: int
    t_first_s: float | None
    t_last_s: float | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "expected_messages": self.expected_messages,
            "messages_lost": self.messages_lost,
            "topics": dict(sorted(self.topics.items())),
            "chunks_lost": self.chunks_lost,
            "metadata_lost": list(self.metadata_lost),
            "bytes_damaged": self.bytes_damaged,
            "t_first_s": self.t_first_s,
            "t_last_s": self.t_last_s,
        }


def total_loss(
    damage: list[Damage], ix: Indexes, recovered: dict[int, int], n_chunks: int, n_meta: int
) -> Loss:
    """Sum the damage; where the Statistics survived, count against them (exact)."""
    topics: dict[str, int | None] = {}
    for d in damage:
        for t, n in d.topics.items():
            topics[t] = None if n is None or topics.get(t, 0) is None else topics.get(t, 0) + n
    st = ix.statistics
    chunks = sum(d.chunks for d in damage)
    meta = tuple(m for d in damage for m in d.metadata)
    if st is not None:
        expected = int(st.message_count)
        lost = expected - sum(recovered.values())
        topics = {}
        for cid, n in st.channel_message_counts.items():
            k = int(n) - recovered.get(cid, 0)
            if k:
                topics[_topic(ix, cid)] = k
        chunks = max(chunks, int(st.chunk_count) - n_chunks)
        if int(st.metadata_count) > n_meta and not meta:
            meta = (f"{int(st.metadata_count) - n_meta} record(s), names unknown",)
    else:
        expected = None
        known = [n for d in damage for n in ([d.messages] if d.chunks or d.topics else [])]
        lost = sum(known) if all(n is not None for n in known) else None  # type: ignore[misc]
    spans = [(d.t_first_ns, d.t_last_ns) for d in damage if d.chunks or d.topics]
    lo = [a for a, _ in spans if a is not None]
    hi = [b for _, b in spans if b is not None]
    return Loss(
        expected_messages=expected,
        messages_lost=lost,
        topics=topics,
        chunks_lost=chunks,
        metadata_lost=meta,
        bytes_damaged=sum(d.n_bytes for d in damage),
        t_first_s=min(lo) / 1e9 if lo else None,
        t_last_s=max(hi) / 1e9 if hi else None,
    )


@dataclass(frozen=True)
class Recovery:
    """How much of a log was read, and what was lost.

    complete : the file is whole and undamaged (footer and closing magic read, no damaged
        byte range). The writer's own verdict is ``status``.
    n_messages, n_chunks : messages and chunks recovered.
    bytes_read : offset up to which the file was read (the start of a truncated tail, or
        the end of the last intact record); file_size : bytes of the file.
    stopped_at : where reading could not go on (start of a truncated tail, or the end of a
        file without a footer), ``None`` when the footer was reached.
    error : why the file is not complete (``None`` if complete).
    status : the writer's ``run_end`` status (complete/interrupted/error) or ``None`` if the
        file has no ``run_end`` record (the writer was killed, or the record was damaged).
    undecodable : messages whose bytes were not a JSON object or whose channel is unknown
        (skipped); per topic in ``undecodable_per_topic``.
    truncated : the file ends inside a record (cut short).
    damage : every damaged byte range and what it held (:class:`sim.log.loss.Damage`).
    loss : the totals (:class:`sim.log.loss.Loss`): messages, topics, chunks, metadata,
        bytes and time span lost.
    summary_section : "intact", "missing", "damaged (...)" or "not checked (no CRC)".
    data_crc_ok : the data section's CRC matches (None: the writer recorded none, or the
        DataEnd record was not reached).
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
    truncated: bool = False
    damage: tuple[Damage, ...] = ()
    loss: Loss | None = None
    undecodable_per_topic: dict[str, int] = field(default_factory=dict)
    summary_section: str = "missing"
    data_crc_ok: bool | None = None
    malformed_per_topic: dict[str, int] = field(default_factory=dict)

    @property
    def losses(self) -> list[str]:
        """Every loss or doubt, one line each ([] for a whole, undamaged, finished file)."""
        out = [f"damaged {d.describe()}" for d in self.damage]
        lo = self.loss
        if lo is not None and lo.messages_lost:
            tops = ", ".join(f"{t} {'?' if k is None else k}" for t, k in lo.topics.items())
            out.append(
                f"{lo.messages_lost} of {lo.expected_messages} messages lost ({tops})"
                if lo.expected_messages is not None
                else f"{lo.messages_lost} messages lost ({tops})"
            )
        if self.undecodable:
            out.append(
                "undecodable messages skipped: "
                + ", ".join(f"{t} {k}" for t, k in self.undecodable_per_topic.items())
            )
        if self.malformed_per_topic:
            out.append(
                "messages not matching their topic's schema skipped: "
                + ", ".join(f"{t} {k}" for t, k in self.malformed_per_topic.items())
            )
        if self.summary_section not in ("intact", "not checked (no CRC)"):
            out.append(f"summary section {self.summary_section}")
        if self.data_crc_ok is False and all(d.part == "summary section" for d in self.damage):
            # unexplained by a damaged range of the data section
            out.append(
                "data section CRC mismatch: a record without a CRC of its own (header, "
                "metadata, index) is damaged, so its content may be wrong"
            )
        if not (self.complete or self.damage or out):
            out.append(self.error or "incomplete")
        if self.n_messages == 0:
            out.append("no message recovered")
        return out

    def summary(self) -> str:
        """One line for the console (no paths)."""
        head = "complete" if self.complete else "incomplete"
        s = (
            f"{head}: {self.n_messages} messages in {self.n_chunks} chunks "
            f"({self.bytes_read} of {self.file_size} bytes)"
        )
        if self.status is not None:
            s += f"; writer status {self.status}"
        if self.stopped_at is not None:
            s += f"; stopped at byte {self.stopped_at}"
        if not self.complete:
            s += f": {self.error}"
        if self.undecodable:
            s += f"; {self.undecodable} undecodable messages skipped"
        return s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (replay.json's ``span.recovery``)."""
        return {
            "complete": self.complete,
            "truncated": self.truncated,
            "messages": self.n_messages,
            "chunks": self.n_chunks,
            "damaged_ranges": [d.to_dict() for d in self.damage],
            "loss": None if self.loss is None else self.loss.to_dict(),
            "undecodable_per_topic": dict(self.undecodable_per_topic),
            "summary_section": self.summary_section,
            "data_crc_ok": self.data_crc_ok,
            "malformed_per_topic": dict(self.malformed_per_topic),
            "losses": self.losses,
        }


__all__ = ["Damage", "Indexes", "Loss", "Recovery", "damage_of", "indexes_of", "total_loss"]
