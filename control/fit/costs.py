r"""Fit eq:Cost, the paper's cost model, to measured costs (DESIGN §5).

Costs (eq:Cost): c(i, u) = (1 - tanh(s_i / chi)) C_u, fitted by (weighted) least squares:
for fixed chi the C_u are linear (closed form), and chi > 0 is found by a bounded 1-D search
of the profile residual sum of squares over log chi. Quality: weighted R^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from .jsonable import fields_to_json


@dataclass(frozen=True)
class CostFit:
    """Least-squares fit of eq:Cost, c(i,u) = (1 - tanh(s_i / chi)) C_u.

    C_u : (U,) fitted action costs; chi_db : fitted chi (dB, > 0).
    C_u_se, chi_se_db : Gauss-Newton standard errors (residual variance from the fit).
    c : (X, U) fitted costs; rss : weighted residual sum of squares; r2 : weighted R^2
    (1 - rss / total sum of squares about the weighted mean).
    at_bound : True when chi sits at an end of its search interval (chi not identified:
    costs nearly constant or nearly a step in SINR).
    """

    C_u: np.ndarray
    chi_db: float
    C_u_se: np.ndarray
    chi_se_db: float
    c: np.ndarray
    rss: float
    r2: float
    at_bound: bool

    def to_dict(self) -> dict:
        """Every field, JSON-ready, arrays with their shapes (:mod:`control.fit.jsonable`)."""
        return fields_to_json(self)


def fit_costs(
    c: np.ndarray,
    sinr_db: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    chi_bounds_db: tuple[float, float] = (0.1, 1000.0),
) -> CostFit:
    """Weighted least squares C_u, chi of eq:Cost to costs c (X, U).

    c : (X, U) measured (or estimated) costs c(i, u); NaN entries are ignored.
    sinr_db : (X,) bin SINRs in dB.
    weights : (X, U) >= 0, e.g. visit counts of (i, u) (the variance of a mean cost goes
        as 1/visits); default all ones.
    chi_bounds_db : search interval for chi (dB), 0 < lo < hi.
    """
    c = np.asarray(c, dtype=float)
    s = np.asarray(sinr_db, dtype=float)
    if c.ndim != 2 or s.shape != (c.shape[0],):
        raise ValueError(
            f"fit_costs: c must be (X, U) with X = len(sinr_db) = {s.size}, got {c.shape}"
        )
    w = np.ones_like(c) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != c.shape or np.any(~np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"fit_costs: weights must be finite, >= 0 and shaped {c.shape}")
    lo, hi = (float(b) for b in chi_bounds_db)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ValueError(
            f"fit_costs: chi_bounds_db must satisfy 0 < lo < hi, got {chi_bounds_db!r}"
        )
    w = np.where(np.isfinite(c), w, 0.0)
    y = np.where(np.isfinite(c), c, 0.0)
    if np.count_nonzero(w) < c.shape[1] + 1:
        raise ValueError("fit_costs: fewer weighted finite costs than parameters (U + 1)")

    def profile(log_chi: float) -> tuple[float, np.ndarray]:
        f = 1.0 - np.tanh(s / np.exp(log_chi))  # (X,)
        den = (w * f[:, None] ** 2).sum(0)
        C = np.where(den > 0, (w * y * f[:, None]).sum(0) / np.where(den > 0, den, 1.0), 0.0)
        return float((w * (y - np.outer(f, C)) ** 2).sum()), C

    grid = np.linspace(np.log(lo), np.log(hi), 121)
    rss_grid = np.array([profile(g)[0] for g in grid])
    k = int(np.argmin(rss_grid))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = optimize.minimize_scalar(
        lambda g: profile(g)[0], bounds=(a, b), method="bounded", options={"xatol": 1e-10}
    )
    log_chi = float(res.x) if res.fun <= rss_grid[k] else float(grid[k])
    rss, C = profile(log_chi)
    chi = float(np.exp(log_chi))
    at_bound = bool(log_chi - np.log(lo) < 1e-3 or np.log(hi) - log_chi < 1e-3)
    fitted = np.outer(1.0 - np.tanh(s / chi), C)
    ybar = (w * y).sum() / w.sum()
    tss = float((w * (y - ybar) ** 2).sum())
    r2 = 1.0 - rss / tss if tss > 0 else float("nan")

    # Gauss-Newton covariance: J = d fitted / d(C, chi), sigma^2 = rss / (n - p)
    f = 1.0 - np.tanh(s / chi)
    df_dchi = (s / chi**2) / np.cosh(s / chi) ** 2  # d(1 - tanh(s/chi))/dchi
    X, U = c.shape
    J = np.zeros((X, U, U + 1))
    J[:, np.arange(U), np.arange(U)] = f[:, None]
    J[:, :, U] = np.outer(df_dchi, C)
    mask = w > 0
    Jm, wm = J[mask], w[mask]
    dof = int(mask.sum()) - (U + 1)
    C_se, chi_se = np.full(U, np.nan), float("nan")
    if dof > 0:
        sigma2 = rss / dof
        try:
            cov = sigma2 * np.linalg.inv(Jm.T @ (wm[:, None] * Jm))
            se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
            C_se, chi_se = se[:U], float(se[U])
        except np.linalg.LinAlgError:
            pass
    return CostFit(
        C_u=C,
        chi_db=chi,
        C_u_se=C_se,
        chi_se_db=chi_se,
        c=fitted,
        rss=rss,
        r2=r2,
        at_bound=at_bound,
    )
