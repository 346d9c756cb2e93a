r"""Steps 2-4 of the pipeline: the empirical MDP, its plans, and log det F in every form.

- :func:`estimate_mdp`: :func:`control.estimate_empirical_mdp` with the scenario's
  ``[control]`` prior, chi and state grid, and the two Markov-order tests (order 1 against
  order 2, and against the previous action);
- :func:`solve_plans`: the unmasked plan (eq:LPPrim, :func:`control.solve_plan`) and the
  masked plan (eq:ECCMLog1 at a cost budget, ``control.MaskingProblem``, in the Fisher form
  ``control.fisher_form`` of the scenario, floor ``masking.pi_min``);
- :func:`logdets`: log det F of a plan in every form of ``control.FISHER_FORMS``.

``mfrsim run``, the study's points and ``mfrsim replay`` all call these.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

import control
from sim.analysis.explore import Transitions

#: Dirichlet concentrations of the prior-sensitivity sweep of ``mfrsim run``
PRIOR_SWEEP = (0.1, 0.5, 1.0, 2.0, 5.0)


def estimate_mdp(
    tr: Transitions, control_section, *, level: float = 0.99, min_pair_visits: int = 50
) -> control.EmpiricalMDP:
    """The empirical MDP of ``tr`` under the scenario's ``[control]`` (prior strength,
    chi, state grid, actions)."""
    c = control_section
    return control.estimate_empirical_mdp(
        tr.bins,
        tr.actions,
        tr.sinr_db,
        tr.resource_cost,
        n_bins=c.n_states,
        action_labels=tuple(c.actions),
        alpha=c.prior_alpha,
        level=level,
        fallback_alpha=c.dirichlet_prior,
        chi=c.chi_db,
        min_pair_visits=min_pair_visits,
    )


def markov_tests(
    tr: Transitions, bin_map: np.ndarray, n_states: int, n_actions: int
) -> dict[str, control.MarkovTest]:
    """G tests of the reachable-state sequence (``bin_map`` (n_bins,) bin -> state):
    ``"order"`` (order 1 against order 2) and ``"previous_action"`` (against
    P(x_{k+1} | u_{k-1}, x_k, u_k))."""
    states = np.asarray(bin_map)[tr.bins]
    prev_u = np.concatenate([[0], tr.actions[:-1]])  # h_k = u_{k-1}
    return {
        "order": control.markov_order_test(states, tr.actions, n_states, n_actions),
        "previous_action": control.markov_order_test(
            states, tr.actions, n_states, n_actions, previous=prev_u, n_previous=n_actions
        ),
    }


@dataclass(frozen=True)
class Plan:
    """A sensing plan: occupation ``pi`` (X, U), policy mu(u|i) (X, U), average cost c.pi,
    and what its solver reported (``info``; JSON-ready)."""

    pi: np.ndarray
    policy: np.ndarray
    cost: float
    info: dict[str, Any]

    @property
    def converged(self) -> bool:
        return bool(self.info.get("converged", True))


def solve_plans(
    mdp: control.MDP,
    *,
    budget: float,
    fisher_form: str = "exact",
    pi_min: float = 0.0,
    masked: bool = True,
) -> dict[str, Plan]:
    """``{"unmasked": LP plan, "masked": min log det F(fisher_form) s.t. c.pi <= (1 +
    budget) c.pi0}``. A budget beyond b_max cannot lower log det F further: the
    unconstrained minimiser is returned, flagged ``budget_clipped_to_b_max``.
    ``masked=False`` (``masking.problem = "none"``) gives the unmasked plan for both."""
    p0 = control.solve_plan(mdp)
    plans = {
        "unmasked": Plan(
            p0.pi,
            p0.policy,
            float(p0.cost),
            {"status": p0.status, "deterministic": bool(p0.deterministic)},
        )
    }
    if not masked:
        plans["masked"] = plans["unmasked"]
        return plans
    prob = control.MaskingProblem(mdp, p0.pi, fisher_form=fisher_form, pi_min=pi_min)
    b_max = prob.b_max
    clipped = budget > b_max
    m = prob.unconstrained if clipped else prob.solve_budget(budget)
    plans["masked"] = Plan(
        m.pi,
        m.policy,
        float(m.cost),
        {
            "status": m.status,
            "converged": bool(m.converged),
            "budget": budget,
            "b_max": float(b_max),
            "budget_clipped_to_b_max": bool(clipped),
            "budget_active": bool(m.budget_active),
            "multiplier": float(m.multiplier),
            "kkt_residual": float(m.kkt_residual),
            "form": control.canonical_form(fisher_form),
            "cost_perturbation": float(m.cost_perturbation),
            "floor_binds": bool(m.floor_binds),
        },
    )
    return plans


def scenario_plans(emp: control.EmpiricalMDP, control_section) -> dict[str, Plan]:
    """:func:`solve_plans` with the scenario's ``[control]`` (budget, Fisher form, floor)."""
    c = control_section
    return solve_plans(
        emp.mdp(),
        budget=c.masking.budget,
        fisher_form=c.fisher_form,
        pi_min=c.masking.pi_min,
        masked=c.masking.problem != "none",
    )


def logdets(plans: dict[str, Plan], P: np.ndarray) -> dict[str, dict[str, float]]:
    """log det F per sample of every plan under P (U, X, X), in every Fisher form."""
    return {kind: control.logdet_table(p.pi, P) for kind, p in plans.items()}


def tv_rows(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over rows of the total variation between two row-stochastic arrays."""
    return float(np.mean(0.5 * np.abs(np.asarray(a) - np.asarray(b)).sum(axis=-1)))


def action_effect(emp: control.EmpiricalMDP) -> list[dict]:
    """Do the fine and coarse modes' P differ beyond their credible intervals?

    For each (fine, coarse) pair of the same kind: the states i where some entry j has
    disjoint intervals [P_lower, P_upper] under the two actions.
    """
    labels = list(emp.action_labels)
    out = []
    for kind in ("scan", "track"):
        f, c = f"fine_{kind}", f"coarse_{kind}"
        if f not in labels or c not in labels:
            continue
        uf, uc = labels.index(f), labels.index(c)
        disjoint = (emp.P_lower[uf] > emp.P_upper[uc]) | (emp.P_lower[uc] > emp.P_upper[uf])
        rows = [int(i) for i in np.flatnonzero(disjoint.any(axis=1))]
        out.append(
            {
                "fine": f,
                "coarse": c,
                "states_differing": rows,
                "n_states": emp.n_states,
                "differ": bool(rows),
                "tv_mean": tv_rows(emp.P[uf], emp.P[uc]),
            }
        )
    return out


def prior_sensitivity(
    emp: control.EmpiricalMDP, control_section, masked_policy: np.ndarray
) -> list[dict]:
    """The masked plan for other Dirichlet concentrations alpha (same counts)."""
    out = []
    for a in PRIOR_SWEEP:
        P = control.dirichlet_mean(emp.counts, a)
        plans = scenario_plans(dataclasses.replace(emp, P=P), control_section)
        out.append(
            {
                "alpha": a,
                "masked_policy_tv_vs_default": tv_rows(plans["masked"].policy, masked_policy),
                "masked_cost": plans["masked"].cost,
                "unmasked_cost": plans["unmasked"].cost,
                "masked_logdet_exact": control.logdet_table(plans["masked"].pi, P)["exact"],
            }
        )
    return out
