r"""The sensing plan (eq:LPPrim): policy iteration, the LP and relative value iteration.

Three independent algorithms for the average-cost MDP (eq:cost, eq:optpolicy), all
returning the same optimum (tests/control/test_plan.py checks them against each other to
1e-10, and `mfrsim plan` prints all three):

* :func:`solve_plan` (default ``method="policy_iteration"``, ``control.policy_iteration``):
  Howard's policy iteration with Puterman's multichain improvement rule; exact (one linear
  solve per step), deterministic, 40-250x faster than the cvxpy LP at 10 x 4 .. 200 x 10
  (CPU time, ``benchmarks/bench_plan.py``);
* ``solve_plan(mdp, method="lp")`` (:class:`PlanLP`, module ``plan_lp``): eq:LPPrim with
  cvxpy + Clarabel over the occupation measure, purified to its vertex;
* :func:`relative_value_iteration`: h <- T h - (T h)(ref) on the aperiodic transform
  P_tau = tau P + (1 - tau) I (same optimal policies and average cost; Puterman 1994,
  §8.5.4) until the span of T h - h is below ``tol``; min(Th - h) <= g <= max(Th - h).

Chain structure: policy iteration detects it for every policy it evaluates
(``control.chains``) and states the returned policy's (``PlanResult.policy_chain``) and the
optimal gain from each start state (``PlanResult.gains``). For unichain MDPs the LP optimum
equals the RVI average cost (Puterman 1994, Thm. 8.8.2); for a multichain MDP the LP's
optimum is the smallest optimal gain over the start states (its plan lives on the cheapest
closed class), which is what policy iteration returns as ``gain``, and RVI, which needs a
constant optimal gain, does not converge.
"""

from __future__ import annotations

import numpy as np

from .chains import evaluate_policy as evaluate_policy
from .chains import stationary_occupation as stationary_occupation
from .mdp import MDP
from .plan_lp import CLARABEL_SETTINGS as CLARABEL_SETTINGS
from .plan_lp import PlanLP as PlanLP
from .plan_types import PLAN_METHODS as PLAN_METHODS
from .plan_types import PlanResult as PlanResult
from .plan_types import PlanSolverError as PlanSolverError
from .plan_types import RVIResult as RVIResult
from .policy_iteration import policy_iteration as policy_iteration


def solve_plan(mdp: MDP, *, method: str = "policy_iteration", **options: float) -> PlanResult:
    """The optimal sensing plan of ``mdp`` (eq:LPPrim's optimum) by ``method``.

    method : "policy_iteration" (default; options: ``max_iter``) or "lp" (cvxpy + Clarabel,
        the cross-check; options: ``purify_tol`` and Clarabel settings, as
        :meth:`PlanLP.solve`; for repeated LP solves of one size build a :class:`PlanLP`).

    Raises PlanSolverError when the solver does not reach the optimum.
    """
    if method == "policy_iteration":
        return policy_iteration(mdp, **options)
    if method == "lp":
        return PlanLP(n_states=mdp.n_states, n_actions=mdp.n_actions).solve(mdp, **options)
    raise ValueError(f"solve_plan: method must be one of {PLAN_METHODS}, got {method!r}")


def relative_value_iteration(
    mdp: MDP,
    *,
    tol: float = 1e-12,
    max_iter: int = 200_000,
    tau: float = 0.5,
    ref_state: int = 0,
) -> RVIResult:
    """Average-cost relative value iteration (Puterman 1994, §8.5.5), independent of the LP.

    mdp : the MDP (unichain for the average cost to be state independent).
    tol : stop when span(T h - h) < tol (absolute, in cost units); then |g - cost| < tol/2.
    tau : aperiodicity transform P_tau = tau P + (1 - tau) I, 0 < tau <= 1 (tau = 1: none).
    ref_state : state whose relative value is pinned to 0.

    Raises PlanSolverError if the span has not fallen below ``tol`` after ``max_iter``.
    """
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"relative_value_iteration: tau must be in (0, 1], got {tau!r}")
    if not 0 <= ref_state < mdp.n_states:
        raise ValueError(f"relative_value_iteration: ref_state {ref_state!r} out of range")
    P = tau * np.asarray(mdp.P) + (1.0 - tau) * np.eye(mdp.n_states)[None]
    c = np.asarray(mdp.c)
    h = np.zeros(mdp.n_states)
    lo, hi, iterations = -np.inf, np.inf, 0
    while hi - lo >= tol and iterations < max_iter:
        Th = (c + np.einsum("uij,j->iu", P, h)).min(axis=1)  # Bellman operator T h
        diff = Th - h
        lo, hi = float(diff.min()), float(diff.max())
        h = Th - Th[ref_state]
        iterations += 1
    if hi - lo >= tol:
        raise PlanSolverError(
            f"relative_value_iteration: span {hi - lo:.3g} >= tol {tol:g} after {max_iter} "
            "iterations (is the MDP unichain?)"
        )
    actions = np.argmin(c + np.einsum("uij,j->iu", P, h), axis=1)
    policy = np.eye(mdp.n_actions)[actions]
    bias = tau * h  # g + tau h = c + P (tau h): relative values of the original P
    bias = bias - bias[ref_state]
    return RVIResult(
        cost=0.5 * (lo + hi),
        cost_bounds=(lo, hi),
        bias=bias,
        policy=policy,
        actions=actions,
        iterations=iterations,
    )
