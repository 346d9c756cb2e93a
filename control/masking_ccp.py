r"""Convex–concave procedure (CCP) for the masking problems (DESIGN §5, eq:ECCMLog1).

With L(pi) = a sum_j log pi_X(j) + b sum log pi(i,u) split into its convex part
L_vex (terms with negative coefficients) and concave part L_cave (positive coefficients),
one CCP step at the iterate x_k solves the convex problem

    budget:  min_x  grad L_cave(x_k) . x + L_vex(x)
             s.t.   x in the occupation polytope, x >= pi_min, c0 . x <= B
    gamma:   min_x  (c0 . x - c0 . pi0)^2 + gamma [grad L_cave(x_k) . x + L_vex(x)]
             s.t.   x in the occupation polytope, x >= pi_min

with cvxpy + Clarabel (exponential cone for -log). The linearisation majorises the concave
part, so the true objective never increases (Lipp & Boyd 2016, "Variations and extension of
the convex–concave procedure", Optim. Eng. 17); a fixed point is a KKT point of the original
problem. The problems are built once with cvxpy Parameters (DPP) and re-solved along a front.

When b = 0 and a > 0 (the paper's form) every step is an LP and the iterates are vertices of
the cost-sliced polytope; :mod:`control.masking_edges` then searches neighbouring edges.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.linalg import null_space

from .masking_common import DC, Polytope

#: Clarabel settings for the convex subproblems (tighter than its defaults, so that the
#: CCP's objective decrease is not buried in solver noise).
CLARABEL_SETTINGS = {
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
    "max_iter": 200,
}
#: Fallback for a step whose answer failed or broke the constraints.
TIGHT_SETTINGS = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "max_iter": 400,
    "static_regularization_constant": 1e-9,
}


@dataclass(frozen=True, eq=False)
class CCPRun:
    """One CCP run. x (X*U,), objective value at x, iterations, converged, status text,
    multiplier of the budget constraint (budget mode with a budget, else NaN)."""

    x: np.ndarray
    objective: float
    iterations: int
    converged: bool
    status: str
    multiplier: float


class CCPSolver:
    """CCP for one masking problem: DC objective ``dc`` over ``poly``.

    mode : "budget" (min L s.t. c0 . x <= B, B a Parameter; B = None drops the constraint
        by setting it above max c0) or "gamma" (min (c0 . x - cost0)^2 + gamma L).
    pi_min : floor on every pi(i,u) (0 = none).
    """

    def __init__(
        self, poly: Polytope, dc: DC, *, cost0: float, mode: str, pi_min: float = 0.0
    ) -> None:
        if mode not in ("budget", "gamma"):
            raise ValueError(f"CCP mode must be 'budget' or 'gamma', got {mode!r}")
        self.poly, self.dc, self.cost0, self.mode, self.pi_min = poly, dc, cost0, mode, pi_min
        n = poly.n
        x = cp.Variable(n, name="pi")
        self._w = cp.Parameter(n, name="w")
        A_eq, b_eq = poly.equality(drop_redundant=True)  # a redundant row hurts accuracy
        cons = [A_eq @ x == b_eq, x >= pi_min]
        vex_b = cp.Parameter(nonneg=True, name="vex_b")
        vex_a = cp.Parameter(nonneg=True, name="vex_a")
        self._vex_b, self._vex_a = vex_b, vex_a
        obj = self._w @ x
        if dc.convex_b > 0:
            obj = obj + vex_b * cp.sum(-cp.log(x))
        if dc.convex_a > 0:
            obj = obj + vex_a * cp.sum(-cp.log(poly.S @ x))
        self._budget = None
        if mode == "budget":
            # c0 . x <= (1 + b) cost0 written as ((c0 - cost0) / cost0) . x <= b (sum x = 1),
            # which keeps small budgets well conditioned
            self._B = cp.Parameter(name="b")
            self._ctil = (poly.c - cost0) / cost0
            self._budget = self._ctil @ x <= self._B
            cons.append(self._budget)
        else:
            obj = obj + cp.square(poly.c @ x - cost0)
        self._x = x
        self._problem = cp.Problem(cp.Minimize(obj), cons)
        assert self._problem.is_dcp(dpp=True)

    # -- the true objective ---------------------------------------------------------------
    def objective(self, x: np.ndarray, gamma: float | None = None) -> float:
        """Budget mode: L(x). Gamma mode: (c0 . x - cost0)^2 + gamma L(x)."""
        L = self.dc.value(x, self.poly.n_states)
        if self.mode == "budget":
            return L
        return float((self.poly.c @ x - self.cost0) ** 2 + gamma * L)

    def _step(self, x: np.ndarray, gamma: float) -> tuple[np.ndarray | None, str, float]:
        """One CCP step from x; on a failed or inaccurate-and-infeasible answer, the step is
        solved once more with TIGHT_SETTINGS. Returns (x_new or None, status, lambda)."""
        scale = 1.0 if self.mode == "budget" else gamma
        self._w.value = scale * self.dc.concave_grad(x, self.poly.n_states)
        self._vex_b.value = scale * self.dc.convex_b
        self._vex_a.value = scale * self.dc.convex_a
        out = self._solve(CLARABEL_SETTINGS)
        if out[0] is None:
            out = self._solve(TIGHT_SETTINGS)
        return out

    def _solve(self, settings: dict) -> tuple[np.ndarray | None, str, float]:
        try:
            with warnings.catch_warnings():  # an inaccurate answer is checked below instead
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self._problem.solve(solver=cp.CLARABEL, **settings)
        except cp.SolverError as exc:
            return None, f"solver_error: {exc}", np.nan
        status = self._problem.status
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._x.value is None:
            return None, str(status), np.nan
        lam = np.nan
        x_new = np.clip(np.asarray(self._x.value, dtype=float), max(self.pi_min, 0.0), None)
        x_new = x_new / x_new.sum()
        if self._budget is not None:
            lam = float(self._budget.dual_value) / self.cost0
            excess = self._ctil @ x_new - self._B.value
            if excess > 1e-5 * max(self._B.value, 1e-12):
                return None, f"{status} with the budget violated by {excess:.3g}", np.nan
        gap = np.max(np.abs(self.poly.E @ x_new))
        if gap > 1e-4:
            return None, f"{status} with the balance violated by {gap:.3g}", np.nan
        return x_new, str(status), lam

    def run(
        self,
        x_start: np.ndarray,
        *,
        budget_cost: float | None = None,
        gamma: float | None = None,
        max_iter: int = 300,
        rtol: float = 1e-9,
    ) -> CCPRun:
        """Iterate from ``x_start`` (X*U,; only its concave gradient is used, so a vertex
        such as pi0 is a valid start) until the objective decrease is <= rtol*max(1,|f|)
        on two consecutive steps, or ``max_iter``."""
        if self.mode == "gamma" and (gamma is None or not gamma > 0):
            raise ValueError(f"gamma must be > 0, got {gamma!r}")
        if self.mode == "budget":
            top = float(np.max(self._ctil)) + 1.0  # no budget: a bound that never binds
            self._B.value = top if budget_cost is None else budget_cost / self.cost0 - 1.0
        x = np.asarray(x_start, dtype=float).copy()
        if self.pi_min > 0:  # linearise at a point of the floored box (pi0 has zeros)
            x = np.maximum(x, self.pi_min)
        f = self.objective(x, gamma)
        lam, quiet, status = np.nan, 0, "max_iter"
        for k in range(1, max_iter + 1):
            x_new, st, lam_new = self._step(x, gamma)
            if x_new is None:
                return CCPRun(x, f, k, False, f"subproblem {st}", lam)
            f_new = self.objective(x_new, gamma)
            decrease = f - f_new if np.isfinite(f) else np.inf
            x, lam = x_new, lam_new
            f = f_new
            quiet = quiet + 1 if abs(decrease) <= rtol * max(1.0, abs(f)) else 0
            if quiet >= 2:
                return CCPRun(x, f, k, True, "converged", lam)
        return CCPRun(x, f, max_iter, False, status, lam)


def newton_polish(
    poly: Polytope,
    dc: DC,
    x: np.ndarray,
    *,
    budget_cost: float | None,
    gamma: float | None,
    cost0: float,
    max_iter: int = 30,
) -> np.ndarray | None:
    """Newton's method on the KKT equations at an interior CCP answer x (X*U,; all x > 0).

    Equations: grad f(x) + A^T nu + lam c = 0, A x = (0, 1), and c . x = budget_cost when
    the budget is active (|c . x / budget_cost - 1| <= 1e-6); f = L (gamma None) or
    (c . x - cost0)^2 + gamma L. Hessian of L: -a S^T diag(1/pi_X^2) S - b diag(1/pi^2).
    Steps are halved to keep x > 0 and to decrease the residual. Returns the polished x, or
    None when Newton does not reach a residual below 1e-12 (relative), lam turns < 0, or the
    Hessian is not positive definite on the tangent space of the constraints (a saddle).
    """
    x = np.asarray(x, dtype=float).copy()
    if np.any(x <= 0):
        return None
    A, rhs = poly.equality(drop_redundant=True)
    c = poly.c
    X = poly.n_states
    active = budget_cost is not None and abs(c @ x / budget_cost - 1.0) <= 1e-6
    G = np.vstack([A, c[None]]) if active else A
    g_rhs = np.append(rhs, budget_cost) if active else rhs

    def grad_hess(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        px = poly.S @ x
        g = dc.grad(x, X)
        H = -dc.a * (poly.S.T * (1.0 / px**2)) @ poly.S - np.diag(dc.b / x**2)
        if gamma is not None:
            g = 2.0 * (c @ x - cost0) * c + gamma * g
            H = 2.0 * np.outer(c, c) + gamma * H
        return g, H

    g, H = grad_hess(x)
    mult = np.linalg.lstsq(G.T, -g, rcond=None)[0]

    def residual(x, mult, g) -> np.ndarray:
        return np.concatenate([g + G.T @ mult, G @ x - g_rhs])

    r = residual(x, mult, g)
    scale = max(1.0, float(np.max(np.abs(g))))
    m = G.shape[0]
    for _ in range(max_iter):
        if np.max(np.abs(r)) <= 1e-13 * scale:
            break
        K = np.block([[H, G.T], [G, np.zeros((m, m))]])
        try:
            step = np.linalg.solve(K, -r)
        except np.linalg.LinAlgError:
            return None
        dx, dm = step[: poly.n], step[poly.n :]
        t = 1.0
        while t > 1e-8:
            xn = x + t * dx
            if np.all(xn > 0):
                gn, Hn = grad_hess(xn)
                rn = residual(xn, mult + t * dm, gn)
                if np.linalg.norm(rn) < np.linalg.norm(r):
                    break
            t *= 0.5
        else:
            return None
        x, mult, g, H, r = xn, mult + t * dm, gn, Hn, rn
    if np.max(np.abs(r)) > 1e-12 * scale:
        return None
    if active and mult[-1] < 0:
        return None
    # second-order sufficient condition: H positive definite on the tangent space of G
    Z = null_space(G)
    if Z.shape[1] and np.linalg.eigvalsh(Z.T @ H @ Z)[0] <= 0:
        return None
    return x


def gamma_step(poly, dc, x0: np.ndarray, gamma: float, cost0: float):
    """The pi-step of the block coordinate descents (Algorithms 1 and 2): the CCP at fixed
    gamma from ``x0``, then the Newton polish where it lowers the objective (DC forms with a
    convex -log pi part only). Returns ``(x, run)``; check ``run`` for a failed subproblem."""
    solver = CCPSolver(poly, dc, cost0=cost0, mode="gamma")
    run = solver.run(x0, gamma=gamma)
    x = run.x
    if dc.b < 0:
        xp = newton_polish(poly, dc, x, budget_cost=None, gamma=gamma, cost0=cost0)
        if xp is not None and solver.objective(xp, gamma) <= run.objective:
            x = xp
    return x, run
