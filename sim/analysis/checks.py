"""Loud on bad results: the checks whose failure a command prints, records and exits on.

A :class:`ResultWarning` is one failed check. ``fails`` says whether the command's purpose
failed with it (exit code 1 whatever the options: a solver that did not converge gave no
plan to trust); the others (a rejected Markov test, a closed-loop value outside its
predicted interval, a fit at a bound) are results a user must see but may accept: exit
code 0, or 1 with ``--strict``. Every command prints them last (:func:`print_warnings`) and
records them in its summary under ``warnings`` (``mfrsim run``: also in the log, inside the
``/run/summary`` record).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, TextIO

EXIT_OK, EXIT_FAILED = 0, 1


@dataclass(frozen=True)
class ResultWarning:
    """One failed check: ``code`` (stable name), ``message`` (one line, with the numbers)
    and ``fails`` (the command's purpose failed)."""

    code: str
    message: str
    fails: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def markov_warnings(tests: Mapping[str, Any], level: float) -> list[ResultWarning]:
    """A Markov-order test rejecting at 1 - ``level`` (``tests``: name -> control.MarkovTest
    or its dict)."""
    alpha = 1.0 - float(level)
    what = {
        "order": "order 1 against order 2",
        "previous_action": "order 1 against the previous action",
    }
    out = []
    for name, t in tests.items():
        d = t if isinstance(t, Mapping) else t.to_dict()
        p = d["p_value"]
        if p is not None and p < alpha:
            out.append(
                ResultWarning(
                    f"markov_test_rejected.{name}",
                    f"Markov test ({what.get(name, name)}) rejects: p = {p:.3g} < {alpha:g} "
                    f"(G = {d['statistic']:.4g}, {d['dof']} dof, {d['n_transitions']} "
                    "transitions): the states are not first-order Markov, so the MDP's "
                    "predictions are suspect",
                )
            )
    return out


def state_warnings(state) -> list[ResultWarning]:
    """The state of ``[control.state]`` (a :class:`sim.analysis.state.StateMap`, or None)
    failing its joint Markov test (bootstrap p < 1 %): with ``select = "auto"``, no
    candidate made the state Markov."""
    if state is None or state.markov_ok:
        return []
    m = state.markov
    feats = list(state.features) or ["none (SINR bin only)"]
    if state.select == "auto":
        why = (
            f"no candidate of {list(state.design.candidates)} makes the state Markov "
            f"(selection stopped: {state.design.steps[-1].reason}); chosen features {feats}"
        )
    else:
        why = f"the fixed state (features {feats}) is not Markov"
    return [
        ResultWarning(
            "state_not_markov",
            f"{why}: joint test (order 1 against order 2 and the previous action) bootstrap "
            f"p = {m['bootstrap_p']:.3g} < {m['alpha']:g} (G = {m['joint']['statistic']:.4g}, "
            f"{m['joint']['dof']} dof, {state.n_states} states); the MDP's plans, masking and "
            "predictions rest on a model the data reject",
        )
    ]


def interval_warnings(
    inside: Mapping[str, Any], realised: Mapping[str, Any], predicted: Mapping[str, Any]
) -> list[ResultWarning]:
    """Closed-loop values outside their predictive intervals (``compare_realised``)."""
    rows = (
        ("cost", realised["cost"], predicted["cost_interval"]),
        ("adversary_tv_policy", realised["adversary_tv_policy"], predicted["tv_policy_interval"]),
        ("adversary_tv_P", realised["adversary_tv_P"], predicted["tv_P_interval"]),
        (
            "occupation_tv",
            realised["occupation_tv_to_predicted_mean"],
            predicted["occupation_tv_interval"],
        ),
    )
    outside = [(k, v, iv) for k, v, iv in rows if not inside[k]]
    if not outside:
        return []
    text = "; ".join(f"{k} = {v:.4g} not in [{iv[0]:.4g}, {iv[1]:.4g}]" for k, v, iv in outside)
    return [
        ResultWarning(
            "closed_loop_outside_predicted",
            f"closed loop outside {len(outside)} of its {len(rows)} predicted intervals: {text}",
        )
    ]


def solver_warnings(plans: Mapping[str, Any], what: str = "") -> list[ResultWarning]:
    """Plans whose solver did not converge, or whose masking was skipped (an unmasked plan
    that costs nothing) (``plans``: kind -> sim.analysis.plans.Plan)."""
    out = []
    for kind, p in plans.items():
        if p.info.get("masking_skipped"):
            out.append(
                ResultWarning(
                    f"masking_skipped.{kind}", f"{kind} plan{what}: " + p.info["masking_skipped"]
                )
            )
        if not p.converged:
            info = p.info
            res = info.get("kkt_residual", info.get("residual"))
            out.append(
                ResultWarning(
                    f"solver_not_converged.{kind}",
                    f"{kind} plan{what}: solver did not converge (status {info.get('status')!r}"
                    + (f", residual {res:.3g}" if res is not None else "")
                    + ")",
                    fails=True,
                )
            )
    return out


def exit_code(warnings: Iterable[ResultWarning], *, strict: bool = False) -> int:
    """1 if a warning ``fails`` the command, or any warning with ``strict``; else 0."""
    ws = list(warnings)
    if any(w.fails for w in ws) or (strict and ws):
        return EXIT_FAILED
    return EXIT_OK


def print_warnings(
    command: str, warnings: Iterable[ResultWarning], file: TextIO | None = None
) -> None:
    """One ``WARNING`` line per warning (to stderr by default), the command's last output."""
    f = sys.stderr if file is None else file
    for w in warnings:
        print(f"{command}: WARNING [{w.code}]: {w.message}", file=f)
