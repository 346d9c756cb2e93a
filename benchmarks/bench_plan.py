"""LP sensing plan (eq:LPPrim): cvxpy + Clarabel vs SciPy HiGHS linprog, same problem, same run.

Times, per problem size (the paper model, 10 x 4; a random MDP with |X| = 100, |U| = 10):
  * control.solve_plan: build the cvxpy problem, canonicalise, solve with Clarabel, purify;
  * control.PlanLP.solve: re-solve of a problem built once with cvxpy Parameters (c, P);
  * scipy.optimize.linprog(method="highs") on the same equality-form LP (the baseline);
and checks that the three optima agree. Run: python benchmarks/bench_plan.py
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a clone, uninstalled

import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.optimize import linprog  # noqa: E402

import control  # noqa: E402


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def _highs(mdp):
    X, U = mdp.n_states, mdp.n_actions
    S = np.kron(np.eye(X), np.ones((1, U)))
    Pt = np.transpose(mdp.P, (2, 1, 0)).reshape(X, -1)
    A_eq = np.vstack([S - Pt, np.ones((1, X * U))])
    b_eq = np.zeros(X + 1)
    b_eq[-1] = 1.0
    res = linprog(mdp.c.ravel(), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if res.status != 0:
        raise RuntimeError(f"HiGHS: {res.message}")
    return res.fun


def bench(name, mdp, repeats):
    t_highs, f_highs = _median_time(lambda: _highs(mdp), repeats)
    t_fresh, plan = _median_time(lambda: control.solve_plan(mdp), repeats)
    lp = control.PlanLP(n_states=mdp.n_states, n_actions=mdp.n_actions)
    lp.solve(mdp)  # first solve compiles the parameterised problem
    t_resolve, plan2 = _median_time(lambda: lp.solve(mdp), repeats)
    assert abs(plan.lp_cost - f_highs) < 1e-7 and abs(plan2.lp_cost - f_highs) < 1e-7
    print(
        f"{name:>22}: HiGHS linprog {1e3 * t_highs:8.2f} ms | solve_plan {1e3 * t_fresh:8.2f} ms "
        f"({t_fresh / t_highs:5.1f}x HiGHS) | PlanLP re-solve {1e3 * t_resolve:8.2f} ms "
        f"({t_resolve / t_highs:5.1f}x HiGHS, {t_fresh / t_resolve:4.1f}x faster than fresh) "
        f"| cost {plan.cost:.10f} (HiGHS {f_highs:.10f})"
    )


def main():
    print(f"median of repeats; cvxpy + Clarabel tolerances {control.plan.CLARABEL_SETTINGS}")
    bench("paper model 10x4", control.paper_model(), repeats=21)
    bench("random 100x10", control.random_mdp(100, 10, np.random.default_rng(0)), repeats=7)


if __name__ == "__main__":
    main()
