r"""The sensing plan by policy iteration (Howard 1960; Puterman 1994, §8.6 and §9.2).

Exact for the average-cost MDP (eq:cost, eq:optpolicy), whatever its chain structure:

1. *Evaluation*: for the deterministic policy d, the gain g (X,) and a bias h (X,) of its
   chain P_d (``control.chains.evaluate_chain``: one linear solve when P_d is unichain, a
   solve per closed class plus one for the transient states otherwise).
2. *Improvement* (Puterman's multichain rule, Alg. 9.2.1): where some action has a strictly
   smaller P(u) g, take it (only possible when g is not constant); otherwise, among the
   actions with the smallest P(u) g, take the one with a strictly smaller
   c(i,u) + sum_j P_ij(u) h(j). An action is kept unless another is better by more than
   ``1e-12 * max|q|`` (no cycling on round-off ties).
3. Stop when nothing changes: (g, h) then solve the optimality equations, so d is optimal
   from every start state; with a unichain d (the usual case: every P entry of an empirical
   MDP is > 0) g is the constant g* and min(T h - h) >= g - gap with gap =
   max_i (q_d(i) - min_u q(i,u)) <= 1e-12 max|q| (reported).

For a unichain MDP this is plain Howard iteration (one solve per step); the multichain
steps only run when a policy on the way has several closed classes. Whether an MDP is
unichain cannot be checked in polynomial time (Tsitsiklis 2007), so the structure is
detected per policy, and the result states it (``policy_chain``, ``gains``).

The plan returned is eq:LPPrim's optimum: the occupation measure of the optimal policy's
cheapest closed class (the only one when it is unichain), with exact zeros elsewhere. At the
states it never visits the policy's action is the improvement step's (optimal from there).
"""

from __future__ import annotations

import time

import numpy as np

from .chains import class_occupation, evaluate_chain
from .mdp import MDP
from .plan_types import PlanResult, PlanSolverError

#: Relative tolerance of a strict improvement (times max |q|, at least 1).
IMPROVEMENT_TOL = 1e-12


def policy_iteration(mdp: MDP, *, max_iter: int = 1000) -> PlanResult:
    """The optimal average-cost plan of ``mdp`` by policy iteration (see module doc).

    max_iter : raise PlanSolverError if the policy still changes after this many steps
        (Howard iteration typically needs 3-10 steps at |X| <= 200).
    Starts from the myopic policy argmin_u c(i,u).
    """
    if max_iter < 1:
        raise ValueError(f"policy_iteration: max_iter must be >= 1, got {max_iter!r}")
    t0 = time.perf_counter()
    P, c = mdp.P, mdp.c
    n_states, n_actions = mdp.n_states, mdp.n_actions
    rows = np.arange(n_states)
    actions = np.argmin(c, axis=1)
    multichain_steps = 0
    iteration = 0
    while True:
        iteration += 1
        if iteration > max_iter:
            raise PlanSolverError(
                f"policy_iteration: the policy still changes after {max_iter} steps "
                "(raise max_iter, or check the costs for ties at round-off scale)"
            )
        P_d = P[actions, rows, :]  # row i is P[d(i), i, :]
        values = evaluate_chain(P_d, c[rows, actions])
        g, h = values.gain, values.bias
        if not values.unichain:
            multichain_steps += 1
            Pg = np.einsum("uij,j->iu", P, g)
            tol_g = IMPROVEMENT_TOL * max(1.0, float(np.abs(Pg).max()))
            best_g = Pg.min(axis=1)
            better = Pg[rows, actions] > best_g + tol_g
            if np.any(better):
                actions = np.where(better, np.argmin(Pg, axis=1), actions)
                continue
            admissible = Pg <= best_g[:, None] + tol_g
        else:
            admissible = None  # g constant: P(u) g = g for every u
        q = c + np.einsum("uij,j->iu", P, h)
        tol = IMPROVEMENT_TOL * max(1.0, float(np.abs(q).max()))
        q_adm = q if admissible is None else np.where(admissible, q, np.inf)
        best = q_adm.min(axis=1)
        current = q[rows, actions]
        better = current > best + tol
        if not np.any(better):
            break
        actions = np.where(better, np.argmin(q_adm, axis=1), actions)
    # eq:LPPrim's optimum: the cheapest closed class of the optimal policy (ties: the class
    # with the smallest state)
    cheapest = min(values.classes, key=lambda s: float(g[s[0]]))
    policy = np.eye(n_actions)[actions]
    pi = class_occupation(P, policy, cheapest)
    gain = float(g[cheapest[0]])
    for a in (policy, pi, h, g):
        a.setflags(write=False)
    return PlanResult(
        pi=pi,
        policy=policy,
        cost=float(np.sum(c * pi)),
        status="optimal",
        lp_cost=None,
        bias=h,
        gain=gain,
        deterministic=True,
        purified=True,
        actions=actions,
        method="policy_iteration",
        policy_chain="unichain" if values.unichain else "multichain",
        gains=g,
        solver_stats={
            "iterations": iteration,
            "solve_time_s": time.perf_counter() - t0,
            "optimality_gap_bound": float(np.max(current - best)),
            "multichain_steps": multichain_steps,
        },
    )
