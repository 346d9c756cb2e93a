r"""Masking by perturbing the state-action costs: eq:ECCMLogCost by Algorithm 1 (alg:BCD).

    J(c, pi) = (c . pi - c0 . pi0)^2 + gamma1 ||c - c0||^2 + gamma2 T(pi)

over costs c (X, U) (free, as printed) and pi in the occupation polytope of the fixed P.
T is a :class:`control.masking.paper_objectives.FisherTerm` in pi (P fixed): the library's
log det F(form) (default "exact") or eq:ECCMLogCost's literal log prod pi_X ("literal").

Block coordinate descent (alg:BCD), from (c_in, pi_in):

* c-step (line 7): c_k = argmin_c J(c, pi_{k-1}), a convex QP without constraints; its
  closed form is ridge regression on one datum: with r = c0 . pi0 - c0 . pi,
  c = c0 + pi r / (gamma1 + ||pi||^2) (pi = pi_{k-1}). As printed c is free, and small
  gamma1 makes some costs negative; ``cost_floor`` adds c >= floor (then a 1-D root).
* pi-step (line 8): pi_k = argmin_pi J(c_k, pi), the masking problem eq:ECCMLog1 with cost
  vector c_k and target c0 . pi0: the convex–concave procedure of
  :mod:`control.masking.ccp` (Clarabel) warm-started at pi_{k-1} (then the KKT Newton
  polish when T has b < 0). CCP never increases the objective from its start, and pi_{k-1}
  is feasible, so J(c_k, pi_k) <= J(c_k, pi_{k-1}) <= J(c_{k-1}, pi_{k-1}): monotone.
* stop (line 9): eps_k = ||[c_k; pi_k] - [c_{k-1}; pi_{k-1}]||_2^2 <= tol (the paper's
  criterion), or ``max_iter`` (then converged = False).

At the answer the stationarity residuals are computed afresh: the c-gradient
2 (c . pi - t) pi + 2 gamma1 (c - c0), and the KKT residual of the pi-block over the
polytope (:func:`control.masking.kkt_residual`). Both blocks' residuals zero is the KKT
condition of the joint problem (the constraints involve pi only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from ..fisher import logdet_table
from ..mdp import MDP
from .ccp import gamma_step
from .common import (
    DC,
    check_bcd_settings,
    check_pi0,
    occupation_from_policy,
    polytope,
    uniform_policy_plan,
)
from .paper_objectives import FisherTerm, eccm_log_cost, fisher_term, literal_term
from .result import KKT_TOL, kkt_residual

INITS: tuple[str, ...] = ("uniform", "random")


@dataclass(frozen=True, eq=False)
class CostMaskingResult:
    """Output of :func:`mask_costs` (Algorithm 1).

    c : (X, U) perturbed costs; pi, policy : (X, U) plan and mu(u|i).
    objective : J at (c, pi) with the term used; parts : its ObjectiveValue.
    literal : eq:ECCMLogCost evaluated as printed at (c, pi), same gamma1, gamma2.
    history : (2K+1,) J after init, then after each c-step and each pi-step (monotone).
    eps : (K,) the paper's ||[c_k; pi_k] - [c_{k-1}; pi_{k-1}]||_2^2 per iteration.
    residual_c, residual_pi : stationarity residuals at the answer (module doc);
    residual = max of the two.
    cost : true operating cost c0 . pi; cost_perturbation : (c0 . pi - c0 . pi0)/(c0 . pi0).
    perturbed_cost_gap : c . pi - c0 . pi0 (the printed first term's root).
    cost_change : sum (c - c0)^2 (the printed penalty without gamma1).
    logdet_forms : log det F of pi in every form (control.fisher).
    iterations, converged, status; term : the Fisher term's name.
    iterates : the (c, pi) behind each entry of ``history``.
    """

    c: np.ndarray
    pi: np.ndarray
    policy: np.ndarray
    objective: float
    parts: object
    literal: object
    history: np.ndarray
    eps: np.ndarray
    residual_c: float
    residual_pi: float
    residual: float
    cost: float
    cost_perturbation: float
    perturbed_cost_gap: float
    cost_change: float
    logdet_forms: dict
    iterations: int
    converged: bool
    status: str
    term: str
    gamma1: float
    gamma2: float
    iterates: tuple = ()


def cost_step(
    pi: np.ndarray,
    c0: np.ndarray,
    target: float,
    gamma1: float,
    *,
    floor: float | None = None,
) -> np.ndarray:
    """argmin_c (c . pi - target)^2 + gamma1 ||c - c0||^2 (s.t. c >= floor if given).

    pi, c0 : (X, U); target : c0 . pi0; gamma1 > 0. Without a floor the closed form is
    c = c0 + pi r/(gamma1 + ||pi||^2), r = target - c0 . pi (the gradient
    2 (c . pi - t) pi + 2 gamma1 (c - c0) vanishes: c - c0 is parallel to pi). With a floor
    the KKT conditions give c = max(floor, c0 - s pi / gamma1) with s = c . pi - t, the root
    of the strictly decreasing s -> pi . max(floor, c0 - s pi/gamma1) - t - s (brentq).
    """
    pi = np.asarray(pi, dtype=float)
    c0 = np.asarray(c0, dtype=float)
    if floor is None:
        r = target - float(np.sum(c0 * pi))
        return c0 + pi * (r / (gamma1 + float(np.sum(pi * pi))))
    if np.any(c0 < floor):
        raise ValueError(f"cost_floor = {floor!r} exceeds min c0 = {float(c0.min())!r}")

    def g(s: float) -> float:
        return float(np.sum(pi * np.maximum(floor, c0 - s * pi / gamma1))) - target - s

    lo = -abs(g(0.0)) - 1.0 if g(0.0) < 0 else 0.0
    hi = 0.0 if g(0.0) < 0 else abs(g(0.0)) + 1.0
    while g(lo) < 0:
        lo = 2.0 * lo - 1.0
    while g(hi) > 0:
        hi = 2.0 * hi + 1.0
    s = brentq(g, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return np.maximum(floor, c0 - s * pi / gamma1)


def _initial(mdp: MDP, init: str, rng, c0):
    X, U = mdp.n_states, mdp.n_actions
    if init == "uniform":
        return c0.copy(), uniform_policy_plan(mdp)
    if init == "random":
        if rng is None:
            raise ValueError("init = 'random' needs rng (a numpy Generator)")
        mu = rng.dirichlet(np.ones(U), size=X)
        c = c0 * rng.uniform(0.5, 1.5, size=c0.shape)
        return c, occupation_from_policy(mdp.P, mu)
    raise ValueError(f"unknown init {init!r}; expected one of {INITS}")


def mask_costs(
    mdp: MDP,
    pi0: np.ndarray,
    *,
    gamma1: float,
    gamma2: float,
    fisher: str = "exact",
    init: str = "uniform",
    c_init: np.ndarray | None = None,
    pi_init: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    tol: float = 1e-12,
    max_iter: int = 200,
    cost_floor: float | None = None,
) -> CostMaskingResult:
    """eq:ECCMLogCost by block coordinate descent (Algorithm 1, module doc).

    mdp : P and c0; pi0 : (X, U) the unmasked plan (eq:LPPrim).
    gamma1 > 0 : weight of sum (c - c0)^2; gamma2 > 0 : weight of the Fisher term.
    fisher : "exact", "paper", "structured_mu" (gamma2 * log det F of that form) or
        "literal" (eq:ECCMLogCost's log prod pi_X as printed).
    init : "uniform" (c0 and the uniform-policy plan) or "random" (c0 times U(0.5, 1.5)
        entries and a Dirichlet(1) policy's plan; needs rng); c_init / pi_init override.
    tol : threshold on the paper's eps (squared 2-norm of the step).
    cost_floor : None (c free, as printed: small gamma1 gives negative costs) or a bound
        c >= cost_floor (<= min c0, e.g. 0), kept by the c-step.
    """
    gamma1, gamma2 = check_bcd_settings(gamma1, gamma2, tol, max_iter)
    X, U = mdp.n_states, mdp.n_actions
    pi0, target = check_pi0(mdp, pi0)
    c0 = np.asarray(mdp.c, dtype=float)
    term: FisherTerm = fisher_term(fisher, "ECCMLogCost", X, U)
    if term.b > 0:
        raise ValueError(f"Fisher term {term.name!r} has b > 0: ill-posed for masking")
    lit = literal_term("ECCMLogCost", X, U)
    # the pi-dependent part of T as the masking core's DC (the p sum log P part is constant)
    kappa = term.p * float(np.sum(np.log(mdp.P))) if term.p != 0.0 else 0.0
    dc = DC(term.a, term.b, kappa)
    base = polytope(mdp)

    c, pi = _initial(mdp, init, rng, c0)
    if c_init is not None:
        c = np.array(c_init, dtype=float)
        if c.shape != (X, U) or not np.all(np.isfinite(c)):
            raise ValueError(f"c_init must be finite with shape {(X, U)}, got {c.shape}")
    if pi_init is not None:
        pi, _ = check_pi0(replace(mdp, c=np.ones((X, U))), pi_init)
        pi = np.array(pi, dtype=float)
    if cost_floor is not None:
        cost_floor = float(cost_floor)
        if not (np.isfinite(cost_floor) and cost_floor <= float(c0.min())):
            raise ValueError(
                f"cost_floor = {cost_floor!r} must be finite and <= min c0 = {float(c0.min())!r}"
            )
        c = np.maximum(c, cost_floor)  # start feasible, so every step is a descent

    def J(c, pi):
        return eccm_log_cost(
            pi, c, c0=c0, pi0=pi0, P=mdp.P, gamma1=gamma1, gamma2=gamma2, term=term
        ).total

    history, eps = [J(c, pi)], []
    its = [(c, pi)]
    converged, status = False, "max_iter"
    for _k in range(int(max_iter)):
        c_new = cost_step(pi, c0, target, gamma1, floor=cost_floor)  # line 7
        history.append(J(c_new, pi))
        its.append((c_new, pi))
        poly = replace(base, c=c_new.ravel())
        x, run = gamma_step(poly, dc, pi.ravel(), gamma2, target)  # line 8
        if not run.converged and run.status.startswith("subproblem"):
            status = f"pi-step failed: {run.status}"
            break
        pi_new = x.reshape(X, U)
        if J(c_new, pi_new) > J(c_new, pi):  # never accept an ascent (solver noise)
            pi_new = pi
        e = float(np.sum((c_new - c) ** 2) + np.sum((pi_new - pi) ** 2))  # line 9
        c, pi = c_new, pi_new
        history.append(J(c, pi))
        its.append((c, pi))
        eps.append(e)
        if e <= tol:
            converged, status = True, f"converged: eps {e:.3g} <= tol {tol:g}"
            break

    # stationarity residuals, afresh
    d = float(np.sum(c * pi)) - target
    g_c = 2.0 * d * pi + 2.0 * gamma1 * (c - c0)
    if cost_floor is not None:  # at the bound only a negative gradient violates KKT
        g_c = np.where(c <= cost_floor + 1e-12, np.minimum(g_c, 0.0), g_c)
    res_c = float(np.max(np.abs(g_c)) / max(1.0, float(np.max(np.abs(2.0 * gamma1 * c0)))))
    poly = replace(base, c=c.ravel())
    x = pi.ravel()
    g_pi = 2.0 * d * poly.c + gamma2 * dc.grad(x, X)
    res_pi, _ = kkt_residual(poly, x, g_pi, budget_cost=None)
    parts = eccm_log_cost(pi, c, c0=c0, pi0=pi0, P=mdp.P, gamma1=gamma1, gamma2=gamma2, term=term)
    literal = eccm_log_cost(pi, c, c0=c0, pi0=pi0, P=mdp.P, gamma1=gamma1, gamma2=gamma2, term=lit)
    residual = max(res_c, float(res_pi))
    if converged and residual > KKT_TOL:  # a small step is not a stationary point
        converged = False
        status = (
            f"stalled: eps {eps[-1]:.3g} <= tol {tol:g} but stationarity residual "
            f"{residual:.3g} > {KKT_TOL:g}"
        )
    cost = float(np.sum(c0 * pi))
    return CostMaskingResult(
        c=c,
        pi=pi,
        policy=pi / pi.sum(axis=1, keepdims=True),
        objective=parts.total,
        parts=parts,
        literal=literal,
        history=np.asarray(history),
        eps=np.asarray(eps),
        residual_c=res_c,
        residual_pi=float(res_pi),
        residual=residual,
        cost=cost,
        cost_perturbation=(cost - target) / target,
        perturbed_cost_gap=d,
        cost_change=float(np.sum((c - c0) ** 2)),
        logdet_forms=logdet_table(pi, mdp.P, omit_undefined=True),
        iterations=len(eps),
        converged=converged,
        status=status,
        term=term.name,
        gamma1=gamma1,
        gamma2=gamma2,
        iterates=tuple(its),
    )
