"""STAP fast path against a plain per-bin loop (issue 6): N = M = 16, K = 512, 500 bins.

Both paths run in this process on the same simulated CPI (Ward clutter, beta = 1, a
jammer, targets, one in the training cells of others) with the four detectors (LR-ANMF at
a fixed rank, ANMF, AMF, Kelly). Prints the median wall and CPU time of each path
over ``--repeats`` runs, their ratio, the load average before and after, the largest
difference of the statistics (absolute for the bounded ANMF/Kelly/LR-ANMF, relative to
the map's largest value for the AMF), and the achieved GFLOP/s of each path (by its own
flop count, on CPU time) against a large complex matrix multiply on this machine. An
extra line, not the headline ratio: the fast path on range segments across ``--workers``
processes (wall time; each segment starts with a full eigh).

    python benchmarks/bench_stap.py [--repeats 3] [--bins 500] [--workers 2]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import multiprocessing as mp  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import physical as ph  # noqa: E402


def flops_plain(n: int, K: int, D: int, r: int) -> float:
    """Real flops of one plain bin: S (8 K n^2), Cholesky (4/3 n^3), solves (8 n^2 (1+D)),
    Hermitian eigh (about 4 x 9 n^3 for complex, counted as tridiagonal reduction + QR)."""
    return 8 * K * n**2 + 4 / 3 * n**3 + 8 * n**2 * (1 + D) + 36 * n**3 / 1.0


def flops_fast(n: int, K: int, D: int, r: int, k: int = 8, a: int = 4, L: int = 32) -> float:
    """Real flops of one fast bin (dominant terms): the S update (8 a n^2), k Krylov
    products (8 a n^2 each), their projection against [U, K_0..K_j] (one pass, 16 n a
    (r + a (j + 1)), and a second for the first block), the Rayleigh-Ritz eigenproblem of
    dimension m = r + a k (nominally 36 m^3 as a full Hermitian eigh, like the plain
    loop's count; the code does less: tridiagonal reduction, real divide and conquer and
    the back-transformation of r vectors), the Ritz vectors (8 n m r), the residual probes
    (8 n^2 a + 16 n r a); SMI per chunk of L bins: S_C by zherk (4 (K - 2L) n^2), Cholesky
    (4/3 n^3), the triangular solve of L + D + 4L columns (4 n^2 each), the Grams
    (8 n (4L)^2) and the 2L-dimensional Cholesky cores (4/3 (2L)^3 per bin), over L bins."""
    m = r + a * k
    track = 8 * a * n**2 * (k + 1) + sum(16 * n * a * (r + a * (j + 1)) for j in range(k))
    track += 16 * n * a * (r + a) + 36 * m**3 + 8 * n * m * r + 8 * n**2 * a + 16 * n * r * a
    smi = (4 * (K - 2 * L) * n**2 + 4 / 3 * n**3 + 4 * n**2 * (5 * L + D)
           + 8 * n * (4 * L) ** 2) / L + 4 / 3 * (2 * L) ** 3  # fmt: skip
    return track + smi


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--bins", type=int, default=500)
    p.add_argument("--profile", action="store_true", help="profile the fast path only")
    p.add_argument("--workers", type=int, default=2,
                   help="extra line: the fast path on range segments across this many "
                        "processes (0: skip); not part of the headline ratio")  # fmt: skip
    args = p.parse_args()
    N = M = 16
    n, K, G = N * M, 512, 2
    base = ph.Scene(array=ph.ArrayConfig(n_elements=N), waveform=ph.WaveformConfig(n_pulses=M))
    scene = ph.Scene(
        array=base.array,
        waveform=base.waveform,
        platform=ph.PlatformConfig(velocity_mps=50.0 / base.beta),  # beta = 1
        clutter=ph.ClutterConfig(gamma_db=-10.0),
        jammers=(ph.JammerConfig(azimuth_deg=-30.0, jnr_db=30.0),),
    )
    n_total = args.bins + K + 2 * G + 2
    first = K // 2 + G + 1
    bins = np.arange(first, first + args.bins)
    targets = tuple(
        ph.TargetConfig(range_bin=int(b), azimuth_deg=0.0, doppler=0.25, snr_db=-10.0)
        for b in bins[(np.array([0.02, 0.4, 0.406, 0.8]) * bins.size).astype(int)]
    )
    rng = np.random.default_rng(6)
    cpi = ph.simulate_cpi(scene, first_range_m=40e3, n_bins=n_total, rng=rng, targets=targets)
    lam = np.linalg.eigvalsh(ph.interference_covariance(scene, float(cpi.ranges_m[bins[0]])))
    # LR-ANMF rank from the measured eigen-spectrum of the first bin's R_hat (fixed after)
    win = ph.training_window(n_total, int(bins[0]), K=K, guard_cells=G)
    r = ph.estimate_rank(np.linalg.eigvalsh(ph.sample_covariance(cpi.data[win])), K=K)
    brennan = ph.brennan_rank(N, M, scene.beta) + M * len(scene.jammers)
    kw = dict(
        n_elements=N, n_pulses=M, spatial_freq=0.0, training_cells=K, guard_cells=G, bins=bins,
        detectors=("lr-anmf", "anmf", "amf", "kelly"), rank=r,
    )  # fmt: skip
    if args.profile:
        cProfile.runctx("ph.process_cpi(cpi.data, fast=True, **kw)", globals(), locals(),
                        sort="cumtime")  # fmt: skip
        return 0
    load0 = os.getloadavg()
    times: dict[bool, list[float]] = {False: [], True: []}
    cpu: dict[bool, list[float]] = {False: [], True: []}
    res = {}
    for _ in range(args.repeats):
        for fast in (True, False):
            t0, c0 = time.perf_counter(), time.process_time()
            res[fast] = ph.process_cpi(cpi.data, fast=fast, **kw)
            times[fast].append(time.perf_counter() - t0)
            cpu[fast].append(time.process_time() - c0)
    # matmul reference: complex 1024^3, 8 real flops per complex MAC
    A = (rng.standard_normal((1024, 1024)) + 1j * rng.standard_normal((1024, 1024))).astype(complex)
    mm = []  # CPU time, like the GFLOP/s of the two paths (wall time is load-dependent)
    for _ in range(3):
        t0 = time.process_time()
        A @ A
        mm.append(time.process_time() - t0)
    mm_gflops = 8 * 1024**3 / statistics.median(mm) / 1e9
    load1 = os.getloadavg()
    t_plain, t_fast = statistics.median(times[False]), statistics.median(times[True])
    D = res[True].dopplers.size
    c_plain, c_fast = statistics.median(cpu[False]), statistics.median(cpu[True])
    gf_plain = flops_plain(n, K, D, r) * args.bins / c_plain / 1e9
    gf_fast = flops_fast(n, K, D, r) * args.bins / c_fast / 1e9
    print(f"N = M = {N}, NM = {n}, K = {K}, guard = {G}, bins = {args.bins}, rank r = {r}, "
          f"(Brennan + M per jammer: {brennan}), cond(R_u) = {lam[-1] / lam[0]:.2e}, "
          f"OPENBLAS_NUM_THREADS = {os.environ['OPENBLAS_NUM_THREADS']}")  # fmt: skip
    fr = res[True]
    print(f"plain per-bin loop : median {t_plain:8.3f} s wall, {c_plain:8.3f} s CPU "
          f"({args.repeats} runs; CPU {', '.join(f'{x:.2f}' for x in cpu[False])})")  # fmt: skip
    print(f"fast path          : median {t_fast:8.3f} s wall, {c_fast:8.3f} s CPU "
          f"(CPU runs {', '.join(f'{x:.2f}' for x in cpu[True])}; residual-check fall-backs "
          f"{fr.fallbacks}, full eigh {fr.eigendecompositions}, Cholesky "
          f"{fr.refactorisations})")  # fmt: skip
    print(f"per bin            : plain {c_plain / args.bins * 1e3:.2f} ms, fast "
          f"{c_fast / args.bins * 1e3:.2f} ms CPU")  # fmt: skip
    print(f"speed-up           : {t_plain / t_fast:8.1f} x wall, {c_plain / c_fast:.1f} x CPU "
          f"(1-min load average {load0[0]:.1f} before, {load1[0]:.1f} after the timed runs, "
          f"on {os.cpu_count()} cores)")  # fmt: skip
    for d, a in res[True].statistics.items():
        b = res[False].statistics[d]
        diff = np.max(np.abs(a - b)) / (np.max(np.abs(b)) if d == "amf" else 1.0)
        kind = "relative to max" if d == "amf" else "absolute"
        print(f"max |fast - plain| {d:8s}: {diff:.2e} ({kind})")
    print(f"large matmul       : {mm_gflops:8.2f} GFLOP/s (complex 1024^3, CPU time)")
    print(f"plain loop achieves: {gf_plain:8.2f} GFLOP/s (CPU time) = {gf_plain / mm_gflops:.0%} "
          f"of matmul")  # fmt: skip
    print(f"fast path achieves : {gf_fast:8.2f} GFLOP/s (CPU time, its own flop count "
          f"{flops_fast(n, K, D, r) / 1e6:.0f} vs plain {flops_plain(n, K, D, r) / 1e6:.0f} "
          f"MFLOP per bin) = {gf_fast / mm_gflops:.0%} of matmul")  # fmt: skip
    dets = sorted({(x.range_bin, x.detector) for x in res[True].detections})
    same = [(x.range_bin, x.detector, x.doppler) for x in res[True].detections] == [
        (x.range_bin, x.detector, x.doppler) for x in res[False].detections
    ]
    print(f"detections (bin, detector) at Pfa 1e-6: {dets}; same reports as plain: {same}")
    if args.workers > 1:
        _parallel_line(cpi.data, kw, res[False], args, t_plain)
    return 0


_DATA = None  # the CPI, inherited by the forked workers (not pickled per task)


def _segment(task):
    seg, kw = task
    return ph.process_cpi(_DATA, fast=True, **{**kw, "bins": seg})


def _parallel_line(data, kw, plain, args, t_plain):
    """Extra, not the headline: the bins under test split into ``workers`` consecutive
    segments (multiples of the 32-bin chunk, each started by a full eigh), one process
    each; wall time from submitting to having all results, pool already started."""
    global _DATA
    _DATA = data
    bins = kw["bins"]
    cuts = np.linspace(0, bins.size / 32, args.workers + 1).round().astype(int) * 32
    ends = np.minimum(cuts, bins.size)
    ends[-1] = bins.size
    segs = [bins[a:b] for a, b in zip(ends[:-1], ends[1:], strict=True)]
    walls = []
    with mp.get_context("fork").Pool(args.workers) as pool:
        pool.map(_segment, [(s[:32], kw) for s in segs])  # warm-up (imports, caches)
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            parts = pool.map(_segment, [(s, kw) for s in segs])
            walls.append(time.perf_counter() - t0)
    t_par = statistics.median(walls)
    diff = max(
        np.max(np.abs(np.concatenate([q.statistics[d] for q in parts]) - plain.statistics[d]))
        / (np.max(np.abs(plain.statistics[d])) if d == "amf" else 1.0)
        for d in plain.statistics
    )
    got = sorted((x.range_bin, x.detector, x.doppler) for q in parts for x in q.detections)
    same = got == sorted((x.range_bin, x.detector, x.doppler) for x in plain.detections)
    print(f"EXTRA (not the headline): fast path on {args.workers} processes (range segments of "
          f"{[s.size for s in segs]} bins): median {t_par:.3f} s wall ({args.repeats} runs: "
          f"{', '.join(f'{x:.2f}' for x in walls)}), {t_plain / t_par:.1f} x the plain loop's "
          f"wall; max |diff| {diff:.2e}; same detections: {same}; full eigh "
          f"{sum(q.eigendecompositions for q in parts)}")  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
