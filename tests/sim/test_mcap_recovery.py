"""Damaged logs: killed writers, files cut at every byte offset, corrupted bytes.

The reference for "what should be recovered" is computed independently of the loader:
the chunk records of the complete file and their end offsets come from mcap's own
``StreamReader`` (emit_chunks=True, with a position-tracking file), and the messages each
chunk holds from ``breakup_chunk``; a file cut at byte b must give back exactly the
messages of the chunks that end at or before b.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from sim import Recorder, SchemaRegistry, TopicSchema, load_log

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent(
    """
    import sys, time
    from sim import Recorder

    def msg(k):
        return {"epoch": k, "phase": "exploration", "state": k % 10, "action": k % 4,
                "action_label": "a", "sinr_db": 0.1 * k, "cost": 1.0 / (k + 1)}

    path = sys.argv[1]
    with Recorder(path, seed=5, scenario_toml="name = 'kill'\\n", flush_interval_s=None,
                  chunk_size_bytes=1 << 30, handle_sigterm=True) as rec:
        for k in range(500):
            rec.write("/control/epoch", msg(k), time_s=0.25 * k)
            if (k + 1) % 100 == 0:
                rec.flush()
        for k in range(500, 550):      # written, never flushed
            rec.write("/control/epoch", msg(k), time_s=0.25 * k)
        print("waiting", flush=True)
        time.sleep(120)
    """
)


def child_msg(k: int) -> dict:
    return {
        "epoch": k,
        "phase": "exploration",
        "state": k % 10,
        "action": k % 4,
        "action_label": "a",
        "sinr_db": 0.1 * k,
        "cost": 1.0 / (k + 1),
    }


def _run_child_and_signal(tmp_path: Path, sig: int) -> Path:
    f = tmp_path / "killed.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(f)], stdout=subprocess.PIPE, cwd=ROOT, env=env, text=True
    )
    try:
        line = proc.stdout.readline()
        assert line.strip() == "waiting", line
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    return f


def test_sigkill_mid_write_keeps_every_flushed_message(tmp_path):
    f = _run_child_and_signal(tmp_path, signal.SIGKILL)
    log = load_log(f)
    rec = log.recovery
    assert not rec.complete and rec.status is None
    # 5 flushes of 100 messages each; the 50 unflushed ones were in the writer's memory.
    assert rec.n_chunks == 5 and rec.n_messages == 500
    assert log.records("/control/epoch") == [child_msg(k) for k in range(500)]
    assert log.log_time_ns("/control/epoch").tolist() == [250_000_000 * k for k in range(500)]
    assert log.seed == 5 and log.scenario_toml == "name = 'kill'\n"
    assert rec.stopped_at == rec.bytes_read == rec.file_size
    assert rec.error == "file ends without a footer (the writer did not finish)"
    assert "incomplete: 500 messages in 5 chunks" in rec.summary()
    assert str(tmp_path) not in rec.summary()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sigterm_and_ctrl_c_finish_the_file(tmp_path, sig):
    f = _run_child_and_signal(tmp_path, sig)
    log = load_log(f)
    assert log.recovery.complete and log.recovery.status == "interrupted"
    assert log.records("/control/epoch") == [child_msg(k) for k in range(550)]


def _reference_chunks(data: bytes) -> list[tuple[int, int]]:
    """(end offset, number of messages) of every chunk, from mcap's StreamReader."""
    fh = io.BytesIO(data)
    out = []
    for r in StreamReader(fh, emit_chunks=True).records:
        if isinstance(r, Chunk):
            n = sum(isinstance(x, Message) for x in breakup_chunk(r, validate_crc=True))
            out.append((fh.tell(), n))
    return out


def _small_log(path: Path) -> list[dict]:
    """16 small messages in chunks of 5, 5, 5, 1 (a tiny schema keeps the file ~1 kB)."""
    msgs = [{"k": k, "x": 0.5 * k} for k in range(16)]
    reg = SchemaRegistry()
    reg.register(TopicSchema("/t/x", 1, {"type": "object"}))
    with Recorder(
        path,
        registry=reg,
        seed=1,
        scenario_toml="x = 1\n",
        flush_every_messages=5,
        flush_interval_s=None,
    ) as rec:
        for k, m in enumerate(msgs):
            rec.write("/t/x", m, time_s=float(k))
    return msgs


@pytest.mark.slow  # ~2400 loads of a 2.4 kB file: ~2 s idle, longer on a loaded machine
def test_cut_at_every_byte_offset_recovers_exactly_the_complete_chunks(tmp_path):
    full = tmp_path / "full.mcap"
    msgs = _small_log(full)
    data = full.read_bytes()
    chunks = _reference_chunks(data)
    assert [n for _, n in chunks] == [5, 5, 5, 1]
    cut = tmp_path / "cut.mcap"
    for b in range(len(data) + 1):
        cut.write_bytes(data[:b])
        log = load_log(cut)  # must never raise
        expected = sum(n for end, n in chunks if end <= b)
        got = log.records("/t/x")
        assert got == msgs[:expected], b
        r = log.recovery
        assert r.n_messages == expected and r.file_size == b
        assert r.bytes_read <= b
        assert r.complete == (b == len(data)), b  # a missing closing magic is a cut too
        if b < len(data) - 8:  # cut before the footer was read
            assert r.stopped_at == r.bytes_read and r.error and r.losses, b
    # metadata recovered as soon as its records are complete
    cut.write_bytes(data[: chunks[0][0]])
    assert load_log(cut).seed == 1


def test_random_byte_corruption_never_crashes_and_keeps_intact_chunks(tmp_path):
    full = tmp_path / "full.mcap"
    msgs = _small_log(full)
    data = bytearray(full.read_bytes())
    rng = np.random.default_rng(20261213)
    bad = tmp_path / "bad.mcap"
    for _ in range(300):
        d = bytearray(data)
        pos = rng.integers(8, len(d), size=rng.integers(1, 4))
        for p in pos:
            d[p] ^= int(rng.integers(1, 256))
        bad.write_bytes(bytes(d))
        log = load_log(bad)
        got = log.records("/t/x")
        # chunks are CRC-checked and the loader resynchronises after a damaged one: what
        # comes back is the true messages with whole chunks missing, in file order
        it = iter(msgs)
        assert all(any(g == m for m in it) for g in got)
        assert log.recovery.error and log.recovery.losses  # every flip is noticed


def test_truncated_magic_and_empty_file(tmp_path):
    f = tmp_path / "e.mcap"
    f.write_bytes(b"")
    r = load_log(f).recovery
    assert (r.n_messages, r.complete, r.error) == (0, False, "file ends inside the magic bytes")
    f.write_bytes(b"\x89MCA")
    assert load_log(f).recovery.error == "file ends inside the magic bytes"


def test_loader_summary_is_json_friendly(tmp_path):
    full = tmp_path / "full.mcap"
    _small_log(full)
    import dataclasses

    d = dataclasses.asdict(load_log(full).recovery)
    assert json.loads(json.dumps(d))["n_messages"] == 16


RUN_CHILD = textwrap.dedent(
    """
    import sys, time
    from sim import load_scenario
    from sim.analysis.run import run_scenario

    scn = load_scenario("scenarios/test-small.toml", overrides=[
        "control.n_states=3", "run.exploration_epochs=36", "run.closed_loop_epochs=8",
        "run.min_pair_visits=2", "run.log_flush_every_epochs=2"])

    def progress(phase, n):
        done = [0]
        def tick():
            done[0] += 1
            if phase == "closed loop" and done[0] == 5:   # mid closed loop: wait for the kill
                print("waiting", flush=True)
                time.sleep(300)
        return tick

    run_scenario(scn, sys.argv[1], plots=False, progress=progress)
    """
)


def test_sigkilled_run_replays_with_its_companion_topics(tmp_path):
    """A real ``run_scenario`` SIGKILLed in its closed loop: every epoch up to the last
    flush is in the file, on the mfrsim and the Foxglove topics alike, each well-known
    schema under its name, every companion message valid, and replay works on it."""
    import jsonschema

    from sim.log.foxglove import official_schema_bytes
    from sim.replay import replay_file

    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", RUN_CHILD, str(out)],
        stdout=subprocess.PIPE,
        cwd=ROOT,
        env=env,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "waiting"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    log = load_log(out / "run.mcap")
    rec = log.recovery
    assert not rec.complete and rec.status is None  # killed: no footer, no run_end
    n_epochs = len(log.records("/control/epoch"))
    U = len(log.scenario().control.actions)
    ran = 2 * U + 36 + 5  # warm-up, exploration, 5 closed-loop epochs; flushed every 2
    assert n_epochs == ran - ran % 2 and n_epochs - 2 * U - 36 == 4
    for topic in ("/foxglove/scene", "/foxglove/tf", "/plot/epoch", "/truth/targets"):
        assert len(log.records(topic)) == n_epochs, topic
    assert len(log.records("/plot/adversary")) == 3  # from the 2nd of the 4 flushed
    types = {"/foxglove/scene": "SceneUpdate", "/foxglove/tf": "FrameTransforms"}
    types |= {"/foxglove/angle_doppler": "RawImage", "/foxglove/log": "Log"}
    for topic, t in types.items():
        assert log.topics[topic].schema_name == f"foxglove.{t}"
        doc = json.loads(official_schema_bytes(t))
        v = jsonschema.validators.validator_for(doc)(doc)
        assert all(v.is_valid(m) for m in log.records(topic)), topic
    res = replay_file(out / "run.mcap", n_trials=0, min_pair_visits=2)
    assert res.summary["epochs"]["closed_loop"]["n"] == 4
    assert res.summary["span"]["description"].startswith("TRUNCATED log")
