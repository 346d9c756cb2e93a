"""Adversary throughput on 10^6-step trajectories against plain Python loops.

Run: python benchmarks/bench_adversary.py   (about a minute on one core)

* estimation: adversary.estimate_mle (np.bincount) and estimate_bayes vs a plain Python
  loop that counts the transitions of the augmented chain one by one;
* sampling: adversary.sample_trajectory (blocked, vectorised) vs a per-step Python loop
  with pre-drawn uniforms and per-row cumulative tables (the same draws).
MDP: 10 states x 4 actions (the paper's size), random interior plan.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import adversary as adv  # noqa: E402
from control import random_mdp  # noqa: E402

N = 1_000_000
X, U = 10, 4


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def loop_counts(states, actions):
    M = X * U
    N_ = [[0] * M for _ in range(M)]
    s, a = states.tolist(), actions.tolist()
    prev = s[0] * U + a[0]
    for k in range(1, len(s)):
        cur = s[k] * U + a[k]
        N_[prev][cur] += 1
        prev = cur
    return N_


def loop_sample(mdp, mu, n, rng, x0):
    v = rng.random(n + 2)
    cum = np.cumsum((mu[:, :, None] * np.transpose(mdp.P, (1, 0, 2))).reshape(X, U * X), axis=1)
    cum_rows = [row.tolist() for row in cum]
    from bisect import bisect_right

    x, xs, us = x0, [x0], []
    for k in range(n):
        o = min(bisect_right(cum_rows[x], v[k + 1]), U * X - 1)
        us.append(o // X)
        x = o % X
        xs.append(x)
    return xs, us


def main():
    rng = np.random.default_rng(0)
    mdp = random_mdp(X, U, rng)
    mu = rng.dirichlet(np.ones(U), size=X)
    traj = adv.sample_trajectory(mdp, mu, N, np.random.default_rng(1))
    ref = np.array(loop_counts(traj.states, traj.actions), dtype=float)
    assert np.array_equal(ref, adv.estimate_mle(traj, X, U).transition_counts)

    t_loop = _median_time(lambda: loop_counts(traj.states, traj.actions), 3)
    t_mle = _median_time(lambda: adv.estimate_mle(traj, X, U), 5)
    t_bayes = _median_time(lambda: adv.estimate_bayes(traj, X, U), 5)
    print(f"estimation, {N:.0e} transitions, X={X}, U={U} (median)")
    print(f"  plain Python counting loop : {t_loop:8.3f} s  {N / t_loop:12.3g} samples/s")
    print(
        f"  estimate_mle (bincount)    : {t_mle:8.3f} s  {N / t_mle:12.3g} samples/s"
        f"  ratio {t_loop / t_mle:6.1f}x"
    )
    print(
        f"  estimate_bayes (+ intervals): {t_bayes:7.3f} s  {N / t_bayes:12.3g} samples/s"
        f"  ratio {t_loop / t_bayes:6.1f}x"
    )

    t_sloop = _median_time(lambda: loop_sample(mdp, mu, N, np.random.default_rng(2), 0), 3)
    t_samp = _median_time(
        lambda: adv.sample_trajectory(mdp, mu, N, np.random.default_rng(2), initial_state=0), 5
    )
    print(f"sampling, {N:.0e} steps (median)")
    print(f"  per-step Python loop       : {t_sloop:8.3f} s  {N / t_sloop:12.3g} steps/s")
    print(
        f"  sample_trajectory (blocked): {t_samp:8.3f} s  {N / t_samp:12.3g} steps/s"
        f"  ratio {t_sloop / t_samp:6.1f}x"
    )


if __name__ == "__main__":
    main()
