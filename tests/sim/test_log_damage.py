"""Damaged run logs: one small real run (session fixture), damaged in every part of the file.

Reference: the best the stock ``mcap`` readers recover (:func:`stock_best`: ``StreamReader``
front to back until it fails, the seeking reader's ``iter_messages``/``iter_metadata``, and
every chunk of the summary's chunk index read on its own, skipping the ones that fail), all
with CRCs checked. On every damaged file the loader must recover at least that, never raise,
and say that something was lost; the exact loss of a damaged chunk is checked against the
chunk's own messages in the intact file.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer

import sim.log.recorder
from sim import Recorder, load_log, load_scenario, scenario_to_toml
from sim.analysis.run import run_scenario
from sim.cli.main import main
from sim.log.run_topics import run_registry

OVERRIDES = [
    "run.exploration_epochs=40",
    "run.closed_loop_epochs=30",
    "run.log_flush_every_epochs=2",
]
REPLAY = ["--no-plots", "--adversary-trials", "0", "--min-pair-visits", "2"]


@pytest.fixture(scope="session")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("damage_run")
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES, seed=0)
    run_scenario(
        scn, out, plots=False, min_pair_visits=2, n_draws=20, scenario_toml=scenario_to_toml(scn)
    )
    return out / "run.mcap"


@pytest.fixture(scope="session")
def intact(run_file):
    data = run_file.read_bytes()
    chunks = []  # (start, end, [(topic, log_time, sequence, data)]) from the stock reader
    channels: dict[int, str] = {}
    fh = io.BytesIO(data)
    pos = 8
    for r in StreamReader(fh, emit_chunks=True).records:
        if isinstance(r, Chunk):
            msgs = []
            for x in breakup_chunk(r, validate_crc=True):
                if isinstance(x, Channel):
                    channels[x.id] = x.topic
                elif isinstance(x, Message):
                    msgs.append((channels[x.channel_id], x.log_time, x.sequence, bytes(x.data)))
            chunks.append((pos, fh.tell(), msgs))
        pos = fh.tell()
    _TRUE_META.update(load_log(run_file).metadata)
    _TRUE_TOPICS.update(channels.values())
    return data, chunks


def _key(m):
    return (m.topic, m.log_time_ns, m.sequence, json.dumps(m.data, separators=(",", ":")))


def _ours(log):
    return {_key(m) for m in log.messages}


def _norm(topic, t, seq, raw):
    return (topic, t, seq, json.dumps(json.loads(raw), separators=(",", ":")))


def stock_best(data: bytes) -> tuple[set, dict]:
    """Messages and metadata the stock mcap readers recover from ``data`` (module docstring)."""
    msgs: set = set()
    meta: dict = {}

    def add(topic, m):
        try:
            msgs.add(_norm(topic, m.log_time, m.sequence, m.data))
        except ValueError:
            pass  # not JSON: nothing a run log holds

    channels: dict[int, str] = {}
    try:
        for r in StreamReader(io.BytesIO(data), validate_crcs=True).records:
            if isinstance(r, Channel):
                channels[r.id] = r.topic
            elif isinstance(r, Message) and r.channel_id in channels:
                add(channels[r.channel_id], r)
            elif isinstance(r, Metadata):
                meta[r.name] = dict(r.metadata)
    except Exception:  # noqa: BLE001 - the stock reader stops at the first bad record
        pass
    summary = None
    try:
        reader = make_reader(io.BytesIO(data), validate_crcs=True)
        summary = reader.get_summary()
        for _, ch, m in reader.iter_messages(log_time_order=False):
            add(ch.topic, m)
    except Exception:  # noqa: BLE001
        pass
    try:
        for m in make_reader(io.BytesIO(data), validate_crcs=True).iter_metadata():
            meta.setdefault(m.name, dict(m.metadata))
    except Exception:  # noqa: BLE001
        pass
    if summary is not None:  # "skipping the bad chunk": every indexed chunk on its own
        for ci in summary.chunk_indexes:
            try:
                s = ReadDataStream(io.BytesIO(data[ci.chunk_start_offset + 9 :]))
                for x in breakup_chunk(Chunk.read(s), validate_crc=True):
                    if isinstance(x, Message):
                        add(summary.channels[x.channel_id].topic, x)
            except Exception:  # noqa: BLE001
                continue
    return msgs, meta


_TRUE_META: dict = {}
_TRUE_TOPICS: set = set()


def _check(data: bytes, tmp_path, name="d.mcap"):
    """Load ``data``: never raises, at least the stock readers' best; returns the log.

    Metadata count as recovered by the stock reader only with their true content (its
    readers do not check that a record parses to its declared length, so a hit length
    field can give them a shortened map)."""
    p = tmp_path / name
    p.write_bytes(data)
    log = load_log(p)
    ref, meta = stock_best(data)
    # a hit channel record in the summary gives the stock reader a garbled topic name
    missing = {m for m in ref if m[0] in _TRUE_TOPICS} - _ours(log)
    assert not missing, sorted(missing)[:3]
    assert len(_ours(log)) == len(log.messages)  # no message read twice
    for k, v in meta.items():
        if _TRUE_META.get(k) == v:
            assert log.metadata.get(k) == v, k
    return log


def test_intact_file_is_complete_and_equals_the_stock_reader(run_file, intact, tmp_path):
    data, chunks = intact
    log = _check(data, tmp_path)
    r = log.recovery
    assert r.complete and r.losses == [] and r.damage == ()
    assert r.summary_section == "intact" and r.data_crc_ok is True
    assert _ours(log) == stock_best(data)[0]
    assert r.n_chunks == len(chunks) and r.n_messages == sum(len(c[2]) for c in chunks)
    assert r.loss.messages_lost == 0 and r.loss.expected_messages == r.n_messages


def test_a_flip_in_every_chunk_loses_exactly_that_chunk(intact, tmp_path):
    data, chunks = intact
    every = {_norm(*m) for c in chunks for m in c[2]}
    for k, (start, end, msgs) in enumerate(chunks):
        # payload, and for every 4th chunk also its opcode byte and its length field
        offsets = [(start + end) // 2] + ([start, start + 3] if k % 8 == 0 else [])
        for off in offsets:
            d = bytearray(data)
            d[off] ^= 0x5A
            log = _check(bytes(d), tmp_path)
            r = log.recovery
            assert not r.complete and r.losses, (k, off)
            if off != (start + end) // 2:  # framing hit: the chunk index still reads it
                assert _ours(log) == every, (k, off)
                assert [(x.start, x.end) for x in r.damage] == [(start, start + 9)]
                continue
            lost = {_norm(*m) for m in msgs}
            assert _ours(log) == every - lost, k
            (dmg,) = r.damage
            assert (dmg.start, dmg.end, dmg.chunks, dmg.exact_span) == (start, end, 1, True)
            topics: dict[str, int] = {}
            for m in msgs:
                topics[m[0]] = topics.get(m[0], 0) + 1
            assert dmg.topics == topics and dmg.messages == len(msgs)
            assert (dmg.t_first_ns, dmg.t_last_ns) == (
                min(m[1] for m in msgs),
                max(m[1] for m in msgs),
            )
            assert r.loss.messages_lost == len(msgs) and r.loss.chunks_lost == 1
            assert r.loss.topics == topics


def test_without_a_summary_the_message_indexes_say_what_a_lost_chunk_held(intact, tmp_path):
    data, chunks = intact
    data_end = next(a for name, a, _ in _records(data) if name == "DataEnd")
    n = sum(len(c[2]) for c in chunks)
    cases = [(c, (c[0] + c[1]) // 2) for c in chunks[1::9]] + [(c, c[0]) for c in chunks[2::9]]
    for (start, end, msgs), off in cases:  # a killed writer's file, one chunk damaged
        d = bytearray(data[:data_end])
        d[off] ^= 0x5A  # in the payload, or the opcode byte
        log = _check(bytes(d), tmp_path)
        r = log.recovery
        (dmg,) = r.damage
        if off == start:  # the opcode byte: the chunk is read by its CRC, nothing lost
            assert (dmg.start, dmg.end, dmg.chunks, r.n_messages) == (start, start + 9, 0, n)
            continue
        topics: dict[str, int] = {}
        for m in msgs:
            topics[m[0]] = topics.get(m[0], 0) + 1
        assert (dmg.start, dmg.end, dmg.chunks, dmg.exact_span) == (start, end, 1, True)
        assert dmg.topics == topics and r.loss.messages_lost == len(msgs)
        assert r.loss.expected_messages is None and r.summary_section == "missing"
        assert (dmg.t_first_ns, dmg.t_last_ns) == (min(m[1] for m in msgs), max(m[1] for m in msgs))


def _records(data):
    fh = io.BytesIO(data)
    out, pos = [], 8
    for r in StreamReader(fh, emit_chunks=True).records:
        out.append((type(r).__name__, pos, fh.tell()))
        pos = fh.tell()
    return out


def test_flips_in_header_metadata_and_summary_lose_no_message(intact, tmp_path):
    data, chunks = intact
    every = {_norm(*m) for c in chunks for m in c[2]}
    recs = _records(data)
    meta = [(a, b) for name, a, b in recs if name == "Metadata"]
    summary_start = next(a for name, a, _ in recs if name == "DataEnd")
    offsets = [0, 5, 8, 9, 12, 20, 30]  # magic, header opcode/length/strings
    for a, b in meta:  # opcode, length, name length, name, keys/values, the middle, the end
        offsets += [a, a + 2, a + 9, a + 14, a + 25, (a + b) // 2, b - 1]
    rng = np.random.default_rng(20)
    offsets += sorted(rng.integers(summary_start, len(data), 15).tolist())
    offsets += [len(data) - 30, len(data) - 10, len(data) - 3]  # footer and closing magic
    for off in offsets:
        d = bytearray(data)
        d[off] ^= 0x21
        log = _check(bytes(d), tmp_path)
        r = log.recovery
        assert _ours(log) == every, off  # messages live in chunks: none is lost
        assert not r.complete and r.losses, off  # and every flip is noticed (CRCs)


def test_truncations_at_many_offsets(intact, tmp_path):
    data, chunks = intact
    rng = np.random.default_rng(21)
    cuts = {0, 4, 8, 20, 37, len(data) - 1, len(data) - 8}
    cuts |= {e + d for _, e, _ in chunks[::8] for d in (-1, 0, 1)}
    cuts |= set(rng.integers(8, len(data), 20).tolist())
    for b in sorted(cuts):
        log = _check(data[:b], tmp_path)
        r = log.recovery
        want = {_norm(*m) for s, e, msgs in chunks if e <= b for m in msgs}
        assert _ours(log) == want, b
        assert not r.complete and r.losses, b
        assert r.bytes_read <= b and r.file_size == b


def test_random_multi_byte_damage_never_raises_and_beats_the_stock_reader(intact, tmp_path):
    data, _ = intact
    rng = np.random.default_rng(22)
    for _ in range(12):
        d = bytearray(data)
        for p in rng.integers(0, len(d), rng.integers(1, 6)):
            d[p] ^= int(rng.integers(1, 256))
        r = _check(bytes(d), tmp_path).recovery
        assert r.losses


def _replay(path, tmp_path, capsys, *extra):
    # --force: the cases replay one after another into the same folder
    code = main(["replay", str(path), "--out", str(tmp_path / "o"), "--force", *REPLAY, *extra])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err + cap.out
    return code, cap


def test_cli_strict_exit_codes(run_file, intact, tmp_path, capsys):
    data, chunks = intact
    assert _replay(run_file, tmp_path, capsys, "--strict")[0] == 0
    start, end, msgs = chunks[len(chunks) // 2]
    d = bytearray(data)
    d[(start + end) // 2] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(d))
    code, cap = _replay(bad, tmp_path, capsys)
    assert code == 0 and "DAMAGED log" in cap.out and "lost: damaged bytes" in cap.out
    s = json.loads((tmp_path / "o" / "replay.json").read_text())
    (dmg,) = s["span"]["recovery"]["damaged_ranges"]
    assert dmg["chunks_lost"] == 1 and dmg["messages_lost"] == len(msgs)
    assert s["span"]["messages"] == sum(len(c[2]) for c in chunks) - len(msgs)
    code, cap = _replay(bad, tmp_path, capsys, "--strict")
    assert code == 1 and "--strict: damaged bytes" in cap.err
    # header, each metadata record (mfrsim, scenario, ...) and the summary, hit: replays,
    # strict fails
    recs = _records(data)
    hits = [12] + [a + 14 for name, a, _ in recs if name == "Metadata"]
    hits.append(next(a for name, a, _ in recs if name == "ChunkIndex") + 30)
    for off in hits:
        d = bytearray(data)
        d[off] ^= 0x80
        bad.write_bytes(bytes(d))
        assert _replay(bad, tmp_path, capsys)[0] == 0, off
        code, cap = _replay(bad, tmp_path, capsys, "--strict")
        assert code == 1 and "--strict:" in cap.err, off
    # no message (cut after the metadata), no summary section (cut before DataEnd)
    data_end = next(a for name, a, _ in _records(data) if name == "DataEnd")
    for b in (chunks[0][0], data_end):
        (tmp_path / "cut.mcap").write_bytes(data[:b])
        code, cap = _replay(tmp_path / "cut.mcap", tmp_path, capsys, "--strict")
        assert code == 1, b
        assert ("no message" in cap.err) == (b == chunks[0][0])
        assert "summary section missing" in cap.err
    # zero-length and not-MCAP files: exit 2
    for content in (b"", b"hello world, not a log at all\n" * 3):
        (tmp_path / "z.mcap").write_bytes(content)
        code, cap = _replay(tmp_path / "z.mcap", tmp_path, capsys, "--strict")
        assert code == 2 and "mfrsim replay: error:" in cap.err


def _epoch(k):
    return {
        "epoch": k,
        "phase": "warmup",
        "t_s": 0.25 * k,
        "state": -1 if k == 0 else 0,
        "action": 0,
        "action_label": "fine_scan",
        "sinr_db": 3.0,
        "next_state": 0,
        "resource_cost": 0.1,
        "time_used_s": 0.1,
        "energy_j": 1.0,
        "n_detections": 0,
    }


def test_unknown_log_format_version_is_refused(tmp_path, capsys, monkeypatch):
    for v in (99, "x"):
        monkeypatch.setattr(sim.log.recorder, "LOG_FORMAT_VERSION", v)
        p = tmp_path / f"v{v}.mcap"
        with Recorder(p, registry=run_registry(), seed=1) as rec:
            rec.write("/control/epoch", _epoch(0), time_s=0.0)
        code, cap = _replay(p, tmp_path, capsys)
        assert code == 2 and f"log_format_version '{v}'" in cap.err


def test_malformed_messages_are_skipped_or_refused_cleanly(tmp_path, capsys):
    bad_rows = [{}, {"epoch": "x"}, {"epoch": 3, "phase": 7}, {**_epoch(4), "action": "a"}]
    p = tmp_path / "malformed.mcap"
    with Recorder(p, registry=run_registry(), seed=1) as rec:
        for k in range(3):
            rec.write("/control/epoch", _epoch(k), time_s=0.25 * k)
        for k, row in enumerate(bad_rows):
            rec.write("/control/epoch", row, time_s=1.0 + k)
    code, cap = _replay(p, tmp_path, capsys)
    assert code == 0, cap.err
    s = json.loads((tmp_path / "o" / "replay.json").read_text())
    assert s["span"]["recovery"]["malformed_per_topic"] == {"/control/epoch": len(bad_rows)}
    assert s["epochs"]["warmup"]["n"] == 3
    assert _replay(p, tmp_path, capsys, "--strict")[0] == 1
    # messages that are not JSON objects at all, on every replay topic
    q = tmp_path / "garbage.mcap"
    with Recorder(q, registry=run_registry(), seed=1) as rec:
        for t in ("/control/epoch", "/control/mdp", "/control/plan", "/run/summary"):
            rec.write(t, {"nonsense": [1, 2, {"x": None}]}, time_s=0.0)
    code, cap = _replay(q, tmp_path, capsys)
    assert code in (0, 2), cap.err
    # JSON nested deeper than Python's recursion limit
    deep = tmp_path / "deep.mcap"
    with open(deep, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="mfrsim")
        w.add_metadata("mfrsim", {"package": "mfrsim", "log_format_version": "1"})
        sid = w.register_schema("mfrsim.control.epoch.v2", "jsonschema", b"{}")
        cid = w.register_channel("/control/epoch", "json", sid, {"schema_version": "2"})
        w.add_message(cid, 0, b'{"epoch":0,"x":' + b"[" * 5000 + b"]" * 5000 + b"}", 0)
        w.finish()
    assert load_log(deep).recovery.undecodable_per_topic == {"/control/epoch": 1}
    code, cap = _replay(deep, tmp_path, capsys)
    assert code in (0, 2), cap.err


def test_a_foreign_mcap_is_refused(tmp_path, capsys):
    p = tmp_path / "foreign.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="other")
        sid = w.register_schema(name="img", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/camera", message_encoding="json", schema_id=sid)
        w.add_message(channel_id=cid, log_time=1, publish_time=1, data=b"{}")
        w.finish()
    assert load_log(p).recovery.complete
    code, cap = _replay(p, tmp_path, capsys, "--strict")
    assert code == 2 and "not an mfrsim run log" in cap.err
