r"""Dirichlet posterior of transition rows and the type-II ML strength of its prior (DESIGN §5).

Every row r of a count array (last axis, length K) gets a symmetric Dirichlet(alpha, ...,
alpha) prior. Its posterior is Dirichlet(n_r + alpha) (:func:`dirichlet_posterior`):

    mean_rj = (n_rj + alpha) / (n_r + K alpha),
    marginal of entry j: Beta(n_rj + alpha, n_r + K alpha - n_rj - alpha),

whose quantiles give equal-tailed credible intervals; :func:`dirichlet_draws` samples whole
rows (normalised Gamma variates). The empirical MDP (:func:`control.estimate_empirical_mdp`)
and the adversary's Bayesian estimator (``adversary.estimate_bayes``) both use these.

With hundreds of counts per row alpha barely moves the posterior means, but it sets the mass
the posterior gives to transitions never seen: alpha / (n_r + K alpha) each. Where many
transitions are structurally impossible (a coarse mode cannot produce a fine mode's SINR
bin) alpha = 1 predicts visits that never happen. Instead of a fixed alpha,
:func:`fit_dirichlet_concentration` takes the alpha that maximises the marginal likelihood of
all rows' counts (type-II maximum likelihood; Minka 2000, "Estimating a Dirichlet
distribution", the Polya / Dirichlet-multinomial likelihood):

    L(alpha) = sum_r [ lnG(K alpha) - lnG(K alpha + n_r)
                       + sum_j ( lnG(alpha + n_rj) - lnG(alpha) ) ]

(lnG = log Gamma, n_r the row total, K the row length; rows without counts add 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import minimize_scalar
from scipy.special import digamma, gammaln, polygamma

#: search range of alpha; a fit at either end is flagged (``at_bound``)
ALPHA_BOUNDS = (1e-4, 1e4)


@dataclass(frozen=True)
class ConcentrationFit:
    """Result of :func:`fit_dirichlet_concentration`.

    alpha : the maximiser; log_likelihood : L(alpha) (nats); std_error : from the observed
    information -L''(alpha) (nan at a bound); at_bound : the maximiser is an end of
    ``ALPHA_BOUNDS`` (see :func:`fit_dirichlet_concentration`); n_rows : rows with at least
    one count.
    """

    alpha: float
    log_likelihood: float
    std_error: float
    at_bound: bool
    n_rows: int

    def to_dict(self) -> dict:
        return {
            "alpha": self.alpha,
            "log_likelihood": self.log_likelihood,
            "std_error": self.std_error,
            "at_bound": self.at_bound,
            "n_rows": self.n_rows,
        }


def _rows(counts: np.ndarray) -> np.ndarray:
    c = np.asarray(counts, dtype=float)
    if c.ndim < 1 or c.shape[-1] < 2:
        raise ValueError(
            f"fit_dirichlet_concentration: counts shape {c.shape} needs rows of "
            "length >= 2 (last axis)"
        )
    if not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c != np.round(c)):
        raise ValueError("fit_dirichlet_concentration: counts must be finite non-negative integers")
    c = c.reshape(-1, c.shape[-1])
    c = c[c.sum(axis=1) > 0]
    if c.shape[0] == 0:
        raise ValueError("fit_dirichlet_concentration: every row is empty (no counts)")
    return c


def dirichlet_log_marginal(counts: np.ndarray, alpha: float) -> float:
    """L(alpha) of the module doc for ``counts`` (..., K) (rows on the last axis)."""
    c = _rows(counts)
    if not alpha > 0:
        raise ValueError(f"dirichlet_log_marginal: alpha = {alpha!r} must be > 0")
    K = c.shape[1]
    n = c.sum(axis=1)
    return float(
        np.sum(gammaln(K * alpha) - gammaln(K * alpha + n))
        + np.sum(gammaln(alpha + c) - gammaln(alpha))
    )


def dirichlet_log_marginal_grad(counts: np.ndarray, alpha: float) -> float:
    """dL/dalpha = sum_r [K psi(K alpha) - K psi(K alpha + n_r)
    + sum_j (psi(alpha + n_rj) - psi(alpha))] (psi = digamma)."""
    c = _rows(counts)
    K = c.shape[1]
    n = c.sum(axis=1)
    return float(
        np.sum(K * digamma(K * alpha) - K * digamma(K * alpha + n))
        + np.sum(digamma(alpha + c) - digamma(alpha))
    )


def dirichlet_log_marginal_curvature(counts: np.ndarray, alpha: float) -> float:
    """d^2 L / dalpha^2 = sum_r [K^2 psi'(K alpha) - K^2 psi'(K alpha + n_r)
    + sum_j (psi'(alpha + n_rj) - psi'(alpha))] (psi' = trigamma)."""
    c = _rows(counts)
    K = c.shape[1]
    n = c.sum(axis=1)
    return float(
        np.sum(K * K * (polygamma(1, K * alpha) - polygamma(1, K * alpha + n)))
        + np.sum(polygamma(1, alpha + c) - polygamma(1, alpha))
    )


def fit_dirichlet_concentration(counts: np.ndarray) -> ConcentrationFit:
    """Type-II maximum-likelihood alpha of a symmetric Dirichlet shared by all rows.

    counts : (..., K) non-negative integer counts, one row per (state, action) on the last
        axis (e.g. the (U, X, X) transition counts N[u, i, j]). Empty rows are ignored.
    L is evaluated on a log grid over ``ALPHA_BOUNDS`` (81 points) and maximised by a bounded
    Brent search between the neighbours of the best grid point (so a second local maximum
    cannot capture the search). At an end of the range the maximum is there when the
    gradient points outwards (``at_bound``; e.g. every row in one cell: alpha -> 0; rows
    spread as evenly as multinomial draws from the uniform distribution: alpha -> inf). The
    standard error is 1 / sqrt(-L''(alpha)) (trigamma closed form). Raises ValueError when
    no row has two counts: L is then constant (-sum_r ln K) and alpha is not identified.
    """
    c = _rows(counts)
    if not np.any(c.sum(axis=1) >= 2):
        raise ValueError(
            "fit_dirichlet_concentration: no row has two or more counts, so the "
            "marginal likelihood does not depend on alpha (not identified)"
        )
    lo, hi = (math.log(b) for b in ALPHA_BOUNDS)
    grid = np.linspace(lo, hi, 81)
    vals = np.array([dirichlet_log_marginal(c, math.exp(g)) for g in grid])
    k = int(np.argmax(vals))
    at_bound = (k == 0 and dirichlet_log_marginal_grad(c, ALPHA_BOUNDS[0]) <= 0) or (
        k == grid.size - 1 and dirichlet_log_marginal_grad(c, ALPHA_BOUNDS[1]) >= 0
    )
    if at_bound:
        alpha = ALPHA_BOUNDS[0] if k == 0 else ALPHA_BOUNDS[1]
        se = math.nan
    else:
        a_, b_ = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        res = minimize_scalar(
            lambda la: -dirichlet_log_marginal(c, math.exp(la)),
            bounds=(a_, b_),
            method="bounded",
            options={"xatol": 1e-10, "maxiter": 500},
        )
        alpha = math.exp(float(res.x))
        curv = dirichlet_log_marginal_curvature(c, alpha)
        se = 1.0 / math.sqrt(-curv) if curv < 0 else math.nan
    return ConcentrationFit(
        alpha=alpha,
        log_likelihood=dirichlet_log_marginal(c, alpha),
        std_error=se,
        at_bound=bool(at_bound),
        n_rows=int(c.shape[0]),
    )


def _check_alpha(name: str, alpha: float | np.ndarray) -> None:
    if not np.all(np.isfinite(alpha) & (np.asarray(alpha) > 0)):
        raise ValueError(f"{name}: alpha = {alpha!r} must be finite and > 0")


def _posterior(counts: np.ndarray, alpha: float, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(n_rj + alpha, n_r + K alpha): the Dirichlet posterior's parameters and row sums."""
    _check_alpha(name, alpha)
    post = counts + alpha
    return post, post.sum(axis=-1, keepdims=True)


def dirichlet_mean(counts: np.ndarray, alpha: float) -> np.ndarray:
    """Posterior mean (n_rj + alpha) / (n_r + K alpha) of every row (rows on the last axis)."""
    post, total = _posterior(counts, alpha, "dirichlet_mean")
    return post / total


def dirichlet_posterior(
    counts: np.ndarray, alpha: float, *, level: float
) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and equal-tailed credible bounds of every row (module doc).

    counts : (..., K) counts, rows on the last axis (e.g. N[u, i, j] of shape (U, X, X))
    alpha : the symmetric concentration (> 0); level : credible level, 0 < level < 1
    Returns mean (..., K) and bounds (2, ..., K): the (1 - level)/2 and (1 + level)/2
    quantiles of the Beta marginals.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    post, total = _posterior(counts, alpha, "dirichlet_posterior")  # Dirichlet(n_r + alpha)
    mean = post / total
    tail = (1.0 - level) / 2.0
    rest = total - post  # Beta(n_rj + alpha, n_r + K alpha - ...)
    lo = stats.beta.ppf(tail, post, rest)
    hi = stats.beta.ppf(1.0 - tail, post, rest)
    return mean, np.stack([lo, hi])


def dirichlet_draws(
    counts: np.ndarray, alpha: float | np.ndarray, rng: np.random.Generator, size: int
) -> np.ndarray:
    """(size, ..., K) draws of every row from Dirichlet(counts + alpha).

    counts : (..., K); alpha : the concentration, or (size,) one per draw;
    rng : the generator of the Gamma variates; size : number of draws.
    Each row is a vector of independent Gamma(n_rj + alpha, 1) variates over their sum.
    """
    _check_alpha("dirichlet_draws", alpha)
    a = np.asarray(alpha, float)[(...,) + (None,) * counts.ndim] if np.ndim(alpha) else alpha
    g = rng.standard_gamma(np.broadcast_to(counts + a, (size, *counts.shape)))
    return g / g.sum(axis=-1, keepdims=True)
