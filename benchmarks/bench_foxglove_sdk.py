"""Foxglove's Python SDK (``foxglove-sdk``, protobuf) against our recorder for the companion
topics, and whether the SDK keeps our crash safety. A benchmark-only peer, not a dependency:

    pip install foxglove-sdk==0.30.3   # into a scratch environment or --target DIR
    python benchmarks/bench_foxglove_sdk.py [--epochs 60] [--repeats 5]

Input: the epoch records of a short run of ``scenarios/default.toml`` (engine only). Four
arms, each writing every epoch's ``/foxglove/scene`` and ``/foxglove/tf`` to its own file
and flushing every 10 epochs (as ``mfrsim run`` does), run once per repeat, interleaved:

* ``ours``: :class:`sim.log.foxglove_topics.CompanionLogger` -> :class:`sim.Recorder` (JSON,
  Foxglove's JSON Schemas): building the messages and writing them;
* ``sdk protobuf``: the same messages converted into the SDK's ``foxglove.messages``
  objects (SceneUpdate, FrameTransforms) and logged on its typed channels (protobuf) to its
  Rust MCAP writer -- the cost of the SDK route (build objects, encode, write);
* ``ours write``: only ``Recorder.write_encoded`` of the pre-encoded JSON bytes;
* ``sdk write``: only the SDK's writer logging the same JSON bytes on JSON-Schema channels.

Crash safety: a child process writes 500 JSON messages through the SDK's writer, calling
``flush()`` every 100, writes 50 more and is SIGKILLed; ``sim.load_log`` (our resynchronising
reader) then reports how many messages it recovers and whether the chunks carry CRCs.
Prints medians and median per-repeat ratios (min-max), CPU time (``time.process_time``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim import load_log, load_scenario  # noqa: E402
from sim.engine import Engine  # noqa: E402
from sim.log.foxglove import official_schema_bytes  # noqa: E402
from sim.log.foxglove_topics import CompanionLogger  # noqa: E402
from sim.log.recorder import Recorder  # noqa: E402
from sim.log.run_topics import TopicSelection, run_registry  # noqa: E402

try:
    import foxglove
    import foxglove.messages as fm
except ImportError:  # pragma: no cover - a benchmark-only peer
    sys.exit("bench_foxglove_sdk.py needs foxglove-sdk (pip install foxglove-sdk==0.30.3)")

TOPICS = ("/foxglove/scene", "/foxglove/tf")
FLUSH_EPOCHS = 10
# dict key -> the SDK class of its value (or of each element of its list)
CLASSES = {
    "timestamp": fm.Timestamp,
    "lifetime": fm.Duration,
    "pose": fm.Pose,
    "position": fm.Vector3,
    "orientation": fm.Quaternion,
    "size": fm.Vector3,
    "color": fm.Color,
    "colors": fm.Color,
    "translation": fm.Vector3,
    "rotation": fm.Quaternion,
    "metadata": fm.KeyValuePair,
    "arrows": fm.ArrowPrimitive,
    "cubes": fm.CubePrimitive,
    "spheres": fm.SpherePrimitive,
    "cylinders": fm.CylinderPrimitive,
    "lines": fm.LinePrimitive,
    "triangles": fm.TriangleListPrimitive,
    "texts": fm.TextPrimitive,
    "models": fm.ModelPrimitive,
    "entities": fm.SceneEntity,
    "deletions": fm.SceneEntityDeletion,
    "points": fm.Point3,
    "transforms": fm.FrameTransform,
}
LINE_TYPES = (fm.LinePrimitiveLineType.LineStrip, fm.LinePrimitiveLineType.LineLoop)
LINE_TYPES += (fm.LinePrimitiveLineType.LineList,)


def to_sdk(cls, d: dict):
    """Our JSON dict of a Foxglove message -> the SDK's object of class ``cls``."""
    kw = {}
    for k, v in d.items():
        if k == "type" and cls is fm.LinePrimitive:
            kw[k] = LINE_TYPES[v]
        elif isinstance(v, dict):
            kw[k] = to_sdk(CLASSES[k], v)
        elif isinstance(v, list):
            kw[k] = [to_sdk(CLASSES[k], x) if isinstance(x, dict) else x for x in v]
        else:
            kw[k] = v
    return cls(**kw)


def records(n_epochs: int):
    scn = load_scenario("scenarios/default.toml")
    out = []
    eng = Engine(scn, observers=(out.append,))
    eng.warm_up(2 * eng.n_actions)
    eng.explore(n_epochs)
    return scn, eng, out


def ours(path: Path, scn, eng, recs, keep: list | None = None) -> float:
    t0 = time.process_time()
    rec = TopicSelection(
        Recorder(path, registry=run_registry(), flush_interval_s=None),
        ("/foxglove/scene", "/foxglove/tf"),
    )
    rec.open()
    fox = CompanionLogger(rec, scn, tuple(scn.control.actions))
    fox.attach(eng)
    if keep is not None:  # keep the encoded messages for the other arms
        orig = rec.recorder.write_encoded

        def spy(topic, data, **kw):
            keep.append((topic, data, kw["time_s"]))
            orig(topic, data, **kw)

        rec.recorder.write_encoded = spy
    for k, r in enumerate(recs):
        fox(r)
        if (k + 1) % FLUSH_EPOCHS == 0:
            rec.flush()
    rec.close()
    return time.process_time() - t0


def ours_write(path: Path, msgs) -> float:
    t0 = time.process_time()
    with Recorder(path, registry=run_registry(), flush_interval_s=None) as rec:
        for k, (topic, data, t) in enumerate(msgs):
            rec.write_encoded(topic, data, time_s=t)
            if (k + 1) % (2 * FLUSH_EPOCHS) == 0:
                rec.flush()
    return time.process_time() - t0


def _sdk_writer(path: Path):
    ctx = foxglove.Context()
    return ctx, foxglove.open_mcap(path, allow_overwrite=True, context=ctx)


def sdk_protobuf(path: Path, msgs) -> float:
    """From our dicts (decoded outside the timer) to SDK objects, logged as protobuf."""
    dicts = [(topic, json.loads(data), t) for topic, data, t in msgs]
    t0 = time.process_time()
    ctx, w = _sdk_writer(path)
    ch = {
        "/foxglove/scene": foxglove.channels.SceneUpdateChannel("/foxglove/scene", context=ctx),
        "/foxglove/tf": foxglove.channels.FrameTransformsChannel("/foxglove/tf", context=ctx),
    }
    cls = {"/foxglove/scene": fm.SceneUpdate, "/foxglove/tf": fm.FrameTransforms}
    for k, (topic, d, t) in enumerate(dicts):
        ch[topic].log(to_sdk(cls[topic], d), log_time=int(round(t * 1e9)))
        if (k + 1) % (2 * FLUSH_EPOCHS) == 0:
            w.flush()
    w.close()
    return time.process_time() - t0


def sdk_write(path: Path, msgs) -> float:
    t0 = time.process_time()
    ctx, w = _sdk_writer(path)
    ch = {
        t: foxglove.Channel(
            t,
            schema=foxglove.Schema(
                name=f"foxglove.{n}", encoding="jsonschema", data=official_schema_bytes(n)
            ),
            message_encoding="json",
            context=ctx,
        )
        for t, n in (("/foxglove/scene", "SceneUpdate"), ("/foxglove/tf", "FrameTransforms"))
    }
    for k, (topic, data, t) in enumerate(msgs):
        ch[topic].log(data, log_time=int(round(t * 1e9)))
        if (k + 1) % (2 * FLUSH_EPOCHS) == 0:
            w.flush()
    w.close()
    return time.process_time() - t0


KILL_CHILD = textwrap.dedent(
    """
    import sys, time, foxglove
    ctx = foxglove.Context()
    w = foxglove.open_mcap(sys.argv[1], allow_overwrite=True, context=ctx)
    ch = foxglove.Channel("/control/epoch", schema={"type": "object"}, context=ctx)
    for k in range(550):
        ch.log({"epoch": k, "sinr_db": 0.1 * k}, log_time=k * 1000)
        if k < 500 and (k + 1) % 100 == 0:
            w.flush()
    print("waiting", flush=True)
    time.sleep(120)
    """
)


def crash_check(path: Path) -> str:
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_CHILD, str(path)], stdout=subprocess.PIPE, text=True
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
    log = load_log(path)
    from mcap.records import Chunk

    from sim.log.scan import scan_mcap

    chunks = [r.record for r in scan_mcap(path.read_bytes()).records if isinstance(r.record, Chunk)]
    crc = all(c.uncompressed_crc != 0 for c in chunks)
    return (
        f"SDK writer SIGKILLed after 5 flushes of 100 messages (+50 unflushed): load_log "
        f"recovers {log.recovery.n_messages} messages in {len(chunks)} chunks (flushed: 500), "
        f"chunk CRCs {'present' if crc else 'MISSING'}, file {path.stat().st_size} bytes"
    )


def _ratio(num, den) -> str:
    r = sorted(a / b for a, b in zip(num, den, strict=True))
    return f"{statistics.median(r):.2f} (min {r[0]:.2f}, max {r[-1]:.2f})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    scn, eng, recs = records(args.epochs)
    msgs: list = []
    rows = {k: [] for k in ("ours", "sdk protobuf", "ours write", "sdk write")}
    with tempfile.TemporaryDirectory() as d:
        dd = Path(d)
        ours(dd / "warm.mcap", scn, eng, recs, keep=msgs)
        for _ in range(args.repeats):
            rows["ours"].append(ours(dd / "ours.mcap", scn, eng, recs))
            rows["sdk protobuf"].append(sdk_protobuf(dd / "sdk_pb.mcap", msgs))
            rows["ours write"].append(ours_write(dd / "ours_w.mcap", msgs))
            rows["sdk write"].append(sdk_write(dd / "sdk_w.mcap", msgs))
        sizes = {p.name: p.stat().st_size for p in dd.glob("*.mcap")}
        crash = crash_check(dd / "killed.mcap")
    n = len(recs)
    print(
        f"{n} epochs of the default scenario ({len(msgs)} messages, /foxglove/scene + tf), "
        f"{args.repeats} interleaved repeats, CPU ms per epoch (medians):"
    )
    for k, v in rows.items():
        print(f"  {k:<14} {1e3 * statistics.median(v) / n:7.3f}")
    print(f"  sdk protobuf / ours (build + write): {_ratio(rows['sdk protobuf'], rows['ours'])}")
    same = _ratio(rows["sdk write"], rows["ours write"])
    print(f"  sdk write / ours write (same JSON bytes): {same}")
    print(f"  file sizes: {sizes}")
    print(f"  {crash}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
