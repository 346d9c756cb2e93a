"""Intercept receiver throughput: physical.intercept_pulses (vectorised over every pulse of
every dwell) against a per-pulse Python loop with the same laws, and the receiver's cost
per epoch against the engine's epoch.

Run: python benchmarks/bench_intercept.py [--repeats R]   (about a minute on one core)

* pulses: 2000 dwells x 16 pulses at SNRs around the sensitivity; the loop draws the same
  normals in the same order per pulse (a reference, not bit-identical: the vectorised
  version draws envelope noise for every pulse first); times are CPU times
  (time.process_time), paired and interleaved, ratio = median over repeats of the
  per-repeat ratio, with its min-max spread;
* epochs: scenarios/test-small.toml, 30 exploration epochs through the engine, then the
  receiver (``sim.intercept.Interceptor.epoch``) on each: median CPU time per epoch of each.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import physical  # noqa: E402
from sim import load_scenario  # noqa: E402
from sim.engine import Engine  # noqa: E402
from sim.intercept import Interceptor  # noqa: E402

RX = physical.ReceiverConfig()
D, M = 2000, 16


def loop_pulses(power, start, pri, tau, carrier, aoa, rng):
    """The same model, one pulse at a time."""
    noise = physical.receiver_noise_w(RX)
    out = []
    for d in range(D):
        prev = None
        for m in range(M):
            snr = power[d] / noise
            w = complex(rng.standard_normal(), rng.standard_normal()) / math.sqrt(2)
            pm = noise * abs(math.sqrt(snr) + w) ** 2
            if pm <= RX.sensitivity_w:
                continue
            sd = physical.descriptor_std(RX, snr, tau)
            e = rng.standard_normal(4)
            toa = start[d] + m * pri + float(sd["toa_s"]) * e[0]
            out.append(
                (
                    d,
                    toa,
                    tau + float(sd["pw_s"]) * e[1],
                    None if prev is None else toa - prev,
                    carrier + float(sd["freq_hz"]) * e[2],
                    10 * math.log10(pm / 1e-3),
                    aoa + float(sd["aoa_rad"]) * e[3],
                )
            )
            prev = toa
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    power = RX.sensitivity_w * 10 ** rng.uniform(-0.5, 2.0, D)
    start = np.arange(D) * 0.006
    t_vec, t_loop = [], []
    for _ in range(args.repeats):
        g = np.random.default_rng(1)
        t0 = time.process_time()
        physical.intercept_pulses(
            RX, power_w=power, n_pulses=np.full(D, M), start_s=start, pri_s=1 / 3000,
            pulse_width_s=50e-6, carrier_hz=3e9, aoa_rad=np.full(D, 0.3),
            range_m=np.full(D, 5e4), rng=g,
        )  # fmt: skip
        t_vec.append(time.process_time() - t0)
        g = np.random.default_rng(1)
        t0 = time.process_time()
        loop_pulses(power, start, 1 / 3000, 50e-6, 3e9, 0.3, g)
        t_loop.append(time.process_time() - t0)
    r = np.array(t_loop) / np.array(t_vec)
    print(
        f"pulses ({D * M}): vectorised {np.median(t_vec) * 1e3:.1f} ms, per-pulse loop "
        f"{np.median(t_loop) * 1e3:.0f} ms, ratio {np.median(r):.0f} "
        f"(min {r.min():.0f}, max {r.max():.0f}) over {args.repeats} repeats"
    )
    scn = load_scenario(
        "scenarios/test-small.toml",
        overrides=["adversary.receiver.enabled=true", "control.n_states=3"],
    )
    recs, times = [], []
    last = [time.process_time()]

    def obs(rec):
        now = time.process_time()
        times.append(now - last[0])
        recs.append(rec)
        last[0] = time.process_time()

    eng = Engine(scn, observers=(obs,))
    last[0] = time.process_time()
    eng.explore(30, rule="uniform")
    icp = Interceptor(scn.adversary.receiver, eng.physics, eng.epoch_config.background_mode)
    g = np.random.default_rng(2)
    t_rx = []
    for rec in recs:
        t0 = time.process_time()
        icp.epoch(rec, g)
        t_rx.append(time.process_time() - t0)
    print(
        f"per epoch (test-small, {len(recs)} epochs): engine {np.median(times) * 1e3:.0f} ms, "
        f"receiver {np.median(t_rx) * 1e3:.2f} ms "
        f"({np.median(t_rx) / np.median(times):.1%} of the engine's epoch)"
    )


if __name__ == "__main__":
    main()
