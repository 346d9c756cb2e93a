r"""The sensing plan as the occupation-measure LP eq:LPPrim (cvxpy + Clarabel).

:class:`PlanLP` solves, over the occupation measure pi (X, U)::

    min_pi  sum_{i,u} c(i,u) pi(i,u)
    s.t.    pi >= 0,   sum_u pi(j,u) = sum_{i,u} P_ij(u) pi(i,u)  (j in X),   sum pi = 1

An interior-point solver returns tiny positive values (~1e-10) where the optimal vertex has
exact zeros (DESIGN §5). When the plan is deterministic up to ``purify_tol`` the result is
*purified*: the deterministic policy is read off, its stationary law is solved exactly from
P, and that vertex (with exact zeros) is returned, after checking that its cost equals the
LP optimum. The duals of the balance constraints are the relative values (bias) h of the
average-cost optimality equation g + h(i) = min_u c(i,u) + sum_j P_ij(u) h(j). At states the
plan never visits the action comes from policy improvement with the plan's exact relative
values (:func:`_improve_unvisited`).

``control.solve_plan`` uses policy iteration by default (``control.policy_iteration``, the
same optimum 40-250x faster in CPU time, ``benchmarks/bench_plan.py``); the LP is its cross-check
(``solve_plan(mdp, method="lp")``).
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np

from .chains import class_occupation, closed_classes, evaluate_policy, policy_chain
from .fisher import policy_from_occupation
from .mdp import MDP
from .plan_types import PlanResult, PlanSolverError

#: Clarabel tolerances used by :class:`PlanLP` (tighter than the defaults so that the LP
#: agrees with relative value iteration to 1e-8 before purification).
CLARABEL_SETTINGS: dict[str, float] = {
    "tol_gap_abs": 1e-11,
    "tol_gap_rel": 1e-11,
    "tol_feas": 1e-11,
}


class PlanLP:
    """eq:LPPrim built once for (X, U) with cvxpy Parameters for c and P (DPP), re-solvable.

    >>> lp = PlanLP(n_states=10, n_actions=4)
    >>> result = lp.solve(mdp)          # doctest: +SKIP
    """

    def __init__(self, *, n_states: int, n_actions: int) -> None:
        if n_states < 1 or n_actions < 1:
            raise ValueError(f"PlanLP: need n_states, n_actions >= 1, got {n_states}, {n_actions}")
        self.n_states, self.n_actions = n_states, n_actions
        XU = n_states * n_actions
        self._pi = cp.Variable(XU, nonneg=True, name="pi")  # pi.ravel(), m = i*U + u
        self._c = cp.Parameter(XU, name="c")
        # inflow[j] = sum_{i,u} P[u,i,j] pi[i,u] = (Pt @ pi)[j], Pt[j, i*U+u] = P[u,i,j]
        self._Pt = cp.Parameter((n_states, XU), name="P_flat")
        # outflow[j] = sum_u pi[j,u] = (S @ pi)[j]
        S = np.kron(np.eye(n_states), np.ones((1, n_actions)))
        self._balance = (S - self._Pt) @ self._pi == 0
        self._norm = cp.sum(self._pi) == 1
        self._problem = cp.Problem(cp.Minimize(self._c @ self._pi), [self._balance, self._norm])

    def solve(self, mdp: MDP, *, purify_tol: float = 1e-6, **settings: float) -> PlanResult:
        """Solve for ``mdp`` (same sizes as the LP was built for).

        purify_tol : a state counts as deterministic when one action holds at least
            1 - purify_tol of its mass; when all states do, pi is replaced by its exact vertex.
        settings : extra Clarabel settings (override :data:`CLARABEL_SETTINGS`).

        Raises PlanSolverError when the status is not optimal.
        """
        if (mdp.n_states, mdp.n_actions) != (self.n_states, self.n_actions):
            raise ValueError(
                f"PlanLP built for (X, U) = ({self.n_states}, {self.n_actions}), "
                f"got an MDP with ({mdp.n_states}, {mdp.n_actions})"
            )
        self._c.value = mdp.c.ravel()
        self._Pt.value = np.transpose(mdp.P, (2, 1, 0)).reshape(self.n_states, -1)
        opts = {**CLARABEL_SETTINGS, **settings}
        # cvxpy warns "Solution may be inaccurate" for inaccurate statuses; those raise below
        # with the status, so the warning is recorded into the error instead of emitted.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                self._problem.solve(solver=cp.CLARABEL, **opts)
            except cp.error.SolverError as exc:
                raise PlanSolverError(f"eq:LPPrim: Clarabel failed: {exc}") from exc
        status = self._problem.status
        if status != cp.OPTIMAL:
            notes = "; ".join(str(w.message) for w in caught)
            raise PlanSolverError(
                f"eq:LPPrim: solver status {status!r} (expected 'optimal'); "
                f"is the MDP unichain and are the costs finite? {notes}".rstrip()
            )
        for w in caught:  # an optimal solve's warnings are passed on unchanged
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        lp_cost = float(self._problem.value)
        raw = np.asarray(self._pi.value, dtype=float).reshape(self.n_states, self.n_actions)
        # Dual signs: cvxpy's Lagrangian is c.pi + y_bal.(S - Pt) pi + y_norm (sum pi - 1), so
        # with h = -y_bal and g = -y_norm the dual feasibility reads g + h(i) <= c + P h.
        h = -np.asarray(self._balance.dual_value, dtype=float)
        gain = -float(self._norm.dual_value)
        stats = self._problem.solver_stats
        solver_stats = {
            "iterations": getattr(stats, "num_iters", None),
            "solve_time_s": getattr(stats, "solve_time", None),
        }
        return _finish(mdp, raw, lp_cost, status, h - h[0], gain, purify_tol, solver_stats)


def _improve_unvisited(mdp: MDP, policy: np.ndarray, unvisited: np.ndarray) -> np.ndarray:
    """Policy-improvement steps (Howard) restricted to the states the plan never visits.

    Changing the action of an unvisited state leaves the recurrent class, pi and the cost
    unchanged, so only those rows are improved, until no strict improvement remains.
    """
    policy = policy.copy()
    eye = np.eye(mdp.n_actions)
    for _ in range(mdp.n_states + 1):
        _, h = evaluate_policy(mdp.P, mdp.c, policy)
        q = mdp.c + np.einsum("uij,j->iu", mdp.P, h)
        tol = 1e-12 * max(1.0, float(np.abs(q).max()))
        current = np.sum(policy * q, axis=1)
        better = unvisited & (current > q.min(axis=1) + tol)
        if not np.any(better):
            break
        policy[better] = eye[np.argmin(q[better], axis=1)]
    return policy


def _finish(
    mdp: MDP,
    raw: np.ndarray,
    lp_cost: float,
    status: str,
    bias: np.ndarray,
    gain: float,
    purify_tol: float,
    solver_stats: dict,
) -> PlanResult:
    eye = np.eye(mdp.n_actions)
    raw = np.clip(raw, 0.0, None)
    raw /= raw.sum()
    pi_x = raw.sum(axis=1)
    # States with (numerically) no mass are not visited by the plan: start from the greedy
    # action of the LP duals there (improved below with the plan's exact relative values).
    unvisited = pi_x <= purify_tol * pi_x.max()
    q = mdp.c + np.einsum("uij,j->iu", mdp.P, bias)
    actions = np.where(unvisited, np.argmin(q, axis=1), np.argmax(raw, axis=1))
    share = raw[np.arange(mdp.n_states), actions] / np.where(pi_x > 0, pi_x, 1.0)
    deterministic = bool(np.all(share[~unvisited] >= 1.0 - purify_tol))
    pi, purified = raw, False
    policy = policy_from_occupation(raw)
    policy[unvisited] = eye[actions[unvisited]]
    if deterministic:
        policy = eye[actions]
        # the vertex: the stationary law of the closed class holding the LP's mass (the only
        # class when the policy is unichain)
        P_mu = policy_chain(mdp.P, policy)
        mass_class = max(closed_classes(P_mu), key=lambda s: float(raw[s].sum()))
        vertex = class_occupation(mdp.P, policy, mass_class)
        vertex_cost = float(np.sum(mdp.c * vertex))
        if abs(vertex_cost - lp_cost) <= 1e-6 * max(1.0, abs(lp_cost)):
            pi, purified = vertex, True
            unvisited = vertex.sum(axis=1) == 0.0
    n_classes = len(closed_classes(policy_chain(mdp.P, policy)))
    if np.any(unvisited) and n_classes == 1:
        # (a multichain plan keeps the duals' greedy action at unvisited states: the
        # unichain improvement step does not apply; policy iteration handles that case)
        policy = _improve_unvisited(mdp, policy, unvisited)
        n_classes = len(closed_classes(policy_chain(mdp.P, policy)))
    for a in (policy, pi, bias):
        a.setflags(write=False)
    return PlanResult(
        pi=pi,
        policy=policy,
        cost=float(np.sum(mdp.c * pi)),
        status=status,
        lp_cost=lp_cost,
        bias=bias,
        gain=gain,
        deterministic=deterministic,
        purified=purified,
        actions=np.argmax(policy, axis=1),
        method="lp",
        policy_chain="unichain" if n_classes == 1 else "multichain",
        gains=None,
        solver_stats=solver_stats,
    )
