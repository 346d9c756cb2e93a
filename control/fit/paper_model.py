"""Both fits of the paper's parametric model (eq:TransProb and eq:Cost) and their summary."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .costs import CostFit, fit_costs
from .jsonable import json_value
from .transitions import TransitionFit, fit_transitions


@dataclass(frozen=True)
class PaperModelFit:
    """Both fits of :func:`fit_paper_model`."""

    transitions: TransitionFit
    costs: CostFit

    def to_dict(self) -> dict:
        """Both fits in full (:meth:`TransitionFit.to_dict`, :meth:`CostFit.to_dict`)."""
        return {"transitions": self.transitions.to_dict(), "costs": self.costs.to_dict()}

    def summary(self) -> dict:
        """The main numbers, JSON-ready (:mod:`control.fit.jsonable`: arrays with their shapes,
        NaN -> None): K (X,), t (U,), their standard errors, C_u (U,), chi_db, the deviance
        tests, tv_mean and tv_max over the visited rows, cost_r2 and the status flags."""
        tr, co = self.transitions, self.costs
        return {
            "K": json_value(tr.K),
            "t": json_value(tr.t),
            "t_max": tr.t_max,
            "K_se": json_value(tr.K_se),
            "t_se": json_value(tr.t_se),
            "deviance": tr.deviance,
            "df": tr.df,
            "p_value": json_value(tr.p_value),
            "row_deviance": tr.row_deviance,
            "row_df": tr.row_df,
            "rank_one_lr": tr.rank_one_lr,
            "rank_one_df": tr.rank_one_df,
            "rank_one_p_value": json_value(tr.rank_one_p_value),
            "tv_mean": json_value(float(np.nanmean(tr.tv))),
            "tv_max": json_value(float(np.nanmax(tr.tv))),
            "transitions_converged": tr.converged,
            "positive": tr.positive,
            "C_u": json_value(co.C_u),
            "chi_db": co.chi_db,
            "cost_r2": json_value(co.r2),
            "chi_at_bound": co.at_bound,
        }


def fit_paper_model(
    counts: np.ndarray,
    c: np.ndarray,
    sinr_db: np.ndarray,
    *,
    cost_weights: np.ndarray | None = None,
    t_max: float = 1.0,
    pseudo_count: float = 0.0,
) -> PaperModelFit:
    """Fit eq:TransProb (ML on ``counts`` (U, X, X)) and eq:Cost (LS on ``c`` (X, U)).

    ``cost_weights`` defaults to the visit counts of (i, u), counts.sum(-1).T.
    """
    counts = np.asarray(counts, dtype=float)
    if cost_weights is None and counts.ndim == 3:
        cost_weights = counts.sum(axis=-1).T
    return PaperModelFit(
        transitions=fit_transitions(counts, sinr_db, t_max=t_max, pseudo_count=pseudo_count),
        costs=fit_costs(c, sinr_db, weights=cost_weights),
    )
