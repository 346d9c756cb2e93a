r"""Estimation errors: total variation per row, summed, and the paper's l1 sum (DESIGN §6).

For each of A (rows m = (i,u)), P (rows (u, i)) and mu (rows j):

    TV_r = 1/2 * || row_r(estimate) - row_r(truth) ||_1          (total variation, in [0, 1])
    tv_sum = sum_r TV_r,        l1_sum = sum_r || . ||_1 = 2 * tv_sum

``l1_sum`` of P is what the paper's Fig. "Comparison" plots (it calls it the sum of total
variation distances; total variation is half the l1 norm).

Rows the adversary never visited have no MLE. Two conventions, both reporting how many:

* ``unvisited="uniform"``: such a row is scored as the uniform guess 1/K (what a
  maximum-ignorance adversary would say); every row enters the sums.
* ``unvisited="exclude"``: such rows are left out of the sums (their TV_r is NaN).

A near-deterministic plan leaves most rows (i, u) of A and P unvisited: under "uniform" this
inflates the P error while mu may be known exactly; "exclude" shows the error on what the
adversary could actually see. Always read the sums together with ``n_unvisited``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control import MDP

from .estimate import Estimate
from .trajectory import _check_policy

UNVISITED = ("uniform", "exclude")


@dataclass(frozen=True, eq=False)
class TrueModel:
    """The radar's true P (U, X, X) and plan mu (X, U); A follows by eq:AugTrans."""

    P: np.ndarray
    policy: np.ndarray

    def __post_init__(self) -> None:
        P = MDP(self.P, np.zeros((np.shape(self.P)[1], np.shape(self.P)[0]))).P
        mu = _check_policy(self.policy, P.shape[1], P.shape[0])
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "policy", mu)

    @classmethod
    def from_mdp(cls, mdp: MDP, policy: np.ndarray) -> TrueModel:
        return cls(mdp.P, policy)

    @property
    def A(self) -> np.ndarray:
        """(M, M) A[(i,u),(j,u')] = mu(u'|j) P_ij(u)  (eq:AugTrans)."""
        U, X, _ = self.P.shape
        return np.einsum("uij,jv->iujv", self.P, self.policy).reshape(X * U, X * U)


@dataclass(frozen=True, eq=False)
class ComponentError:
    """Error of one estimated object (A, P or policy).

    tv_rows : per-row total variation, shape of the rows ((M,), (U, X) or (X,)); NaN for
        excluded rows
    tv_sum, l1_sum : sums over the scored rows (l1_sum = 2 tv_sum, the paper's plotted sum)
    tv_mean : tv_sum / n_scored (NaN if nothing scored)
    max_abs : largest entry-wise |estimate - truth| over scored rows
    n_rows, n_unvisited, n_scored : rows in total, rows never visited, rows in the sums
    """

    tv_rows: np.ndarray
    tv_sum: float
    l1_sum: float
    tv_mean: float
    max_abs: float
    n_rows: int
    n_unvisited: int
    n_scored: int

    def to_dict(self) -> dict:
        return {
            "tv_rows": [None if np.isnan(x) else float(x) for x in self.tv_rows.ravel()],
            "tv_rows_shape": list(self.tv_rows.shape),
            "tv_sum": self.tv_sum,
            "l1_sum": self.l1_sum,
            "tv_mean": self.tv_mean,
            "max_abs": self.max_abs,
            "n_rows": self.n_rows,
            "n_unvisited": self.n_unvisited,
            "n_scored": self.n_scored,
        }


@dataclass(frozen=True, eq=False)
class ErrorReport:
    """Errors of A, P and the policy under one ``unvisited`` convention."""

    A: ComponentError
    P: ComponentError
    policy: ComponentError
    unvisited: str

    def to_dict(self) -> dict:
        return {
            "unvisited": self.unvisited,
            "A": self.A.to_dict(),
            "P": self.P.to_dict(),
            "policy": self.policy.to_dict(),
        }


def _component(est: np.ndarray, true: np.ndarray, counts: np.ndarray, unvisited: str):
    visited = counts > 0
    K = est.shape[-1]
    if unvisited == "uniform":
        est = np.where(visited[..., None], est, 1.0 / K)
        scored = np.ones_like(visited)
    else:
        scored = visited
    diff = np.abs(est - true)
    tv = np.where(scored, 0.5 * diff.sum(axis=-1), np.nan)
    n_scored = int(scored.sum())
    tv_sum = float(np.nansum(tv))
    max_abs = float(diff[scored].max()) if n_scored else float("nan")
    return ComponentError(
        tv_rows=tv,
        tv_sum=tv_sum,
        l1_sum=2.0 * tv_sum,
        tv_mean=tv_sum / n_scored if n_scored else float("nan"),
        max_abs=max_abs,
        n_rows=int(visited.size),
        n_unvisited=int((~visited).sum()),
        n_scored=n_scored,
    )


def estimation_error(
    estimate: Estimate, truth: TrueModel, unvisited: str = "uniform"
) -> ErrorReport:
    """Total-variation errors of an :class:`Estimate` against the truth (module docstring).

    estimate : from estimate_mle / estimate_bayes / estimate_em; truth : :class:`TrueModel`.
    unvisited : "uniform" (unvisited rows scored as 1/K) or "exclude" (left out, counted).
    """
    if unvisited not in UNVISITED:
        raise ValueError(f"unvisited must be one of {UNVISITED}, got {unvisited!r}")
    if not isinstance(truth, TrueModel):
        raise TypeError(f"truth must be a TrueModel, got {type(truth).__name__}")
    if truth.P.shape != estimate.P.shape:
        raise ValueError(
            f"truth P {truth.P.shape} does not match the estimate's {estimate.P.shape}"
        )
    return ErrorReport(
        A=_component(estimate.A, truth.A, estimate.A_row_counts, unvisited),
        P=_component(estimate.P, truth.P, estimate.P_row_counts, unvisited),
        policy=_component(estimate.policy, truth.policy, estimate.policy_row_counts, unvisited),
        unvisited=unvisited,
    )
