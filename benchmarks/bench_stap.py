"""STAP fast path against the plain per-bin loop and its kernel floor, per detector.

One simulated CPI (N = M = 16, NM = 256, K = 512, 2 guard cells, 500 bins under test; Ward
clutter with beta = 1, a 30 dB jammer, four -10 dB targets, two in each other's training
cells), processed by :func:`physical.process_cpi` for each detector alone and for all four
together (LR-ANMF at the rank measured on the first bin's spectrum), three ways:

* plain: ``fast=False``, the per-bin loop (R_hat, Cholesky, full eigh per bin);
* fast: ``fast=True``;
* floor: the kernel floor of that fast run, the BLAS/LAPACK calls it made, alone
  (recorded from the run and replayed back to back; definition in ``_stap_floor.py``).

Timings are paired and interleaved: every repeat runs every case's three paths, the
order of the paths rotating from repeat to repeat; each line gives the median CPU time
over the repeats with its range, and the ratios plain/fast and fast/floor as the median
(range) of the per-repeat ratios. Also printed: the largest |fast - plain| per detector
(absolute for the bounded statistics, relative to the largest value for the AMF), the
counts (fall-backs, full eigh, Cholesky), whether the detections are the same, the floor
split by step, and the 1-min load average before and after.

    python benchmarks/bench_stap.py [--quick] [--repeats 5] [--bins 500] [--profile]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _stap_floor import Operands, record, replay  # noqa: E402

import physical as ph  # noqa: E402

ALL = ("lr-anmf", "anmf", "amf", "kelly")
CASES = {"all four": ALL, **{d: (d,) for d in ALL}}
PATHS = ("plain", "fast", "floor")


def _cpi(n_bins: int):
    """The benchmark's scene, CPI, bins under test and process_cpi keywords."""
    N = M = 16
    K, G = 512, 2
    base = ph.Scene(array=ph.ArrayConfig(n_elements=N), waveform=ph.WaveformConfig(n_pulses=M))
    scene = ph.Scene(
        array=base.array,
        waveform=base.waveform,
        platform=ph.PlatformConfig(velocity_mps=50.0 / base.beta),  # beta = 1
        clutter=ph.ClutterConfig(gamma_db=-10.0),
        jammers=(ph.JammerConfig(azimuth_deg=-30.0, jnr_db=30.0),),
    )
    n_total = n_bins + K + 2 * G + 2
    first = K // 2 + G + 1
    bins = np.arange(first, first + n_bins)
    targets = tuple(
        ph.TargetConfig(range_bin=int(b), azimuth_deg=0.0, doppler=0.25, snr_db=-10.0)
        for b in bins[(np.array([0.02, 0.4, 0.406, 0.8]) * bins.size).astype(int)]
    )
    cpi = ph.simulate_cpi(scene, first_range_m=40e3, n_bins=n_total,
                          rng=np.random.default_rng(6), targets=targets)  # fmt: skip
    win = ph.training_window(n_total, int(bins[0]), K=K, guard_cells=G)
    r = ph.estimate_rank(np.linalg.eigvalsh(ph.sample_covariance(cpi.data[win])), K=K)
    kw = dict(n_elements=N, n_pulses=M, spatial_freq=0.0, training_cells=K, guard_cells=G,
              bins=bins, rank=r)  # fmt: skip
    lam = np.linalg.eigvalsh(ph.interference_covariance(scene, float(cpi.ranges_m[bins[0]])))
    head = (f"N = M = {N}, NM = {N * M}, K = {K}, guard = {G}, bins = {n_bins}, rank r = {r} "
            f"(Brennan + M per jammer: {ph.brennan_rank(N, M, scene.beta) + M}), cond(R_u) = "
            f"{lam[-1] / lam[0]:.2e}, OPENBLAS_NUM_THREADS = "
            f"{os.environ['OPENBLAS_NUM_THREADS']}")  # fmt: skip
    return cpi, kw, head


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - t0


def _span(xs, fmt="{:.3f}"):
    return f"{fmt.format(statistics.median(xs))} [{fmt.format(min(xs))}, {fmt.format(max(xs))}]"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="64 bins, 5 repeats (a smoke run)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--bins", type=int, default=500)
    p.add_argument("--profile", action="store_true", help="profile the fast path only")
    args = p.parse_args()
    if args.quick:
        args.bins, args.repeats = 64, 5
    if args.repeats < 1 or args.bins < 2:
        p.error(f"--repeats >= 1 and --bins >= 2 needed, got {args.repeats}, {args.bins}")
    cpi, kw, head = _cpi(args.bins)
    if args.profile:
        cProfile.runctx("ph.process_cpi(cpi.data, fast=True, detectors=ALL, **kw)", globals(),
                        locals(), sort="cumtime")  # fmt: skip
        return 0
    print(head)
    events, results = {}, {}
    for name, dets in CASES.items():  # record each fast run's calls (untimed)
        with record([]) as ev:
            ph.process_cpi(cpi.data, fast=True, detectors=dets, **kw)
        events[name] = ev
    track = [e for e in events["all four"] if e[0] == "track"]
    kmax = max((e[3] for e in track), default=1)
    K, bins = kw["training_cells"], kw["bins"]
    windows = [ph.training_window(cpi.data.shape[0], int(b), K=K, guard_cells=kw["guard_cells"])
               for b in bins[:2]]  # fmt: skip
    V = ph.steering_vector(0.0, np.arange(16) / 16 - 0.5, n_elements=16, n_pulses=16)
    ops = Operands(cpi.data, windows, bins, V, K=K, kmax=kmax, rmax=kw["rank"])
    for name in CASES:  # warm the operands' Lanczos bases (not timed)
        replay(events[name], ops)
    cpu = {(c, q): [] for c in CASES for q in PATHS}
    wall = {(c, q): [] for c in CASES for q in PATHS}
    load0 = os.getloadavg()[0]
    for rep in range(args.repeats):
        for name, dets in CASES.items():
            run = {
                "plain": lambda d=dets: ph.process_cpi(cpi.data, fast=False, detectors=d, **kw),
                "fast": lambda d=dets: ph.process_cpi(cpi.data, fast=True, detectors=d, **kw),
                "floor": lambda name=name: replay(events[name], ops),
            }
            for q in PATHS[rep % 3 :] + PATHS[: rep % 3]:
                out, c, w = _timed(run[q])
                cpu[name, q].append(c)
                wall[name, q].append(w)
                if rep == 0 and q != "floor":
                    results[name, q] = out
    load1 = os.getloadavg()[0]
    print(f"{args.repeats} paired repeats, CPU s: median [min, max]; 1-min load average "
          f"{load0:.1f} before, {load1:.1f} after, {os.cpu_count()} cores")  # fmt: skip
    for name in CASES:
        pc, fc, lc = (cpu[name, q] for q in PATHS)
        sp = [a / b for a, b in zip(pc, fc, strict=True)]
        fl = [a / b for a, b in zip(fc, lc, strict=True)]
        ms = 1e3 / args.bins
        w_ratio = statistics.median(wall[name, "plain"]) / statistics.median(wall[name, "fast"])
        print(f"{name:9s} plain {_span(pc)}  fast {_span(fc)}  floor {_span(lc)}  | per bin: "
              f"{statistics.median(pc) * ms:.2f} / {statistics.median(fc) * ms:.2f} / "
              f"{statistics.median(lc) * ms:.2f} ms | plain/fast {_span(sp, '{:.2f}')} x, "
              f"fast/floor {_span(fl, '{:.2f}')} x | wall plain/fast {w_ratio:.2f} x")  # fmt: skip
    _checks(results)
    _floor_split(events["all four"], ops, args.bins)
    return 0


def _checks(results) -> None:
    """Differences fast - plain, counts and detections of every case."""
    for name in CASES:
        f, q = results[name, "fast"], results[name, "plain"]
        diffs = []
        for d, a in f.statistics.items():
            b = q.statistics[d]
            scale = np.max(np.abs(b)) if d == "amf" else 1.0
            diffs.append(f"{d} {np.max(np.abs(a - b)) / scale:.1e}")
        same = [(x.range_bin, x.detector, x.doppler) for x in f.detections] == [
            (x.range_bin, x.detector, x.doppler) for x in q.detections
        ]
        hits = sorted({(x.range_bin, x.detector) for x in f.detections})
        hits = hits if name == "all four" else ""
        print(f"{name:9s} max |fast - plain|: {', '.join(diffs)} (AMF relative to its max); "
              f"fall-backs {f.fallbacks}, full eigh {f.eigendecompositions} (plain "
              f"{q.eigendecompositions}), Cholesky {f.refactorisations} (plain "
              f"{q.refactorisations}); same detections: {same} {hits}")  # fmt: skip


def _floor_split(events, ops, n_bins) -> None:
    """The floor of the all-four run by step (median of 3 replays of that step's calls)."""
    track = [e for e in events if e[0] == "track"]
    ks = [e[3] for e in track]
    m = np.mean([e[1] + e[2] * e[3] for e in track])
    parts = []
    for kind in ("track", "residual", "forms", "update", "sum", "smi", "eigh"):
        sel = [e for e in events if e[0] == kind]
        if sel:
            t = statistics.median(_timed(lambda s=sel: replay(s, ops))[1] for _ in range(3))
            parts.append(f"{kind} {t / n_bins * 1e3:.3f}")
    print(f"floor of 'all four' by step, ms per bin: {', '.join(parts)}; tracking steps "
          f"{len(track)}, Krylov blocks mean {np.mean(ks):.1f} (min {min(ks)}, max {max(ks)}), "
          f"Rayleigh-Ritz dimension mean {m:.0f}")  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
