"""Engine speed: epochs per second in the cheap (per-epoch) and the full-CPI fidelity, the
share of wall time per layer (physics, tracking, control, prediction, logging), and a run
with logging on against the same run with logging off, in one process.

    python benchmarks/bench_engine.py

Scenario: the default (scenarios/default.toml) with 600 exploration and 300 closed-loop
epochs (the full default run is printed by ``mfrsim run``). Medians of REPEATS runs.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

from sim import load_scenario  # noqa: E402
from sim.analysis.run import run_scenario  # noqa: E402
from sim.engine.engine import Engine  # noqa: E402

REPEATS = 3
OVERRIDES = ["run.exploration_epochs=600", "run.closed_loop_epochs=300"]


def timed_tracker(eng: Engine) -> dict:
    """Wrap the tracker's step to separate tracking time from the physics."""
    acc = {"tracking_s": 0.0}
    step = eng.tracker.step

    def wrapped(*a, **k):
        t0 = time.perf_counter()
        try:
            return step(*a, **k)
        finally:
            acc["tracking_s"] += time.perf_counter() - t0

    eng.tracker.step = wrapped
    return acc


def epochs_per_second(fidelity: str, n: int, warm: int) -> tuple[float, float]:
    """Steady-state epochs/s: ``warm`` exploration epochs first fill the covariance cache."""
    scn = load_scenario("scenarios/default.toml")
    eng = Engine(scn, fidelity=fidelity)
    acc = timed_tracker(eng)
    eng.warm_up(8)
    eng.explore(warm)
    acc["tracking_s"] = 0.0
    t0 = time.perf_counter()
    eng.explore(n)
    dt = time.perf_counter() - t0
    return n / dt, acc["tracking_s"] / dt


def main() -> None:
    scn = load_scenario("scenarios/default.toml", overrides=OVERRIDES)
    totals = {False: [], True: []}
    last = {}
    for _ in range(REPEATS):  # interleaved: logging off, then on
        for log in (False, True):
            with tempfile.TemporaryDirectory() as d:
                _, tm = run_scenario(scn, d, log=log, plots=False, min_pair_visits=20)
            totals[log].append(tm.total_s)
            last[log] = tm
    off, on = statistics.median(totals[False]), statistics.median(totals[True])
    print(
        f"pipeline, {last[True].n_epochs} epochs, median of {REPEATS}: logging off "
        f"{off:.2f} s, on {on:.2f} s, ratio on/off {on / off:.3f} (runs off "
        f"{[round(x, 2) for x in totals[False]]}, on {[round(x, 2) for x in totals[True]]})"
    )
    for log in (False, True):
        tm = last[log]
        phys = tm.epochs_s - tm.tracking_s - tm.logging_s
        print(
            f"  logging {'on ' if log else 'off'} (last run, {tm.total_s:.2f} s): "
            f"physics+epoch {phys:.2f} s ({phys / tm.total_s:.0%}), tracking "
            f"{tm.tracking_s:.2f} s ({tm.tracking_s / tm.total_s:.0%}), control "
            f"{tm.control_s:.2f} s ({tm.control_s / tm.total_s:.0%}), prediction "
            f"{tm.prediction_s:.2f} s ({tm.prediction_s / tm.total_s:.0%}), logging "
            f"{tm.logging_s:.2f} s ({tm.logging_s / tm.total_s:.0%}); "
            f"{tm.n_epochs / tm.epochs_s:.1f} epochs/s; cache {tm.extra}"
        )
    for fid, n, warm in (("cheap", 300, 300), ("full", 40, 40)):
        rates, shares = zip(*(epochs_per_second(fid, n, warm) for _ in range(REPEATS)), strict=True)
        print(
            f"fidelity {fid:5s}: {statistics.median(rates):7.1f} epochs/s "
            f"(tracking {statistics.median(shares):.0%} of the epoch time)"
        )


if __name__ == "__main__":
    main()
