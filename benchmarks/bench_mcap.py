"""Recorder throughput vs raw mcap ``add_message`` of pre-encoded bytes (same run).

    python benchmarks/bench_mcap.py [--messages N] [--repeats R]

Baseline: ``mcap.writer.Writer.add_message`` with the JSON bytes encoded beforehand (the
floor any JSON MCAP writer pays: chunking, zstd, indexes). Ours: ``sim.Recorder.write``
with a dict per message, so it includes JSON encoding of numpy values, the sequence
counter and the flush rule (``flush_every_messages=1000``, as a run flushing every few
epochs would). Also shown: ours with ``validate=True`` (jsonschema per message, the test
setting), the loader's read rate against mcap's own ``StreamReader``, and the loader's
recovery speed on the same file with one damaged chunk mid-file and cut at 80 %. Messages are
``/control/epoch`` records plus one ``/physical/cpi`` record with 64-bin arrays per 4
epochs. Every measurement runs once per repeat, interleaved; prints the medians and, for each
ratio, the median of the per-repeat ratios with their min-max.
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
from mcap.records import Message  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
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


def stock_read(path: Path) -> int:
    """mcap's own StreamReader over the whole file, chunks CRC-checked (the stock floor)."""
    n = 0
    with open(path, "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            n += isinstance(r, Message)
    return n


def _timed(fn, *a) -> float:
    t0 = time.perf_counter()
    fn(*a)
    return time.perf_counter() - t0


def _ratio_line(label: str, num: list[float], den: list[float]) -> str:
    """Median and spread (min-max) of the per-repeat ratios num/den (paired repeats)."""
    r = sorted(a / b for a, b in zip(num, den, strict=True))
    return f"  {label:<44} {statistics.median(r):6.2f}  (min {r[0]:.2f}, max {r[-1]:.2f})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    n = args.messages
    msgs = make_messages(n)
    encoded = [(tp, encode_message(m), int(round(t * 1e9))) for tp, m, t in msgs]
    m = max(n // 10, 1)  # validation is slow: fewer messages, scaled to the same count
    rows: dict[str, list[float]] = {
        k: [] for k in ("raw", "encode", "ours", "ours_validate", "load", "stock", "damaged", "cut")
    }
    with tempfile.TemporaryDirectory() as d:
        p, bad, cut = Path(d) / "bench.mcap", Path(d) / "bad.mcap", Path(d) / "cut.mcap"
        for _ in range(args.repeats):  # every measurement once per repeat, interleaved
            rows["raw"].append(raw_mcap(p, encoded))
            rows["encode"].append(_timed(lambda: [encode_message(x) for _, x, _ in msgs]))
            rows["ours"].append(recorder(p, msgs, validate=False))
            size = p.stat().st_size
            data = bytearray(p.read_bytes())
            data[len(data) // 2] ^= 0xFF  # one damaged chunk mid-file
            bad.write_bytes(bytes(data))
            cut.write_bytes(bytes(data[: int(0.8 * len(data))]))
            rows["stock"].append(_timed(stock_read, p))
            rows["load"].append(_timed(load_log, p))
            rows["damaged"].append(_timed(load_log, bad))
            rows["cut"].append(_timed(load_log, cut))
            log, dlog = load_log(p), load_log(bad)
            assert log.recovery.n_messages == n and log.recovery.complete
            assert dlog.recovery.damage and dlog.recovery.loss.messages_lost > 0
            lost = dlog.recovery.loss.messages_lost
            rows["ours_validate"].append(recorder(p, msgs[:m], validate=True) * n / m)
    med = {k: statistics.median(v) for k, v in rows.items()}
    rate = {k: n / v for k, v in med.items()}
    print(
        f"{n} messages (4:1 /control/epoch : /physical/cpi with 3x64 arrays), "
        f"{args.repeats} paired, interleaved repeats; medians (rates) and median per-repeat "
        "ratios with their min-max"
    )
    print(f"  raw mcap add_message (pre-encoded): {rate['raw']:>10.0f} msg/s")
    print(f"  sim.Recorder.write (dict -> JSON):  {rate['ours']:>10.0f} msg/s")
    print(f"  JSON encoding alone (encode_message): {rate['encode']:>8.0f} msg/s")
    print(f"  sim.Recorder.write, validate=True:  {rate['ours_validate']:>10.0f} msg/s")
    print(f"  mcap StreamReader (CRCs checked):   {rate['stock']:>10.0f} msg/s")
    print(f"  sim.load_log, intact file:          {rate['load']:>10.0f} msg/s")
    print(f"  sim.load_log, one damaged chunk:    {rate['damaged']:>10.0f} msg/s ({lost} lost)")
    print(f"  sim.load_log, cut at 80 %:          {rate['cut']:>10.0f} msg/s")
    print("ratios (time / time, paired per repeat):")
    print(_ratio_line("Recorder.write / raw add_message", rows["ours"], rows["raw"]))
    enc_raw = [a + b for a, b in zip(rows["raw"], rows["encode"], strict=True)]
    print(_ratio_line("(raw + JSON encoding) / raw", enc_raw, rows["raw"]))
    print(_ratio_line("Recorder.write, validate=True / raw", rows["ours_validate"], rows["raw"]))
    print(_ratio_line("load_log intact / mcap StreamReader", rows["load"], rows["stock"]))
    print(_ratio_line("load_log one damaged chunk / intact", rows["damaged"], rows["load"]))
    print(_ratio_line("load_log cut at 80 % / intact", rows["cut"], rows["load"]))
    print(
        f"  log file (zstd chunks): {size} bytes; raw JSON bytes of all messages: "
        f"{sum(len(e[1]) for e in encoded)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
