"""Masking at scale: the Newton route against the Clarabel route on the same problems.

    python benchmarks/bench_masking.py [--quick] [--sizes 10 50 100 200] [--repeats 5]
                                       [--old-repeats R] [--budget 0.2] [--front-points 8]
                                       [--slsqp-starts N] [--starts N]

For each |X| in ``--sizes`` (4 actions): a random MDP (``control.random_mdp``, seed |X|), its
unmasked plan, and the exact-form budget problem at cost budget ``--budget`` (b = 0.2: 20 %
more cost than the unmasked plan; the same b for both routes, checked against both b_max).
Each repeat solves it from scratch by both routes, alternated (old, new, old, new, ...):
``MaskingProblem(..., solver="clarabel")`` (today's solver: CCP steps as cvxpy + Clarabel
exponential-cone programs, dense KKT polish) and ``solver="newton"`` (the default: barrier
Newton CCP steps, block-structured polish). The time of a solve is the CPU time
(``time.process_time``, one BLAS thread) of b_max (the unconstrained minimiser) plus
``solve_budget(b)``, the whole cost of ``mask_budget``. Printed per size: medians and
[min, max] over the repeats, the paired ratio old/new (median over repeats of the per-repeat
ratio, with its spread), the relative objective gap (f_new - f_old) / |f_old| (< 0: the
new route lower; "equally good" means <= 1e-6), both KKT residuals, and the growth exponent
of each route (slope of log t against log |X|, least squares, and between neighbouring
sizes). The time to an equally good answer is the new route's time when its gap is
<= 1e-6 (it stops at its own answer), else reported as "not reached".

``--front-points K`` (sizes <= 50): the front at K budgets geometric over
[b_max / 100, b_max] (b_max the smaller of the two routes'), both routes, paired, with the
worst gap over the points. ``--slsqp-starts N``: on the 10x4 paper model, at 3 budgets,
SLSQP from N random starts (the paper-style baseline) against one cold default solve per
budget, paired; best objectives compared. ``--old-repeats``: repeats of the Clarabel route
at |X| >= 100 (default: ``--repeats``), where one of its solves takes minutes; the new
route still runs ``--repeats`` times, and the paired ratio uses the pairs that exist.
``--old-max-size N``: the Clarabel route only at |X| <= N (the summary then has NaN
for it above N, and its growth exponent uses the sizes it ran).
``--starts N``: instead of the timings, which documented start wins (each alone, Newton
route) on N random models per size at 0.05, 0.3 and 0.8 b_max.
``--quick``: sizes 10 and 50, 3 repeats, a 5-point front, no SLSQP.
``--structure state``: the same measurements on MDPs shaped like the data-chosen state of
issue 17 (:func:`state_mdp`: 10 SINR bins x |X|/10 levels of a slow feature, banded and
sticky rows, a 1e-3 uniform leak) instead of ``random_mdp``'s dense rows.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import control  # noqa: E402
from control.masking.multistart import masking_multistart  # noqa: E402

ROUTES = ("clarabel", "newton")
EQUAL_RTOL = 1e-6


def timed_solve(mdp, pi0, budget, solver):
    """(cpu seconds, b_max, result) of b_max + solve_budget from a fresh problem."""
    t = time.process_time()
    prob = control.MaskingProblem(mdp, pi0, fisher_form="exact", solver=solver)
    b_max = prob.b_max
    res = prob.solve_budget(budget)
    return time.process_time() - t, b_max, res


def spread(v):
    v = np.asarray(v, dtype=float)
    return f"{np.median(v):8.3f} [{v.min():.3f}, {v.max():.3f}]"


def state_mdp(X, rng):
    """The data-chosen state's MDP shape (:func:`control.feature_state_mdp`)."""
    return control.feature_state_mdp(X, rng)


def make_mdp(X, structure):
    rng = np.random.default_rng(X)
    return control.random_mdp(X, 4, rng) if structure == "dense" else state_mdp(X, rng)


def bench_size(X, *, budget, repeats, old_repeats, structure="dense"):
    mdp = make_mdp(X, structure)
    pi0 = control.solve_plan(mdp).pi
    times = {r: [] for r in ROUTES}
    out = {}
    for k in range(repeats):
        for route in ROUTES:
            if route == "clarabel" and k >= old_repeats:
                continue
            t, b_max, res = timed_solve(mdp, pi0, budget, route)
            times[route].append(t)
            out[route] = (b_max, res)
    if "clarabel" not in out:  # --old-repeats 0: the Newton route alone
        bn, rn = out["newton"]
        print(
            f"\n|X| = {X:3d} x 4, b = {budget:g} (b_max newton {bn:.6g}); newton alone, "
            f"{repeats} repeats\n  newton   cpu s {spread(times['newton'])}  f = "
            f"{rn.objective:.12g}  KKT {rn.kkt_residual:.2g}  start {rn.start}  {rn.status}"
        )
        t_new = float(np.median(times["newton"]))
        return {
            "t_old": np.nan,
            "t_new": t_new,
            "gap": np.nan,
            "kkt_old": np.nan,
            "kkt_new": rn.kkt_residual,
        }
    (bo, ro), (bn, rn) = out["clarabel"], out["newton"]
    gap = (rn.objective - ro.objective) / abs(ro.objective)
    ratios = [o / n for o, n in zip(times["clarabel"], times["newton"], strict=False)]
    print(
        f"\n|X| = {X:3d} x 4, b = {budget:g} (b_max: clarabel {bo:.6g}, newton {bn:.6g}); "
        f"repeats: clarabel {len(times['clarabel'])}, newton {len(times['newton'])}"
    )
    for route, r in (("clarabel", ro), ("newton", rn)):
        print(
            f"  {route:8s} cpu s {spread(times[route])}  f = {r.objective:.12g}  "
            f"KKT {r.kkt_residual:.2g}  start {r.start}  {r.status}"
        )
    equal = gap <= EQUAL_RTOL
    tte = f"{np.median(times['newton']):.3f} s" if equal else "not reached"
    print(
        f"  gap (f_new - f_old)/|f_old| = {gap:.3g} ({'equally good' if equal else 'WORSE'}); "
        f"time to an equally good answer {tte}; paired ratio old/new "
        f"{np.median(ratios):.1f}x [{min(ratios):.1f}, {max(ratios):.1f}]"
    )
    return {
        "t_old": float(np.median(times["clarabel"])),
        "t_new": float(np.median(times["newton"])),
        "gap": gap,
        "kkt_old": ro.kkt_residual,
        "kkt_new": rn.kkt_residual,
    }


def bench_front(X, *, n_points, repeats):
    mdp = control.random_mdp(X, 4, np.random.default_rng(X))
    pi0 = control.solve_plan(mdp).pi
    b_max = min(control.MaskingProblem(mdp, pi0, solver=r).b_max for r in ROUTES)
    budgets = b_max * np.geomspace(1e-2, 1.0, n_points)
    times = {r: [] for r in ROUTES}
    fronts = {}
    for _ in range(repeats):
        for route in ROUTES:
            t = time.process_time()
            prob = control.MaskingProblem(mdp, pi0, solver=route)
            fronts[route] = prob.front(budgets)
            times[route].append(time.process_time() - t)
    fo = np.array([r.objective for r in fronts["clarabel"]])
    fn = np.array([r.objective for r in fronts["newton"]])
    gaps = (fn - fo) / np.abs(fo)
    kkt = max(r.kkt_residual for r in fronts["newton"])
    ratios = [o / n for o, n in zip(times["clarabel"], times["newton"], strict=False)]
    print(
        f"\nfront |X| = {X} x 4, {n_points} budgets over [b_max/100, b_max], b_max = "
        f"{b_max:.6g}, {repeats} repeats\n  clarabel cpu s {spread(times['clarabel'])}\n"
        f"  newton   cpu s {spread(times['newton'])}  max KKT {kkt:.2g}\n  worst gap "
        f"{gaps.max():.3g}, best {gaps.min():.3g} (< 0: newton lower); paired ratio "
        f"{np.median(ratios):.1f}x [{min(ratios):.1f}, {max(ratios):.1f}]"
    )


def bench_slsqp(n_starts, repeats):
    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    prob = control.MaskingProblem(mdp, pi0)
    print(f"\npaper model 10x4: default solve (cold) against SLSQP x {n_starts}, paired")
    for b in prob.b_max * np.array([0.05, 0.3, 0.8]):
        t_ours, t_ms = [], []
        for k in range(repeats):
            t = time.process_time()
            ours = control.MaskingProblem(mdp, pi0).solve_budget(b)
            t_ours.append(time.process_time() - t)
            t = time.process_time()
            ms = masking_multistart(prob, rng=np.random.default_rng(k), budget=b, n_starts=n_starts)
            t_ms.append(time.process_time() - t)
        rel = (ours.objective - ms.best.objective) / max(1.0, abs(ms.best.objective))
        print(
            f"  b = {b:.4g}: ours {spread(t_ours)} s f = {ours.objective:.10g}; SLSQP "
            f"{spread(t_ms)} s best f = {ms.best.objective:.10g} ({ms.n_converged} ok); "
            f"(ours - best)/max(1,|f|) = {rel:.2g}; ratio "
            f"{np.median(np.array(t_ms) / np.array(t_ours)):.1f}x"
        )


def bench_starts(sizes, n_seeds):
    """Which documented start wins: per size, seed (random_mdp seed 1000 |X| + s) and budget
    (0.05, 0.3, 0.8 b_max), each start alone by the Newton route; prints each start's
    relative gap to the best and counts how often each is within 1e-6 of it."""
    print("\nstarts: relative gap of each start alone to the best of all (Newton route)")
    for X in sizes:
        wins = {}
        for seed in range(n_seeds):
            mdp = control.random_mdp(X, 4, np.random.default_rng(1000 * X + seed))
            prob = control.MaskingProblem(mdp, control.solve_plan(mdp).pi)
            for frac in (0.05, 0.3, 0.8):
                b = frac * prob.b_max
                names = list(prob._starts_with(None, None, b))
                f = {}
                for name in names:
                    r = prob.solve_budget(b, starts=(name,))
                    f[name] = r.objective if r.converged else np.inf
                best = min(f.values())
                gaps = {k: (v - best) / abs(best) for k, v in f.items()}
                for k, g in gaps.items():
                    wins[k] = wins.get(k, 0) + (g <= EQUAL_RTOL)
                row = " ".join(f"{k} {g:.1e}" for k, g in gaps.items())
                print(f"  {X}x4 seed {seed} b = {frac} b_max: {row}")
        total = 3 * n_seeds
        print(f"  {X}x4: best (within 1e-6) in {total} problems: {wins}")


def growth(sizes, t):
    lx, lt = np.log(sizes), np.log(t)
    slope = np.polyfit(lx, lt, 1)[0]
    steps = ", ".join(
        f"{sizes[k]}->{sizes[k + 1]}: {np.diff(lt)[k] / np.diff(lx)[k]:.2f}"
        for k in range(len(sizes) - 1)
    )
    return f"{slope:.2f} (pairwise {steps})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 100, 200])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--old-repeats", type=int, default=None)
    ap.add_argument(
        "--old-max-size",
        type=int,
        default=None,
        help="run the Clarabel route only up to this |X| (one of its solves takes minutes at "
        "100 x 4 and more above)",
    )
    ap.add_argument("--budget", type=float, default=0.2)
    ap.add_argument("--front-points", type=int, default=8)
    ap.add_argument("--slsqp-starts", type=int, default=0)
    ap.add_argument(
        "--starts", type=int, default=0, help="measure which start wins on N seeds per size"
    )
    ap.add_argument(
        "--structure",
        choices=("dense", "state"),
        default="dense",
        help="dense: random_mdp; state: the product (SINR bin x slow feature) MDPs of the "
        "data-chosen state, sparse up to a 1e-3 leak (issue 17)",
    )
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.repeats, args.front_points, args.slsqp_starts = [10, 50], 3, 5, 0
    if args.starts:
        bench_starts(args.sizes, args.starts)
        return
    rows = {}
    for X in args.sizes:
        old = args.repeats if X < 100 or args.old_repeats is None else args.old_repeats
        if args.old_max_size is not None and X > args.old_max_size:
            old = 0
        rows[X] = bench_size(
            X, budget=args.budget, repeats=args.repeats, old_repeats=old, structure=args.structure
        )
    sizes = np.array(args.sizes)
    print(
        f"\nsummary ({args.structure} MDPs; median cpu s; targets 2 s @ 50, 5 s @ 100, 20 s @ 200)"
    )
    print(f"{'|X|':>5} {'clarabel':>10} {'newton':>10} {'ratio':>7} {'gap':>10} {'KKT new':>9}")
    for X in args.sizes:
        r = rows[X]
        print(
            f"{X:5d} {r['t_old']:10.3f} {r['t_new']:10.3f} {r['t_old'] / r['t_new']:7.1f} "
            f"{r['gap']:10.2g} {r['kkt_new']:9.2g}"
        )
    if len(sizes) > 1:
        for route, key in (("clarabel", "t_old"), ("newton", "t_new")):
            t = np.array([rows[X][key] for X in args.sizes])
            ran = np.isfinite(t)
            if ran.sum() > 1:
                print(f"growth exponent of t with |X|, {route}: {growth(sizes[ran], t[ran])}")
    for X in [s for s in args.sizes if s <= 50] if args.front_points else []:
        bench_front(X, n_points=args.front_points, repeats=min(args.repeats, 3))
    if args.slsqp_starts:
        bench_slsqp(args.slsqp_starts, min(args.repeats, 3))


if __name__ == "__main__":
    main()
