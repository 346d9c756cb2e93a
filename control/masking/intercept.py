r"""Masking against a listening adversary: minimise the *intercept* Fisher information at a
cost budget (issue 19, item 5).

The label forms (:mod:`control.masking.problem`) minimise what an adversary reading the
labels learns. A listener reads the action through its classifier's confusion Ca (U x K,
with "not intercepted"), so what it learns is F_int of :mod:`control.intercept_fisher` (the
state read exactly; closed form, smooth in the occupation measure pi). The masking form
"intercept" is

    min_pi  log det F_int(pi; Ca)[block]   s.t.  pi in the occupation polytope (eq:LPPrim),
                                                c0 . pi <= (1 + b) c0 . pi0,

with block "policy" (default: the efficient information about the plan mu, P a nuisance;
equal to the label form ``structured_mu`` when Ca = I, which is well posed) or "both" (ill
posed like ``structured_both``: unused actions make P unobservable, so it needs pi_min > 0).
The objective is not a difference of the two log terms the CCP route handles, so it is
solved by SLSQP with the analytic gradient (:func:`control.intercept_logdet_grad`) from
documented starts, the best kept: "label" (the label-masked ``structured_mu`` plan at the
same budget), "maxent" (the maximum-entropy plan at the same budget) and "uniform" (the
uniform-policy plan pulled towards pi0 onto the budget). A start is counted when SLSQP ends
with success (or "positive directional derivative") and, after a minimum-norm correction
of the equalities, the budget holds to 1e-6 relative.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from ..fisher import logdet
from ..intercept_fisher import intercept_logdet, intercept_logdet_grad
from ..mdp import MDP
from .common import check_pi0, polytope, uniform_policy_plan
from .maxent import max_entropy_plan
from .problem import MaskingProblem

STARTS = ("label", "maxent", "uniform")
FEAS_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class InterceptMaskingResult:
    """pi, policy : the plan; logdet : log det F_int[block] (the objective); logdet_label :
    the label adversary's ``structured_mu`` log det of the same plan; cost,
    cost_perturbation, budget, budget_active; block; start : the start of the best run;
    objectives : start -> its final objective (NaN: failed); converged; status."""

    pi: np.ndarray
    policy: np.ndarray
    logdet: float
    logdet_label: float
    cost: float
    cost_perturbation: float
    budget: float
    budget_active: bool
    block: str
    start: str
    objectives: dict = field(default_factory=dict)
    converged: bool = False
    status: str = ""


def mask_intercept(
    mdp: MDP,
    pi0: np.ndarray,
    budget: float,
    action_confusion: np.ndarray,
    *,
    block: str = "policy",
    pi_min: float = 1e-9,
    starts: tuple[str, ...] = STARTS,
    maxiter: int = 500,
) -> InterceptMaskingResult:
    """The masking form "intercept" (module doc).

    mdp : the radar's MDP (P > 0); pi0 : (X, U) the unmasked plan; budget : b > 0, the
    relative cost increase allowed; action_confusion : (U, K) the listener's Ca[true, read];
    block : "policy" or "both"; pi_min : lower bound on every pi(i, u) (> 0; "both" needs
    it well above 0); starts : a subset of :data:`STARTS`; maxiter : SLSQP's cap per start.
    """
    pi0, cost0 = check_pi0(mdp, pi0)
    if not (np.isfinite(budget) and budget > 0):
        raise ValueError(f"budget b = {budget!r} must be > 0 (a relative cost increase)")
    if not (np.isfinite(pi_min) and 0 < pi_min < 1.0 / (mdp.n_states * mdp.n_actions)):
        raise ValueError(f"pi_min = {pi_min!r} must be in (0, 1/(X U))")
    bad = [s for s in starts if s not in STARTS]
    if bad or not starts:
        raise ValueError(f"starts must be a non-empty subset of {STARTS}, got {starts!r}")
    X, U = mdp.n_states, mdp.n_actions
    poly = polytope(mdp)
    A, rhs = poly.equality(drop_redundant=True)
    A_pinv = np.linalg.pinv(A)
    c = poly.c
    bc = (1.0 + budget) * cost0

    def fun(x):
        v = intercept_logdet(x.reshape(X, U), mdp.P, action_confusion, block)
        return v if np.isfinite(v) else 1e300

    def jac(x):
        return intercept_logdet_grad(x.reshape(X, U), mdp.P, action_confusion, block).ravel()

    cons = [
        {"type": "eq", "fun": lambda x: A @ x - rhs, "jac": lambda x: A},
        {"type": "ineq", "fun": lambda x: np.array([bc - c @ x]), "jac": lambda x: -c[None]},
    ]
    x0s = {}
    for s in starts:
        if s == "label":
            x0s[s] = MaskingProblem(mdp, pi0, fisher_form="structured_mu").solve_budget(budget).pi
        elif s == "maxent":
            x0s[s] = max_entropy_plan(mdp, pi0, budget).pi
        else:
            x = uniform_policy_plan(mdp)
            extra = float(np.sum(mdp.c * x)) - cost0
            t = min(1.0, 0.999 * budget * cost0 / max(extra, 1e-300))
            x0s[s] = (1 - t) * pi0 + t * x
    objectives, best = {}, None
    for s, x0 in x0s.items():
        out = minimize(
            fun,
            np.maximum(np.asarray(x0, float).ravel(), pi_min),
            jac=jac,
            method="SLSQP",
            bounds=[(pi_min, 1.0)] * poly.n,
            constraints=cons,
            options={"maxiter": int(maxiter), "ftol": 1e-12},
        )
        x = np.clip(out.x - A_pinv @ (A @ out.x - rhs), pi_min * (1 - 1e-9), None)
        f = fun(x)
        ok = out.status in (0, 8) and f < 1e300 and c @ x <= bc * (1 + FEAS_TOL)
        objectives[s] = float(f) if ok else float("nan")
        if ok and (best is None or f < best[0]):
            best = (f, x, s, out)
    if best is None:
        raise RuntimeError(f"mask_intercept: SLSQP failed from every start {tuple(x0s)}")
    f, x, s, out = best
    pi = x.reshape(X, U)
    cost = float(c @ x)
    return InterceptMaskingResult(
        pi=pi,
        policy=pi / pi.sum(axis=1, keepdims=True),
        logdet=float(f),
        logdet_label=float(logdet(pi, mdp.P, "structured", "policy")),
        cost=cost,
        cost_perturbation=(cost - cost0) / cost0,
        budget=float(budget),
        budget_active=bool(cost >= bc * (1 - 1e-6)),
        block=block,
        start=s,
        objectives=objectives,
        converged=bool(out.status in (0, 8)),
        status=str(out.message),
    )
