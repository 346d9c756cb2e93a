"""The sensing plan (eq:LPPrim) by every method, same problems, same run, paired timings.

Methods, on the paper model (10 x 4) and random MDPs (50 x 8, 100 x 10, 200 x 10):
  * control.solve_plan: policy iteration (the default; the floor the others are held to);
  * control.relative_value_iteration (to span 1e-12);
  * scipy.optimize.linprog(method="highs") on eq:LPPrim in equality form (HiGHS);
  * control.solve_plan(method="lp"): build the cvxpy problem, canonicalise, Clarabel, purify;
  * control.PlanLP.solve: the LP re-solved from cvxpy Parameters (built and compiled once).
Every repeat runs every method once, in turn (paired, interleaved); the times are CPU times
(time.process_time, one BLAS thread), and each ratio is the median over repeats of that
repeat's time / policy iteration's time, with its min-max spread. Before timing, every
method's optimum is checked against policy iteration's: gain within 1e-10 (HiGHS 1e-9:
its default tolerances), same actions at the visited states.
Run: python benchmarks/bench_plan.py [--repeats R] [--quick]
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

import control  # noqa: E402


def highs(mdp):
    """eq:LPPrim in equality form by HiGHS: (optimal value, occupation (X, U))."""
    X, U = mdp.n_states, mdp.n_actions
    S = np.kron(np.eye(X), np.ones((1, U)))
    Pt = np.transpose(mdp.P, (2, 1, 0)).reshape(X, -1)
    A_eq = np.vstack([S - Pt, np.ones((1, X * U))])
    b_eq = np.zeros(X + 1)
    b_eq[-1] = 1.0
    res = linprog(mdp.c.ravel(), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if res.status != 0:
        raise RuntimeError(f"HiGHS: {res.message}")
    return float(res.fun), res.x.reshape(X, U)


def methods(mdp):
    """name -> (solve(), value of g from its result, actions at visited states or None)."""
    lp = control.PlanLP(n_states=mdp.n_states, n_actions=mdp.n_actions)
    lp.solve(mdp)  # the first solve compiles the parameterised problem
    return {
        "policy iteration": (lambda: control.solve_plan(mdp), lambda r: r.gain),
        "RVI": (lambda: control.relative_value_iteration(mdp), lambda r: r.cost),
        "HiGHS linprog": (lambda: highs(mdp), lambda r: r[0]),
        "cvxpy LP (fresh)": (lambda: control.solve_plan(mdp, method="lp"), lambda r: r.lp_cost),
        "PlanLP re-solve": (lambda: lp.solve(mdp), lambda r: r.lp_cost),
    }


def _actions(result):
    if isinstance(result, tuple):  # HiGHS: argmax of the occupation
        return np.argmax(result[1], axis=1)
    return result.actions


def check(mdp, runs):
    """Every method's optimum against policy iteration's (gain and visited actions)."""
    ref = control.solve_plan(mdp)
    visited = ref.pi.sum(axis=1) > 0
    for name, (solve, gain) in runs.items():
        r = solve()
        tol = 1e-9 if name == "HiGHS linprog" else 1e-10
        dg = abs(gain(r) - ref.gain)
        same = np.array_equal(_actions(r)[visited], ref.actions[visited])
        if dg > tol or not same:
            raise AssertionError(f"{name}: |g - g_PI| = {dg:.2e}, same actions {same}")
    return ref


def bench(name, mdp, repeats):
    runs = methods(mdp)
    ref = check(mdp, runs)
    times = {k: [] for k in runs}
    clarabel_share = []  # Clarabel's own (wall) solve time / the fresh LP's wall time
    for _ in range(repeats):
        for k, (solve, _) in runs.items():
            t0, w0 = time.process_time(), time.perf_counter()
            r = solve()
            times[k].append(time.process_time() - t0)
            if k == "cvxpy LP (fresh)":
                clarabel_share.append(r.solver_stats["solve_time_s"] / (time.perf_counter() - w0))
    t = {k: np.array(v) for k, v in times.items()}
    floor = t["policy iteration"]
    print(
        f"\n{name} (PI: {ref.solver_stats['iterations']} steps, {ref.policy_chain}; "
        f"g = {ref.gain:.12f})"
    )
    print(f"  {'method':<18} {'median':>9} {'[min - max]':>24}   ratio to PI: median [min - max]")
    for k, v in t.items():
        spread = f"[{_ms(v.min())} - {_ms(v.max())}]"
        line = f"  {k:<18} {_ms(np.median(v)):>9} {spread:>24}"
        if k != "policy iteration":
            ratio = v / floor
            line += f"   {np.median(ratio):7.1f}x [{ratio.min():.1f} - {ratio.max():.1f}]"
        print(line)
    share = np.array(clarabel_share)
    print(
        f"  Clarabel's own solve time in the fresh cvxpy LP: {np.median(share):.1%} "
        f"[{share.min():.1%} - {share.max():.1%}] of its wall time (the rest: cvxpy)"
    )


def _ms(s):
    return f"{1e3 * s:.3g} ms" if s < 1 else f"{s:.3g} s"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="only the two smallest problems")
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error(f"--repeats must be >= 5 for a median and its spread, got {args.repeats}")
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"CPU time per solve, {args.repeats} paired interleaved repeats; cvxpy + Clarabel "
        f"tolerances {control.plan.CLARABEL_SETTINGS}; load average {load} "
        f"on {os.cpu_count()} CPUs"
    )
    problems = [("paper model 10x4", control.paper_model())]
    sizes = [(50, 8)] if args.quick else [(50, 8), (100, 10), (200, 10)]
    for X, U in sizes:
        problems.append((f"random {X}x{U}", control.random_mdp(X, U, np.random.default_rng(0))))
    for name, mdp in problems:
        bench(name, mdp, args.repeats)


if __name__ == "__main__":
    main()
