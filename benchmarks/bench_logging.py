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
ratios on/off with min-max, and the share of the logging observers' own wall time.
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
from sim import load_scenario  # noqa: E402
from sim.analysis.run import run_scenario  # noqa: E402

ARMS = {"off": None, "mfrsim": ["-foxglove"], "all": []}


def one(arm: str, scn_args: list[str], out: Path) -> tuple[float, float, int]:
    topics = ARMS[arm]
    over = list(scn_args) + ([f"run.log_topics={topics!r}".replace("'", '"')] if topics else [])
    scn = load_scenario("scenarios/default.toml", overrides=over)
    t0 = time.process_time()
    _, tm = run_scenario(scn, out, log=topics is not None, plots=False)
    cpu = time.process_time() - t0
    size = (out / "run.mcap").stat().st_size if topics is not None else 0
    return cpu, tm.logging_s, size


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=None)
    args = ap.parse_args()
    over = []
    if args.epochs:
        over = [
            f"run.exploration_epochs={args.epochs}",
            f"run.closed_loop_epochs={max(args.epochs // 2, 1)}",
            "run.min_pair_visits=5",
        ]
    cpu = {a: [] for a in ARMS}
    log_s = {a: [] for a in ARMS}
    size = {}
    names = list(ARMS)
    with tempfile.TemporaryDirectory() as d:
        for rep in range(args.repeats):
            order = names[rep % 3 :] + names[: rep % 3]
            for arm in order:
                c, ls, sz = one(arm, over, Path(d) / arm)
                cpu[arm].append(c)
                log_s[arm].append(ls)
                size[arm] = sz
                print(f"  repeat {rep} {arm:>6}: {c:7.2f} s CPU, observers {ls:6.2f} s", flush=True)
    med = {a: statistics.median(v) for a, v in cpu.items()}
    what = "the default scenario" + (f" cut to {args.epochs} epochs" if args.epochs else "")
    print(f"{what}, {args.repeats} paired repeats (time.process_time); medians:")
    for a in ARMS:
        extra = f", run.mcap {size[a] / 1e6:.1f} MB" if size[a] else ""
        print(f"  {a:>6}: {med[a]:7.2f} s{extra}")
    for a in ("mfrsim", "all"):
        r = sorted(x / y for x, y in zip(cpu[a], cpu["off"], strict=True))
        share = statistics.median(ls / c for ls, c in zip(log_s[a], cpu[a], strict=True))
        print(
            f"  {a} / off: {statistics.median(r):.3f} (min {r[0]:.3f}, max {r[-1]:.3f}); "
            f"overhead {100 * (statistics.median(r) - 1):.1f} %; the loggers' own wall time "
            f"{100 * share:.1f} % of the run"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
