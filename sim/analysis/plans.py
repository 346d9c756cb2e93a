r"""Steps 2-4 of the pipeline: the empirical MDP, its plans, and log det F in every form.

- :func:`estimate_mdp`: :func:`control.estimate_empirical_mdp` with the scenario's
  ``[control]`` prior, chi and state grid, and the two Markov-order tests (order 1 against
  order 2, and against the previous action);
- :func:`solve_plans`: the unmasked plan (eq:LPPrim, :func:`control.solve_plan`) and the
  masked plan of :class:`MaskingSettings` (:func:`solve_masked`; from the scenario's
  ``[control.masking]`` and ``control.fisher_form``: eq:ECCMLog1 at a cost budget by CCP
  or multistart, Algorithm 1 or Algorithm 2; ``mfrsim mask`` solves the same way);
- :func:`logdets`: log det F of a plan in every form of ``control.FISHER_FORMS``;
- :func:`analyse_exploration`: all of these on an exploration, with their warnings.

``mfrsim run``, the study's points and ``mfrsim replay`` all call these.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import control
from sim.analysis.checks import markov_warnings, solver_warnings, state_warnings
from sim.analysis.explore import Transitions
from sim.analysis.seeds import streams
from sim.analysis.state import design_state

#: Dirichlet concentrations of the prior-sensitivity sweep of ``mfrsim run``
PRIOR_SWEEP = (0.1, 0.5, 1.0, 2.0, 5.0)


def estimate_mdp(
    tr: Transitions,
    control_section,
    *,
    level: float = 0.99,
    min_pair_visits: int = 50,
    n_bins: int | None = None,
) -> control.EmpiricalMDP:
    """The empirical MDP of ``tr`` under the scenario's ``[control]`` (prior strength,
    chi, state grid, actions); ``n_bins``: the labels of ``tr.bins`` when they are not the
    SINR grid's bins (the states of :func:`state_mdp`)."""
    c = control_section
    return control.estimate_empirical_mdp(
        tr.bins,
        tr.actions,
        tr.sinr_db,
        tr.resource_cost,
        n_bins=c.n_states if n_bins is None else n_bins,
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


@dataclass(frozen=True)
class MaskingSettings:
    """How the masked plan is made (``[control.masking]`` and ``control.fisher_form``, or
    ``mfrsim mask``'s flags): ``problem`` "none" (the unmasked plan), "total_cost"
    (eq:ECCMLog1 at ``budget``, by ``solver`` "ccp" or "multistart" with ``n_starts``
    starts drawn from ``seed``, floor ``pi_min``), "state_action_cost" (eq:ECCMLogCost,
    Algorithm 1) or "transition" (eq:ECCMLogTransition, Algorithm 2) at ``gamma1``,
    ``gamma2``; the Fisher term is log det F(``fisher_form``)."""

    problem: str = "total_cost"
    fisher_form: str = "exact"
    budget: float = 0.2
    solver: str = "ccp"
    n_starts: int = 200
    gamma1: float = 1.0
    gamma2: float = 1e-6
    pi_min: float = 0.0
    seed: int = 0

    @classmethod
    def from_control(cls, control_section, seed: int = 0) -> MaskingSettings:
        m = control_section.masking
        return cls(
            problem=m.problem,
            fisher_form=control_section.fisher_form,
            budget=m.budget,
            solver=m.solver,
            n_starts=m.n_starts,
            gamma1=m.gamma1,
            gamma2=m.gamma2,
            pi_min=m.pi_min,
            seed=int(seed),
        )

    def resolved(self) -> dict[str, Any]:
        """The settings that act on this problem (summary.json's ``settings.masking``)."""
        out: dict[str, Any] = {"problem": self.problem}
        if self.problem == "none":
            return out
        out["fisher_form"] = control.canonical_form(self.fisher_form)
        if self.problem == "total_cost":
            out |= {"budget": self.budget, "solver": self.solver, "pi_min": self.pi_min}
            if self.solver == "multistart":
                out |= {"n_starts": self.n_starts, "seed": self.seed}
        else:
            out |= {"gamma1": self.gamma1, "gamma2": self.gamma2}
        return out


def _lp_plan(p0: control.PlanResult) -> Plan:
    info = {"status": p0.status, "deterministic": bool(p0.deterministic)}
    return Plan(p0.pi, p0.policy, float(p0.cost), info)


def solve_masked(
    mdp: control.MDP,
    p0: control.PlanResult,
    settings: MaskingSettings,
    problem: control.MaskingProblem | None = None,
) -> tuple[Plan, Any]:
    """The masked plan of ``settings`` from the unmasked plan ``p0``: (Plan, the solver's
    own result: ``control.MaskingResult``, ``MultistartResult``, ``CostMaskingResult``,
    ``TransitionMaskingResult``, or None for problem "none").

    The Plan's ``pi`` is the occupation the policy has under the true ``mdp.P`` (for
    Algorithm 2 the solver's pi is stationary for its perturbed P instead) and ``cost`` is
    c0 . pi, the cost the plan runs at. ``problem``: the eq:ECCMLog1 problem of these
    settings if the caller has built it already (``mfrsim mask``)."""
    s = settings
    if s.problem == "none":
        return _lp_plan(p0), None
    form = control.canonical_form(s.fisher_form)
    if s.problem == "total_cost" and not p0.cost > 0:
        # the budget (1 + b) c0.pi0 is relative to a plan that costs nothing (e.g. tracking
        # modes that spend nothing while there is no track): no masking is defined
        plan = _lp_plan(p0)
        why = (
            f"the unmasked plan costs c0 . pi0 = {p0.cost!r}, so a budget relative to it "
            "is undefined; the masked plan is the unmasked one"
        )
        return Plan(plan.pi, plan.policy, plan.cost, {**plan.info, "masking_skipped": why}), None
    if s.problem == "total_cost":
        prob = problem or control.MaskingProblem(mdp, p0.pi, fisher_form=form, pi_min=s.pi_min)
        b_max = prob.b_max
        clipped = s.budget > b_max
        raw = None
        if s.solver == "multistart":
            raw = control.masking_multistart(
                prob,
                rng=np.random.default_rng(s.seed),
                budget=min(s.budget, b_max),
                n_starts=s.n_starts,
            )
            m = raw.best
        else:
            m = prob.unconstrained if clipped else prob.solve_budget(s.budget)
            raw = m
        info = {
            "problem": s.problem,
            "solver": s.solver,
            "status": m.status,
            "converged": bool(m.converged),
            "budget": s.budget,
            "b_max": float(b_max),
            "budget_clipped_to_b_max": bool(clipped),
            "budget_active": bool(m.budget_active),
            "multiplier": float(m.multiplier),
            "kkt_residual": float(m.kkt_residual),
            "form": form,
            "cost_perturbation": float(m.cost_perturbation),
            "floor_binds": bool(m.floor_binds),
        }
        if s.solver == "multistart":
            info |= {"n_starts": s.n_starts, "n_converged": int(raw.n_converged)}
        return Plan(m.pi, m.policy, float(m.cost), info), raw
    alg = control.mask_costs if s.problem == "state_action_cost" else control.mask_transitions
    r = alg(mdp, p0.pi, gamma1=s.gamma1, gamma2=s.gamma2, fisher=form)
    pi = control.stationary_occupation(mdp.P, r.policy)
    cost = float(np.sum(np.asarray(mdp.c) * pi))
    info = {
        "problem": s.problem,
        "solver": "bcd",
        "status": r.status,
        "converged": bool(r.converged),
        "iterations": int(r.iterations),
        "gamma1": s.gamma1,
        "gamma2": s.gamma2,
        "form": form,
        "residual": float(r.residual),
        "cost_perturbation": (cost - float(p0.cost)) / float(p0.cost),
    }
    if s.problem == "state_action_cost":
        info["cost_change"] = float(r.cost_change)
    else:
        info |= {
            "transition_perturbation": float(r.transition_perturbation),
            "solver_cost_perturbation": float(r.cost_perturbation),
        }
    return Plan(pi, r.policy, cost, info), r


def solve_plans(
    mdp: control.MDP,
    *,
    budget: float = 0.2,
    fisher_form: str = "exact",
    pi_min: float = 0.0,
    settings: MaskingSettings | None = None,
) -> dict[str, Plan]:
    """``{"unmasked": LP plan (eq:LPPrim), "masked": :func:`solve_masked`}``; without
    ``settings``, eq:ECCMLog1 at ``budget`` by CCP: min log det F(fisher_form) s.t. c.pi
    <= (1 + budget) c.pi0. A budget beyond b_max cannot lower log det F further: the
    unconstrained minimiser is returned, flagged ``budget_clipped_to_b_max``."""
    if settings is None:
        settings = MaskingSettings(budget=budget, fisher_form=fisher_form, pi_min=pi_min)
    p0 = control.solve_plan(mdp)
    return {"unmasked": _lp_plan(p0), "masked": solve_masked(mdp, p0, settings)[0]}


def scenario_plans(emp: control.EmpiricalMDP, control_section, seed: int = 0) -> dict[str, Plan]:
    """:func:`solve_plans` with the scenario's ``[control]`` (:meth:`MaskingSettings.
    from_control`; ``seed`` draws the multistart's starts)."""
    return solve_plans(emp.mdp(), settings=MaskingSettings.from_control(control_section, seed))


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
    emp: control.EmpiricalMDP, control_section, masked_policy: np.ndarray, seed: int = 0
) -> list[dict]:
    """The masked plan (same settings) for other Dirichlet concentrations alpha (same
    counts)."""
    out = []
    for a in PRIOR_SWEEP:
        P = control.dirichlet_mean(emp.counts, a)
        plans = scenario_plans(dataclasses.replace(emp, P=P), control_section, seed)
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


@dataclass(frozen=True)
class ExplorationAnalysis:
    """Steps 3-4 of the pipeline on the exploration's transitions (module doc)."""

    emp: Any
    tests: dict
    masking: MaskingSettings
    plans: dict
    logdets: dict
    prior_sensitivity: list
    warnings: tuple
    state: Any = None


def analyse_exploration(
    tr: Transitions,
    control_section,
    seed: int,
    *,
    level: float,
    min_pair_visits: int,
    prior_sweep: bool = True,
    tick: Callable[[], None] | None = None,
    state_design: bool = False,
) -> ExplorationAnalysis:
    """The empirical MDP, its Markov tests, the plans of ``[control]`` (the multistart's
    starts drawn from ``seed``), log det F and the prior sweep (``prior_sweep``; else
    empty), with the warnings of the tests and solvers (:mod:`sim.analysis.checks`).
    ``tick()`` after each of these four steps (a progress bar)."""
    step = tick or (lambda: None)
    c = control_section
    smap = None
    if c.state.features or state_design:
        emp, smap = state_mdp(tr, c, seed, level=level, min_pair_visits=min_pair_visits)
        tests = {k: control.MarkovTest(**smap.markov[k]) for k in ("order", "previous_action")}
        step()
    else:
        emp = estimate_mdp(tr, c, level=level, min_pair_visits=min_pair_visits)
        step()
        tests = markov_tests(tr, emp.bin_map, emp.n_states, emp.n_actions)
    step()
    plans = scenario_plans(emp, c, seed)
    step()
    sens = prior_sensitivity(emp, c, plans["masked"].policy, seed) if prior_sweep else []
    step()
    return ExplorationAnalysis(
        emp,
        tests,
        MaskingSettings.from_control(c, seed),
        plans,
        logdets(plans, emp.P),
        sens,
        tuple(state_warnings(smap) + markov_warnings(tests, level) + solver_warnings(plans)),
        smap,
    )


def state_mdp(
    tr: Transitions, control_section, seed: int, *, level: float, min_pair_visits: int
) -> tuple[control.EmpiricalMDP, Any]:
    """The state of ``[control.state]`` (:func:`sim.analysis.state.design_state`, its
    bootstrap drawn from the run's ``state`` stream) and the empirical MDP on it. The MDP's
    ``bins`` are the SINR bins that represent its states (the most visited of each state's
    core, repeated across the states of one bin) and ``bin_map`` the SINR-only projection
    (bin -> the most visited state of its core); the states themselves come from
    :class:`sim.analysis.state.StateMap`."""
    c = control_section
    if tr.raw is None:
        raise ValueError(
            f"control.state.features = {list(c.state.features)} needs the epochs' features "
            "(tracks, dwells); these transitions carry SINR bins only"
        )
    smap = design_state(
        tr.bins,
        tr.actions,
        tr.raw,
        c.state,
        n_bins=c.n_states,
        action_labels=tuple(c.actions),
        min_pair_visits=min_pair_visits,
        rng=streams(seed)["state"],
    )
    states = smap.states(tr.bins, tr.raw)
    joint = dataclasses.replace(tr, bins=states, raw=None)
    emp = estimate_mdp(joint, c, level=level, min_pair_visits=min_pair_visits, n_bins=smap.n_states)
    biggest = smap.biggest[smap.bin_map]  # grid bin -> its core's most visited state
    visits = np.bincount(tr.bins[:-1], minlength=c.n_states)
    emp = dataclasses.replace(emp, bins=smap.state_bin.copy(), bin_map=biggest, bin_visits=visits)
    return emp, smap
