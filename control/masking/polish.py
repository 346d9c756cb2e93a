r"""Newton's method on the KKT equations of a masking problem (DESIGN §5, eq:ECCMLog1).

The polish that finishes the convex–concave procedure at an interior answer: Newton on

    grad f(x) + G^T nu = 0,   G x = g

with G the balance rows (one redundant row dropped), the row of ones and, when the budget is
taken as active, the budget row; f = L (budget mode) or (c0 . x - cost0)^2 + gamma L.

Two linear algebras for the same Newton iteration (``structured``):

* dense: the (n + m) KKT matrix with H = -a S^T diag(1/pi_X^2) S - b diag(1/pi^2) formed and
  factorised (n = X U, m ~ X); O(n^3) per step, and the second-order check from an explicit
  null-space basis of G (an SVD) -- the route of the Clarabel solver.
* structured: in budget mode H is block diagonal, one U x U block per state,
  H_i = diag(-b / pi(i, .)^2) - (a / pi_X(i)^2) 1 1^T. The KKT system is solved through the
  Schur complement G H^-1 G^T (m x m), O(m^2 n + n U^2) per step, and the second-order check
  by inertia: H is positive definite on null(G) iff the KKT matrix has n positive and m
  negative eigenvalues (Gould 1985), and by Haynsworth's inertia additivity
  In(K) = In(H) + In(-G H^-1 G^T), i.e. n_-(H) + n_+(G H^-1 G^T) = m with no zero eigenvalue.
  A block too close to singular (relative eigenvalue < BLOCK_SINGULAR_RTOL) falls back to
  the dense algebra.

:func:`ccp_then_polish` is the driver of one start: CCP in growing chunks, the polish after
each (used by :class:`control.masking.problem.MaskingProblem`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.linalg import lstsq, null_space
from scipy.linalg.blas import dsyrk

from .common import DC, Polytope

#: Relative excess of c0 . x over the budget that the Newton polish accepts (rounding).
BUDGET_FEAS_RTOL = 1e-12
#: A Hessian block with |eigenvalue| below this times its largest is treated as singular.
BLOCK_SINGULAR_RTOL = 1e-12
#: Newton steps of the polish in the Newton route (the Clarabel route: 30). Measured on the
#: 50x4 benchmark problem: every polish that succeeded took <= 9 steps, and 11 of the 24
#: that failed ran all 30 (the CCP then continues).
NEWTON_POLISH_ITER = 15
FINAL_POLISH_ITER = 100


def newton_polish(
    poly: Polytope,
    dc: DC,
    x: np.ndarray,
    *,
    budget_cost: float | None,
    gamma: float | None,
    cost0: float,
    max_iter: int = 30,
    structured: bool = False,
) -> np.ndarray | None:
    """Newton's method on the KKT equations at an interior CCP answer x (X*U,; all x > 0).

    Equations: grad f(x) + A^T nu + lam ctil = 0, A x = (0, 1), and, when the budget is
    taken as active, ctil . x = budget_cost / cost0 - 1 with ctil = (c - cost0) / cost0 (the
    budget c . x <= budget_cost on the simplex, in the CCP's well-scaled form, divided by
    ||ctil||_inf); f = L (gamma
    None) or (c . x - cost0)^2 + gamma L. Hessian of L: -a S^T diag(1/pi_X^2) S -
    b diag(1/pi^2). Steps are halved to keep x > 0 and to decrease the residual.

    The budget's activity is a guess: first "active" if |c . x / budget_cost - 1| <= 1e-6 at
    x, else "inactive"; then the other guess. An answer is returned only if it is a KKT point
    of the inequality-constrained problem: with the budget active, lam >= 0; with it
    inactive, c . x <= budget_cost (1 + BUDGET_FEAS_RTOL). (Dropping the budget and keeping
    whatever Newton reached once returned the budget-free minimiser, 8.6x over the budget.)
    Returns the polished x, or None when no guess gives such a point with a residual below
    1e-12 (stationarity relative to max(1, ||grad||_inf), constraints absolute) and a Hessian
    positive definite on the tangent space of the active constraints (not a saddle).
    ``structured`` : the block-diagonal linear algebra of the module doc (budget mode only;
    gamma mode always uses the dense one).
    """
    x = np.asarray(x, dtype=float).copy()
    if np.any(x <= 0):
        return None
    kw = {"gamma": gamma, "cost0": cost0, "max_iter": max_iter}
    kw["structured"] = structured and gamma is None
    if budget_cost is None:
        return _newton_kkt(poly, dc, x, budget=None, **kw)
    b = budget_cost / cost0 - 1.0
    near = abs(poly.c @ x / budget_cost - 1.0) <= 1e-6
    for active in (near, not near):
        xp = _newton_kkt(poly, dc, x, budget=b if active else None, **kw)
        if xp is not None and (active or poly.c @ xp <= budget_cost * (1 + BUDGET_FEAS_RTOL)):
            return xp
    return None


class _DenseHessian:
    """H as an (n, n) matrix: KKT solves by LU of the full KKT matrix."""

    def __init__(self, H: np.ndarray) -> None:
        self.H = H

    def kkt_solve(self, G: np.ndarray, r1: np.ndarray, r2: np.ndarray):
        n, m = self.H.shape[0], G.shape[0]
        K = np.block([[self.H, G.T], [G, np.zeros((m, m))]])
        step = np.linalg.solve(K, np.concatenate([r1, r2]))
        return step[:n], step[n:]

    def reduced_positive_definite(self, G: np.ndarray) -> bool:
        Z = null_space(G)
        return not (Z.shape[1] and np.linalg.eigvalsh(Z.T @ self.H @ Z)[0] <= 0)


class _BlockHessian:
    """H block diagonal, blocks (X, U, U): KKT solves by the Schur complement G H^-1 G^T,
    formed from the blocks' eigendecompositions H_i = Q diag(lam) Q^T as B_+ B_+^T - B_- B_-^T
    with B = G Q |lam|^-1/2 split by the sign of lam (two symmetric rank-k updates: half the
    flops of G (H^-1 G^T))."""

    def __init__(self, blocks: np.ndarray) -> None:
        ev, Q = np.linalg.eigh(blocks)
        top = np.max(np.abs(ev), axis=1)
        if np.any(np.min(np.abs(ev), axis=1) <= BLOCK_SINGULAR_RTOL * top):
            raise np.linalg.LinAlgError("a Hessian block is singular")
        self.ev, self.Q = ev, Q
        self.n_negative = int(np.sum(ev < 0))

    def _hinv(self, v: np.ndarray) -> np.ndarray:
        """H^-1 v for v (n,)."""
        X, U = self.ev.shape
        z = np.einsum("xvu,xv->xu", self.Q, v.reshape(X, U)) / self.ev
        return np.einsum("xuv,xv->xu", self.Q, z).reshape(-1)

    def schur(self, G: np.ndarray) -> np.ndarray:
        """G H^-1 G^T (m, m)."""
        X, U = self.ev.shape
        m = G.shape[0]
        # (X, m, U) @ (X, U, U): one batched BLAS product (einsum here does not use BLAS)
        B = np.matmul(G.reshape(m, X, U).transpose(1, 0, 2), self.Q)
        B = (B / np.sqrt(np.abs(self.ev))[:, None, :]).transpose(1, 0, 2).reshape(m, -1)
        neg = (self.ev < 0).reshape(-1)
        M = dsyrk(1.0, B[:, ~neg], lower=1)
        if neg.any():
            M = M - dsyrk(1.0, B[:, neg], lower=1)
        return np.tril(M) + np.tril(M, -1).T

    def kkt_solve(self, G: np.ndarray, r1: np.ndarray, r2: np.ndarray):
        Hr1 = self._hinv(r1)
        dm = np.linalg.solve(self.schur(G), G @ Hr1 - r2)
        return Hr1 - self._hinv(G.T @ dm), dm

    def reduced_positive_definite(self, G: np.ndarray) -> bool:
        ev = np.linalg.eigvalsh(self.schur(G))
        if np.min(np.abs(ev)) <= 1e-14 * np.max(np.abs(ev)):
            return False
        return self.n_negative + int(np.sum(ev > 0)) == G.shape[0]


def _newton_kkt(poly, dc, x, *, budget, gamma, cost0, max_iter, structured=False):
    """Newton on the KKT equations with the budget row ctil . x = budget (None: no row);
    see :func:`newton_polish`. Returns x or None (no convergence, lam < 0, or a saddle)."""
    A, rhs = poly.equality(drop_redundant=True)
    c = poly.c
    X, U = poly.n_states, poly.n_actions
    if budget is not None:
        ctil = (c - cost0) / cost0
        top = float(np.max(np.abs(ctil))) or 1.0  # unit row: the absolute tolerance fits it
        G = np.vstack([A, (ctil / top)[None]])
        g_rhs = np.append(rhs, budget / top)
    else:
        G, g_rhs = A, rhs
    n = poly.n

    def grad(x: np.ndarray) -> np.ndarray:
        g = dc.grad(x, X)
        return g if gamma is None else 2.0 * (c @ x - cost0) * c + gamma * g

    def hess(x: np.ndarray):
        px = poly.S @ x
        if structured:
            blocks = np.zeros((X, U, U))
            blocks += (-dc.a / px**2)[:, None, None]
            idx = np.arange(U)
            blocks[:, idx, idx] -= dc.b / x.reshape(X, U) ** 2
            return _BlockHessian(blocks)
        H = -dc.a * (poly.S.T * (1.0 / px**2)) @ poly.S - np.diag(dc.b / x**2)
        if gamma is not None:
            H = 2.0 * np.outer(c, c) + gamma * H
        return _DenseHessian(H)

    g = grad(x)
    try:
        H = hess(x)
    except np.linalg.LinAlgError:  # a singular block: the dense algebra instead
        if not structured:
            return None
        return _newton_kkt(poly, dc, x, budget=budget, gamma=gamma, cost0=cost0, max_iter=max_iter)
    mult = lstsq(G.T, -g, lapack_driver="gelsy", check_finite=False)[0]
    scale = max(1.0, float(np.max(np.abs(g))))

    def residual(x, mult, g) -> np.ndarray:
        # stationarity relative to the gradient's size, constraints (rows O(1)) absolute
        return np.concatenate([(g + G.T @ mult) / scale, G @ x - g_rhs])

    r = residual(x, mult, g)
    for _ in range(max_iter):
        if np.max(np.abs(r)) <= 1e-13:
            break
        try:
            dx, dm = H.kkt_solve(G, -r[:n] * scale, -r[n:])
        except np.linalg.LinAlgError:
            return None
        t = 1.0
        while t > 1e-8:
            xn = x + t * dx
            if np.all(xn > 0):
                gn = grad(xn)
                rn = residual(xn, mult + t * dm, gn)
                if np.linalg.norm(rn) < np.linalg.norm(r):
                    try:
                        H = hess(xn)
                        break
                    except np.linalg.LinAlgError:
                        pass
            t *= 0.5
        else:
            return None
        x, mult, g, r = xn, mult + t * dm, gn, rn
    if np.max(np.abs(r)) > 1e-12:
        return None
    if budget is not None and mult[-1] < 0:
        return None
    # second-order sufficient condition: H positive definite on the tangent space of G
    if not H.reduced_positive_definite(G):
        return None
    return x


def ccp_then_polish(solver, x0, budget_cost, gamma, max_iter, *, cost0, structured):
    """One start of a masking solve: ``solver`` (a :class:`control.masking.ccp.CCPSolver`
    or a Newton-route subclass; its ``poly`` and ``dc`` are the problem's) from x0 (X*U,),
    ``structured``: the Newton route's polish and its final long polish.

    CCP in chunks of 4, 8, 16, ... steps (loose tolerance 1e-7); after each chunk,
    when the answer is interior (b < 0), Newton on the KKT equations. Newton's point is
    kept when it solves them, passes the second-order check (reduced Hessian positive
    definite: a strict local minimum) and does not raise the objective by more than
    1e-7 relative (the chunk's tolerance). If CCP
    converges and Newton still fails, CCP continues to its tight tolerance (1e-9), and
    in the Newton route one last polish of FINAL_POLISH_ITER steps follows.
    Returns (CCPRun, x)."""
    kw = {"budget_cost": budget_cost} if solver.mode == "budget" else {"gamma": gamma}
    if solver.dc.b >= 0:
        run = solver.run(x0, max_iter=max_iter, **kw)
        return run, run.x
    done, x, chunk = 0, x0, 4

    def polish(run, n_iter):
        """Newton's point from run.x, or None (not a strict local minimum, or higher)."""
        xp = newton_polish(
            solver.poly,
            solver.dc,
            run.x,
            budget_cost=budget_cost,
            gamma=gamma,
            cost0=cost0,
            structured=structured,
            max_iter=n_iter,
        )
        # CCP's point may sit over the budget or off balance by the solver's tolerance,
        # which lowers its objective by ~1e-9 relative: compare at CCP's tolerance
        if xp is not None and solver.objective(xp, gamma) <= run.objective + 1e-7 * max(
            1.0, abs(run.objective)
        ):
            return xp
        return None

    polished = "converged (CCP + Newton)"
    while True:
        run = solver.run(x, max_iter=min(chunk, max_iter - done), rtol=1e-7, **kw)
        done += run.iterations
        x = run.x
        failed = run.status.startswith("subproblem")
        xp = polish(run, NEWTON_POLISH_ITER if structured else 30)
        if xp is not None:
            return replace(run, converged=True, status=polished, iterations=done), xp
        if failed:  # a CCP step failed and Newton could not finish from its last point
            return replace(run, iterations=done), x
        if run.converged or done >= max_iter:
            break
        chunk *= 2
    if done >= max_iter:
        return replace(run, iterations=done), x
    more = solver.run(x, max_iter=max_iter - done, **kw)
    if structured and not more.status.startswith("subproblem"):
        # CCP stalls at a KKT residual of ~1e-6 where the concave part dominates; Newton
        # from its final point, given FINAL_POLISH_ITER steps for a long damped phase
        # (measured: 31-50 steps on the 50x4 front), ends it
        xp = polish(more, FINAL_POLISH_ITER)
        if xp is not None:
            it = done + more.iterations
            return replace(more, converged=True, status=polished, iterations=it), xp
    return replace(more, iterations=done + more.iterations), more.x
