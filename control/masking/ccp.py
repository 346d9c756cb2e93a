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
the cost-sliced polytope; :mod:`control.masking.edges` then searches neighbouring edges.

Scaling. Each step is solved for y = x / s with s = max(x_k, SCALE_FLOOR / (X U)) (a
diagonal change of variables: the same minimiser, -log x = -log y - log s). In x the linear
term a / pi_X(i) reaches 1e5 where a state is rarely visited, the optimal pi(i,u) are
~1e-5 and the multipliers ~1e5: on a 4x4 empirical MDP with costs 1e-3..5e-2 Clarabel then
stopped at "optimal_inaccurate" (balance off by 5e-6, the budget 1e-4 short) at every
step, and the CCP wandered between -13.3 and -13.7 for 300 steps instead of descending to
-14.04. In y the linear term is a mu_k(u|i) <= a, y ~ 1 near a fixed point, and each step
is solved to "optimal" (the same model converges in 6-10 steps). The step's objective is
also divided by kappa, its largest coefficient (max of |w_s|, the -log weights and, in gamma
mode, max (c0 s)^2; the budget's multiplier is scaled back): with a = X U^2 = 3200 on a 50x8
model the y-scaled steps otherwise ended in Clarabel's "InsufficientProgress".
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .common import DC, Polytope
from .polish import newton_polish

#: Clarabel settings for the convex subproblems (tighter than its defaults, so that the
#: CCP's objective decrease is not buried in solver noise).
CLARABEL_SETTINGS = {
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
    "max_iter": 200,
}
#: Floor of the per-step variable scaling s = max(x_k, SCALE_FLOOR / (X U)) (module doc).
SCALE_FLOOR = 1e-3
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
        # the step is solved for y = x / s (module doc, "Scaling"); s is set per step
        y = cp.Variable(n, name="y")
        self._w = cp.Parameter(n, name="w_s")  # (concave gradient at x_k) * s
        A_eq, b_eq = poly.equality(drop_redundant=True)  # a redundant row hurts accuracy
        self._A_eq = A_eq
        self._A_s = cp.Parameter(A_eq.shape, name="A_s")  # A_eq diag(s)
        cons = [self._A_s @ y == b_eq]
        if pi_min > 0:
            self._lb = cp.Parameter(n, nonneg=True, name="pi_min_over_s")
            cons.append(y >= self._lb)
        else:
            self._lb = None
            cons.append(y >= 0)
        vex_b = cp.Parameter(nonneg=True, name="vex_b")
        vex_a = cp.Parameter(nonneg=True, name="vex_a")
        self._vex_b, self._vex_a = vex_b, vex_a
        obj = self._w @ y
        if dc.convex_b > 0:  # -log x = -log y - log s (a constant dropped)
            obj = obj + vex_b * cp.sum(-cp.log(y))
        self._S_s = None
        if dc.convex_a > 0:  # -log pi_X = -log z - log(S s), z = (S diag(s) / S s) y
            self._S_s = cp.Parameter(poly.S.shape, nonneg=True, name="S_s")
            z = cp.Variable(poly.n_states, name="pi_X_over_S_s")  # log(param @ y): not DPP
            cons.append(z == self._S_s @ y)
            obj = obj + vex_a * cp.sum(-cp.log(z))
        self._budget = None
        if mode == "budget":
            # c0 . x <= (1 + b) cost0 written as ((c0 - cost0) / cost0) . x <= b (sum x = 1),
            # which keeps small budgets well conditioned
            self._B = cp.Parameter(name="b")
            self._ctil = (poly.c - cost0) / cost0
            self._c_s = cp.Parameter(n, name="ctil_s")  # ctil * s
            self._budget = self._c_s @ y <= self._B
            cons.append(self._budget)
        else:
            # (c0 . x - cost0)^2 / kappa = ((c0 * s / sqrt(kappa)) . y - cost0 / sqrt(kappa))^2
            self._c_s = cp.Parameter(n, name="c_s")
            self._t = cp.Parameter(name="cost0_over_sqrt_kappa")
            obj = obj + cp.square(self._c_s @ y - self._t)
        self._y = y
        self._s, self._kappa = np.ones(n), 1.0
        self._problem = cp.Problem(cp.Minimize(obj), cons)
        assert self._problem.is_dcp(dpp=True)

    def _set_scale(self, x: np.ndarray) -> None:
        """Variables of the next step: y = x / s with s = max(x_k, SCALE_FLOOR / n)."""
        s = np.maximum(np.asarray(x, dtype=float), SCALE_FLOOR / self.poly.n)
        self._s = s
        self._A_s.value = self._A_eq * s
        if self._lb is not None:
            self._lb.value = self.pi_min / s
        if self._S_s is not None:
            Ss = self.poly.S * s
            self._S_s.value = Ss / Ss.sum(axis=1, keepdims=True)
        if self.mode == "budget":  # gamma mode: set with the objective's scale (_step)
            self._c_s.value = self._ctil * s

    def _set_budget(self, budget_cost: float | None) -> None:
        """The budget of the next steps, as ctil . x <= b (None: a bound that never binds)."""
        top = float(np.max(self._ctil)) + 1.0
        self._B.value = top if budget_cost is None else budget_cost / self.cost0 - 1.0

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
        self._set_scale(x)
        w = scale * self.dc.concave_grad(x, self.poly.n_states) * self._s
        vb, va = scale * self.dc.convex_b, scale * self.dc.convex_a
        # the objective divided by its largest coefficient (same minimiser): an interior
        # point method's progress depends on the objective's size (module doc, "Scaling")
        parts = [float(np.max(np.abs(w))), vb, va]
        if self.mode == "gamma":
            cs = self.poly.c * self._s
            parts.append(float(np.max(np.abs(cs))) ** 2)
        kappa = max(parts)
        kappa = kappa if np.isfinite(kappa) and kappa > 0 else 1.0
        self._kappa = kappa
        self._w.value = w / kappa
        self._vex_b.value, self._vex_a.value = vb / kappa, va / kappa
        if self.mode == "gamma":
            self._c_s.value = cs / np.sqrt(kappa)
            self._t.value = self.cost0 / np.sqrt(kappa)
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
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._y.value is None:
            return None, str(status), np.nan
        lam = np.nan
        x_new = np.clip(self._s * np.asarray(self._y.value, dtype=float), self.pi_min, None)
        x_new = x_new / x_new.sum()
        if self._budget is not None:
            lam = float(self._budget.dual_value) * self._kappa / self.cost0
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
            self._set_budget(budget_cost)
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
