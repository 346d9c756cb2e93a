"""Study execution speed: points per second, speed-up from 1 to 2 workers, Dask overhead.

Runs the same study (the paper-model point; N_TASKS tasks) as
  * baseline: a plain in-process loop over the tasks (no executor, no store; run once
    untimed first, so its one-time imports are not counted),
  * the process pool with 1 and 2 workers (spawn start-up included),
  * a Dask LocalCluster with 2 single-threaded worker processes (start-up included),
REPEATS times, paired and interleaved (every repeat runs every backend once, in turn), and
prints the median wall time, points per second and each ratio as the median of the
per-repeat ratios with its min-max spread: 1 -> 2 pool workers and Dask against the pool
compare like with like (same store, same tasks); the pool against the in-process loop is
the cost of the executor and the store. Every run also checks that its summary equals the
1-worker pool's (results must not depend on the backend).
Usage: python benchmarks/bench_study.py [--tasks N] [--seeds S] [--repeats R]
(issue 21's scale case, 100 points x 10 seeds: --tasks 1000 --seeds 10).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def study_text(n_tasks: int, seeds: int = 2) -> str:
    chis = ", ".join(f"{5.0 + k:.1f}" for k in range(max(1, n_tasks // seeds)))
    return f"""
[study]
name = "bench"
scenario = "{PAPER}"
point = "paper-model"
seed = 1
seeds_per_point = {seeds}
quantities = ["logdet_exact", "adversary_tv_policy"]
[sweep.parameters]
"control.paper.chi" = [{chis}]
[analysis]
exploration_visits = 100
adversary_epochs = 1000
posterior_draws = 16
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=16)
    ap.add_argument("--seeds", type=int, default=2, help="seeds per point (points = tasks/seeds)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error(f"--repeats must be >= 5 for a median and its spread, got {args.repeats}")

    from sim.study.points import run_task
    from sim.study.runner import run_study
    from sim.study.spec import build_tasks, load_study

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sf = tmp / "bench.toml"
        sf.write_text(study_text(args.tasks, args.seeds))
        tasks = build_tasks(load_study(sf))
        n = len(tasks)

        def baseline() -> None:
            for t in tasks:
                run_task("paper-model", t.scenario, t.seed, t.analysis)

        runs = {"baseline (in-process loop)": baseline}
        ref: dict = {}
        counter = iter(range(10**6))

        def check(summary: dict) -> None:
            ref.setdefault("summary", summary)
            a, b = dict(summary), dict(ref["summary"])
            ca, cb = a.pop("code_fingerprints"), b.pop("code_fingerprints")
            if a != b:
                if ca != cb:  # a shared working tree: someone edited the code mid-benchmark
                    print(f"  (code changed during the benchmark: {cb} -> {ca}; not compared)")
                    ref["summary"] = summary
                else:
                    raise AssertionError("results differ between backends for the same code")

        def pool(workers: int):
            def f() -> None:
                out = tmp / f"run{next(counter)}"
                check(run_study(sf, out, workers=workers, plots=False).summary)

            return f

        def dask_local() -> None:
            out = tmp / f"run{next(counter)}"
            check(run_study(sf, out, workers=2, dask="local", plots=False).summary)

        runs["process pool, 1 worker"] = pool(1)
        runs["process pool, 2 workers"] = pool(2)
        runs["dask LocalCluster, 2 workers"] = dask_local
        # paired and interleaved: every repeat runs every backend once, in turn, so each
        # ratio is taken between runs made under the same load
        baseline()  # untimed: the in-process loop's one-time imports and caches
        times: dict[str, list[float]] = {name: [] for name in runs}
        for _ in range(args.repeats):
            for name, fn in runs.items():
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
        wall = {name: np.array(v) for name, v in times.items()}
        for name, v in wall.items():
            print(
                f"{name:32s} median {np.median(v):7.2f} s  ({n / np.median(v):6.2f} points/s)"
                f"  runs: {', '.join(f'{x:.2f}' for x in v)}"
            )
        b = wall["baseline (in-process loop)"]
        p1 = wall["process pool, 1 worker"]
        p2 = wall["process pool, 2 workers"]
        dk = wall["dask LocalCluster, 2 workers"]
        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
        print(
            f"\n{n} tasks, {os.cpu_count()} CPUs (shared; load average {load}), wall times of "
            f"{args.repeats} paired interleaved repeats; ratios: median [min - max] over repeats"
        )
        print(f"speed-up 1 -> 2 workers (pool):            {_ratio(p1, p2)}")
        print(
            f"pool (1 worker) vs in-process loop:        {_ratio(p1, b)} the time "
            f"(start-up and store {np.median(p1 - b):+.2f} s)"
        )
        print(
            f"Dask LocalCluster vs pool, 2 workers:      {_ratio(dk, p2)} the time "
            f"(overhead {np.median(dk - p2):+.2f} s)"
        )


def _ratio(a: np.ndarray, b: np.ndarray) -> str:
    """Median and min-max of the per-repeat ratio a / b."""
    r = a / b
    return f"{np.median(r):.2f}x [{r.min():.2f} - {r.max():.2f}]"


if __name__ == "__main__":
    main()
