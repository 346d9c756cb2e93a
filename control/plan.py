r"""The sensing plan: the occupation-measure LP (eq:LPPrim) and relative value iteration.

Two independent algorithms for the average-cost MDP (eq:cost, eq:optpolicy):

* :func:`solve_plan` solves eq:LPPrim with cvxpy + Clarabel over the occupation measure
  pi (X, U)::

      min_pi  sum_{i,u} c(i,u) pi(i,u)
      s.t.    pi >= 0,   sum_u pi(j,u) = sum_{i,u} P_ij(u) pi(i,u)  (j in X),   sum pi = 1

  An interior-point solver returns tiny positive values (~1e-10) where the optimal vertex
  has exact zeros (DESIGN §5). When the plan is deterministic up to ``purify_tol`` the
  result is *purified*: the deterministic policy is read off, its stationary law is solved
  exactly from P, and that vertex (with exact zeros) is returned, after checking that its
  cost equals the LP optimum. The duals of the balance constraints are the relative values
  (bias) h of the average-cost optimality equation g + h(i) = min_u c(i,u) + sum_j P_ij(u) h(j).

* :func:`relative_value_iteration` iterates h <- T h - (T h)(ref) on the aperiodic
  transform P_tau = tau P + (1 - tau) I (same optimal policies and average cost; Puterman
  1994, §8.5.4) until the span of T h - h is below ``tol``; min(Th - h) <= g <= max(Th - h).

For unichain MDPs the LP optimum equals the RVI average cost (Puterman 1994, Thm. 8.8.2).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from .fisher import policy_from_occupation
from .mdp import MDP

#: Clarabel tolerances used by :func:`solve_plan` (tighter than the defaults so that the LP
#: agrees with relative value iteration to 1e-8 before purification).
CLARABEL_SETTINGS: dict[str, float] = {
    "tol_gap_abs": 1e-11,
    "tol_gap_rel": 1e-11,
    "tol_feas": 1e-11,
}


class PlanSolverError(RuntimeError):
    """The LP did not reach an optimal status, or RVI did not converge."""


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A sensing plan from :func:`solve_plan`.

    pi : (X, U) occupation measure (purified vertex when ``purified``).
    policy : (X, U) mu(u|i) = pi(i,u) / pi_X(i); at states the plan never visits
        (pi_X = 0) the action that is optimal there (policy improvement with the plan's exact
        relative values), one-hot.
    cost : average cost sum c * pi of the returned ``pi``.
    status : cvxpy status string ("optimal"; other statuses raise).
    lp_cost : the LP's objective value as returned by the solver (before purification).
    bias : (X,) relative values h from the balance duals, h[0] = 0 (unique on the states
        the plan visits; at unvisited states the dual is only an upper bound).
    gain : average cost g from the normalisation dual (equals ``cost`` at optimum).
    deterministic : every state's mass is on one action (within ``purify_tol``).
    purified : ``pi`` was replaced by the exact vertex of the deterministic policy.
    actions : (X,) int, the chosen action per state (argmax of the policy).
    solver_stats : number of iterations and solve time [s] reported by the solver.
    """

    pi: np.ndarray
    policy: np.ndarray
    cost: float
    status: str
    lp_cost: float
    bias: np.ndarray
    gain: float
    deterministic: bool
    purified: bool
    actions: np.ndarray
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
        """Solve for ``mdp`` (same sizes as the LP was built for); ``purify_tol`` and the
        extra keyword settings (Clarabel's) as in :func:`solve_plan`. Raises PlanSolverError."""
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


def solve_plan(mdp: MDP, *, purify_tol: float = 1e-6, **settings: float) -> PlanResult:
    """Solve eq:LPPrim for ``mdp`` with cvxpy + Clarabel (see module doc).

    purify_tol : a state counts as deterministic when one action holds at least
        1 - purify_tol of its mass; when all states do, pi is replaced by its exact vertex.
    settings : extra Clarabel settings (override :data:`CLARABEL_SETTINGS`).

    Raises PlanSolverError when the status is not optimal. For repeated solves of the same
    size use :class:`PlanLP` (cvxpy Parameters; no re-canonicalisation).
    """
    return PlanLP(n_states=mdp.n_states, n_actions=mdp.n_actions).solve(
        mdp, purify_tol=purify_tol, **settings
    )


def stationary_occupation(P: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """Occupation measure pi (X, U) of a stationary policy mu (X, U) under P (U, X, X).

    Solves pi_X (I - P_mu) = 0, sum pi_X = 1 with P_mu[i, j] = sum_u mu(u|i) P_ij(u), then
    pi(i,u) = pi_X(i) mu(u|i). Requires P_mu unichain (a unique stationary law); states
    outside its recurrent class get exactly 0.
    """
    P = np.asarray(P, dtype=float)
    policy = np.asarray(policy, dtype=float)
    n_states = P.shape[1]
    P_mu = np.einsum("iu,uij->ij", policy, P)
    lhs = np.vstack([(np.eye(n_states) - P_mu).T, np.ones((1, n_states))])
    rhs = np.zeros(n_states + 1)
    rhs[-1] = 1.0
    pi_x, _, rank, _ = np.linalg.lstsq(lhs, rhs, rcond=None)
    resid = np.abs(lhs @ pi_x - rhs).max()
    if rank < n_states or resid > 1e-9:
        raise ValueError(
            f"stationary_occupation: no unique stationary law (rank {rank} of {n_states}, "
            f"residual {resid:.3g}); the policy's chain is not unichain"
        )
    # Transient states have exactly zero mass: keep only the closed class reachable (through
    # P_mu > 0) from the state with the largest mass, so rounding residue (~1e-16) is not
    # mistaken for a visited state.
    recurrent = np.zeros(n_states, dtype=bool)
    frontier = [int(np.argmax(pi_x))]
    recurrent[frontier] = True
    while frontier:
        reach = np.any(P_mu[frontier] > 0, axis=0) & ~recurrent
        recurrent |= reach
        frontier = list(np.flatnonzero(reach))
    pi_x = np.where(recurrent, np.clip(pi_x, 0.0, None), 0.0)
    pi_x /= pi_x.sum()
    return pi_x[:, None] * policy


def evaluate_policy(P: np.ndarray, c: np.ndarray, policy: np.ndarray) -> tuple[float, np.ndarray]:
    """Gain g and relative values h (h[0] = 0) of a stationary policy mu (X, U).

    Solves the Poisson equation g + h(i) = c_mu(i) + sum_j P_mu(i,j) h(j) (Puterman 1994,
    §8.2) with c_mu(i) = sum_u mu(u|i) c(i,u); requires P_mu unichain.
    """
    P = np.asarray(P, dtype=float)
    policy = np.asarray(policy, dtype=float)
    n_states = P.shape[1]
    P_mu = np.einsum("iu,uij->ij", policy, P)
    c_mu = np.sum(policy * np.asarray(c, dtype=float), axis=1)
    # unknowns (h_1..h_{X-1}, g) with h_0 = 0: (I - P_mu) h + g 1 = c_mu
    lhs = np.concatenate([(np.eye(n_states) - P_mu)[:, 1:], np.ones((n_states, 1))], axis=1)
    sol = np.linalg.solve(lhs, c_mu)
    return float(sol[-1]), np.concatenate([[0.0], sol[:-1]])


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
        vertex = stationary_occupation(mdp.P, policy)
        vertex_cost = float(np.sum(mdp.c * vertex))
        if abs(vertex_cost - lp_cost) <= 1e-6 * max(1.0, abs(lp_cost)):
            pi, purified = vertex, True
            unvisited = vertex.sum(axis=1) == 0.0
    if np.any(unvisited):
        policy = _improve_unvisited(mdp, policy, unvisited)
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
        solver_stats=solver_stats,
    )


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
