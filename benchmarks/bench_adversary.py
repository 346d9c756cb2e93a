"""Adversary throughput on 10^6-step trajectories against vectorised numpy baselines.

Run: python benchmarks/bench_adversary.py [--repeats R] [--section counts|em|all]
[--em-plain]   (counts: about half a minute on one core; em: a few minutes)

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
* EM on a misread sequence (section "em"; 3 x 2 MDP, states misread 10 %, actions 10 %,
  10^4 transitions, the same sequence for every method):
  - adversary.estimate_em with the confusion known (tol 1e-7), the reference;
  - adversary.estimate_em_joint (the state confusion estimated): method "lbfgs"
    (L-BFGS on the row logits with the score from Fisher's identity, then SQUAREM to the
    EM-step tolerance), "squarem" (the default: SQUAREM alone) and, with --em-plain, "em" (plain
    Baum-Welch; slow: thousands of steps), with their E-step counts and log-likelihoods;
  - the ridge of a free action confusion: the joint EM also re-estimating Ca, from two
    starts, ends at equal likelihoods with different Ca and (mu, P) (not identifiable).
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


def em_section(repeats, plain):
    from control import MDP

    Xs, Us, n = 3, 2, 10_000
    rng = np.random.default_rng(7)
    P = 0.9 * rng.dirichlet(np.ones(Xs) * 0.8, size=(Us, Xs)) + 0.1 / Xs
    mu = rng.dirichlet(np.ones(Us) * 3, size=Xs)
    mdp = MDP(P=P, c=np.ones((Xs, Us)))
    Cs = 0.9 * np.eye(Xs) + 0.1 / Xs
    Ca = 0.9 * np.eye(Us) + 0.1 / Us
    conf = adv.Confusion(states=Cs, actions=Ca)
    rng = np.random.default_rng(100)
    obs = adv.observe(adv.sample_trajectory(mdp, mu, n, rng), conf, rng)
    Cs0 = 0.8 * np.eye(Xs) + 0.2 / Xs
    runs = {
        "estimate_em, confusion known": lambda: adv.estimate_em(obs, Xs, Us, conf, tol=1e-7),
        "joint, lbfgs": lambda: adv.estimate_em_joint(obs, Xs, Us, Ca, Cs0, method="lbfgs"),
        "joint, squarem (default)": lambda: adv.estimate_em_joint(obs, Xs, Us, Ca, Cs0),
    }
    if plain:
        runs["joint, plain EM"] = lambda: adv.estimate_em_joint(
            obs, Xs, Us, Ca, Cs0, method="em", max_iter=20_000
        )
    print(f"\nEM on a misread 3 x 2 sequence of {n} transitions; {repeats} paired repeats")
    for k, fn in runs.items():
        r = fn()
        if isinstance(r, adv.JointEstimate):
            err = np.abs(r.state_confusion - Cs).max()
            print(f"  {k:<30} E-steps {r.em_steps:5d}  converged {r.converged}  "
                  f"log p(o) {r.log_likelihood:.4f}  max|Cs_hat - Cs| {err:.3f}")  # fmt: skip
        else:
            print(f"  {k:<30} E-steps {r.info['iterations']:5d}  log p(o) "
                  f"{r.info['log_likelihood']:.4f} (at the true Cs)")  # fmt: skip
    t = paired(runs, repeats)
    ref = "estimate_em, confusion known"
    print(f"EM (CPU s; ratio = time / {ref!r}, median [min - max] over repeats)")
    for k, v in t.items():
        ratio = v / t[ref]
        print(f"  {k:<30} {np.median(v):8.3f} s [{v.min():.3f} - {v.max():.3f}]  "
              f"{np.median(ratio):6.2f}x [{ratio.min():.2f} - {ratio.max():.2f}]")  # fmt: skip
    print("free action confusion (not identifiable): joint L-BFGS also over Ca, two starts")
    for a in (0.8, 0.95):
        Ca0 = a * np.eye(Us) + (1 - a) / Us
        r = adv.estimate_em_joint(obs, Xs, Us, Ca0, Cs0, method="lbfgs", _estimate_actions=True)
        print(f"  Ca start diag {a + (1 - a) / Us:.3f}: log p(o) {r.log_likelihood:.4f}, "
              f"Ca_hat diag {np.round(np.diag(r.action_confusion), 3)}, "
              f"mu_hat[0] {np.round(r.estimate.policy[0], 3)}")  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--section", choices=("counts", "em", "all"), default="all")
    ap.add_argument("--em-plain", action="store_true", help="also time plain Baum-Welch")
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error(f"--repeats must be >= 5 for a median and its spread, got {args.repeats}")
    if args.section in ("em", "all"):
        em_section(args.repeats, args.em_plain)
    if args.section == "em":
        return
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
