"""Study execution speed: points per second, speed-up from 1 to 2 workers, Dask overhead.

Runs the same study (the paper-model point; N_TASKS tasks) as
  * baseline: a plain in-process loop over the tasks (no executor, no store),
  * the process pool with 1 and 2 workers (spawn start-up included),
  * a Dask LocalCluster with 2 single-threaded worker processes (start-up included),
REPEATS times each, and prints the median wall time, points per second and the ratios.
Every run also checks that its summary equals the 1-worker pool's (results must not depend
on the backend). Usage: python benchmarks/bench_study.py [--tasks N] [--repeats R]
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


def study_text(n_tasks: int) -> str:
    chis = ", ".join(f"{5.0 + k:.1f}" for k in range(n_tasks // 2))
    return f"""
[study]
name = "bench"
scenario = "{PAPER}"
point = "paper-model"
seed = 1
seeds_per_point = 2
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
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    from sim.study.points import run_task
    from sim.study.runner import run_study
    from sim.study.spec import build_tasks, load_study

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sf = tmp / "bench.toml"
        sf.write_text(study_text(args.tasks))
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
        medians = {}
        for name, fn in runs.items():
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t0)
            medians[name] = statistics.median(times)
            print(
                f"{name:32s} median {medians[name]:7.2f} s  ({n / medians[name]:6.2f} points/s)"
                f"  runs: {', '.join(f'{t:.2f}' for t in times)}"
            )
        b = medians["baseline (in-process loop)"]
        p1 = medians["process pool, 1 worker"]
        p2 = medians["process pool, 2 workers"]
        dk = medians["dask LocalCluster, 2 workers"]
        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
        print(
            f"\n{n} tasks, {os.cpu_count()} CPUs (shared; load average {load}), "
            f"medians of {args.repeats} runs"
        )
        print(f"speed-up 1 -> 2 workers (pool):            {p1 / p2:.2f}x")
        print(
            f"pool (1 worker) vs in-process loop:        {p1 / b:.2f}x the time "
            f"(start-up {p1 - b:+.2f} s)"
        )
        print(
            f"Dask LocalCluster vs pool, 2 workers:      {dk / p2:.2f}x the time "
            f"(overhead {dk - p2:+.2f} s)"
        )


if __name__ == "__main__":
    main()
