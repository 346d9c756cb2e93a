r"""A support-aware Dirichlet prior for the rows of P: mass only where the physics can go
(DESIGN §5; structural zeros).

The symmetric prior Dirichlet(alpha, ..., alpha) (:mod:`control.dirichlet`) gives every
transition never seen the posterior mass alpha / (n_r + K alpha). Where many transitions are
structurally impossible — coarse tracking cannot produce a fine mode's SINR bins — that mass
is pure bias, and it reaches the plans, the Fisher information and the adversary's
predictions. This prior keeps alpha on the *support* of each action, the next states seen
under that action from any state, and puts a small *leak* epsilon elsewhere:

    alpha_{u,i,j} = alpha    if j was ever reached under action u (from any state i'),
                    epsilon  otherwise.

alpha is the type-II maximum-likelihood value on the support (the Dirichlet-multinomial
marginal with a non-symmetric parameter vector, Minka 2000). epsilon cannot be fitted on the
same data — the off-support entries have no counts by construction, so the marginal
likelihood always prefers epsilon -> 0 — so it is chosen by blocked cross-validation: the
sequence is cut into ``n_folds`` contiguous blocks; for each, the support and counts come
from the other blocks and the held-out transitions are scored by their posterior-mean
log probability (a proper score). The same score compares the support prior with the fitted
symmetric prior (:func:`compare_priors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import gammaln

from .dirichlet import ALPHA_BOUNDS, fit_dirichlet_concentration

#: candidate leaks, relative to alpha
LEAK_GRID = tuple(10.0**e for e in range(-6, 1))


def counts_of(states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int):
    """(U, X, X) transition counts N[u, i, j] of a sequence (u_n enters no transition)."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    N = np.zeros((n_actions, n_states, n_states))
    np.add.at(N, (a[:-1], s[:-1], s[1:]), 1)
    return N


def support(counts: np.ndarray) -> np.ndarray:
    """(U, X, X) bool: j reached under action u from any state (broadcast over i)."""
    seen = np.asarray(counts).sum(axis=1, keepdims=True) > 0
    return np.broadcast_to(seen, np.shape(counts))


def support_alpha(counts: np.ndarray, alpha: float, leak: float) -> np.ndarray:
    """(U, X, X) prior parameters: alpha on :func:`support`, ``leak`` (absolute) elsewhere."""
    return np.where(support(counts), float(alpha), float(leak))


def log_marginal(counts: np.ndarray, prior: np.ndarray) -> float:
    """Dirichlet-multinomial log marginal of every non-empty row, prior (..., K)."""
    c = np.asarray(counts, dtype=float).reshape(-1, np.shape(counts)[-1])
    a = np.broadcast_to(prior, np.shape(counts)).reshape(c.shape)
    keep = c.sum(axis=1) > 0
    c, a = c[keep], a[keep]
    A, n = a.sum(axis=1), c.sum(axis=1)
    return float(np.sum(gammaln(A) - gammaln(A + n)) + np.sum(gammaln(a + c) - gammaln(a)))


def fit_support_alpha(counts: np.ndarray, leak_rel: float) -> float:
    """Type-II ML alpha of the support prior with leak = leak_rel * alpha."""
    S = support(counts)

    def neg(la: float) -> float:
        a = math.exp(la)
        return -log_marginal(counts, np.where(S, a, leak_rel * a))

    lo, hi = (math.log(b) for b in ALPHA_BOUNDS)
    grid = np.linspace(lo, hi, 41)
    k = int(np.argmin([neg(g) for g in grid]))
    res = minimize_scalar(
        neg,
        bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]),
        method="bounded",
        options={"xatol": 1e-8},
    )
    return math.exp(float(res.x))


def _folds(n: int, n_folds: int) -> list[np.ndarray]:
    edges = np.linspace(0, n, n_folds + 1).astype(int)
    return [np.arange(edges[f], edges[f + 1]) for f in range(n_folds)]


def cv_log_score(
    states: np.ndarray,
    actions: np.ndarray,
    n_states: int,
    n_actions: int,
    prior: str,
    *,
    leak_rel: float = 0.0,
    n_folds: int = 5,
) -> float:
    """Mean held-out log p(x_{k+1} | x_k, u_k) of blocked cross-validation (module doc);
    ``prior`` "symmetric" (alpha fitted by :func:`control.fit_dirichlet_concentration`) or
    "support" (alpha by :func:`fit_support_alpha`, leak = leak_rel * alpha)."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    n = s.size - 1
    total = 0.0
    for idx in _folds(n, n_folds):
        train = np.ones(n, dtype=bool)
        train[idx] = False
        N = np.zeros((n_actions, n_states, n_states))
        k = np.flatnonzero(train)
        np.add.at(N, (a[k], s[k], s[k + 1]), 1)
        if prior == "symmetric":
            fit = fit_dirichlet_concentration(N)
            pri = np.full(N.shape, fit.alpha)
        elif prior == "support":
            al = fit_support_alpha(N, leak_rel)
            pri = np.where(support(N), al, leak_rel * al)
        else:
            raise ValueError(f"cv_log_score: prior = {prior!r} not 'symmetric' or 'support'")
        post = N + pri
        P = post / post.sum(axis=-1, keepdims=True)
        total += float(np.sum(np.log(np.maximum(P[a[idx], s[idx], s[idx + 1]], 1e-300))))
    return total / n


@dataclass(frozen=True)
class PriorComparison:
    """Blocked-CV log scores (nats per transition) of the symmetric and the support prior
    (its leak chosen on ``LEAK_GRID``), and the support prior fitted to all the data."""

    symmetric: float
    support: float
    leak_rel: float
    scores: dict[float, float]
    alpha: float
    n_folds: int

    @property
    def better(self) -> str:
        return "support" if self.support > self.symmetric else "symmetric"

    def to_dict(self) -> dict:
        return {
            "cv_log_score_symmetric": self.symmetric,
            "cv_log_score_support": self.support,
            "leak_relative": self.leak_rel,
            "cv_log_score_by_leak": {f"{k:g}": v for k, v in self.scores.items()},
            "alpha_support": self.alpha,
            "better": self.better,
            "n_folds": self.n_folds,
        }


def compare_priors(
    states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int, *, n_folds: int = 5
) -> PriorComparison:
    """The leak by blocked CV, and the symmetric prior's CV score beside it."""
    scores = {
        lr: cv_log_score(
            states, actions, n_states, n_actions, "support", leak_rel=lr, n_folds=n_folds
        )
        for lr in LEAK_GRID
    }
    best = max(scores, key=scores.get)
    sym = cv_log_score(states, actions, n_states, n_actions, "symmetric", n_folds=n_folds)
    alpha = fit_support_alpha(counts_of(states, actions, n_states, n_actions), best)
    return PriorComparison(sym, scores[best], best, scores, alpha, n_folds)
