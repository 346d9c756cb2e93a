"""A resynchronising scan of an MCAP file: every intact record, and the byte ranges that are not.

An MCAP file is the magic, then records of opcode (1 byte) + length (uint64 LE) + body,
then the magic again. :func:`scan_mcap` parses them front to back with ``mcap``'s own record
classes. A record is *intact* when its opcode is an MCAP opcode, its body lies inside the
file and parses to exactly its declared length, and, for a chunk, the body decompresses and
matches its CRC (``mcap.stream_reader.breakup_chunk``). At the first record that is not, the
scan marks a *damaged range* and resynchronises on the next intact record:

1. where the bad record's own length points to an intact record (a chunk whose payload was
   hit but whose framing was not), the range is exactly that record;
2. otherwise every later offset whose byte is an opcode and whose 8-byte length fits in the
   file is tried in order (found with numpy, a block at a time); a chunk with a CRC is
   accepted alone (a false CRC match has odds 2^-32), any other record only when the record
   after it is intact too (or it ends at the end of the file), so a few bytes of a damaged
   chunk that happen to parse as, say, a 17-byte SummaryOffset are not taken for a record.

A record whose opcode byte alone was hit is still read as a chunk when its body parses as one
and matches the chunk's CRC; its 9-byte prefix is reported as a damaged range.

Nothing here raises on a damaged file. ``mcap``'s ``StreamReader`` would stop at the first
bad record (or skip an unknown opcode silently); its seeking reader needs an intact summary.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import MCAP0_MAGIC

MAGIC = bytes(MCAP0_MAGIC)
_TYPES: dict[int, type[McapRecord]] = {
    Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk,
    Opcode.CHUNK_INDEX: ChunkIndex,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
    Opcode.HEADER: Header,
    Opcode.MESSAGE: Message,
    Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.METADATA: Metadata,
    Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SCHEMA: Schema,
    Opcode.STATISTICS: Statistics,
    Opcode.SUMMARY_OFFSET: SummaryOffset,
}
_OPS = np.array(sorted(int(o) for o in _TYPES), dtype=np.uint8)
_BLOCK = 1 << 16  # resync candidates are searched a block at a time


@dataclass(frozen=True)
class Record:
    """One intact record: its byte range, the parsed record, and a chunk's inner records."""

    start: int
    end: int
    record: McapRecord
    inner: tuple[McapRecord, ...] = ()


@dataclass(frozen=True)
class Bad:
    """A damaged byte range [start, end): nothing in it parsed as an intact record.

    reason : why the record at ``start`` was rejected; opcode : the byte at ``start`` (what
    the record claimed to be, itself possibly damaged); truncated : the range runs to the
    end of the file and its record was cut short there.
    """

    start: int
    end: int
    reason: str
    opcode: int | None = None
    truncated: bool = False

    @property
    def n_bytes(self) -> int:
        return self.end - self.start


@dataclass
class Scan:
    """What :func:`scan_mcap` found: intact records (file order) and damaged ranges."""

    file_size: int
    records: list[Record] = field(default_factory=list)
    damaged: list[Bad] = field(default_factory=list)
    magic_ok: bool = True
    trailing_magic: bool = False


def _parse(data: bytes, pos: int) -> tuple[Record | None, str, int | None]:
    """The intact record at ``pos``, or (None, reason, the end its length claims or None)."""
    n = len(data)
    if pos + 9 > n:
        return None, "record cut short (file truncated)", None
    op = data[pos]
    length = int.from_bytes(data[pos + 1 : pos + 9], "little")
    cls = _TYPES.get(op)
    if cls is None:
        return None, f"unknown record opcode 0x{op:02x} (damaged)", None
    if length > n - pos - 9:
        return None, "record runs past the end of the file (cut short or damaged length)", None
    end = pos + 9 + length
    return _parse_body(data, pos, end, cls)


def _parse_body(
    data: bytes, pos: int, end: int, cls: type[McapRecord]
) -> tuple[Record | None, str, int | None]:
    """Parse data[pos + 9 : end] as a ``cls`` record (exactly; a chunk CRC-checked)."""
    length = end - pos - 9
    stream = ReadDataStream(io.BytesIO(data[pos + 9 : end]))
    try:
        rec = Message.read(stream, length) if cls is Message else cls.read(stream)
    except Exception as exc:  # noqa: BLE001 - any parse failure is damage
        return None, f"{cls.__name__} record does not parse ({type(exc).__name__})", end
    if stream.count != length:
        return None, f"{cls.__name__} record has a wrong length (damaged)", end
    inner: tuple[McapRecord, ...] = ()
    if isinstance(rec, Chunk):
        try:
            inner = tuple(breakup_chunk(rec, validate_crc=True))
        except Exception as exc:  # noqa: BLE001
            name = type(exc).__name__
            why = "CRC mismatch" if name == "CRCValidationError" else f"does not decode ({name})"
            return None, f"chunk {why}", end
    return Record(pos, end, rec, inner), "", end


def _followed_well(data: bytes, rec: Record) -> bool:
    """Whether what follows ``rec`` confirms it: the end of the file, the closing magic after a
    footer, or another intact record."""
    if rec.end == len(data):
        return True
    if isinstance(rec.record, Footer):
        return data[rec.end : rec.end + 8] == MAGIC
    return _parse(data, rec.end)[0] is not None


def _accept(data: bytes, q: int) -> Record | None:
    rec = _parse(data, q)[0]
    if rec is None:
        return None
    if isinstance(rec.record, Chunk) and rec.record.uncompressed_crc != 0:
        return rec
    return rec if _followed_well(data, rec) else None


def _candidates(arr: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Offsets q in [lo, hi) whose byte is an opcode and whose length fits in the file."""
    n = arr.size
    hi = min(hi, n - 9 + 1)
    if hi <= lo:
        return np.empty(0, dtype=np.int64)
    q = np.nonzero(np.isin(arr[lo:hi], _OPS))[0].astype(np.int64) + lo
    if q.size == 0:
        return q
    lengths = np.ascontiguousarray(arr[q[:, None] + 1 + np.arange(8)]).view("<u8").ravel()
    return q[lengths <= (n - q - 9).astype(np.uint64)]


def _resync(data: bytes, arr: np.ndarray, pos: int, hint: int | None) -> tuple[int, Record | None]:
    """The next intact record after the bad one at ``pos`` (or the end of the file)."""
    if hint is not None and pos < hint < len(data):
        rec = _accept(data, hint)
        if rec is not None:
            return hint, rec
    lo = pos + 1
    while lo < len(data) - 8:
        for q in _candidates(arr, lo, lo + _BLOCK):
            rec = _accept(data, int(q))
            if rec is not None:
                return int(q), rec
        lo += _BLOCK
    return len(data), None


def _chunk_by_crc(data: bytes, pos: int) -> Record | None:
    """The record at ``pos`` read as a chunk whatever its opcode, if its CRC matches."""
    length = int.from_bytes(data[pos + 1 : pos + 9], "little")
    if length > len(data) - pos - 9:
        return None
    rec = _parse_body(data, pos, pos + 9 + length, Chunk)[0]
    return rec if rec is not None and rec.record.uncompressed_crc != 0 else None


def scan_mcap(data: bytes) -> Scan:
    """Every intact record of ``data`` and every damaged range (module docstring).

    The leading magic may be damaged (counted as a damaged range); the caller decides
    whether the bytes look like MCAP at all.
    """
    n = len(data)
    out = Scan(file_size=n, magic_ok=data[:8] == MAGIC)
    arr = np.frombuffer(data, dtype=np.uint8)
    if not out.magic_ok:
        out.damaged.append(Bad(0, min(8, n), "magic bytes damaged or cut short"))
    pos = min(8, n)
    while pos < n:
        rec, reason, hint = _parse(data, pos)
        if rec is not None:
            out.records.append(rec)
            pos = rec.end
            if isinstance(rec.record, Footer) and data[pos : pos + 8] == MAGIC:
                out.trailing_magic = True
                pos += 8
                if pos < n:
                    out.damaged.append(Bad(pos, n, "bytes after the closing magic"))
                break
            continue
        op = data[pos]
        rec = _chunk_by_crc(data, pos) if op not in _TYPES else None
        if rec is not None:  # only the opcode byte was hit: the CRC vouches for the chunk
            out.damaged.append(Bad(pos, pos + 9, f"{reason}; chunk read by its CRC", op))
            out.records.append(rec)
            pos = rec.end
            continue
        nxt, rec = _resync(data, arr, pos, hint)
        if rec is None and n - pos >= 8 and data[n - 8 :] == MAGIC:
            out.trailing_magic = True  # the closing magic is there: the end is damaged, not cut
            if pos < n - 8:
                out.damaged.append(Bad(pos, n - 8, reason, op))
            break
        truncated = rec is None and ("cut short" in reason or "runs past" in reason)
        out.damaged.append(Bad(pos, nxt, reason, op, truncated))
        pos = nxt
    return out


def salvage(data: bytes, scan: Scan) -> None:
    """Recover chunks and metadata records inside damaged ranges through the summary's indexes.

    A ChunkIndex or MetadataIndex gives a record's offset and length, so a record whose
    opcode or length field was hit (its body intact) is still read, as ``mcap``'s seeking
    reader would. The record is kept, its 9-byte prefix stays a damaged range, and the rest of
    the range is split around it. ``scan`` is updated in place.
    """
    hints = [
        (r.record.chunk_start_offset, r.record.chunk_length, Chunk)
        for r in scan.records
        if isinstance(r.record, ChunkIndex)
    ] + [
        (r.record.offset, r.record.length, Metadata)
        for r in scan.records
        if isinstance(r.record, MetadataIndex)
    ]
    have = {r.start for r in scan.records}
    for o, length, cls in sorted(hints):
        if o in have:  # already read (e.g. a chunk read by its CRC)
            continue
        for k, bad in enumerate(scan.damaged):
            if bad.start <= o < bad.end and o + length <= len(data) and length >= 9:
                rec = _parse_body(data, o, o + length, cls)[0]
                if rec is None:
                    break
                parts = [Bad(bad.start, o, bad.reason, bad.opcode)] if o > bad.start else []
                parts.append(Bad(o, o + 9, f"{bad.reason}; record read through its index"))
                if o + length < bad.end:
                    parts.append(
                        Bad(o + length, bad.end, bad.reason, data[o + length], bad.truncated)
                    )
                scan.damaged[k : k + 1] = parts
                scan.records.append(rec)
                scan.records.sort(key=lambda r: r.start)
                break


__all__ = ["MAGIC", "Bad", "Record", "Scan", "salvage", "scan_mcap"]
