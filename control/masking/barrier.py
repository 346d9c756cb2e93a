r"""CCP steps by Newton's method instead of an exponential-cone solve (DESIGN §5).

For the well-posed DC forms ("exact", "structured_mu": b < 0, a >= 0, no floor) one CCP step
of :mod:`control.masking.ccp` in budget mode is

    min_x  w . x - v sum log x    s.t.  A x = (0, 1),  ctil . x <= beta,

with w = grad L_cave(x_k) (a / pi_X(i) per entry), v = -b > 0, A the balance rows (one
redundant row dropped) and the row of ones, ctil = (c0 - cost0) / cost0. The objective is a
linear term plus a log barrier: strictly convex and self-concordant, so the infeasible-start
Newton method (Boyd & Vandenberghe 2004, Sec. 10.3) converges quadratically from any
interior point. Each Newton step needs one Cholesky factorisation of G diag(y^2) G^T,
m x m with m = X (+ 1 with the budget row), after an O(m^2 X U) product: at 200 x 4 about
a millisecond of BLAS, against ~0.3 s for Clarabel's cone program of the same step.

The budget is the only inequality. Since the step is convex, its answer either satisfies the
budget without it or has it active with a multiplier >= 0: the step is solved with the guess
of the previous step (active or not) and, when the guess is wrong (multiplier < 0, or the
budget exceeded), once more with the other.

Scaling as in :mod:`control.masking.ccp`: the step is solved for y = x / s with
s = max(x_k, SCALE_FLOOR / (X U)), and the objective is divided by v; Newton's direction is
invariant to the change, its merit (the residual norm of the line search) is not, and in y
every term is O(1) near a fixed point.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.linalg.blas import dsyrk

from ..mdp import MDP
from ..plan_types import PlanSolverError
from ..policy_iteration import policy_iteration
from .ccp import SCALE_FLOOR, CCPSolver
from .common import DC, Polytope

#: Newton's stopping tolerance: relative dual residual y (w + G^T nu) - 1 and the absolute
#: constraint residual, both in the sup norm.
NEWTON_TOL = 1e-12
#: The dual residual y w - 1 + y G^T nu is a sum of terms that cancel; in floating point it
#: cannot fall below ~eps times their size, so each entry's tolerance is at least
#: ROUNDOFF_FACTOR eps (|y w| + 1 + y |G|^T |nu|) (docs/masking.md, the sparse MDPs).
ROUNDOFF_FACTOR = 16.0
NEWTON_MAX_ITER = 100
#: Relative excess of the budget an inactive-budget step may have (rounding).
BUDGET_RTOL = 1e-12
EPS = float(np.finfo(float).eps)
#: Newton steps per point of the continuation of :func:`barrier_homotopy`, and its
#: smallest step in tau (below it the step is reported failed).
HOMOTOPY_INNER = 12
HOMOTOPY_MIN_STEP = 1e-6
#: Squared Newton decrement at which an intermediate point of the continuation is accepted
#: (inside the quadratic region; on the 200 x 4 step measured: 371 Newton steps instead of
#: 1075 when every point was solved to NEWTON_TOL).
HOMOTOPY_CENTRED = 0.0625
#: Weight of the interior plan in the start of a step from a plan with zeros (y ~ 1 there).
START_MIX = SCALE_FLOOR


def barrier_applicable(dc: DC, mode: str, pi_min: float) -> bool:
    """Whether :class:`BarrierCCPSolver` solves this problem's CCP steps: budget mode, a
    convex -log pi part (b < 0), no convex -log pi_X part (a >= 0) and no floor."""
    return mode == "budget" and dc.convex_b > 0 and dc.convex_a == 0 and pi_min == 0.0


def barrier_newton(
    Gs: np.ndarray,
    h: np.ndarray,
    w: np.ndarray,
    y0: np.ndarray,
    max_iter: int = NEWTON_MAX_ITER,
    centred: float | None = None,
) -> tuple[np.ndarray, np.ndarray, int] | None:
    """min w . y - sum log y s.t. Gs y = h, by infeasible-start Newton from y0 > 0.

    Gs : (m, n) full row rank; h : (m,); w : (n,). Returns (y, nu, iterations) with the
    multipliers nu of Gs y = h (w - 1/y + Gs^T nu = 0), or None without convergence. From
    an infeasible y0 the steps can be cut short by the boundary y > 0 and crawl; a strictly
    feasible y0 avoids that (the caller's job, :meth:`BarrierCCPSolver._step`).
    ``centred``: return after the first full feasible step whose squared Newton decrement
    is below it (a point near the minimiser, for the continuation's intermediate points).
    """
    y = np.array(y0, dtype=float)
    absG = np.abs(Gs)

    def residual(y, nu):
        return w - 1.0 / y + Gs.T @ nu, Gs @ y - h

    def factor(d):
        # G diag(y^2) G^T = B B^T with B = G diag(y): a symmetric rank-k update (half the
        # flops of the general product), lower triangle only
        M = dsyrk(1.0, Gs * np.sqrt(d), lower=1)
        return cho_factor(M, lower=True, check_finite=False)

    try:
        d = y * y
        # least-squares multipliers at the start: min || y (w - 1/y + Gs^T nu) ||
        F = factor(d)
        nu = cho_solve(F, -Gs @ (d * w - y), check_finite=False)
        rd, rp = residual(y, nu)
        for k in range(max_iter):
            # per entry: the size of the terms that cancel in y rd = y w - 1 + y G^T nu
            floor = ROUNDOFF_FACTOR * EPS * (np.abs(y * w) + 1.0 + y * (absG.T @ np.abs(nu)))
            if np.all(np.abs(y * rd) <= np.maximum(NEWTON_TOL, floor)) and (
                np.max(np.abs(rp)) <= NEWTON_TOL
            ):
                return y, nu, k
            if k:
                F = factor(d)
            dnu = cho_solve(F, rp - Gs @ (d * rd), check_finite=False)
            dy = -d * (rd + Gs.T @ dnu)
            neg = dy < 0
            t = min(1.0, 0.99 * float(np.min(-y[neg] / dy[neg]))) if np.any(neg) else 1.0
            # merit: once feasible, the objective (Armijo; the residual norm can stall while
            # y spreads over decades); before, the residual norm (Sec. 10.3.2)
            feasible = np.max(np.abs(rp)) <= NEWTON_TOL
            slope = float((w - 1.0 / y) @ dy)
            f0 = float(w @ y - np.sum(np.log(y)))
            norm = np.sqrt(rd @ rd + rp @ rp)
            while t >= 1e-12:
                yn, nun = y + t * dy, nu + t * dnu
                rdn, rpn = residual(yn, nun)
                if feasible:
                    ok = float(w @ yn - np.sum(np.log(yn))) <= f0 + 0.01 * t * slope
                else:
                    ok = np.sqrt(rdn @ rdn + rpn @ rpn) <= (1.0 - 0.01 * t) * norm
                # Newton decrement^2 = -slope < 1/16: the full step stays in the domain and
                # converges quadratically (self-concordance), no line search needed
                if ok or (feasible and t == 1.0 and -slope < 0.0625):
                    break
                t *= 0.5
            if t < 1e-12:
                return None
            y, nu, rd, rp = yn, nun, rdn, rpn
            d = y * y
            if centred is not None and feasible and t == 1.0 and -slope < centred:
                return y, nu, k + 1  # near enough to the minimiser (a path point)
    except LinAlgError:
        return None
    return None


def barrier_homotopy(
    Gs: np.ndarray, h: np.ndarray, w: np.ndarray, y0: np.ndarray, *, newton_first: bool = True
) -> tuple[np.ndarray, np.ndarray, int] | None:
    """:func:`barrier_newton`, and where it fails from y0, continuation in the linear term.

    y0 (Gs y0 = h, y0 > 0) is the exact minimiser of the same problem with the linear term
    w0 = 1/y0 - Gs^T nu0 (nu0 the least-squares multipliers); w(tau) = w0 + tau (w - w0) is
    followed from tau = 0 to 1, each point by at most HOMOTOPY_INNER Newton steps from the
    previous one (tau's step halved when they do not converge, doubled when half of them
    do). On sparse, nearly decomposable MDPs (``state_mdp(200)`` of bench_masking) a step
    from a vertex-like start is far outside Newton's quadratic region: the damped phase
    (boundary cuts of 1e-3) did not finish in 100 steps, while the continuation solved each
    such step in 100-180 tau steps (~800-1075 Newton steps, 1075 on the traced hard step;
    ~50 tau steps and 371 Newton steps on it with the intermediate points only centred,
    HOMOTOPY_CENTRED). Returns (y, nu,
    Newton steps), or None. ``newton_first=False``: the continuation alone (tests)."""
    out = barrier_newton(Gs, h, w, y0) if newton_first else None
    if out is not None:
        return out
    y = np.array(y0, dtype=float)
    d = y * y
    try:
        F = cho_factor(dsyrk(1.0, Gs * y, lower=1), lower=True, check_finite=False)
    except LinAlgError:
        return None
    w0 = 1.0 / y - Gs.T @ cho_solve(F, -Gs @ (d * w - y), check_finite=False)
    tau, dtau, total = 0.0, 1.0, 0
    while dtau >= HOMOTOPY_MIN_STEP:
        t_next = min(1.0, tau + dtau)
        # intermediate points only near the path (decrement^2 < 1/16), the last one exact
        centred = HOMOTOPY_CENTRED if t_next < 1.0 else None
        out = barrier_newton(
            Gs, h, w0 + t_next * (w - w0), y, max_iter=HOMOTOPY_INNER, centred=centred
        )
        if out is None:
            dtau *= 0.5
            continue
        y, nu, k = out
        total += k
        tau = t_next
        if tau >= 1.0:
            return y, nu, total
        if k <= HOMOTOPY_INNER // 2:
            dtau *= 2.0
    return None


class BarrierCCPSolver(CCPSolver):
    """The CCP of :class:`control.masking.ccp.CCPSolver` (budget mode) with every step
    solved by :func:`barrier_newton` (module doc); same ``run`` and ``objective``."""

    def __init__(
        self, poly: Polytope, dc: DC, *, cost0: float, pi0: np.ndarray, interior: np.ndarray
    ) -> None:
        if not barrier_applicable(dc, "budget", 0.0):
            raise ValueError(f"Newton CCP steps need b < 0 and a >= 0 (got a = {dc.a}, b = {dc.b})")
        self.poly, self.dc, self.cost0, self.mode, self.pi_min = poly, dc, cost0, "budget", 0.0
        A, self._h = poly.equality(drop_redundant=True)
        self._A = A
        self._ctil = (poly.c - cost0) / cost0
        self._beta: float | None = None
        self._active = False
        self._pi0 = np.asarray(pi0, dtype=float).ravel()  # ctil . pi0 = 0 < beta
        # a plan > 0 in the polytope (the uniform policy's): mixed into a start with zeros
        self._interior = np.asarray(interior, dtype=float).ravel()

    def _set_budget(self, budget_cost: float | None) -> None:
        self._beta = None if budget_cost is None else budget_cost / self.cost0 - 1.0
        self._active = False

    def _on_budget(self, x_hi: np.ndarray) -> np.ndarray:
        """A strictly feasible start on the budget: theta x_hi + (1 - theta) pi0 with
        ctil . x_hi > beta > 0 = ctil . pi0 (x_hi > 0, so the mixture is > 0)."""
        theta = self._beta / float(self._ctil @ x_hi)
        return theta * x_hi + (1.0 - theta) * self._pi0

    def _solve(self, s, w, x_start, active):
        """The step with the budget row (active) or without it, from x_start; returns
        (x_new, lam) or None (no convergence, lam < 0, or the budget exceeded)."""
        As = self._A * s
        if active:
            Gs = np.vstack([As, (self._ctil * s)[None]])
            out = barrier_homotopy(Gs, np.append(self._h, self._beta), w, x_start / s)
        else:
            out = barrier_homotopy(As, self._h, w, x_start / s)
        if out is None:
            return None
        y, nu, _ = out
        x_new = s * y
        x_new = x_new / x_new.sum()
        if active:
            lam = float(nu[-1]) * self.dc.convex_b / self.cost0
            return (x_new, lam) if lam >= 0 else None
        return x_new, (np.nan if self._beta is None else 0.0)

    def _step(self, x: np.ndarray, gamma: float | None) -> tuple[np.ndarray | None, str, float]:
        """One step (module doc): with the previous step's budget activity as the guess; the
        budget-free step from x_k (or its floored copy s), and the budget-active step from a
        strictly feasible mixture on the budget."""
        x = np.asarray(x, dtype=float)
        s = np.maximum(x, SCALE_FLOOR / self.poly.n)
        w = self.dc.concave_grad(x, self.poly.n_states) * s / self.dc.convex_b
        ok = "optimal (Newton)"
        if self._beta is not None and self._active and np.all(x > 0):
            # the previous step's answer lies on the budget up to rounding: start there (a
            # residual of ~1e-16 is removed by the first full Newton step)
            x_on = self._on_budget(x) if self._ctil @ x > self._beta else x
            out = self._solve(s, w, x_on, True)
            if out is not None:
                return out[0], ok, out[1]
        # a strictly feasible start: x_k itself when interior, else (a vertex such as pi0)
        # mixed with the interior plan; from the infeasible s the boundary cut every step to
        # ~1e-2 and 100 steps did not reach feasibility (state_mdp(50), the "pi0" start)
        if np.all(x > 0):
            x_free = x
        else:
            x_free = (1.0 - START_MIX) * x + START_MIX * self._interior
        out = self._solve(s, w, x_free, False)
        if out is None:
            return None, "Newton step failed (budget-free step)", np.nan
        x_u = out[0]
        if self._beta is None or self._ctil @ x_u <= self._beta + BUDGET_RTOL * (
            1.0 + abs(self._beta)
        ):
            self._active = False
            return x_u, ok, out[1]
        out = self._solve(s, w, self._on_budget(x_u), True)
        if out is None:
            return None, "Newton step failed (budget-active step)", np.nan
        self._active = True
        return out[0], ok, out[1]


def lp_applicable(dc: DC, mode: str, pi_min: float) -> bool:
    """Whether :class:`LPCCPSolver` solves this problem's CCP steps: budget mode, a concave
    L (b = 0, a > 0: every step an LP) and no floor."""
    return mode == "budget" and dc.b == 0.0 and dc.a > 0.0 and pi_min == 0.0


def lagrangian_lp(P, w, ctil, beta):
    """min w . x over the occupation polytope with ctil . x <= beta (beta None: no budget),
    exactly: the Lagrangian min (w + lam ctil) . x is an average-cost MDP, solved by policy
    iteration; its value is concave and piecewise linear in lam, and the cutting-plane
    search over its breakpoints ends at lam* with two optimal plans on either side of the
    budget, whose mixture on the budget is the LP's optimum (complementary slackness).
    Returns (x (X*U,), lam)."""
    X, U = w.shape

    def plan(lam):
        """(x, w . x, ctil . x) of the Lagrangian's optimal plan (control.policy_iteration)."""
        x = policy_iteration(MDP(P, w + lam * ctil)).pi
        return x, float(np.sum(w * x)), float(np.sum(ctil * x))

    lo = plan(0.0)
    if beta is None or lo[2] <= beta:
        return lo[0].ravel(), 0.0
    lam = float(np.max(np.abs(w))) / max(float(np.max(np.abs(ctil))), 1e-300)
    while True:  # lo: a plan over the budget, hi: one within it
        hi = plan(lam)
        if hi[2] <= beta:
            break
        lo, lam = hi, 2.0 * lam
    for _ in range(10 * X * U + 100):
        # the lines w.x + lam ctil.x of the two plans meet at lam_x
        lam_x = (hi[1] - lo[1]) / (lo[2] - hi[2])
        mid = plan(lam_x)
        val = mid[1] + lam_x * mid[2]
        if val >= hi[1] + lam_x * hi[2] - 1e-12 * max(1.0, abs(val)):
            break  # both plans optimal at lam_x
        if mid[2] > beta:
            lo = mid
        else:
            hi = mid
    theta = (beta - hi[2]) / (lo[2] - hi[2])
    x = theta * lo[0] + (1.0 - theta) * hi[0]
    return x.ravel(), lam_x


class LPCCPSolver(CCPSolver):
    """The CCP (budget mode) of a concave L, each step the LP min w . x over the cost-sliced
    polytope solved exactly by :func:`lagrangian_lp` (policy iteration on the Lagrangian:
    a vertex or a point of an edge, which is where the edge search of
    :mod:`control.masking.edges` starts) instead of Clarabel. P : (U, X, X)."""

    def __init__(self, poly: Polytope, dc: DC, *, cost0: float, P: np.ndarray) -> None:
        if not lp_applicable(dc, "budget", 0.0):
            raise ValueError(f"LP CCP steps need b = 0 < a (got a = {dc.a}, b = {dc.b})")
        self.poly, self.dc, self.cost0, self.mode, self.pi_min = poly, dc, cost0, "budget", 0.0
        self._A, self._h = poly.equality(drop_redundant=True)
        self._ctil = (poly.c - cost0) / cost0
        self._beta: float | None = None
        self._P = P

    def _set_budget(self, budget_cost: float | None) -> None:
        self._beta = None if budget_cost is None else budget_cost / self.cost0 - 1.0

    def _step(self, x: np.ndarray, gamma: float | None) -> tuple[np.ndarray | None, str, float]:
        X, U = self.poly.n_states, self.poly.n_actions
        x = np.asarray(x, dtype=float)
        w = self.dc.concave_grad(x, X)
        w = (w / float(np.max(np.abs(w)))).reshape(X, U)  # same minimiser, O(1) costs
        try:
            x_new, lam = lagrangian_lp(self._P, w, self._ctil.reshape(X, U), self._beta)
        except (PlanSolverError, np.linalg.LinAlgError) as exc:
            return None, f"policy iteration: {exc}", np.nan
        x_new = np.clip(x_new, 0.0, None)
        return x_new / x_new.sum(), "optimal (policy iteration)", lam
