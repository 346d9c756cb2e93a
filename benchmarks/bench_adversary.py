"""Adversary throughput on 10^6-step trajectories against vectorised numpy baselines.

Run: python benchmarks/bench_adversary.py [--repeats R]   (about half a minute on one core)

* estimation (the same trajectory, the same counts):
  - floor: a bare np.bincount of the augmented pairs and a row normalisation of A (the
    least any count MLE can do);
  - np.add.at into the (M, M) count matrix and the same normalisation (the other common
    vectorised counting idiom);
  - adversary.estimate_mle (label checks, counts, A, P and mu, occupation) and
    adversary.estimate_bayes (+ Dirichlet posterior means and Beta-marginal intervals);
* sampling (the same uniforms, the same trajectory):
  - a per-step loop with per-row cumulative tables and bisection (a chain is sequential:
    numpy has no vectorised one-chain sampler to compare with);
  - adversary.sample_trajectory (blocked walkers with coupling, vectorised);
  - floor: n i.i.d. draws from the stationary joint law with one np.searchsorted (what
    the draws cost without the chain's dependence; not a sampler of the chain).
Every repeat runs every method once, in turn (paired, interleaved); times are CPU times
(time.process_time); each ratio is the median over repeats of that repeat's ratio, with its
min-max spread. MDP: 10 states x 4 actions (the paper's size), random interior plan.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from bisect import bisect_right  # noqa: E402

import numpy as np  # noqa: E402

import adversary as adv  # noqa: E402
from control import random_mdp, stationary_occupation  # noqa: E402

N = 1_000_000
X, U = 10, 4
M = X * U


def bincount_mle(traj):
    m = traj.states * U + traj.actions
    N_ = np.bincount(m[:-1] * M + m[1:], minlength=M * M).reshape(M, M).astype(float)
    return N_, N_ / np.maximum(N_.sum(axis=1, keepdims=True), 1.0)


def add_at_mle(traj):
    m = traj.states * U + traj.actions
    N_ = np.zeros((M, M))
    np.add.at(N_, (m[:-1], m[1:]), 1.0)
    return N_, N_ / np.maximum(N_.sum(axis=1, keepdims=True), 1.0)


def loop_sample(mdp, mu, n, rng, x0):
    v = rng.random(n + 2)
    cum = np.cumsum((mu[:, :, None] * np.transpose(mdp.P, (1, 0, 2))).reshape(X, U * X), axis=1)
    cum_rows = [row.tolist() for row in cum]
    x, xs, us = x0, [x0], []
    for k in range(n):
        o = min(bisect_right(cum_rows[x], v[k + 1]), U * X - 1)
        us.append(o // X)
        x = o % X
        xs.append(x)
    return xs, us


def iid_floor(pi, n, rng):
    cum = np.cumsum(pi.ravel())
    return np.minimum(np.searchsorted(cum, rng.random(n), side="right"), M - 1)


def paired(runs, repeats):
    """name -> (R,) CPU times, every repeat running every method once, in turn."""
    times = {k: [] for k in runs}
    for _ in range(repeats):
        for k, fn in runs.items():
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    return {k: np.array(v) for k, v in times.items()}


def report(title, t, ref, unit):
    print(f"{title} (CPU s; ratio = time / {ref!r}, median [min - max] over repeats)")
    for k, v in t.items():
        ratio = v / t[ref]
        spread = f"[{v.min():.4f} - {v.max():.4f}]"
        line = f"  {k:<36} {np.median(v):8.4f} s {spread:>18}  {N / np.median(v):9.3g} {unit}/s"
        if k != ref:
            line += f"  {np.median(ratio):6.2f}x [{ratio.min():.2f} - {ratio.max():.2f}]"
        print(line)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error(f"--repeats must be >= 5 for a median and its spread, got {args.repeats}")
    rng = np.random.default_rng(0)
    mdp = random_mdp(X, U, rng)
    mu = rng.dirichlet(np.ones(U), size=X)
    traj = adv.sample_trajectory(mdp, mu, N, np.random.default_rng(1))
    counts = adv.estimate_mle(traj, X, U).transition_counts
    for name, fn in (("bincount", bincount_mle), ("add.at", add_at_mle)):
        N_, A = fn(traj)
        assert np.array_equal(N_, counts), name
        assert np.allclose(A, adv.estimate_mle(traj, X, U).A, rtol=0, atol=1e-15), name
    xs, us = loop_sample(mdp, mu, 2000, np.random.default_rng(2), 0)
    ref = adv.sample_trajectory(mdp, mu, 2000, np.random.default_rng(2), initial_state=0)
    assert np.array_equal(xs, ref.states) and np.array_equal(us, ref.actions[:-1])

    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"{N:.0e} transitions, X={X}, U={U}; {args.repeats} paired interleaved repeats; "
          f"load average {load} on {os.cpu_count()} CPUs\n")  # fmt: skip
    t = paired(
        {
            "floor: np.bincount + normalise A": lambda: bincount_mle(traj),
            "np.add.at + normalise A": lambda: add_at_mle(traj),
            "estimate_mle (A, P, mu, occupation)": lambda: adv.estimate_mle(traj, X, U),
            "estimate_bayes (+ intervals)": lambda: adv.estimate_bayes(traj, X, U),
        },
        args.repeats,
    )
    report("estimation", t, "floor: np.bincount + normalise A", "samples")

    pi = stationary_occupation(mdp.P, mu)
    t = paired(
        {
            "sample_trajectory (blocked)": lambda: adv.sample_trajectory(
                mdp, mu, N, np.random.default_rng(2), initial_state=0
            ),
            "per-step loop, bisection": lambda: loop_sample(
                mdp, mu, N, np.random.default_rng(2), 0
            ),
            "floor: i.i.d. searchsorted": lambda: iid_floor(pi, N, np.random.default_rng(2)),
        },
        args.repeats,
    )
    print()
    report("sampling", t, "sample_trajectory (blocked)", "steps")


if __name__ == "__main__":
    main()
