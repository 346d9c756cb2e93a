"""Recorder throughput vs raw mcap ``add_message`` of pre-encoded bytes (same run).

    python benchmarks/bench_mcap.py [--messages N] [--repeats R]

Baseline: ``mcap.writer.Writer.add_message`` with the JSON bytes encoded beforehand (the
floor any JSON MCAP writer pays: chunking, zstd, indexes). Ours: ``sim.Recorder.write``
with a dict per message, so it includes JSON encoding of numpy values, the sequence
counter and the flush rule (``flush_every_messages=1000``, as a run flushing every few
epochs would). Also shown: ours with ``validate=True`` (jsonschema per message, the test
setting) and the loader's read rate. Messages are ``/control/epoch`` records plus one
``/physical/cpi`` record with 64-bin arrays per 4 epochs. Prints medians and ratios.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from mcap.writer import Writer  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim import Recorder, default_registry, load_log  # noqa: E402
from sim.log.recorder import encode_message  # noqa: E402


def make_messages(n: int) -> list[tuple[str, dict, float]]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        if k % 5 == 4:
            msg = {
                "epoch": k // 5,
                "dwell": k,
                "mode": "fine_scan",
                "beam_azimuth_deg": 3.5,
                "n_pulses": 16,
                "n_range_bins": 64,
                "training_cells": 48,
                "clutter_rank": 30,
                "peak_power_w": 1e4,
                "range_m": np.linspace(1e4, 2e4, 64),
                "sinr_db": rng.normal(10, 3, 64),
                "statistic": rng.random(64),
            }
            out.append(("/physical/cpi", msg, 0.25 * k))
        else:
            msg = {
                "epoch": k,
                "phase": "exploration",
                "state": int(k % 10),
                "action": int(k % 4),
                "action_label": "fine_scan",
                "sinr_db": float(rng.normal(15, 5)),
                "cost": np.float64(rng.random()),
                "next_state": int((k + 1) % 10),
            }
            out.append(("/control/epoch", msg, 0.25 * k))
    return out


def raw_mcap(path: Path, encoded: list[tuple[str, bytes, int]]) -> float:
    reg = default_registry()
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = {}
        for topic in ("/control/epoch", "/physical/cpi"):
            sid = w.register_schema(reg[topic].name, "jsonschema", reg[topic].encoded())
            ch[topic] = w.register_channel(topic, "json", sid)
        for topic, data, t in encoded:
            w.add_message(ch[topic], t, data, t)
        w.finish()
    return time.perf_counter() - t0


def recorder(path: Path, msgs: list[tuple[str, dict, float]], validate: bool) -> float:
    t0 = time.perf_counter()
    with Recorder(
        path,
        seed=0,
        scenario_toml="",
        flush_every_messages=1000,
        flush_interval_s=None,
        validate=validate,
    ) as rec:
        for topic, msg, t in msgs:
            rec.write(topic, msg, time_s=t)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    n = args.messages
    msgs = make_messages(n)
    encoded = [(tp, encode_message(m), int(round(t * 1e9))) for tp, m, t in msgs]
    rows: dict[str, list[float]] = {
        "raw": [],
        "encode": [],
        "ours": [],
        "ours_validate": [],
        "load": [],
    }
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bench.mcap"
        for _ in range(args.repeats):
            rows["raw"].append(raw_mcap(p, encoded))
            t0 = time.perf_counter()
            for _, msg, _ in msgs:
                encode_message(msg)
            rows["encode"].append(time.perf_counter() - t0)
            rows["ours"].append(recorder(p, msgs, validate=False))
            size = p.stat().st_size
            t0 = time.perf_counter()
            log = load_log(p)
            rows["load"].append(time.perf_counter() - t0)
            assert log.recovery.n_messages == n
        # validation is slow: fewer messages, scaled to the same count
        m = max(n // 10, 1)
        for _ in range(args.repeats):
            rows["ours_validate"].append(recorder(p, msgs[:m], validate=True) * n / m)
    med = {k: statistics.median(v) for k, v in rows.items()}
    rate = {k: n / v for k, v in med.items()}
    print(
        f"{n} messages (4:1 /control/epoch : /physical/cpi with 3x64 arrays), "
        f"{args.repeats} repeats, medians"
    )
    print(f"  raw mcap add_message (pre-encoded): {rate['raw']:>10.0f} msg/s")
    print(
        f"  sim.Recorder.write (dict -> JSON):  {rate['ours']:>10.0f} msg/s  "
        f"(ratio ours/raw time {med['ours'] / med['raw']:.2f})"
    )
    print(
        f"  JSON encoding alone (encode_message): {rate['encode']:>8.0f} msg/s  "
        f"(raw + encoding = {(med['raw'] + med['encode']) / med['raw']:.2f} x raw time)"
    )
    print(
        f"  sim.Recorder.write, validate=True:  {rate['ours_validate']:>10.0f} msg/s  "
        f"(ratio {med['ours_validate'] / med['raw']:.2f})"
    )
    print(f"  sim.load_log (walk + decode):       {rate['load']:>10.0f} msg/s")
    print(
        f"  log file (zstd chunks): {size} bytes; raw JSON bytes of all messages: "
        f"{sum(len(e[1]) for e in encoded)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
