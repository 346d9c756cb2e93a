r"""Masking by perturbing the transition logic: eq:ECCMLogTransition by Algorithm 2.

    J(pi, P) = (c0 . (pi - pi0))^2 + gamma1 sum_{u,i,j} |P_ij(u) - P0_ij(u)|
               + gamma2 T(pi, P),
    T(pi, P) = a sum_j log pi_X(j) + b sum log pi(i,u) + p sum log P_ij(u)     (p < 0)

s.t. P row-stochastic and positive, pi >= 0, sum pi = 1 and pi stationary for P:
sum_u pi(j,u) = sum_{i,u} P_ij(u) pi(i,u). T is the library's log det F(form) (default
"exact": (|X||U|^2, -1, -|U|)) or eq:ECCMLogTransition's literal term
(|X||U|, 0, -1) (:mod:`control.masking.paper_objectives`).

The balance constraint is bilinear in (pi, P), but linear in each block, and
alg:BCDTransition alternates:

* P-step (line 8), pi = pi_{k-1} fixed: min gamma1 ||P - P0||_1 - gamma2 |p| sum log P over
  row-stochastic P with the balance constraint (linear in P). Convex: l1 plus -log
  (exponential cone), solved by cvxpy + Clarabel (built once; pi, gamma1, gamma2 are DPP
  Parameters). The same T is used as in the pi-step, so both steps decrease one J. The
  Remark of the paper swaps the words: T is concave in pi (a > 0, b <= 0 here: a DC
  function) and convex in P (p < 0).
* pi-step (line 9), P = P_k fixed: the masking problem eq:ECCMLog1 over the occupation
  polytope of P_k with T's (a, b): the convex–concave procedure of :mod:`control.masking.ccp`
  warm-started at pi_{k-1} (feasible: it is stationary for P_k by the P-step's
  constraint), then the KKT Newton polish when b < 0.
* stop (line 10): eps_k = ||[vec P_k; pi_k] - [vec P_{k-1}; pi_{k-1}]||_1 <= tol, or
  ``max_iter``.

Each step starts from a feasible point and never increases J, so J(pi_k, P_k) is
non-increasing. At the answer, residuals are computed afresh: the pi-block KKT residual
(:func:`control.masking.kkt_residual`), the P-block KKT residual (multipliers of the row
sums and the balance, l1 subgradients in [-gamma1, gamma1] where P = P0, fitted by bounded
least squares) and the joint residual, with one balance multiplier shared by both blocks
(the KKT condition of the joint problem). A BCD fixed point is block-wise optimal; its
joint residual need not vanish (coupled constraints), and is reported, not hidden.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy import sparse

from ..fisher import logdet_table
from ..mdp import MDP
from .ccp import CLARABEL_SETTINGS, gamma_step
from .common import (
    DC,
    check_bcd_settings,
    check_pi0,
    occupation_from_policy,
    polytope,
    uniform_policy_plan,
)
from .paper_objectives import (
    FisherTerm,
    eccm_log_transition,
    fisher_term,
    literal_term,
    transition_perturbation,
)
from .result import kkt_residual

#: "converged" needs both block residuals below this (the exponential-cone P-step is solved
#: to about 1e-6 relative accuracy, so the bar is looser than the masking core's KKT_TOL).
BLOCK_TOL = 1e-4

INITS: tuple[str, ...] = ("uniform", "random")
#: |P - P0| below which an entry counts as on the l1 kink (subgradient free in [-1, 1]).
KINK_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class TransitionMaskingResult:
    """Output of :func:`mask_transitions` (Algorithm 2).

    P : (U, X, X) perturbed transitions; pi, policy : (X, U).
    objective : J at (pi, P) with the term used; parts : its ObjectiveValue.
    literal : eq:ECCMLogTransition evaluated as printed at (pi, P), same gamma1, gamma2.
    history : (2K+1,) J after init, then after each P-step and each pi-step (monotone).
    eps : (K,) the paper's l1 step per iteration.
    residual_pi, residual_P : block KKT residuals; residual_joint : with a shared balance
        multiplier; residual = max(residual_pi, residual_P) (block stationarity).
    balance_gap : max_j |pi_X(j) - sum P_ij(u) pi(i,u)|; row_sum_gap : max |sum_j P - 1|;
    min_P : smallest entry of P (> 0).
    cost, cost_perturbation : c0 . pi and its relative change from c0 . pi0.
    transition_perturbation : sum |P - P0| (the paper's l1 sum; TV per row is half).
    logdet_forms : log det F of (pi, P) in every form.
    iterates : the (pi, P) behind each entry of ``history``.
    """

    P: np.ndarray
    pi: np.ndarray
    policy: np.ndarray
    objective: float
    parts: object
    literal: object
    history: np.ndarray
    eps: np.ndarray
    residual_pi: float
    residual_P: float
    residual_joint: float
    residual: float
    balance_gap: float
    row_sum_gap: float
    min_P: float
    cost: float
    cost_perturbation: float
    transition_perturbation: float
    logdet_forms: dict
    iterations: int
    converged: bool
    status: str
    term: str
    gamma1: float
    gamma2: float
    iterates: tuple = ()


class TransitionStep:
    """The P-step as one cvxpy problem over P (U*X rows (u, i), X columns).

    P0 : (U, X, X); p_weight = -p >= 0 (weight of -sum log P). Parameters: w (X*U,) the
    plan in (u, i) order, px (X,) its state marginal, gamma1, gamma2.
    """

    def __init__(self, P0: np.ndarray, p_weight: float) -> None:
        U, X, _ = P0.shape
        self.shape = (U, X, X)
        self.P0 = np.asarray(P0, dtype=float)
        self.p_weight = float(p_weight)
        R = cp.Variable((U * X, X), name="P")
        self._w = cp.Parameter(U * X, nonneg=True, name="w")
        self._px = cp.Parameter(X, name="px")
        self._g1 = cp.Parameter(nonneg=True, name="gamma1")
        self._g2 = cp.Parameter(nonneg=True, name="gamma2")
        obj = self._g1 * cp.sum(cp.abs(R - self.P0.reshape(U * X, X)))
        if p_weight > 0:
            obj = obj + p_weight * self._g2 * cp.sum(-cp.log(R))
        cons = [cp.sum(R, axis=1) == 1, R >= 0, R.T @ self._w == self._px]
        self._R = R
        self._problem = cp.Problem(cp.Minimize(obj), cons)
        assert self._problem.is_dcp(dpp=True)

    def solve(self, pi: np.ndarray, gamma1: float, gamma2: float) -> tuple[np.ndarray, str]:
        """argmin over P for the plan pi (X, U); returns (P (U, X, X), status)."""
        U, X, _ = self.shape
        self._w.value = np.clip(pi.T.ravel(), 0.0, None)  # w[(u, i)] = pi(i, u)
        self._px.value = pi.sum(axis=1)
        # the argmin does not change when the objective is divided by its largest weight,
        # which keeps Clarabel's tolerances meaningful from gamma ~ 1e-5 to 1e1
        scale = max(gamma1, gamma2 * self.p_weight, 1e-300)
        self._g1.value, self._g2.value = gamma1 / scale, gamma2 / scale
        st = None
        for settings in (CLARABEL_SETTINGS, {}):  # tight first, Clarabel's defaults second
            try:
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                    self._problem.solve(solver=cp.CLARABEL, **settings)
            except cp.SolverError as exc:
                st = f"solver_error: {exc}"
                continue
            st = self._problem.status
            if st in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                break
        if st is None or st.startswith("solver_error"):
            return None, st
        if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._R.value is None:
            return None, str(st)
        R = np.clip(np.asarray(self._R.value, dtype=float), 1e-300, None)
        R /= R.sum(axis=1, keepdims=True)
        return R.reshape(U, X, X), str(st)


def balance_gap(pi: np.ndarray, P: np.ndarray) -> float:
    """max_j |sum_u pi(j,u) - sum_{i,u} P_ij(u) pi(i,u)|."""
    return float(np.max(np.abs(pi.sum(axis=1) - np.einsum("uij,iu->j", P, pi))))


def _min_inf_residual(g: np.ndarray, A, lo: np.ndarray, hi: np.ndarray) -> float:
    """min_z ||g + A z||_inf s.t. lo <= z <= hi (an LP; cvxpy + Clarabel)."""
    z = cp.Variable(A.shape[1])
    cons = []
    finite_lo, finite_hi = np.isfinite(lo), np.isfinite(hi)
    if finite_lo.any():
        cons.append(z[np.flatnonzero(finite_lo)] >= lo[finite_lo])
    if finite_hi.any():
        cons.append(z[np.flatnonzero(finite_hi)] <= hi[finite_hi])
    prob = cp.Problem(cp.Minimize(cp.norm_inf(g + A @ z)), cons)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        prob.solve(solver=cp.CLARABEL)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return float("nan")
    return float(prob.value)


def block_residuals(pi, P, *, c0, cost0, P0, gamma1, gamma2, dc: DC, p: float):
    """(residual_pi, residual_P, residual_joint) at (pi, P) (module doc). Each block's
    equations are divided by max(1, ||its gradient||_inf); the residual is the smallest
    max-norm over the multipliers (an LP)."""
    U, X, _ = P.shape
    n = X * U
    poly = polytope(MDP(P, c0))
    x = pi.ravel()
    d = float(poly.c @ x) - cost0
    g_pi = 2.0 * d * poly.c + gamma2 * dc.grad(x, X)
    r_pi, _ = kkt_residual(poly, x, g_pi, budget_cost=None)
    # P block: gamma2 p / P + gamma1 s + eta_(u,i) - nu_j pi(i,u) = 0, s in [-1,1] on kinks
    diff = P - P0
    g_P = (gamma2 * p / P + gamma1 * np.sign(diff) * (np.abs(diff) > KINK_TOL)).ravel()
    kinks = np.flatnonzero(np.abs(diff).ravel() <= KINK_TOL)
    # d/dP[u,i,j] of eta_(u,i) (sum_j P - 1): row (u,i); of nu_j (pi_X(j) - inflow_j): -pi(i,u)
    rows = sparse.kron(sparse.eye(U * X), np.ones((X, 1)))  # (UXX, UX)
    bal = sparse.csr_matrix(-np.einsum("iu,jk->uijk", pi, np.eye(X)).reshape(U * X * X, X))
    sub = sparse.eye(U * X * X, format="csr")[:, kinks] * gamma1  # (UXX, K)
    s_P = max(1.0, float(np.max(np.abs(g_P))))
    s_pi = max(1.0, float(np.max(np.abs(g_pi))))
    inf_lo, inf_hi = np.full(U * X + X, -np.inf), np.full(U * X + X, np.inf)
    lo = np.concatenate([inf_lo, -np.ones(kinks.size)])
    hi = np.concatenate([inf_hi, np.ones(kinks.size)])
    MP = sparse.hstack([rows, bal, sub]).tocsr()
    r_P = _min_inf_residual(g_P / s_P, MP / s_P, lo, hi)
    # joint: pi rows g_pi + E^T nu + 1 sigma - s = 0 with the same nu as the P rows
    at_bound = np.flatnonzero(x <= 1e-9)
    top = (
        sparse.hstack(
            [
                sparse.csr_matrix((n, U * X)),
                sparse.csr_matrix(poly.E.T),
                sparse.csr_matrix((n, kinks.size)),
                np.ones((n, 1)),
                -sparse.eye(n, format="csr")[:, at_bound],
            ]
        )
        / s_pi
    )
    bot = sparse.hstack([MP, sparse.csr_matrix((MP.shape[0], 1 + at_bound.size))]) / s_P
    M = sparse.vstack([top, bot]).tocsr()
    g = np.concatenate([g_pi / s_pi, g_P / s_P])
    lo_j = np.concatenate([lo, [-np.inf], np.zeros(at_bound.size)])
    hi_j = np.concatenate([hi, [np.inf], np.full(at_bound.size, np.inf)])
    r_joint = _min_inf_residual(g, M, lo_j, hi_j)
    return float(r_pi), r_P, r_joint


def _initial(mdp: MDP, init: str, rng):
    U, X = mdp.n_actions, mdp.n_states
    if init == "uniform":
        return mdp.P.copy(), uniform_policy_plan(mdp)
    if init == "random":
        if rng is None:
            raise ValueError("init = 'random' needs rng (a numpy Generator)")
        P = rng.dirichlet(np.ones(X), size=(U, X))
        mu = rng.dirichlet(np.ones(U), size=X)
        return P, occupation_from_policy(P, mu)
    raise ValueError(f"unknown init {init!r}; expected one of {INITS}")


def mask_transitions(
    mdp: MDP,
    pi0: np.ndarray,
    *,
    gamma1: float,
    gamma2: float,
    fisher: str = "exact",
    init: str = "uniform",
    P_init: np.ndarray | None = None,
    pi_init: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    tol: float = 1e-7,
    max_iter: int = 100,
) -> TransitionMaskingResult:
    """eq:ECCMLogTransition by block coordinate descent (Algorithm 2, module doc).

    mdp : P0 (all entries > 0) and c0; pi0 : (X, U) the unmasked plan of P0 (eq:LPPrim).
    gamma1 > 0 : weight of the l1 perturbation of P; gamma2 > 0 : weight of T.
    fisher : "exact", "paper" (gamma2 log det F of that form, P-dependence included) or
        "literal" (eq:ECCMLogTransition's term as printed).
    init : "uniform" (P0 and the uniform-policy plan) or "random" (Dirichlet(1) rows of P
        and a Dirichlet(1) policy's plan under it; needs rng). P_init and pi_init (given
        together; pi_init stationary for P_init, P_init > 0) override it.
    tol : threshold on the paper's eps (l1 norm of the step).
    """
    gamma1, gamma2 = check_bcd_settings(gamma1, gamma2, tol, max_iter)
    if np.any(mdp.P <= 0):
        raise ValueError(
            f"P0 has zero entries (min {float(mdp.P.min())!r}): the Fisher term needs P > 0"
        )
    U, X = mdp.n_actions, mdp.n_states
    pi0, cost0 = check_pi0(mdp, pi0)
    c0, P0 = np.asarray(mdp.c, dtype=float), mdp.P
    term: FisherTerm = fisher_term(fisher, "ECCMLogTransition", X, U)
    if term.b > 0 or term.p > 0:
        raise ValueError(f"Fisher term {term.name!r} has b > 0 or p > 0: ill-posed")
    if term.p == 0:
        raise ValueError(
            f"Fisher term {term.name!r} has no log P part (p = 0): the P-step would have "
            "nothing keeping P > 0; use 'exact', 'paper' or 'literal'"
        )
    lit = literal_term("ECCMLogTransition", X, U)
    dc = DC(term.a, term.b, 0.0)
    step_P = TransitionStep(P0, -term.p)
    P, pi = _initial(mdp, init, rng)
    if (P_init is None) != (pi_init is None):
        raise ValueError("give P_init and pi_init together (pi_init stationary for P_init)")
    if P_init is not None:
        P = MDP(P_init, c0).P.copy()
        if np.any(P <= 0):
            raise ValueError(f"P_init has an entry <= 0 (min {float(P.min())!r})")
        pi, _ = check_pi0(MDP(P, np.ones_like(c0)), pi_init)
        pi = np.array(pi, dtype=float)

    def J(pi, P):
        return eccm_log_transition(
            pi, P, c0=c0, pi0=pi0, P0=P0, gamma1=gamma1, gamma2=gamma2, term=term
        ).total

    history, eps = [J(pi, P)], []
    its = [(pi, P)]
    converged, status = False, "max_iter"
    for _k in range(int(max_iter)):
        P_new, st = step_P.solve(pi, gamma1, gamma2)  # line 8
        if P_new is None:
            status = f"P-step failed: {st}"
            break
        if balance_gap(pi, P_new) > 1e-7 or J(pi, P_new) > J(pi, P):
            P_new = P  # the solver's answer must be feasible and no worse than P_{k-1}
        history.append(J(pi, P_new))
        its.append((pi, P_new))
        poly = polytope(MDP(P_new, c0))  # line 9
        x, run = gamma_step(poly, dc, pi.ravel(), gamma2, cost0)
        if not run.converged and run.status.startswith("subproblem"):
            status = f"pi-step failed: {run.status}"
            break
        pi_new = x.reshape(X, U)
        if J(pi_new, P_new) > J(pi, P_new):
            pi_new = pi
        e = float(np.sum(np.abs(P_new - P)) + np.sum(np.abs(pi_new - pi)))  # line 10
        P, pi = P_new, pi_new
        history.append(J(pi, P))
        its.append((pi, P))
        eps.append(e)
        if e <= tol:
            converged, status = True, f"converged: eps {e:.3g} <= tol {tol:g}"
            break

    r_pi, r_P, r_joint = block_residuals(
        pi, P, c0=c0, cost0=cost0, P0=P0, gamma1=gamma1, gamma2=gamma2, dc=dc, p=term.p
    )
    if converged and max(r_pi, r_P) > BLOCK_TOL:  # a small step is not a block fixed point
        converged = False
        status = (
            f"stalled: eps {eps[-1]:.3g} <= tol {tol:g} but block residual "
            f"{max(r_pi, r_P):.3g} > {BLOCK_TOL:g}"
        )
    parts = eccm_log_transition(
        pi, P, c0=c0, pi0=pi0, P0=P0, gamma1=gamma1, gamma2=gamma2, term=term
    )
    literal = eccm_log_transition(
        pi, P, c0=c0, pi0=pi0, P0=P0, gamma1=gamma1, gamma2=gamma2, term=lit
    )
    cost = float(np.sum(c0 * pi))
    return TransitionMaskingResult(
        P=P,
        pi=pi,
        policy=pi / pi.sum(axis=1, keepdims=True),
        objective=parts.total,
        parts=parts,
        literal=literal,
        history=np.asarray(history),
        eps=np.asarray(eps),
        residual_pi=r_pi,
        residual_P=r_P,
        residual_joint=r_joint,
        residual=max(r_pi, r_P),
        balance_gap=balance_gap(pi, P),
        row_sum_gap=float(np.max(np.abs(P.sum(axis=2) - 1))),
        min_P=float(P.min()),
        cost=cost,
        cost_perturbation=(cost - cost0) / cost0,
        transition_perturbation=transition_perturbation(P, P0),
        logdet_forms=logdet_table(pi, P, omit_undefined=True),
        iterations=len(eps),
        converged=converged,
        status=status,
        term=term.name,
        gamma1=gamma1,
        gamma2=gamma2,
        iterates=tuple(its),
    )
