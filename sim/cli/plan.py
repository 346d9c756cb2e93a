"""`mfrsim plan SCENARIO`: the sensing plan (eq:LPPrim) and the adversary's log det F.

Prints the plan table (policy per state), the average cost, and the plan by its three
methods side by side (policy iteration, which `control.solve_plan` uses; the LP, cvxpy +
Clarabel; relative value iteration): the gain of each, its difference from policy
iteration, its time and whether the actions agree. Then log det F in every form (exact,
paper's eq:detFIM1, structured both/policy/transition) for the plan ("LP plan": eq:LPPrim's
optimum; +-inf where it is deterministic), for the plan mixed with the uniform policy
(weight ``--mix``), and for the uniform policy, whose values are finite.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import control
from sim.errors import EXIT_FAILED, EXIT_OK, InputError
from sim.jsonio import write_json
from sim.scenario.io import add_scenario_arguments, scenario_from_args
from sim.scenario.model import command_model_issue

HELP = "the sensing plan (eq:LPPrim) by three methods, its cost and log det F in every form"

#: The plan's methods as printed, in order: name -> (solver of an MDP, the method's own value
#: of the average cost g: policy iteration's Poisson solve, the LP's objective as Clarabel
#: returned it (before purification), the midpoint of RVI's bounds).
METHODS = {
    "policy iteration": (control.solve_plan, lambda r: r.gain),
    "LP (cvxpy + Clarabel)": (
        lambda mdp: control.solve_plan(mdp, method="lp"),
        lambda r: r.lp_cost,
    ),
    "relative value iteration": (control.relative_value_iteration, lambda r: r.cost),
}

#: Row labels of the log det table (and keys of the JSON summary), per Fisher form of
#: control.fisher.FORMS, in the registry's order.
LOGDET_LABELS: dict[str, str] = {
    "exact": "exact (free entries of A)",
    "paper": "paper (eq:detFIM1)",
    "structured_both": "structured mu+P",
    "structured_mu": "structured mu (policy)",
    "structured_p": "structured P (transition)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--chi", type=float, default=None, help="override chi [dB] (eq:Cost)")
    parser.add_argument(
        "--sinr-point",
        choices=control.paper.SINR_POINTS,
        default=None,
        help="representative SINR of a bin (default: the scenario's, else centre)",
    )
    parser.add_argument(
        "--mix",
        type=float,
        default=0.01,
        help="weight of the uniform policy in the 'neighbourhood' plan (default 0.01)",
    )
    parser.add_argument("--json", type=Path, default=None, help="write a JSON summary here")


def paper_config_from_args(args: argparse.Namespace) -> control.PaperModelConfig:
    """The scenario's ``control.PaperModelConfig`` (SCENARIO, ``--set``, ``--seed`` applied).

    Uses the scenario loader (sim/scenario.py), so every problem is reported with file, key,
    value and rule (InputError, exit 2). `plan` and `mask` work on the paper model; a
    scenario whose ``control.model`` is "empirical" needs the physics: `mfrsim run`.
    """
    scenario = scenario_from_args(args)
    issue = command_model_issue(scenario.control, args.command)
    if issue is not None:
        raise InputError(f"{args.scenario or '<default>'}: {issue}")
    return scenario.control.paper_config


def _logdets(pi: np.ndarray, P: np.ndarray) -> dict[str, float]:
    """log det F of plan pi in every form (control.logdet_table), keyed by LOGDET_LABELS."""
    return {LOGDET_LABELS[name]: v for name, v in control.logdet_table(pi, P).items()}


def _fmt(x: float) -> str:
    return f"{x:+.6g}" if np.isfinite(x) else ("+inf" if x > 0 else "-inf")


def run(args: argparse.Namespace) -> int:
    config = paper_config_from_args(args)
    overrides = {}
    if args.chi is not None:
        overrides["chi"] = args.chi
    if args.sinr_point is not None:
        overrides["sinr_point"] = args.sinr_point
    try:
        config = replace(config, **overrides)
    except ValueError as exc:
        raise InputError(f"command line: {exc}") from exc
    if not 0.0 < args.mix <= 1.0:
        raise InputError(f"command line: --mix must be in (0, 1], got {args.mix!r}")
    mdp = control.paper_model(config)
    results, gains, seconds = {}, {}, {}
    try:
        for name, (solve, own_gain) in METHODS.items():
            t0 = time.perf_counter()
            results[name] = solve(mdp)
            seconds[name] = time.perf_counter() - t0
            gains[name] = float(own_gain(results[name]))
    except control.PlanSolverError as exc:
        print(f"mfrsim plan: {exc}")
        return EXIT_FAILED
    plan = results["policy iteration"]
    g_pi = gains["policy iteration"]
    max_diff = max(abs(g - g_pi) for g in gains.values())
    actions_agree = all(np.array_equal(r.actions, plan.actions) for r in results.values())

    labels = mdp.action_labels
    rho = config.bin_sinr_db()
    print(
        f"scenario {args.scenario}: paper model, |X| = {mdp.n_states}, |U| = {mdp.n_actions}, "
        f"chi = {config.chi:g} dB, bin SINR = {config.sinr_point}"
    )
    head = f"{'state':>12} {'rho_dB':>7} " + " ".join(f"{a:>12}" for a in labels) + "  action"
    print("\nsensing plan mu(u|i) (eq:LPPrim, by policy iteration)")
    print(head)
    for i in range(mdp.n_states):
        row = " ".join(f"{p:12.6f}" for p in plan.policy[i])
        print(f"{mdp.state_labels[i]:>12} {rho[i]:7.2f} {row}  {labels[plan.actions[i]]}")
    print(f"\naverage cost       {plan.cost:.12f}")
    print(
        f"solver status      {plan.status} (policy iteration, "
        f"{plan.solver_stats['iterations']} steps; the optimal policy's chain is "
        f"{plan.policy_chain})"
    )
    print(f"\n{'method':>26} {'average cost':>16} {'|g - g_PI|':>11} {'time':>10}  actions")
    for name, r in results.items():
        same = "same" if np.array_equal(r.actions, plan.actions) else "DIFFERENT"
        print(
            f"{name:>26} {gains[name]:16.12f} {abs(gains[name] - g_pi):11.2e} "
            f"{1e3 * seconds[name]:7.2f} ms  {same}"
        )
    verdict = "agree" if actions_agree and max_diff <= 1e-10 else "DISAGREE"
    print(
        f"{'all three ' + verdict:>26}: max |difference| {max_diff:.2e}, "
        f"actions {'equal' if actions_agree else 'differ'}"
    )

    uniform = control.stationary_occupation(mdp.P, np.full(plan.policy.shape, 1 / mdp.n_actions))
    mixed_policy = (1 - args.mix) * plan.policy + args.mix / mdp.n_actions
    mixed = control.stationary_occupation(mdp.P, mixed_policy)
    columns = {
        "LP plan": _logdets(plan.pi, mdp.P),
        f"LP mixed {args.mix:g}": _logdets(mixed, mdp.P),
        "uniform plan": _logdets(uniform, mdp.P),
    }
    costs = {
        "LP plan": plan.cost,
        f"LP mixed {args.mix:g}": float(np.sum(mdp.c * mixed)),
        "uniform plan": float(np.sum(mdp.c * uniform)),
    }
    print("\nlog det F per sample (docs/fisher.md)")
    print(f"{'form':>27} " + " ".join(f"{k:>16}" for k in columns))
    for label in LOGDET_LABELS.values():
        print(f"{label:>27} " + " ".join(f"{_fmt(col[label]):>16}" for col in columns.values()))
    exact, paper = LOGDET_LABELS["exact"], LOGDET_LABELS["paper"]
    gaps = [col[paper] - col[exact] for col in columns.values()]
    print(f"{'paper - exact = sum log pi':>27} " + " ".join(f"{_fmt(g):>16}" for g in gaps))
    print(f"{'average cost':>27} " + " ".join(f"{v:16.9f}" for v in costs.values()))

    if args.json is not None:
        summary = {
            "model": "paper",
            "chi": config.chi,
            "sinr_point": config.sinr_point,
            "status": plan.status,
            "cost": plan.cost,
            "rvi_cost": gains["relative value iteration"],
            "methods": {
                name: {"cost": gains[name], "actions": [labels[a] for a in r.actions]}
                for name, r in results.items()
            },
            "max_cost_difference": max_diff,
            "actions": [labels[a] for a in plan.actions],
            "policy": plan.policy.tolist(),
            "logdet": {k: {lab: _fmt(v) for lab, v in col.items()} for k, col in columns.items()},
            "cost_by_plan": costs,
        }
        try:
            write_json(args.json, summary)
        except OSError as exc:
            raise InputError(f"{args.json}: cannot write: {exc.strerror or exc}") from exc
    return EXIT_OK
