"""Study execution speed: points per second, speed-up from 1 to 2 workers, Dask overhead,
and the per-task CPU time and executor overhead (which do not depend on the machine's load).

Runs the same study (``--point paper-model``: the paper's model; ``--point engine``: the
engine point in the cheap fidelity on scenarios/studies/base/engine_smi.toml, cut to
``--epochs`` exploration epochs and 3 SINR states so a task takes a few hundred ms;
N_TASKS tasks) as
  * baseline: a plain in-process loop over the tasks (no executor, no store; its first
    few tasks run once untimed first, so its one-time imports are not counted), which also
    times every task's CPU (``time.process_time``; ``--no-baseline`` skips it and the
    numbers taken from it),
  * the process pool with 1 and 2 workers (spawn start-up included),
  * a Dask LocalCluster with 2 single-threaded worker processes (start-up included),
REPEATS times, paired and interleaved (every repeat runs every backend once, in turn), and
prints the median wall time, points per second and each ratio as the median of the
per-repeat ratios with its min-max spread: 1 -> 2 pool workers and Dask against the pool
compare like with like (same store, same tasks); the pool against the in-process loop is
the cost of the executor and the store. Every run also checks that its summary equals the
1-worker pool's (results must not depend on the backend).

Load-independent numbers: the per-task CPU time (median, and the sum over the study) from
the baseline, and each backend's CPU overhead per task, (CPU of the parent and of its
waited-for child processes, ``resource.getrusage``, minus the baseline's summed task CPU) /
tasks: worker start-up and imports, pickling, the store, the summary. The wall-time ratio a
quiet 2-core machine would show is bounded by the ideal speed-up sum(task) /
max(sum(task) / 2, longest batch) computed from the same numbers.

Usage: python benchmarks/bench_study.py [--point paper-model|engine] [--tasks N]
[--seeds S] [--repeats R] [--backends ...]
(issue 21's scale case, 100 points x 10 seeds in the cheap fidelity:
``--point engine --tasks 1000 --seeds 10 --repeats 1``).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"
ENGINE = ROOT / "scenarios" / "studies" / "base" / "engine_smi.toml"
BACKENDS = ("pool1", "pool2", "dask2")


def study_text(n_tasks: int, seeds: int = 2, point: str = "paper-model", epochs: int = 40) -> str:
    n_points = max(1, n_tasks // seeds)
    if point == "paper-model":
        chis = ", ".join(f"{5.0 + k:.1f}" for k in range(n_points))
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
    # the engine point in the cheap fidelity: n_points values of the sea strip's gamma
    gammas = ", ".join(f"{g:.4f}" for g in np.linspace(-45.0, -15.0, n_points))
    return f"""
[study]
name = "bench-engine"
scenario = "{ENGINE}"
point = "engine"
seed = 1
common_random_numbers = true
seeds_per_point = {seeds}
quantities = ["sinr_mean_db", "entropy_rate", "adversary_tv_policy"]
[sweep.parameters]
"environment.clutter_regions.0.gamma_db" = [{gammas}]
[overrides]
"run.exploration_epochs" = {epochs}
"control.n_states" = 3
"control.masking.n_starts" = 4
[analysis]
adversary_epochs = 500
posterior_draws = 4
min_pair_visits = 2
warmup_epochs = 1
"""


def _cpu_all() -> float:
    """CPU seconds of this process and of its waited-for children (the pool's workers)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--point", choices=("paper-model", "engine"), default="paper-model")
    ap.add_argument("--tasks", type=int, default=16)
    ap.add_argument("--seeds", type=int, default=2, help="seeds per point (points = tasks/seeds)")
    ap.add_argument("--epochs", type=int, default=40, help="engine point: exploration epochs")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch-size", type=int, default=None, help="tasks per batch (default: auto)")
    ap.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    ap.add_argument(
        "--no-baseline",
        action="store_true",
        help="skip the in-process loop (and the per-task CPU numbers taken from it)",
    )
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")

    import physical
    from sim.study.points import run_task
    from sim.study.runner import run_study
    from sim.study.spec import build_tasks, load_study

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sf = tmp / "bench.toml"
        sf.write_text(study_text(args.tasks, args.seeds, args.point, args.epochs))
        tasks = build_tasks(load_study(sf))
        n = len(tasks)
        task_cpu = np.zeros(n)

        def baseline() -> None:
            # a cold covariance store in every repeat, as the pool's fresh workers have
            physical.clear_shared_covariances()
            for i, t in enumerate(tasks):
                c0 = time.process_time()
                run_task(args.point, t.scenario, t.seed, t.analysis)
                task_cpu[i] = time.process_time() - c0

        runs = {} if args.no_baseline else {"baseline (in-process loop)": baseline}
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

        def backend(workers: int, dask: str | None = None):
            def f() -> None:
                out = tmp / f"run{next(counter)}"
                res = run_study(
                    sf,
                    out,
                    workers=workers,
                    dask=dask,
                    plots=False,
                    progress=False,
                    batch_size=args.batch_size,
                )
                check(res.summary)

            return f

        names = {
            "pool1": "process pool, 1 worker",
            "pool2": "process pool, 2 workers",
            "dask2": "dask LocalCluster, 2 workers",
        }
        makers = {"pool1": backend(1), "pool2": backend(2), "dask2": backend(2, "local")}
        for b in args.backends:
            runs[names[b]] = makers[b]
        # paired and interleaved: every repeat runs every backend once, in turn, so each
        # ratio is taken between runs made under the same load
        # untimed: the in-process loop's one-time imports, on a few tasks (the loop empties
        # the shared covariance store before each pass: the workers, fresh processes, fill
        # theirs as they go)
        if not args.no_baseline:
            for t in tasks[: min(n, 4)]:
                run_task(args.point, t.scenario, t.seed, t.analysis)
        times: dict[str, list[float]] = {name: [] for name in runs}
        cpus: dict[str, list[float]] = {name: [] for name in runs}
        cpu_sums: list[float] = []
        loads = [os.getloadavg()[0]]
        for _ in range(args.repeats):
            for name, fn in runs.items():
                t0, c0 = time.perf_counter(), _cpu_all()
                fn()
                times[name].append(time.perf_counter() - t0)
                cpus[name].append(_cpu_all() - c0)
                loads.append(os.getloadavg()[0])
            cpu_sums.append(task_cpu.sum())
        wall = {name: np.array(v) for name, v in times.items()}
        for name, v in wall.items():
            print(
                f"{name:32s} median {np.median(v):8.2f} s  ({n / np.median(v):6.2f} points/s)"
                f"  runs: {', '.join(f'{x:.2f}' for x in v)}"
            )
        print(
            f"\n{n} tasks ({args.point}), {os.cpu_count()} CPUs (shared; 1-min load average "
            f"{min(loads):.1f} - {max(loads):.1f} during the runs), {args.repeats} paired "
            f"interleaved repeats; ratios: median [min - max] over repeats"
        )
        for name in runs:
            print(f"total CPU (this process + workers), {name:28s} {np.median(cpus[name]):7.1f} s")
        if not args.no_baseline:
            _from_the_loop(tasks, task_cpu, np.median(cpu_sums), cpus, args.batch_size)
        if "pool1" in args.backends and "pool2" in args.backends:
            p1, p2 = wall[names["pool1"]], wall[names["pool2"]]
            print(f"speed-up 1 -> 2 workers (pool):            {_ratio(p1, p2)}")
        if "pool1" in args.backends and not args.no_baseline:
            p1, b = wall[names["pool1"]], wall["baseline (in-process loop)"]
            print(
                f"pool (1 worker) vs in-process loop:        {_ratio(p1, b)} the time "
                f"(start-up and store {np.median(p1 - b):+.2f} s)"
            )
        if "dask2" in args.backends and "pool2" in args.backends:
            dk, p2 = wall[names["dask2"]], wall[names["pool2"]]
            print(
                f"Dask LocalCluster vs pool, 2 workers:      {_ratio(dk, p2)} the time "
                f"(overhead {np.median(dk - p2):+.2f} s)"
            )


def _from_the_loop(tasks, task_cpu, tc, cpus, batch_size) -> None:
    """Per-task CPU, each backend's CPU overhead per task and the ideal 1 -> 2 worker
    speed-up, from the in-process loop's task times (tc: their sum)."""
    from sim.study.execute import _batches

    n = len(tasks)
    print(
        f"per-task CPU (in-process loop): median {1e3 * np.median(task_cpu):.0f} ms "
        f"[{1e3 * task_cpu.min():.0f} - {1e3 * task_cpu.max():.0f}], sum {tc:.1f} s"
    )
    for name in list(cpus)[1:]:
        print(
            f"CPU overhead per task, {name:28s} {1e3 * (np.median(cpus[name]) - tc) / n:+7.1f} ms"
        )
    # what 2 workers could reach at best: the work split in two, or the longest batch
    sizes = [len(b) for b in _batches(tasks, 2, batch_size)]
    ends = np.cumsum([0, *sizes])
    longest = max(task_cpu[a:b].sum() for a, b in zip(ends[:-1], ends[1:], strict=True))
    print(
        f"ideal 1 -> 2 worker speed-up from the task CPU times: "
        f"{tc / max(tc / 2, longest):.2f}x ({len(sizes)} batches, longest {longest:.1f} s)"
    )


def _ratio(a: np.ndarray, b: np.ndarray) -> str:
    """Median and min-max of the per-repeat ratio a / b."""
    r = a / b
    return f"{np.median(r):.2f}x [{r.min():.2f} - {r.max():.2f}]"


if __name__ == "__main__":
    main()
