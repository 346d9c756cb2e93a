"""`mfrsim mask SCENARIO --budget 0.2`: the masked sensing plan (eq:ECCMLog1) at a cost budget.

Loads the scenario's paper model the way `mfrsim plan` does, solves the LP plan pi0
(eq:LPPrim), then min log det F(pi) s.t. c0 . pi <= (1 + budget) c0 . pi0 with the default
convex–concave procedure (or the SLSQP multistart, ``--solver multistart``). Prints the
masked plan as the paper's Table "Masked Sensing Plan", its numbers (log det F in every
form, cost perturbation, the multiplier and eq:ECCMLog1's gamma, KKT residual, status), the
maximum-entropy plan at the same budget, and with ``--out DIR`` writes summary.json,
plan.csv and front.png (log det F against budget). Exit code 1 if the solver did not
converge.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import control
from sim.cli.args import add_force_argument, count, seed
from sim.cli.outdir import StagedOutput
from sim.cli.plan import paper_config_from_args
from sim.errors import EXIT_FAILED, EXIT_OK, InputError
from sim.jsonio import write_json
from sim.progress import progress_bar
from sim.scenario.io import add_scenario_arguments

HELP = "the masked sensing plan (eq:ECCMLog1) at a cost budget, its numbers and front"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument(
        "--budget",
        type=float,
        default=0.2,
        help="allowed relative cost increase b (default 0.2 = 20 %%)",
    )
    parser.add_argument(
        "--form",
        choices=(*control.FISHER_FORMS, "structured"),
        default="exact",
        help="Fisher form of log det F (control.fisher.FORMS; default exact); "
        "'structured' with --block is the older spelling of structured_mu "
        "(--block policy, the default), structured_p (transition) and "
        "structured_both (both)",
    )
    parser.add_argument(
        "--block",
        choices=("policy", "transition", "both"),
        default=None,
        help="block of --form structured (default policy)",
    )
    parser.add_argument(
        "--pi-min",
        type=float,
        default=0.0,
        help="floor pi >= pi_min (needed by structured_p, structured_both)",
    )
    parser.add_argument(
        "--solver",
        choices=("ccp", "multistart"),
        default="ccp",
        help="convex-concave procedure (default) or SLSQP multistart",
    )
    parser.add_argument("--n-starts", type=count(1), default=200, help="multistart starts")
    parser.add_argument(
        "--multistart-seed",
        type=seed,
        default=0,
        help="seed of the multistart's random starts (default 0)",
    )
    parser.add_argument(
        "--front-points", type=count(0), default=20, help="budgets on the front plot (0: no front)"
    )
    parser.add_argument("--chi", type=float, default=None, help="override chi [dB] (eq:Cost)")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (a non-empty one is refused unless --force)",
    )
    add_force_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress display")


def fisher_form_from_args(args: argparse.Namespace) -> str:
    """The registry name (control.fisher.FORMS) of ``--form`` and ``--block``."""
    if args.form == "structured":
        return control.canonical_form(args.block or "policy")
    if args.block is not None:
        raise InputError(
            f"command line: --block {args.block} applies to --form structured only; the form "
            f"{args.form!r} has no blocks (the structured blocks are the forms structured_mu, "
            "structured_p, structured_both)"
        )
    return args.form


def _fmt(x: float) -> str:
    return f"{x:+.8g}" if np.isfinite(x) else ("+inf" if x > 0 else "-inf")


def _result_summary(res) -> dict:
    return {
        "status": res.status,
        "converged": res.converged,
        "solver": res.solver,
        "start": res.start,
        "iterations": res.iterations,
        "objective": res.objective,
        "logdet": float(res.logdet),
        "logdet_forms": {k: float(v) for k, v in res.logdet_forms.items()},
        "cost": res.cost,
        "cost_perturbation": res.cost_perturbation,
        "budget_active": res.budget_active,
        "multiplier": res.multiplier,
        "gamma": float(res.gamma),
        "kkt_residual": res.kkt_residual,
        "pi_min": res.pi_min,
        "floor_binds": res.floor_binds,
        "policy": res.policy.tolist(),
    }


def run(args: argparse.Namespace) -> int:
    stage = None
    if args.out is not None:
        stage = StagedOutput(args.out, force=args.force, inputs=[args.scenario], what="mask")
    try:
        code = _run(args, None if stage is None else stage.path)
    except BaseException:
        if stage is not None:
            stage.keep("mask")
        raise
    if stage is not None:
        names = sorted(p.name for p in stage.path.iterdir())
        if names:
            stage.commit()
            print(f"\nwrote {', '.join(names)} to {args.out}")
        else:
            stage.keep("mask")
    return code


def _run(args: argparse.Namespace, out: Path | None) -> int:
    config = paper_config_from_args(args)
    if args.chi is not None:
        try:
            config = replace(config, chi=args.chi)
        except ValueError as exc:
            raise InputError(f"command line: --chi: {exc}") from exc
    if args.n_starts < 1:
        raise InputError(f"command line: --n-starts must be >= 1, got {args.n_starts}")
    if args.front_points < 0:
        raise InputError(f"command line: --front-points must be >= 0, got {args.front_points}")
    fisher_form = fisher_form_from_args(args)
    mdp = control.paper_model(config)
    bar = progress_bar(3, "mask: LP plan", "step", enabled=not args.no_progress, leave=False)
    try:
        pi0 = control.solve_plan(mdp).pi
    except control.PlanSolverError as exc:
        bar.close()
        print(f"mfrsim mask: {exc}")
        return EXIT_FAILED
    bar.update(1)
    bar.set_description(f"mask: masked plan ({args.solver})")
    try:
        prob = control.MaskingProblem(mdp, pi0, fisher_form=fisher_form, pi_min=args.pi_min)
        prob.check_budget(args.budget)
    except ValueError as exc:
        bar.close()
        raise InputError(f"command line: {exc}") from exc
    if args.solver == "ccp":
        res = prob.solve_budget(args.budget)
        averaged = None
    else:
        ms = control.masking_multistart(
            prob,
            rng=np.random.default_rng(args.multistart_seed),
            budget=args.budget,
            n_starts=args.n_starts,
        )
        res, averaged = ms.best, ms.averaged
    bar.update(1)
    bar.set_description("mask: max-entropy plan")
    maxent = control.max_entropy_plan(mdp, pi0, args.budget)
    bar.update(1)
    bar.close()

    labels = mdp.action_labels
    print(
        f"scenario {args.scenario}: paper model, |X| = {mdp.n_states}, |U| = {mdp.n_actions}, "
        f"chi = {config.chi:g} dB; form {fisher_form}"
        + f", budget b = {args.budget:g}, b_max = {prob.b_max:.6g}"
    )
    print("\nMasked Sensing Plan mu(u|i)")
    print(f"{'SINR (dB)':>12} " + " ".join(f"{a:>12}" for a in labels))
    for i in range(mdp.n_states):
        print(f"{mdp.state_labels[i]:>12} " + " ".join(f"{p:12.4f}" for p in res.policy[i]))
    print(
        f"\nstatus             {res.status} (solver {res.solver}, start {res.start}, "
        f"{res.iterations} iterations)"
    )
    print(f"KKT residual       {res.kkt_residual:.3g}")
    print(
        f"cost               {res.cost:.9f} (unmasked {prob.cost0:.9f}); perturbation "
        f"{res.cost_perturbation:.6g}, budget active {res.budget_active}"
    )
    print(
        f"multiplier lambda  {res.multiplier:.6g} (= -d log det F / d cost); "
        f"eq:ECCMLog1 gamma = {res.gamma:.6g}"
    )
    if res.pi_min > 0:
        print(f"floor pi_min       {res.pi_min:g} binds: {res.floor_binds}")
    print("log det F          " + ", ".join(f"{k} {_fmt(v)}" for k, v in res.logdet_forms.items()))
    if averaged is not None:
        print(
            f"averaged policy    cost perturbation {averaged.cost_perturbation:.6g}, log det F "
            f"{_fmt(averaged.logdet)} (the paper's average of {args.n_starts} runs)"
        )
    print(
        f"max-entropy plan   entropy {maxent.entropy:.6g} nats, cost perturbation "
        f"{maxent.cost_perturbation:.6g}, log det F exact {_fmt(maxent.logdet_forms['exact'])}"
    )

    front = []
    if args.front_points:
        budgets = prob.b_max * np.geomspace(1e-2, 1.0, args.front_points)
        with progress_bar(
            1, f"mask: front ({args.front_points} budgets)", "step", enabled=not args.no_progress
        ) as bar:
            front = prob.front(budgets)
            bar.update(1)
    if out is not None:
        try:
            summary = {
                "model": "paper",
                "chi": config.chi,
                "fisher_form": fisher_form,
                "form": prob.form,
                "block": prob.block,
                "budget": args.budget,
                "b_max": prob.b_max,
                "cost0": prob.cost0,
                "action_labels": list(labels),
                "state_labels": list(mdp.state_labels),
                "masked": _result_summary(res),
                "averaged": None if averaged is None else _result_summary(averaged),
                "max_entropy": {
                    "entropy": maxent.entropy,
                    "cost_perturbation": maxent.cost_perturbation,
                    "policy": maxent.policy.tolist(),
                    "logdet_forms": {k: float(v) for k, v in maxent.logdet_forms.items()},
                },
                "front": [
                    {
                        "budget": r.budget,
                        "logdet": r.logdet,
                        "converged": r.converged,
                        "multiplier": r.multiplier,
                    }
                    for r in front
                ],
            }
            write_json(out / "summary.json", summary)  # sim.jsonio: inf as "inf"
            rows = ["state," + ",".join(labels)] + [
                f"{mdp.state_labels[i]}," + ",".join(f"{p:.10g}" for p in res.policy[i])
                for i in range(mdp.n_states)
            ]
            (out / "plan.csv").write_text("\n".join(rows) + "\n")
            if front:
                _plot_front(front, res, fisher_form, out / "front.png")
        except OSError as exc:
            raise InputError(f"{args.out}: cannot write: {exc.strerror or exc}") from exc
    ok = res.converged and all(r.converged for r in front)
    return EXIT_OK if ok else EXIT_FAILED


def _plot_front(front, res, fisher_form: str, path: Path) -> None:
    fig = Figure(figsize=(6, 4))  # no pyplot: no global figure state, no GUI backend
    ax = fig.subplots()
    ax.plot(
        [100 * r.budget for r in front],
        [r.logdet for r in front],
        "o-",
        ms=3,
        label="min log det F (CCP)",
    )
    ax.plot([100 * res.cost_perturbation], [res.logdet], "r*", ms=10, label="this plan")
    ax.set_xlabel("cost perturbation b [%]")
    ax.set_ylabel(f"log det F ({fisher_form})")
    ax.set_xscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
