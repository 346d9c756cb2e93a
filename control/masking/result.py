r"""The result of a masking solve and its KKT check (eq:ECCMLog1, DESIGN §5).

:class:`MaskingResult` is what :class:`control.masking.MaskingProblem` returns;
:func:`kkt_residual` computes the stationarity residual of an answer afresh from the gradient
at it (used by every masking solver: the budget/gamma problem and Algorithms 1 and 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lstsq
from scipy.optimize import lsq_linear

#: A result whose KKT residual exceeds this is reported as not converged.
KKT_TOL = 1e-5
#: Relative slack under which the budget counts as active (and the bound pi >= pi_min).
ACTIVE_TOL = 1e-7


@dataclass(frozen=True, eq=False)
class MaskingResult:
    """A masked plan and its numbers.

    pi : (X, U) occupation measure; policy : (X, U) mu(u|i).
    objective : the value minimised (budget: L; gamma: (c0.(pi-pi0))^2 + gamma L).
    logdet : L (scale * log det F in the chosen form); logdet_forms : log det F in every form.
    cost, cost_perturbation : c0 . pi and (c0 . pi - c0 . pi0) / (c0 . pi0).
    budget : the b asked for (None in gamma mode); budget_active : c0 . pi = (1+b) c0 . pi0.
    multiplier : lambda of the budget constraint (>= 0; NaN in gamma mode).
    gamma : eq:ECCMLog1's gamma (given in gamma mode; 2 Delta / lambda in budget mode).
    kkt_residual : ||grad + multipliers||_inf / max(1, ||grad||_inf) at pi.
    status, converged, iterations : of the best run; start : which documented start won.
    pi_min, floor_binds : the floor and whether some pi(i,u) sits on it.
    """

    pi: np.ndarray
    policy: np.ndarray
    objective: float
    logdet: float
    logdet_forms: dict[str, float]
    cost: float
    cost_perturbation: float
    budget: float | None
    budget_active: bool
    multiplier: float
    gamma: float
    kkt_residual: float
    status: str
    converged: bool
    iterations: int
    solver: str
    start: str
    form: str
    block: str
    pi_min: float = 0.0
    floor_binds: bool = False
    extra: dict = field(default_factory=dict)


def kkt_residual(
    poly,
    x: np.ndarray,
    grad: np.ndarray,
    *,
    budget_cost: float | None,
    pi_min: float = 0.0,
    bvls_always: bool = False,
    barrier: bool = False,
) -> tuple[float, float]:
    """Stationarity residual of min f s.t. x in Pi (and c0 . x <= budget_cost), x >= pi_min.

    Finds multipliers nu (free, equalities), lambda >= 0 (budget, if active) and s >= 0
    (bounds at pi_min) minimising ||grad + E^T nu_E + 1 nu_1 + lambda c - s|| by bounded
    least squares and returns (||residual||_inf / max(1, ||grad||_inf), lambda).
    grad : (X*U,) gradient of the objective at x. bvls_always : BVLS even when no bound
    is at zero (the Clarabel route's, and today's, way; the same answer, slower).
    barrier : the objective has a -log pi term and no floor (b < 0, pi_min = 0), so no bound
    is active at a point where it is finite: no bound columns (on a sparse MDP an optimum has
    entries below 1e-9, and BVLS over ~800 such columns took 200 s at 200 x 4); a zero entry
    gives an infinite gradient and an infinite residual.
    """
    if barrier and not np.all(np.isfinite(grad)):
        return np.inf, np.nan
    cols = [poly.E.T, np.ones((poly.n, 1))]
    lo = [np.full(poly.n_states + 1, -np.inf)]
    active_budget = budget_cost is not None and poly.c @ x >= budget_cost * (1 - ACTIVE_TOL)
    if active_budget:
        cols.append(poly.c[:, None])
        lo.append(np.zeros(1))
    at_bound = np.flatnonzero(x <= pi_min + 1e-9) if not barrier else np.zeros(0, dtype=int)
    if at_bound.size:
        cols.append(-np.eye(poly.n)[:, at_bound])
        lo.append(np.zeros(at_bound.size))
    M = np.hstack(cols)
    lower = np.concatenate(lo)
    if at_bound.size or bvls_always:
        z = lsq_linear(M, -grad, bounds=(lower, np.full(lower.size, np.inf)), method="bvls").x
    else:
        # at most one sign constraint (lambda >= 0): the bounded least squares is the plain
        # one if its lambda >= 0, else the plain one without the budget column (lambda = 0)
        # -- the same answer as BVLS, without its O(n) active-set sweeps
        z = lstsq(M, -grad, lapack_driver="gelsy", check_finite=False)[0]
        if active_budget and z[-1] < 0:
            z = lstsq(M[:, :-1], -grad, lapack_driver="gelsy", check_finite=False)[0]
            z = np.append(z, 0.0)
    r = grad + M @ z
    lam = float(z[poly.n_states + 1]) if active_budget else 0.0
    return float(np.max(np.abs(r)) / max(1.0, float(np.max(np.abs(grad))))), lam
