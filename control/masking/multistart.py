r"""The paper-style baseline: SciPy SLSQP from random feasible starts (paper Sec. V-A).

The paper solved eq:ECCMLog1 with fmincon from random initial points and averaged the
policies of 200 runs. Here each start is the occupation measure of a random policy
(Dirichlet(1) rows; interior), pulled towards pi0 along the segment until it meets the
budget (so every start is feasible; still interior), SLSQP minimises the same objective as
:class:`control.masking.MaskingProblem` (budget or gamma form) with the polytope's equalities
(one redundant balance row dropped) and bounds pi >= lower. A run counts when SLSQP ends
with success or "positive directional derivative" and, after a minimum-norm correction of the
equalities, exceeds the budget by at most FEAS_TOL (relative). Both are reported: the best run,
and the plan of the averaged policy (the average of local optima is itself no optimum and
its cost differs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .common import occupation_from_policy
from .problem import MaskingProblem
from .result import MaskingResult


@dataclass(frozen=True, eq=False)
class MultistartResult:
    """best : the lowest-objective converged run; averaged : the plan of the mean policy;
    objectives : (n_starts,) final objective per run (NaN where SLSQP failed);
    n_converged : runs SLSQP reported as successful."""

    best: MaskingResult
    averaged: MaskingResult
    objectives: np.ndarray
    n_converged: int


#: A run is kept when it exceeds the budget by at most this relative amount (SLSQP's
#: inequality is met only to about its ftol; this slack favours the baseline).
FEAS_TOL = 1e-6


class _Run:
    def __init__(self, x, status, converged, iterations) -> None:
        self.x, self.status, self.converged, self.iterations = x, status, converged, iterations


def masking_multistart(
    problem: MaskingProblem,
    *,
    rng: np.random.Generator,
    budget: float | None = None,
    gamma: float | None = None,
    n_starts: int = 200,
    maxiter: int = 500,
    ftol: float = 1e-12,
) -> MultistartResult:
    """SLSQP from ``n_starts`` random feasible starts on ``problem``: the budget form (give
    ``budget``) or the gamma form (give ``gamma``)."""
    if (budget is None) == (gamma is None):
        raise ValueError("give exactly one of budget and gamma")
    if budget is not None:
        budget = problem.check_budget(budget)
    elif not (np.isfinite(gamma) and gamma > 0):
        raise ValueError(f"gamma = {gamma!r} must be > 0 (the weight of log det F)")
    if n_starts < 1:
        raise ValueError(f"n_starts = {n_starts!r} must be >= 1")
    poly, dc, X = problem.poly, problem.dc, problem.mdp.n_states
    A, rhs = poly.equality(drop_redundant=True)
    A_pinv = np.linalg.pinv(A)
    c, cost0 = poly.c, problem.cost0
    lower = max(problem.pi_min, 1e-12 if dc.b != 0 else 0.0)

    if budget is None:

        def fun(x):
            return (c @ x - cost0) ** 2 + gamma * dc.value(x, X)

        def jac(x):
            return 2.0 * (c @ x - cost0) * c + gamma * dc.grad(x, X)
    else:

        def fun(x):
            return dc.value(x, X)

        def jac(x):
            return dc.grad(x, X)

    bc = np.inf if budget is None else (1.0 + budget) * cost0
    cons = [{"type": "eq", "fun": lambda x: A @ x - rhs, "jac": lambda x: A}]
    if budget is not None:
        cons.append(
            {"type": "ineq", "fun": lambda x: np.array([bc - c @ x]), "jac": lambda x: -c[None]}
        )
    mdp = problem.mdp
    mus = rng.dirichlet(np.ones(mdp.n_actions), size=(n_starts, mdp.n_states))
    starts = occupation_from_policy(mdp.P, mus).reshape(n_starts, -1)
    if budget is not None:
        # budget-feasible starts: pull a too-expensive plan towards pi0 along the segment
        # (inside the polytope) until it costs 99.9 % of the allowed increase
        extra = starts @ c - cost0
        t = np.minimum(1.0, 0.999 * budget * cost0 / np.maximum(extra, 1e-300))[:, None]
        starts = (1.0 - t) * problem.pi0.ravel()[None] + t * starts
    objectives = np.full(n_starts, np.nan)
    best, best_f, policies = None, np.inf, []
    for k in range(n_starts):
        out = minimize(
            fun,
            np.maximum(starts[k], lower),
            jac=jac,
            method="SLSQP",
            bounds=[(lower, 1.0)] * poly.n,
            constraints=cons,
            options={"maxiter": maxiter, "ftol": ftol},
        )
        # accept SLSQP's own success and its "positive directional derivative" ending (8),
        # after a minimum-norm correction of the equalities, when the point is feasible
        x = np.clip(out.x - A_pinv @ (A @ out.x - rhs), 0.0, None)
        f = fun(x)
        if out.status not in (0, 8) or not np.isfinite(f):
            continue
        if budget is not None and c @ x > bc * (1.0 + FEAS_TOL):
            continue
        objectives[k] = f
        pi = x.reshape(mdp.n_states, mdp.n_actions)
        policies.append(pi / pi.sum(axis=1, keepdims=True))
        if f < best_f:
            best_f, best = f, (x, out)
    if best is None:
        raise RuntimeError(f"SLSQP failed from all {n_starts} starts")
    x, out = best
    run = _Run(x, "converged", True, int(out.nit))
    kw = (
        {"budget": budget, "gamma": None}
        if budget is not None
        else {"budget": None, "gamma": gamma}
    )
    best_res = problem._result(x, run, start=f"best of {n_starts}", solver="slsqp", **kw)
    mean_mu = np.mean(policies, axis=0)
    x_avg = occupation_from_policy(mdp.P, mean_mu).ravel()
    avg_run = _Run(x_avg, "averaged policy (no optimum)", False, 0)
    avg_res = problem._result(
        x_avg, avg_run, start=f"mean policy of {len(policies)}", solver="slsqp-average", **kw
    )
    return MultistartResult(best_res, avg_res, objectives, len(policies))
