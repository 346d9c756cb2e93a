"""Masking front: the default CCP solver against the paper-style 200-start SLSQP multistart.

    python benchmarks/bench_masking.py [--points 30] [--starts 200] [--slsqp-points K]
                                       [--form exact] [--large]

On the 10x4 paper model (chi = 10, bin centres), for ``--points`` budgets spread
geometrically over [b_max/100, b_max]: the default solver traces the whole front
(warm-started, documented starts); SLSQP from ``--starts`` random feasible starts solves
``--slsqp-points`` of those budgets (all of them with ``--slsqp-points 0``; the default is
every 10th, because 30 x 200 SLSQP runs take minutes on these shared 2-core machines). Prints
per point the two objectives and which is lower (relative to 1e-6 max(1, |f|)), the wall
time per point of each (CCP: the whole front's time over its points; SLSQP: the median
per point), and their ratio. SLSQP's best may exceed the budget by up to
its acceptance slack (1e-6 relative), so "same cost" re-solves CCP at the cost SLSQP
reached and gives (f_CCP - f_SLSQP)/max(1, |f|) there. ``--large`` adds a 50x8 random MDP
(3 budgets, SLSQP from 3 starts at one budget; its 200-start time is extrapolated and labelled so).
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import control  # noqa: E402
from control.masking.multistart import masking_multistart  # noqa: E402


def bench(mdp, *, form, n_points, n_starts, slsqp_every, label):
    pi0 = control.solve_plan(mdp).pi
    t = time.perf_counter()
    prob = control.MaskingProblem(mdp, pi0, form=form)
    b_max = prob.b_max
    t_bmax = time.perf_counter() - t
    budgets = b_max * np.geomspace(1e-2, 1.0, n_points)
    t = time.perf_counter()
    front = prob.front(budgets)  # the library's front: two warm-started passes
    t_front = time.perf_counter() - t
    t_pts = [t_front / n_points]  # per point: the whole front's time / its points
    print(
        f"\n{label}: |X| = {mdp.n_states}, |U| = {mdp.n_actions}, form {form}, "
        f"b_max = {b_max:.6g} (found in {t_bmax:.2f} s)"
    )
    print(
        f"default (CCP) front: {n_points} budgets in {t_front:.2f} s = "
        f"{t_pts[0]:.3f} s/point, all converged: {all(r.converged for r in front)}, "
        f"max KKT residual {max(r.kkt_residual for r in front):.2g}"
    )
    idx = range(0, n_points, slsqp_every) if slsqp_every else range(n_points)
    rows, t_ms = [], []
    rng = np.random.default_rng(20200407)
    for k in idx:
        t = time.perf_counter()
        try:
            ms = masking_multistart(prob, rng=rng, budget=budgets[k], n_starts=n_starts)
        except RuntimeError:
            t_ms.append(time.perf_counter() - t)
            rows.append((k, front[k].objective, np.nan, 0, np.nan, np.nan))
            continue
        t_ms.append(time.perf_counter() - t)
        # SLSQP's best may exceed the budget by up to FEAS_TOL; CCP at the cost it reached
        b_ms = min(max(ms.best.cost_perturbation, budgets[k]), b_max)
        f_at = prob.solve_budget(b_ms, warm_start=front[k].pi).objective
        rows.append(
            (k, front[k].objective, ms.best.objective, ms.n_converged, ms.averaged.objective, f_at)
        )
    print(
        f"{'b':>10} {'CCP f':>16} {'SLSQP best f':>16} {'ok runs':>7} {'lower':>6} "
        f"{'(ccp-best)/max(1,|f|)':>22} {'same cost':>10} {'avg-policy f':>16}"
    )
    never_worse = True
    for k, f, f_ms, n_ok, f_avg, f_at in rows:
        if not np.isfinite(f_ms):
            print(f"{budgets[k]:10.4g} {f:16.9f} {'all failed':>16} {n_ok:7d}")
            continue
        rel = (f - f_ms) / max(1.0, abs(f_ms))
        lower = "CCP" if rel < -1e-6 else ("SLSQP" if rel > 1e-6 else "tie")
        never_worse &= rel <= 1e-6
        rel_at = (f_at - f_ms) / max(1.0, abs(f_ms))
        print(
            f"{budgets[k]:10.4g} {f:16.9f} {f_ms:16.9f} {n_ok:7d} {lower:>6} {rel:22.3g} "
            f"{rel_at:10.2g} {f_avg:16.9f}"
        )
    ratio = np.median(t_ms) / np.median(t_pts)
    print(
        f"SLSQP x{n_starts}: median {np.median(t_ms):.2f} s/point over {len(t_ms)} points; "
        f"ratio SLSQP/CCP per point = {ratio:.1f}x (target >= 50x); CCP never worse "
        f"than SLSQP's best by > 1e-6 max(1,|f|): {never_worse}"
    )
    return ratio, never_worse


def bench_large(n_starts):
    mdp = control.random_mdp(50, 8, np.random.default_rng(0))
    pi0 = control.solve_plan(mdp).pi
    t = time.perf_counter()
    prob = control.MaskingProblem(mdp, pi0)
    b_max = prob.b_max
    t_bmax = time.perf_counter() - t
    print(
        f"\nrandom MDP: |X| = 50, |U| = 8, form exact, b_max = {b_max:.6g} "
        f"(found in {t_bmax:.1f} s, {prob.unconstrained.status})"
    )
    times, res = [], None
    for b in b_max * np.array([0.05, 0.2, 0.5]):
        t = time.perf_counter()
        res = prob.solve_budget(b)
        times.append(time.perf_counter() - t)
        print(
            f"  b = {b:.4g}: CCP {times[-1]:.2f} s, {res.status}, KKT {res.kkt_residual:.2g}, "
            f"f = {res.objective:.9g}"
        )
    k = 3
    t = time.perf_counter()
    try:
        ms = masking_multistart(prob, rng=np.random.default_rng(1), budget=b, n_starts=k)
        best = f"best f = {ms.best.objective:.9g} ({ms.n_converged}/{k} runs ok)"
    except RuntimeError as exc:
        best = str(exc)
    dt = (time.perf_counter() - t) / k
    print(
        f"  SLSQP at b = {b:.4g}: {dt:.2f} s/run, {best}; 200 starts would take "
        f"~{200 * dt:.0f} s (extrapolated) = {200 * dt / times[-1]:.0f}x the CCP point"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=30)
    ap.add_argument("--starts", type=int, default=200)
    ap.add_argument(
        "--slsqp-points",
        type=int,
        default=10,
        help="run SLSQP at every K-th budget (0: at every budget)",
    )
    ap.add_argument("--form", default="exact", choices=("exact", "paper"))
    ap.add_argument("--large", action="store_true", help="also the 50x8 random MDP")
    args = ap.parse_args()
    bench(
        control.paper_model(),
        form=args.form,
        n_points=args.points,
        n_starts=args.starts,
        slsqp_every=args.slsqp_points,
        label="paper model",
    )
    if args.large:
        bench_large(args.starts)


if __name__ == "__main__":
    main()
