"""Result types of the sensing-plan solvers (``control.plan``): :class:`PlanResult`,
:class:`RVIResult` and :class:`PlanSolverError`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The methods of :func:`control.solve_plan`.
PLAN_METHODS = ("policy_iteration", "lp")


class PlanSolverError(RuntimeError):
    """The LP did not reach an optimal status, or policy iteration / RVI did not converge."""


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A sensing plan from :func:`control.solve_plan`.

    pi : (X, U) occupation measure (the exact vertex of the policy when ``purified``).
    policy : (X, U) mu(u|i) = pi(i,u) / pi_X(i); at states the plan never visits
        (pi_X = 0) the action that is optimal there (policy improvement with the plan's exact
        relative values), one-hot.
    cost : average cost sum c * pi of the returned ``pi``.
    status : "optimal" (other outcomes raise PlanSolverError).
    lp_cost : the LP's objective value as returned by the solver (before purification);
        None for policy iteration (no LP solved).
    bias : (X,) relative values h. Policy iteration: the exact solution of the plan's
        Poisson equation, h[0] = 0 (multichain plan: h = 0 at the first state of each
        closed class). LP: the balance duals, h[0] = 0 (unique up to a constant on the states
        the plan visits; elsewhere only a sub-solution: h - h_PI is constant on the visited
        states and at least that constant elsewhere).
    gain : average cost g (policy iteration: of the plan's cheapest closed class, which is
        eq:LPPrim's optimum; LP: the normalisation dual). Equals ``cost`` at optimum.
    deterministic : every state's mass is on one action (within ``purify_tol`` for the LP;
        always for policy iteration).
    purified : ``pi`` is the exact vertex of the deterministic policy (exact zeros): always
        for policy iteration; for the LP when its interior-point answer was replaced by it.
    actions : (X,) int, the chosen action per state (argmax of the policy).
    method : "policy_iteration" or "lp".
    policy_chain : "unichain" when the returned policy's chain has one closed class, else
        "multichain" (then ``pi`` is the law of the cheapest class; see ``gains``).
    gains : (X,) optimal average cost from each start state (policy iteration; constant
        unless the MDP is multichain with start-dependent optimum), None for the LP.
    solver_stats : iterations and solve time [s]; policy iteration adds
        ``"optimality_gap_bound"`` (max_i q_d(i) - min_u q(i,u) = g - min(T h - h), which
        bounds g - g* (the value-iteration bounds, Puterman 1994, §8.5)) and
        ``"multichain_steps"`` (iterations that needed the multichain evaluation).
    """

    pi: np.ndarray
    policy: np.ndarray
    cost: float
    status: str
    lp_cost: float | None
    bias: np.ndarray
    gain: float
    deterministic: bool
    purified: bool
    actions: np.ndarray
    method: str
    policy_chain: str
    gains: np.ndarray | None
    solver_stats: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class RVIResult:
    """Relative value iteration result.

    cost : average cost g (midpoint of the final bounds).
    cost_bounds : (lower, upper) bounds on g from min/max of T h - h.
    bias : (X,) relative values h of the *original* P (h[ref_state] = 0).
    policy : (X, U) deterministic greedy policy (one-hot).
    actions : (X,) int.
    iterations : number of Bellman updates.
    """

    cost: float
    cost_bounds: tuple[float, float]
    bias: np.ndarray
    policy: np.ndarray
    actions: np.ndarray
    iterations: int
