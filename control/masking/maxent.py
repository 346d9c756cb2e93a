r"""Maximum-entropy plans at a cost budget: the baseline of the paper's Fig. "Comparison".

Savas, Ornik, Cubuktepe, Karabag, Topcu, "Entropy maximization for Markov decision processes
under temporal logic constraints", IEEE TAC 65(4), 2020. Two entropies of the plan pi (X, U)
in the occupation polytope, each maximised subject to c0 . pi <= (1 + b) c0 . pi0:

* "occupation": H(pi) = -sum_{i,u} pi(i,u) log pi(i,u) (the paper's replacement of the
  Fisher term in eq:ECCMLog1, Sec. V-D);
* "rate": the entropy rate of the observed state-action chain (eq:AugTrans),
  H = -sum_{i,u} pi(i,u) log mu(u|i) + sum_{i,u} pi(i,u) h_i(u),
  h_i(u) = -sum_j P_ij(u) log P_ij(u); the first term is sum_i pi_X(i) H(mu(.|i)), concave
  in pi (a perspective: -rel_entr(pi(i,u), pi_X(i))).

Both are concave maximisations: one convex cvxpy problem (exponential cone, Clarabel).
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.special import xlogy

from ..fisher import logdet_table
from ..mdp import MDP
from .ccp import CLARABEL_SETTINGS
from .common import check_pi0, polytope

KINDS = ("occupation", "rate")


@dataclass(frozen=True, eq=False)
class MaxEntropyResult:
    """pi, policy (X, U); entropy (nats) of the chosen kind; cost, cost_perturbation;
    budget; budget_active (the constraint binds); multiplier of the budget; logdet_forms;
    status (cvxpy's)."""

    pi: np.ndarray
    policy: np.ndarray
    kind: str
    entropy: float
    cost: float
    cost_perturbation: float
    budget: float | None
    budget_active: bool
    multiplier: float
    logdet_forms: dict[str, float]
    status: str


def entropy(pi: np.ndarray, P: np.ndarray, kind: str = "occupation") -> float:
    """The entropy (nats) of plan pi (X, U) of the given kind (module doc)."""
    pi = np.clip(np.asarray(pi, dtype=float), 0.0, None)
    if kind == "occupation":
        return float(-np.sum(xlogy(pi, pi)))
    if kind == "rate":
        px = pi.sum(axis=1, keepdims=True)
        mu = np.where(px > 0, pi / np.where(px > 0, px, 1.0), 0.0)
        h = -np.sum(xlogy(P, P), axis=2).T  # (X, U): h[i, u] = -sum_j P log P
        return float(-np.sum(xlogy(pi, mu)) + np.sum(pi * h))
    raise ValueError(f"unknown entropy kind {kind!r}; expected one of {KINDS}")


def max_entropy_plan(
    mdp: MDP, pi0: np.ndarray, budget: float | None, *, kind: str = "occupation"
) -> MaxEntropyResult:
    """Maximise the entropy of ``kind`` over the occupation polytope subject to
    c0 . pi <= (1 + budget) c0 . pi0 (``budget`` None: no budget). budget must be > 0."""
    if kind not in KINDS:
        raise ValueError(f"unknown entropy kind {kind!r}; expected one of {KINDS}")
    pi0, cost0 = check_pi0(mdp, pi0)
    if budget is not None and not (np.isfinite(budget) and budget > 0):
        raise ValueError(f"budget b = {budget!r} must be > 0 (a relative cost increase)")
    poly = polytope(mdp)
    x = cp.Variable(poly.n, nonneg=True)
    cons = [poly.E @ x == 0, cp.sum(x) == 1]
    if kind == "occupation":
        obj = cp.sum(cp.entr(x))
    else:
        h = -np.sum(xlogy(mdp.P, mdp.P), axis=2).T.ravel()
        px_rep = poly.S.T @ (poly.S @ x)  # pi_X(i) repeated per action
        obj = -cp.sum(cp.rel_entr(x, px_rep)) + h @ x
    budget_con = None
    if budget is not None:
        ctil = (poly.c - cost0) / cost0  # ((c0 - cost0)/cost0) . x <= b, as in masking_ccp
        budget_con = ctil @ x <= budget
        cons.append(budget_con)
    prob = cp.Problem(cp.Maximize(obj), cons)
    prob.solve(solver=cp.CLARABEL, **CLARABEL_SETTINGS)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
        raise RuntimeError(f"maximum-entropy problem ({kind}) ended with status {prob.status}")
    xv = np.clip(np.asarray(x.value, dtype=float), 0.0, None)
    xv /= xv.sum()
    pi = xv.reshape(mdp.n_states, mdp.n_actions)
    cost = float(poly.c @ xv)
    pert = (cost - cost0) / cost0
    lam = 0.0 if budget_con is None else float(budget_con.dual_value) / cost0
    return MaxEntropyResult(
        pi=pi,
        policy=pi / pi.sum(axis=1, keepdims=True),
        kind=kind,
        entropy=entropy(pi, mdp.P, kind),
        cost=cost,
        cost_perturbation=pert,
        budget=budget,
        budget_active=bool(budget is not None and pert >= budget * (1 - 1e-6)),
        multiplier=lam,
        logdet_forms=logdet_table(pi, mdp.P, omit_undefined=True),
        status=str(prob.status),
    )
