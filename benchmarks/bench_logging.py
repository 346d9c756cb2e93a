"""Logging overhead of ``mfrsim run`` on the default scenario: logging off vs on, same process.

    python benchmarks/bench_logging.py [--repeats 5] [--epochs N]

Arms, run in turn within each repeat (paired, interleaved; the order rotates per repeat):
``off`` (``log = false``: no recorder, no observers' work), ``mfrsim`` (the mfrsim topics
only, ``log_topics = ["-foxglove"]``) and ``all`` (every topic, the default, including the
Foxglove companion topics). Each arm is one whole ``run_scenario`` of
``scenarios/default.toml`` (plots off, the summary written in every arm), timed with
``time.process_time`` (CPU of this process, so other jobs on the shared machine count less).
``--epochs N`` shortens exploration and closed loop to N and N/2 epochs for a quick look;
the default is the scenario as shipped. Prints the medians, the median of the per-repeat
ratios on/off with min-max, and the CPU time spent inside the logging code itself (the
epoch observers, the analysis messages, flushes, open and close, wrapped with
``time.process_time``): on a loaded machine the on/off ratio of two whole runs is noisy,
the share inside the logging code much less so.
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim.analysis.run as run_module  # noqa: E402
from sim import load_scenario  # noqa: E402
from sim.analysis.run import run_scenario  # noqa: E402
from sim.log.foxglove_topics import CompanionLogger  # noqa: E402
from sim.log.recorder import Recorder  # noqa: E402
from sim.log.run_topics import EpochLogger  # noqa: E402

ARMS = {"off": None, "mfrsim": ["-foxglove"], "all": []}
#: CPU seconds inside each logging path of the current run (wrapped below)
CPU: dict[str, float] = {}


def _cpu_wrap(cls, name: str, key: str) -> None:
    f = getattr(cls, name)

    def wrapped(self, *a, **k):
        t0 = time.process_time()
        try:
            return f(self, *a, **k)
        finally:
            CPU[key] = CPU.get(key, 0.0) + time.process_time() - t0

    setattr(cls, name, wrapped)


# the epoch observers (message building + Recorder.write inside them), the analysis
# messages, the epoch flushes, opening (registry, metadata) and closing the file
_cpu_wrap(EpochLogger, "__call__", "mfrsim epoch topics")
_cpu_wrap(CompanionLogger, "__call__", "companion epoch topics")
for _n in ("log_analysis", "watch_adversary", "finish_adversary", "log"):
    _cpu_wrap(CompanionLogger, _n, "companion analysis topics")
for _n in ("write_mdp", "write_estimate"):
    _cpu_wrap(run_module, _n, "mfrsim analysis topics")  # module functions, see below
_cpu_wrap(Recorder, "flush", "flushes (zstd, file)")
_cpu_wrap(Recorder, "open", "open + registry")
_cpu_wrap(Recorder, "close", "close (summary)")


def one(arm: str, scn_args: list[str], out: Path) -> tuple[float, dict, int]:
    topics = ARMS[arm]
    over = list(scn_args) + ([f"run.log_topics={topics!r}".replace("'", '"')] if topics else [])
    scn = load_scenario("scenarios/default.toml", overrides=over)
    CPU.clear()
    t0 = time.process_time()
    run_scenario(scn, out, log=topics is not None, plots=False)
    cpu = time.process_time() - t0
    size = (out / "run.mcap").stat().st_size if topics is not None else 0
    return cpu, dict(CPU), size


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--arms", default="off,mfrsim,all", help="comma-separated subset of ARMS")
    args = ap.parse_args()
    over = []
    if args.epochs:
        over = [
            f"run.exploration_epochs={args.epochs}",
            f"run.closed_loop_epochs={max(args.epochs // 2, 1)}",
            "run.min_pair_visits=5",
        ]
    names = args.arms.split(",")
    cpu: dict[str, list[float]] = {a: [] for a in names}
    parts: dict[str, list[dict]] = {a: [] for a in names}
    size = {}
    with tempfile.TemporaryDirectory() as d:
        for rep in range(args.repeats):
            k = rep % len(names)
            for arm in names[k:] + names[:k]:
                c, p, sz = one(arm, over, Path(d) / arm)
                cpu[arm].append(c)
                parts[arm].append(p)
                size[arm] = sz
                print(f"  repeat {rep} {arm:>6}: {c:7.2f} s CPU, logging {sum(p.values()):6.2f} s")
    med = {a: statistics.median(v) for a, v in cpu.items()}
    what = "the default scenario" + (f" cut to {args.epochs} epochs" if args.epochs else "")
    print(f"{what}, {args.repeats} paired repeats (time.process_time); medians:")
    for a in names:
        extra = f", run.mcap {size[a] / 1e6:.1f} MB" if size[a] else ""
        print(f"  {a:>6}: {med[a]:7.2f} s{extra}")
    for a in names:
        if a == "off":
            continue
        if "off" in names:
            r = sorted(x / y for x, y in zip(cpu[a], cpu["off"], strict=True))
            print(
                f"  {a} / off: {statistics.median(r):.3f} (min {r[0]:.3f}, max {r[-1]:.3f})"
                f" = overhead {100 * (statistics.median(r) - 1):+.1f} %"
            )
        share = sorted(sum(p.values()) / c for p, c in zip(parts[a], cpu[a], strict=True))
        print(
            f"  {a}: CPU inside the logging code {100 * statistics.median(share):.1f} % of the "
            f"run (min {100 * share[0]:.1f}, max {100 * share[-1]:.1f})"
        )
        for key in sorted({k for p in parts[a] for k in p}):
            v = statistics.median(p.get(key, 0.0) for p in parts[a])
            print(f"      {key:<28} {v:7.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
