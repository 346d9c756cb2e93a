"""Engine speed: epochs per second of the default scene per detector in both fidelities,
the share of time per layer (physical / tracking / control / logging), the cheap
fidelity's batched triangular solves against one solve per target (issue 22.4), and the
projected time of a full-CPI LR-ANMF exploration of the default scenario.

    python benchmarks/bench_engine.py [--full-epochs 6] [--repeats 3]
    python benchmarks/bench_engine.py --measure-exploration [--workers W]  # ~10-20 min

Scenario: scenarios/default.toml with ``radar.processing.detector`` set per row (adaptive
low_rank for lr-anmf, smi for the SMI detectors). Layers: "physical" is the dwell physics
(DwellPhysics.frame), "tracking" the tracker's step, "control" the rest of the epoch
(planning the dwells, measurements, the state), "logging" the run-log observer. Epochs/s
from ``time.process_time`` (this process's CPU) and of wall time after a warm-up that fills
the covariance cache; medians of ``--repeats`` runs, interleaved across detectors; the full
CPI with 1 and 2 workers (``run.workers``: the windows of a frame shared with a process
pool, sim.engine.cpi_pool), whose gain is in wall time only. The machine is shared (2
cores, 9 agents): quote the ratios.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.linalg import solve_triangular  # noqa: E402

import physical  # noqa: E402
from sim import load_scenario  # noqa: E402
from sim.engine.engine import Engine  # noqa: E402
from sim.log.recorder import Recorder  # noqa: E402
from sim.log.run_topics import EpochLogger, run_registry  # noqa: E402

DETECTORS = {"lr-anmf": "low_rank", "kelly": "smi", "anmf": "smi", "amf": "smi"}


def _wrap(obj, name, acc, key):
    f = getattr(obj, name)

    def wrapped(*a, **k):
        t0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            acc[key] += time.process_time() - t0

    setattr(obj, name, wrapped)


def run(detector: str, fidelity: str, n: int, warm: int, log: bool, workers: int = 1) -> dict:
    """epochs/s (of this process's CPU: "eps"; of wall time: "eps_wall") and per-layer
    shares (of this process's CPU) of ``n`` exploration epochs after ``warm``, with
    ``run.workers = workers`` (the full CPI's windows on that many processes)."""
    scn = load_scenario(
        "scenarios/default.toml",
        overrides=[
            f'radar.processing.detector="{detector}"',
            f'radar.processing.adaptive="{DETECTORS[detector]}"',
            f"run.workers={workers}",
        ],
    )
    acc = {"physical": 0.0, "tracking": 0.0, "logging": 0.0}
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(os.path.join(d, "run.mcap"), registry=run_registry()) if log else None
        eng = Engine(scn, fidelity=fidelity)
        if rec is not None:
            rec.open()
            logger = EpochLogger(rec, eng.action_labels)

            def observe(r):
                t0 = time.process_time()
                logger(r)
                acc["logging"] += time.process_time() - t0

            eng.observers = (observe,)
        _wrap(eng.physics, "frame", acc, "physical")
        _wrap(eng.tracker, "step", acc, "tracking")
        eng.warm_up(4)
        eng.explore(warm)
        for k in acc:
            acc[k] = 0.0
        t0, w0 = time.process_time(), time.perf_counter()
        eng.explore(n)
        dt, dw = time.process_time() - t0, time.perf_counter() - w0
        if rec is not None:
            rec.close()
    acc["control"] = dt - sum(acc.values())
    return {"eps": n / dt, "eps_wall": n / dw, **{k: v / dt for k, v in acc.items()}}


def _one_rhs_per_call(a, b, **kw):
    """The unbatched baseline of physical.epoch's LAPACK call: one trtrs per right-hand side."""
    from scipy.linalg.lapack import ztrtrs

    b = np.asarray(b)
    cols = [ztrtrs(a, b[:, j], **kw) for j in range(b.shape[1])]
    return np.stack([x for x, _ in cols], axis=1), max(info for _, info in cols)


def engine_batching_gain(repeats: int, n: int) -> None:
    """Cheap-fidelity Kelly epochs/s (SMI shortcut: physical.target_sinr's triangular solves)
    with one solve per shared R_u against one solve per target (same results), interleaved.
    (The low-rank shortcut has no triangular solve: one product with U^H per shared R_u.)"""
    import physical.epoch as pe

    own = pe.ztrtrs
    rates = {"batched": [], "one per target": []}
    for _ in range(repeats):
        for name in rates:
            pe.ztrtrs = own if name == "batched" else _one_rhs_per_call
            try:
                rates[name].append(run("kelly", "cheap", n, 150, log=False)["eps"])
            finally:
                pe.ztrtrs = own
    b, o = (statistics.median(rates[k]) for k in ("batched", "one per target"))
    print(
        f"cheap kelly, batched solves {b:.1f} epochs/s vs one solve per target {o:.1f} "
        f"epochs/s: x{b / o:.2f} (runs {rates})"
    )


def weights_subspace_gain(repeats: int, n: int) -> None:
    """Full-CPI LR-ANMF epochs/s when the low-rank weights reuse process_cpi's subspace of
    the target's bin (the same training cells) against their own eigh, interleaved."""
    import physical.window as pw

    own = pw._weights_sinr

    def no_reuse(*a):
        return own(*a[:8])  # drop the shared subspace: eigh of the target's R_hat

    rates = {"shared subspace": [], "own eigh": []}
    for _ in range(repeats):
        for name in rates:
            pw._weights_sinr = own if name == "shared subspace" else no_reuse
            try:
                rates[name].append(run("lr-anmf", "full", n, 2, log=False)["eps"])
            finally:
                pw._weights_sinr = own
    a, b = (statistics.median(rates[k]) for k in rates)
    print(
        f"full lr-anmf, weights on process_cpi's subspace {a:.3f} epochs/s vs their own eigh "
        f"{b:.3f} epochs/s: x{a / b:.2f} (runs {rates})"
    )


def solve_batching(repeats: int) -> tuple[float, float]:
    """One triangular solve per target against one call for 64 right-hand sides (NM = 128)."""
    rng = np.random.default_rng(0)
    A = rng.standard_normal((128, 128)) + 1j * rng.standard_normal((128, 128))
    L = np.linalg.cholesky(A @ A.conj().T + 128 * np.eye(128))
    V = rng.standard_normal((128, 64)) + 1j * rng.standard_normal((128, 64))
    single, batched = [], []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(20):
            for j in range(64):
                solve_triangular(L, V[:, j], lower=True, check_finite=False)
        single.append((time.process_time() - t0) / 20)
        t0 = time.process_time()
        for _ in range(20):
            solve_triangular(L, V, lower=True, check_finite=False)
        batched.append((time.process_time() - t0) / 20)
    return statistics.median(single), statistics.median(batched)


def engine_kernel_floor(repeats: int, n: int) -> None:
    """The full-CPI LR-ANMF's process_cpi calls of ``n`` default-scene epochs, re-run
    (the fast path as the engine calls it) against the replay of their BLAS/LAPACK calls
    alone (benchmarks/_stap_floor.py: the kernel floor), paired and interleaved."""
    from _stap_floor import Operands, record, replay

    import physical.window as pw

    scn = load_scenario("scenarios/default.toml")
    eng = Engine(scn, fidelity="full")
    eng.warm_up(4)
    eng.explore(2)
    calls, orig = [], pw.process_cpi
    events: list = []

    def capture(data, **kw):
        lo = len(events)
        out = orig(data, **kw)
        calls.append((data, kw, lo, len(events)))  # this call's recorded steps
        return out

    pw.process_cpi = capture
    try:
        with record(events):
            eng.explore(n)
    finally:
        pw.process_cpi = orig
    ops = {}  # operands per size NM (the modes' pulse counts differ), from its first call
    for data, kw, _, _ in calls:
        if data.shape[1] not in ops:
            K, bins = kw["training_cells"], kw["bins"]
            wins = [
                physical.training_window(data.shape[0], int(b), K=K, guard_cells=kw["guard_cells"])
                for b in bins[:2]
            ]
            sf = np.broadcast_to(np.asarray(kw["spatial_freq"], float), (data.shape[0],))
            V = physical.steering_vector(
                sf[bins[0]], kw["dopplers"], n_elements=kw["n_elements"], n_pulses=kw["n_pulses"]
            )
            ops[data.shape[1]] = Operands(data, wins, bins, V, K=K, kmax=1, rmax=kw["rank"])

    def floor_run():
        for data, _, lo, hi in calls:
            replay(events[lo:hi], ops[data.shape[1]])

    floor_run()  # warm
    fast, floor = [], []
    for _ in range(repeats):
        t0 = time.process_time()
        for d, k, _, _ in calls:
            orig(d, **k)
        fast.append(time.process_time() - t0)
        t0 = time.process_time()
        floor_run()
        floor.append(time.process_time() - t0)
    f, fl = statistics.median(fast), statistics.median(floor)
    n_bins = sum(len(k["bins"]) for _, k, _, _ in calls)
    kinds = {}
    for e in events:
        kinds[e[0]] = kinds.get(e[0], 0) + 1
    print(
        f"full lr-anmf, the engine's process_cpi calls of {n} epochs ({len(calls)} calls, "
        f"{n_bins} bins; steps {kinds}): fast path {f * 1e3 / n_bins:.2f} ms/bin, kernel floor "
        f"{fl * 1e3 / n_bins:.2f} ms/bin, fast/floor x{f / fl:.2f} (medians of {repeats}; "
        f"runs {[round(x, 2) for x in fast]} / {[round(x, 2) for x in floor]} s)"
    )


def tracking_gain(repeats: int, n: int) -> None:
    """The full-CPI LR-ANMF's process_cpi calls of ``n`` default-scene epochs (captured as
    the engine makes them) re-run untracked (refresh = 0, a full eigh per bin: what
    process_window uses) and with the fast path's subspace tracking (refresh = 128),
    paired and interleaved; CPU seconds of all calls."""
    import physical.window as pw

    scn = load_scenario("scenarios/default.toml")
    eng = Engine(scn, fidelity="full")
    eng.warm_up(4)
    eng.explore(2)
    calls, orig = [], pw.process_cpi

    def capture(data, **kw):
        calls.append((data, kw))
        return orig(data, **kw)

    pw.process_cpi = capture
    try:
        eng.explore(n)
    finally:
        pw.process_cpi = orig
    t = {0: [], 128: []}
    counts = None
    for rep in range(repeats):
        for r in (0, 128) if rep % 2 == 0 else (128, 0):
            t0 = time.process_time()
            out = [orig(d, **dict(k, refresh=r)) for d, k in calls]
            t[r].append(time.process_time() - t0)
            if r == 128:
                counts = (sum(o.fallbacks for o in out), sum(o.eigendecompositions for o in out))
    a, b = statistics.median(t[0]), statistics.median(t[128])
    n_bins = sum(len(k["bins"]) for _, k in calls)
    print(
        f"full lr-anmf, the engine's process_cpi calls of {n} epochs ({len(calls)} calls, "
        f"{n_bins} bins): untracked {a:.2f} s vs tracked {b:.2f} s CPU, x{b / a:.2f} for "
        f"untracked (tracked: {counts[0]} failed steps, {counts[1]} full eighs; runs "
        f"{ {k: [round(x, 2) for x in v] for k, v in t.items()} })"
    )


def measured_exploration(workers: int | None) -> None:
    """The default scenario's warm-up and exploration (sim.analysis.explore, as `mfrsim
    run` runs them, without logging) in the full-CPI fidelity with its LR-ANMF: CPU and
    wall time; ``workers`` None: the scenario's ``run.workers``."""
    from sim.analysis.explore import explore
    from sim.engine.cpi_pool import pool_stats

    over = [] if workers is None else [f"run.workers={workers}"]
    scn = load_scenario("scenarios/default.toml", overrides=over)
    load0 = os.getloadavg()
    c0, w0 = time.process_time(), time.perf_counter()
    eng = Engine(scn, fidelity="full")  # the pool (if any) starts in the warm-up: timed
    recs = explore(eng)
    c, w = time.process_time() - c0, time.perf_counter() - w0
    st = pool_stats(eng.physics.workers) or {}
    there = st.get("cpu_there_s", 0.0)
    print(
        f"full-CPI LR-ANMF exploration of the default scenario, measured: warm-up "
        f"{2 * eng.n_actions} + {len(recs)} epochs, {eng.physics.workers} worker(s), wall "
        f"{w / 60:.1f} min ({len(recs) / w:.2f} epochs/s), CPU {c / 60:.1f} min here + "
        f"{there / 60:.1f} min in the pool; load average (1, 5, 15 min) before "
        f"{tuple(round(x, 1) for x in load0)}, after "
        f"{tuple(round(x, 1) for x in os.getloadavg())}"
    )
    if st:
        print(f"      pool: {_pool_line(st)}")


def _pool_line(st: dict) -> str:
    b = max(st["batches"], 1)
    return (
        f"started in {st.get('start_s', 0.0):.1f} s; "
        f"{st['batches']} frames ({st.get('chunks', 0)} chunks sent), windows here / in the "
        f"worker {st['jobs_here']} / "
        f"{st['jobs_there']}, their CPU {st['cpu_here_s']:.1f} / {st['cpu_there_s']:.1f} s; "
        f"per frame {1e3 * st['send_s'] / b:.1f} ms sending (pickling), "
        f"{1e3 * st['wait_s'] / b:.1f} ms waiting for the worker once no window was left"
        f" ({100 * st['wait_s'] / max(st.get('run_s', 0.0), 1e-9):.1f} % of the frames' wall)"
    )


def workers_gain(repeats: int, n: int) -> None:
    """Full-CPI LR-ANMF wall-time epochs/s with 1 and 2 workers, interleaved, and the pool's
    overhead (pickling, waiting) per frame."""
    from sim.engine.cpi_pool import pool_stats

    rates = {1: [], 2: []}
    s0 = pool_stats(2)
    for rep in range(repeats):
        for w in (1, 2) if rep % 2 == 0 else (2, 1):
            rates[w].append(run("lr-anmf", "full", n, 2, log=False, workers=w)["eps_wall"])
    s1 = pool_stats(2)
    a, b = (statistics.median(rates[k]) for k in (1, 2))
    print(
        f"full lr-anmf, wall time: 1 worker {a:.3f} epochs/s, 2 workers {b:.3f} epochs/s, "
        f"x{b / a:.2f} (runs {rates}; 1-min load average {os.getloadavg()[0]:.1f})"
    )
    if s1:
        d = {k: s1[k] - (s0 or {}).get(k, 0) for k in s1}
        print(f"      pool: {_pool_line(d)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cheap-epochs", type=int, default=200)
    ap.add_argument("--full-epochs", type=int, default=4)
    ap.add_argument(
        "--measure-exploration",
        action="store_true",
        help="only run the full-CPI LR-ANMF exploration of the default scenario, timed",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        help="run.workers of --measure-exploration (default: the scenario's)",
    )
    args = ap.parse_args()
    if args.measure_exploration:
        measured_exploration(args.workers)
        return
    s, b = solve_batching(args.repeats)
    print(
        f"triangular solves, 64 RHS at NM = 128: one per call {s * 1e3:.2f} ms, batched "
        f"{b * 1e3:.2f} ms, ratio {s / b:.1f}x"
    )
    engine_batching_gain(args.repeats, args.cheap_epochs)
    weights_subspace_gain(args.repeats, args.full_epochs)
    tracking_gain(args.repeats, args.full_epochs)
    engine_kernel_floor(args.repeats, args.full_epochs)
    workers_gain(args.repeats, args.full_epochs)
    # the cheap fidelity runs in one process (run.workers acts on the full CPI's windows)
    cases = [("cheap", args.cheap_epochs, 150, 1)]
    cases += [("full", args.full_epochs, 2, w) for w in (1, 2)]
    for fid, n, warm, w in cases:
        rows = {d: [] for d in DETECTORS}
        for _ in range(args.repeats):  # interleaved across detectors
            for det in DETECTORS:
                rows[det].append(run(det, fid, n, warm, log=True, workers=w))
        for det, rs in rows.items():
            eps = [r["eps"] for r in rs]
            med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
            print(
                f"{fid:5s} {det:7s} {w} worker(s): {med['eps']:8.2f} epochs/s of this "
                f"process's CPU, {med['eps_wall']:8.2f} of wall time (runs "
                f"{[round(x, 2) for x in eps]}); physical {med['physical']:.0%}, tracking "
                f"{med['tracking']:.0%}, control {med['control']:.0%}, logging "
                f"{med['logging']:.0%}"
            )
            if fid == "full" and det == "lr-anmf":
                n_ex = load_scenario("scenarios/default.toml").run.exploration_epochs
                print(
                    f"      full-CPI LR-ANMF exploration of the default ({n_ex} epochs), "
                    f"{w} worker(s): {n_ex / med['eps_wall'] / 60:.0f} min of wall time "
                    f"projected (target: < 10 min)"
                )


if __name__ == "__main__":
    main()
