"""`mfrsim mask SCENARIO --budget 0.2`: the masked sensing plan (eq:ECCMLog1) at a cost budget.

Loads the scenario's paper model the way `mfrsim plan` does, solves the LP plan pi0
(eq:LPPrim), then min log det F(pi) s.t. c0 . pi <= (1 + budget) c0 . pi0 with the default
convex–concave procedure (or the SLSQP multistart, ``--solver multistart``). Prints the
masked plan as the paper's Table "Masked Sensing Plan", its numbers (log det F in every
form, cost perturbation, the multiplier and eq:ECCMLog1's gamma, KKT residual, status), the
maximum-entropy plan at the same budget, and with ``--out DIR`` writes summary.json,
plan.csv and front.png (log det F against budget).

Every setting defaults to the scenario's ``[control.masking]`` and ``control.fisher_form``
(flags override); ``--problem state_action_cost`` / ``transition`` (or the scenario's
problem) runs Algorithm 1 / 2 at gamma1, gamma2 instead. The printed eq:ECCMLog1 gamma is
given both as printed (the weight of log prod pi_X) and in the library's scaling (the
weight of log det F, whose coefficient a of sum log pi_X is |X||U|^2 = 160 for the exact
form on the paper's 10 x 4 model). Exit code 1 if the solver did not converge (a WARNING
line says which).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import control
from sim.analysis.checks import ResultWarning, exit_code, print_warnings
from sim.analysis.plans import MaskingSettings, solve_masked
from sim.cli.args import add_force_argument, count, seed
from sim.cli.outdir import StagedOutput
from sim.cli.plan import paper_config_from_args
from sim.errors import EXIT_FAILED, InputError
from sim.jsonio import write_json
from sim.progress import progress_bar
from sim.scenario.io import add_scenario_arguments, scenario_from_args
from sim.scenario.model import MASKING_PROBLEMS, PROBLEM_FORMS

HELP = "the masked sensing plan (eq:ECCMLog1) at a cost budget, its numbers and front"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument(
        "--problem",
        choices=MASKING_PROBLEMS,
        default=None,
        help="masking problem (default: the scenario's control.masking.problem): none, "
        "total_cost (eq:ECCMLog1 at --budget), state_action_cost (Algorithm 1) or "
        "transition (Algorithm 2) at --gamma1, --gamma2",
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=None,
        help="allowed relative cost increase b (default: control.masking.budget, "
        "0.2 = 20 %% in the shipped scenarios)",
    )
    parser.add_argument(
        "--form",
        choices=(*control.FISHER_FORMS, "structured"),
        default=None,
        help="Fisher form of log det F (control.fisher.FORMS; default: the scenario's "
        "control.fisher_form); 'structured' with --block is the older spelling of "
        "structured_mu (--block policy, the default), structured_p (transition) and "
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
        default=None,
        help="floor pi >= pi_min (default: control.masking.pi_min; needed by structured_p, "
        "structured_both)",
    )
    parser.add_argument(
        "--solver",
        choices=("ccp", "multistart"),
        default=None,
        help="convex-concave procedure or SLSQP multistart (default: control.masking.solver)",
    )
    parser.add_argument(
        "--n-starts",
        type=count(1),
        default=None,
        help="multistart starts (default: masking.n_starts)",
    )
    parser.add_argument(
        "--gamma1",
        type=float,
        default=None,
        help="Algorithms 1 and 2: weight of the cost / transition perturbation "
        "(default: control.masking.gamma1)",
    )
    parser.add_argument(
        "--gamma2",
        type=float,
        default=None,
        help="Algorithms 1 and 2: weight of log det F (default: control.masking.gamma2)",
    )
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


def masking_settings_from_args(args: argparse.Namespace, control_section) -> MaskingSettings:
    """The scenario's ``[control.masking]`` and ``control.fisher_form``, each overridden by
    its flag when given (``--form``/``--block`` by :func:`fisher_form_from_args`)."""
    base = MaskingSettings.from_control(control_section, args.multistart_seed)
    flags = {
        "problem": args.problem,
        "budget": args.budget,
        "solver": args.solver,
        "n_starts": args.n_starts,
        "gamma1": args.gamma1,
        "gamma2": args.gamma2,
        "pi_min": args.pi_min,
        "fisher_form": None if args.form is None else fisher_form_from_args(args),
    }
    if args.form is None and args.block is not None:
        raise InputError(f"command line: --block {args.block} needs --form structured")
    s = replace(base, **{k: v for k, v in flags.items() if v is not None})
    for name in ("gamma1", "gamma2"):
        v = getattr(s, name)
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"command line: --{name} must be > 0, got {v}")
    if s.solver == "multistart" and s.problem != "total_cost":
        raise InputError(
            f"command line: --solver multistart applies to problem total_cost, not {s.problem!r}"
        )
    forms = PROBLEM_FORMS[s.problem]
    if forms is not None and control.canonical_form(s.fisher_form) not in forms:
        raise InputError(
            f"command line: problem {s.problem!r} needs a Fisher form in {list(forms)}, "
            f"got {s.fisher_form!r}"
        )
    return s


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
    settings = masking_settings_from_args(args, scenario_from_args(args).control)
    if args.chi is not None:
        try:
            config = replace(config, chi=args.chi)
        except ValueError as exc:
            raise InputError(f"command line: --chi: {exc}") from exc
    if settings.n_starts < 1:
        raise InputError(f"command line: --n-starts must be >= 1, got {settings.n_starts}")
    if args.front_points < 0:
        raise InputError(f"command line: --front-points must be >= 0, got {args.front_points}")
    mdp = control.paper_model(config)
    bar = progress_bar(3, "mask: LP plan", "step", enabled=not args.no_progress, leave=False)
    try:
        p0 = control.solve_plan(mdp)
    except control.PlanSolverError as exc:
        bar.close()
        print(f"mfrsim mask: {exc}")
        return EXIT_FAILED
    bar.update(1)
    if settings.problem != "total_cost":
        bar.set_description(f"mask: masked plan ({settings.problem})")
        try:
            return _run_other(args, out, config, mdp, p0, settings)
        finally:
            bar.close()
    bar.set_description(f"mask: masked plan ({settings.solver})")
    fisher_form = control.canonical_form(settings.fisher_form)
    budget = settings.budget
    pi0 = p0.pi
    try:
        prob = control.MaskingProblem(mdp, pi0, fisher_form=fisher_form, pi_min=settings.pi_min)
        prob.check_budget(budget)
    except ValueError as exc:
        bar.close()
        raise InputError(f"command line: {exc}") from exc
    _, raw = solve_masked(mdp, p0, settings, problem=prob)
    if settings.solver == "ccp":
        res, averaged = raw, None
    else:
        res, averaged = raw.best, raw.averaged
    bar.update(1)
    bar.set_description("mask: max-entropy plan")
    maxent = control.max_entropy_plan(mdp, pi0, budget)
    bar.update(1)
    bar.close()

    labels = mdp.action_labels
    print(
        f"scenario {args.scenario}: paper model, |X| = {mdp.n_states}, |U| = {mdp.n_actions}, "
        f"chi = {config.chi:g} dB; form {fisher_form}"
        + f", budget b = {budget:g}, b_max = {prob.b_max:.6g}"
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
    a = prob.dc.a  # log det F(form) = a sum_j log pi_X(j) + b sum log pi(i,u) + kappa
    print(
        f"multiplier lambda  {res.multiplier:.6g} (= -d log det F / d cost)\n"
        f"eq:ECCMLog1 gamma  {res.gamma * a:.6g} as printed (weight of log prod_j pi_X(j)); "
        f"{res.gamma:.6g} on log det F({fisher_form}) = {a:g} sum_j log pi_X(j)"
        + (f" {prob.dc.b:+g} sum log pi(i,u)" if prob.dc.b else "")
        + " + const"
    )
    if res.pi_min > 0:
        print(f"floor pi_min       {res.pi_min:g} binds: {res.floor_binds}")
    print("log det F          " + ", ".join(f"{k} {_fmt(v)}" for k, v in res.logdet_forms.items()))
    if averaged is not None:
        print(
            f"averaged policy    cost perturbation {averaged.cost_perturbation:.6g}, log det F "
            f"{_fmt(averaged.logdet)} (the paper's average of {settings.n_starts} runs)"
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
    warnings = _solver_warnings(res, front)
    if out is not None:
        try:
            summary = {
                "model": "paper",
                "chi": config.chi,
                "settings": settings.resolved(),
                "fisher_form": fisher_form,
                "form": prob.form,
                "block": prob.block if prob.form == "structured" else None,
                "budget": budget,
                "b_max": prob.b_max,
                "cost0": prob.cost0,
                "action_labels": list(labels),
                "state_labels": list(mdp.state_labels),
                "masked": _result_summary(res) | {"gamma_as_printed": float(res.gamma * a)},
                "averaged": None if averaged is None else _result_summary(averaged),
                "max_entropy": {
                    "entropy": maxent.entropy,
                    "cost_perturbation": maxent.cost_perturbation,
                    "policy": maxent.policy.tolist(),
                    "logdet_forms": {k: float(v) for k, v in maxent.logdet_forms.items()},
                },
                "warnings": [w.to_dict() for w in warnings],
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
    print_warnings("mfrsim mask", warnings)
    return exit_code(warnings)


def _solver_warnings(res, front=()) -> list[ResultWarning]:
    out = []
    if not res.converged:
        out.append(
            ResultWarning(
                "solver_not_converged.masked",
                f"masked plan: solver did not converge ({res.status})",
                fails=True,
            )
        )
    bad = [r.budget for r in front if not r.converged]
    if bad:
        out.append(
            ResultWarning(
                "solver_not_converged.front",
                f"{len(bad)} of {len(front)} front points did not converge (budgets "
                + ", ".join(f"{b:.3g}" for b in bad)
                + ")",
                fails=True,
            )
        )
    return out


def _run_other(args, out, config, mdp, p0, settings: MaskingSettings) -> int:
    """Problems none, state_action_cost (Algorithm 1) and transition (Algorithm 2)."""
    try:
        plan, raw = solve_masked(mdp, p0, settings)
    except ValueError as exc:
        raise InputError(f"command line: {exc}") from exc
    labels = mdp.action_labels
    print(
        f"scenario {args.scenario}: paper model, |X| = {mdp.n_states}, |U| = {mdp.n_actions}, "
        f"chi = {config.chi:g} dB; problem {settings.problem}, settings {settings.resolved()}"
    )
    print("\nMasked Sensing Plan mu(u|i)" if raw is not None else "\nUnmasked plan mu(u|i)")
    print(f"{'SINR (dB)':>12} " + " ".join(f"{a:>12}" for a in labels))
    for i in range(mdp.n_states):
        print(f"{mdp.state_labels[i]:>12} " + " ".join(f"{p:12.4f}" for p in plan.policy[i]))
    info = plan.info
    print(f"\nstatus             {info['status']}")
    print(
        f"cost               {plan.cost:.9f} under the true P and c0 (unmasked {p0.cost:.9f}); "
        f"perturbation {info.get('cost_perturbation', 0.0):.6g}"
    )
    if raw is not None:
        print(f"iterations         {info['iterations']}, block residual {info['residual']:.3g}")
    logdets = control.logdet_table(plan.pi, mdp.P)
    print("log det F          " + ", ".join(f"{k} {_fmt(v)}" for k, v in logdets.items()))
    warnings = [] if raw is None else _solver_warnings(raw)
    if out is not None:
        try:
            summary = {
                "model": "paper",
                "chi": config.chi,
                "settings": settings.resolved(),
                "action_labels": list(labels),
                "state_labels": list(mdp.state_labels),
                "cost0": float(p0.cost),
                "masked": {
                    "policy": plan.policy.tolist(),
                    "cost": plan.cost,
                    "logdet_forms": {k: float(v) for k, v in logdets.items()},
                    "info": info,
                },
                "warnings": [w.to_dict() for w in warnings],
            }
            write_json(out / "summary.json", summary)
        except OSError as exc:
            raise InputError(f"{args.out}: cannot write: {exc.strerror or exc}") from exc
    print_warnings("mfrsim mask", warnings)
    return exit_code(warnings)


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
