r"""Fit eq:TransProb, the paper's transition model, to transition counts (DESIGN §5).

The bridge from physics to the paper's parameters: given an empirical MDP (transition
counts per action and measured costs), find the K_i, t_u, C_u and chi that make the paper's
model closest to it, and say how close that is.

Transitions (eq:TransProb). With s_j = rho_{j,dB} the SINR that represents bin j,

    P_ij(u) = exp(K_i t_u (s_i - s_j)) / sum_k exp(K_i t_u (s_i - s_k))
            = exp(-theta_iu s_j) / sum_k exp(-theta_iu s_k),      theta_iu = K_i t_u,

so row (i, u) is a one-parameter exponential family in theta_iu, independent of s_i, and
only the products theta_iu are identifiable: (K c, t / c) gives the same P for any c != 0.
**Normalisation:** the fit returns t scaled so that max_u t_u = ``t_max`` (default 1) and K
scaled inversely; compare with other parameter sets through theta = K t^T (or rescale: the
paper's t_u has max 0.928). The fit is maximum likelihood on the transition counts
n[u, i, j] (multinomial log-likelihood, one multinomial per visited row), over the rank-one
matrices theta = K t^T, by Newton's method with the exact Hessian in a gauge where one t
is fixed. Signs are left free (the paper assumes K_i, t_u > 0; the result says whether the
data agree).

Fit quality: the deviance (likelihood-ratio G statistic) against the saturated model
(free rows, P = n / n_row) with its chi-square p-value, the same for the intermediate
"one theta per row" model and the nested test rank-one vs free theta; per-row total
variation 1/2 sum_j |P_fit - P_emp|. The chi-square reference is asymptotic: it needs most
expected counts n_row P_fit,ij to be not small, which rows with tiny P0 (down to 1e-11 in
the paper's model) do not satisfy; read the p-values as indicative when many cells are
sparse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from .jsonable import fields_to_json

#: Newton stops when the largest |score| (scaled by the row counts) falls below this.
SCORE_TOL = 1e-9
MAX_NEWTON_ITER = 200


def _softmax_rows(theta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """P[u, i, j] = exp(-theta[u, i] s_j) / sum_k exp(-theta[u, i] s_k)."""
    logits = -theta[..., None] * s  # (U, X, X)
    logits -= logits.max(axis=-1, keepdims=True)
    P = np.exp(logits)
    return P / P.sum(axis=-1, keepdims=True)


def _row_moments(theta: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E_theta[s] and Var_theta[s] per row (U, X)."""
    P = _softmax_rows(theta, s)
    mean = P @ s
    var = np.maximum(P @ (s**2) - mean**2, 0.0)
    return mean, var


# ----------------------------------------------------------------------------- transitions


@dataclass(frozen=True)
class TransitionFit:
    """Maximum-likelihood fit of eq:TransProb to transition counts.

    K : (X,) fitted K_i (NaN for a state never visited under any action).
    t : (U,) fitted t_u, normalised so that max_u t_u = t_max (NaN for an unused action).
    theta : (U, X) fitted products theta[u, i] = K_i t_u (the identifiable quantities).
    K_se, t_se : (X,), (U,) asymptotic standard errors (inverse observed information) in
        the gauge where t at ``reference_action`` is fixed at t_max (so t_se there is 0).
    P : (U, X, X) fitted transition tensor.
    log_likelihood : multinomial log-likelihood at the fit (without the constant
        multinomial coefficients).
    deviance, df, p_value : G = 2 (l_saturated - l_fit) against free rows, its degrees of
        freedom and chi-square p-value (asymptotic, see the module doc).
    row_deviance, row_df, row_p_value : the same for the "one free theta per row" model.
    rank_one_lr, rank_one_df, rank_one_p_value : nested LR test rank-one theta vs free theta.
    tv : (U, X) total variation 1/2 sum_j |P_fit - P_emp| per row (NaN for unvisited rows).
    visited : (U, X) bool, rows with at least one count.
    converged, n_iter : Newton status.
    positive : True when every identified K_i and t_u is >= 0 (the paper's assumption).
    """

    K: np.ndarray
    t: np.ndarray
    theta: np.ndarray
    K_se: np.ndarray
    t_se: np.ndarray
    P: np.ndarray
    log_likelihood: float
    deviance: float
    df: int
    p_value: float
    row_deviance: float
    row_df: int
    row_p_value: float
    rank_one_lr: float
    rank_one_df: int
    rank_one_p_value: float
    tv: np.ndarray
    visited: np.ndarray
    reference_action: int
    t_max: float
    converged: bool
    n_iter: int
    positive: bool

    def to_dict(self) -> dict:
        """Every field, JSON-ready, arrays with their shapes (:mod:`control.fit.jsonable`)."""
        return fields_to_json(self)


def _check_counts_sinr(counts: np.ndarray, sinr_db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(counts, dtype=float)
    s = np.asarray(sinr_db, dtype=float)
    if n.ndim != 3 or n.shape[1] != n.shape[2]:
        raise ValueError(f"fit: counts must have shape (U, X, X), got {n.shape}")
    if s.shape != (n.shape[1],):
        raise ValueError(
            f"fit: sinr_db must have shape ({n.shape[1]},) to match counts, got {s.shape}"
        )
    if not np.all(np.isfinite(n)) or np.any(n < 0):
        bad = tuple(int(k) for k in np.argwhere(~np.isfinite(n) | (n < 0))[0])
        raise ValueError(f"fit: counts{list(bad)} = {float(n[bad])!r} must be finite and >= 0")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"fit: sinr_db must be finite, got {s!r}")
    if np.ptp(s) <= 0:
        raise ValueError(
            f"fit: sinr_db must not be constant (got {s!r}): theta is then unidentifiable"
        )
    return n, s


def _row_theta_mle(n_row: np.ndarray, sbar: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per-row MLE of theta: E_theta[s] = sbar (monotone decreasing in theta), by bisection
    in a bracket; rows whose mean sits at an end of s get a large finite theta."""
    s_c = s - s.mean()
    span = np.ptp(s)
    lim = 60.0 / span  # exp(-lim * span) ~ 1e-26: effectively a one-hot row
    theta = np.zeros_like(sbar)
    for idx in np.ndindex(sbar.shape):
        if n_row[idx] <= 0:
            continue
        target = sbar[idx] - s.mean()

        def f(th: float, target: float = target) -> float:
            return float(_row_moments(np.array([[th]]), s_c)[0][0, 0] - target)

        lo, hi = f(-lim), f(lim)
        if lo <= 0:  # mean at (or above) the top of s: theta -> -inf
            theta[idx] = -lim
        elif hi >= 0:
            theta[idx] = lim
        else:
            theta[idx] = optimize.brentq(f, -lim, lim, xtol=1e-14 / span)
    return theta


def _loglik(theta: np.ndarray, n: np.ndarray, s: np.ndarray) -> float:
    logits = -theta[..., None] * s
    m = logits.max(axis=-1, keepdims=True)
    logZ = m[..., 0] + np.log(np.exp(logits - m).sum(axis=-1))
    return float(np.sum(n * logits) - np.sum(n.sum(axis=-1) * logZ))


def _saturated_loglik(n: np.ndarray) -> float:
    n_row = n.sum(axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(n > 0, n * np.log(n / np.where(n_row > 0, n_row, 1.0)), 0.0)
    return float(terms.sum())


def fit_transitions(
    counts: np.ndarray,
    sinr_db: np.ndarray,
    *,
    t_max: float = 1.0,
    pseudo_count: float = 0.0,
) -> TransitionFit:
    """Maximum-likelihood K_i, t_u of eq:TransProb from transition counts.

    counts : (U, X, X) float >= 0, counts[u, i, j] = number of observed i -> j under u.
    sinr_db : (X,) SINR in dB that represents each bin (the same the model is built with).
    t_max : normalisation, the fitted t is scaled so that max_u t_u = t_max (> 0).
    pseudo_count : added to every cell of a visited row before fitting (a Dirichlet-like
        smoothing that keeps theta finite when a row's counts sit in one end bin); the
        quality statistics are computed on the raw counts.

    Returns a :class:`TransitionFit`. Raises ValueError on bad shapes or values, or when no
    row has counts.
    """
    n_raw, s = _check_counts_sinr(counts, sinr_db)
    if not (np.isfinite(t_max) and t_max > 0):
        raise ValueError(f"fit_transitions: t_max must be > 0, got {t_max!r}")
    if not (np.isfinite(pseudo_count) and pseudo_count >= 0):
        raise ValueError(f"fit_transitions: pseudo_count must be >= 0, got {pseudo_count!r}")
    n_actions, n_states, _ = n_raw.shape
    visited = n_raw.sum(axis=-1) > 0  # (U, X)
    if not visited.any():
        raise ValueError("fit_transitions: counts are all zero; nothing to fit")
    n = n_raw + pseudo_count * visited[..., None]
    s_c = s - s.mean()  # the shift cancels in every row; centring helps conditioning
    n_row = n.sum(axis=-1)
    sbar = np.where(visited, (n @ s_c) / np.where(visited, n_row, 1.0), 0.0)

    # free theta per row (also the intermediate model of the quality report)
    theta_row = _row_theta_mle(n_row, sbar + s.mean(), s)

    # rank-one start: weighted power iterations on theta_row with weights n_row
    K_ok = visited.any(axis=0)  # states seen under some action
    t_ok = visited.any(axis=1)  # actions used in some state
    w = n_row * visited
    u_ref = int(np.argmax(np.where(t_ok, w.sum(axis=1), -1)))
    t = np.where(t_ok, 1.0, 0.0)
    K = np.zeros(n_states)
    for _ in range(50):
        K = np.where(
            K_ok,
            (w * theta_row * t[:, None]).sum(0) / np.maximum((w * t[:, None] ** 2).sum(0), 1e-300),
            0.0,
        )
        t = np.where(t_ok, (w * theta_row * K).sum(1) / np.maximum((w * K**2).sum(1), 1e-300), 0.0)
        if abs(t[u_ref]) > 0:
            K, t = K * t[u_ref], t / t[u_ref]
    # a state/action whose rank-one start is 0 would stall Newton at a saddle: nudge it
    K = np.where(K_ok & (K == 0), 1e-3 / np.ptp(s), K)
    t = np.where(t_ok & (t == 0), 1.0, t)

    converged, n_iter, K, t = _newton_rank_one(n, visited, s_c, K, t, K_ok, t_ok)

    # normalise: the largest-|t| action gets t = t_max > 0 (a sign flip of (K, t) and a
    # rescaling leave theta = K t^T unchanged)
    u_big = int(np.argmax(np.where(t_ok, np.abs(t), -1.0)))
    scale = t[u_big] / t_max
    K, t = K * scale, t / scale
    theta = np.outer(t, K)
    K_se, t_se = _standard_errors(n, visited, s_c, K, t, K_ok, t_ok, u_big)
    K = np.where(K_ok, K, np.nan)
    t = np.where(t_ok, t, np.nan)

    P = _softmax_rows(np.nan_to_num(theta), s_c)
    ll_fit = _loglik(np.where(visited, np.nan_to_num(theta), 0.0), n_raw, s_c)
    if pseudo_count > 0:  # the intermediate model's MLE on the raw counts
        sbar_raw = np.where(visited, (n_raw @ s) / np.where(visited, n_raw.sum(-1), 1.0), 0.0)
        theta_row = _row_theta_mle(n_raw.sum(-1), sbar_raw, s)
    ll_row = _loglik(theta_row, n_raw, s_c)
    ll_sat = _saturated_loglik(n_raw)
    n_vis = int(visited.sum())
    k_params = int(K_ok.sum() + t_ok.sum() - 1)
    dev = max(2.0 * (ll_sat - ll_fit), 0.0)
    df = n_vis * (n_states - 1) - k_params
    row_dev = max(2.0 * (ll_sat - ll_row), 0.0)
    row_df = n_vis * (n_states - 2)
    lr = max(2.0 * (ll_row - ll_fit), 0.0)
    lr_df = n_vis - k_params
    with np.errstate(invalid="ignore", divide="ignore"):
        P_emp = n_raw / n_raw.sum(axis=-1, keepdims=True)
    tv = np.where(visited, 0.5 * np.abs(P - P_emp).sum(axis=-1), np.nan)
    return TransitionFit(
        K=K,
        t=t,
        theta=np.where(visited | (K_ok[None, :] & t_ok[:, None]), theta, np.nan),
        K_se=K_se,
        t_se=t_se,
        P=P,
        log_likelihood=ll_fit,
        deviance=dev,
        df=df,
        p_value=_chi2_sf(dev, df),
        row_deviance=row_dev,
        row_df=row_df,
        row_p_value=_chi2_sf(row_dev, row_df),
        rank_one_lr=lr,
        rank_one_df=lr_df,
        rank_one_p_value=_chi2_sf(lr, lr_df),
        tv=tv,
        visited=visited,
        reference_action=u_big,
        t_max=float(t_max),
        converged=converged,
        n_iter=n_iter,
        positive=bool(np.all(K[K_ok] >= 0) and np.all(t[t_ok] >= 0)),
    )


def _chi2_sf(x: float, df: int) -> float:
    return float(stats.chi2.sf(x, df)) if df > 0 else float("nan")


def _grad_hess(
    n: np.ndarray, visited: np.ndarray, s: np.ndarray, K: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Score and Hessian of the log-likelihood in (K (X), t (U)).

    With theta = t K^T, g = dl/dtheta = n_row E[s] - sum_j n_j s_j and
    h = -d2l/dtheta2 = n_row Var[s]:
      dl/dK_i = sum_u g_iu t_u,          dl/dt_u = sum_i g_iu K_i,
      d2l/dK_i dK_i = -sum_u h t_u^2,    d2l/dt_u dt_u = -sum_i h K_i^2,
      d2l/dK_i dt_u = -h_iu K_i t_u + g_iu.
    """
    theta = np.outer(t, K)
    mean, var = _row_moments(theta, s)
    n_row = n.sum(axis=-1)
    g = np.where(visited, n_row * mean - n @ s, 0.0)  # (U, X)
    h = np.where(visited, n_row * var, 0.0)
    X, U = K.size, t.size
    grad = np.concatenate([(g * t[:, None]).sum(0), (g * K[None, :]).sum(1)])
    H = np.zeros((X + U, X + U))
    H[np.arange(X), np.arange(X)] = -(h * t[:, None] ** 2).sum(0)
    H[X + np.arange(U), X + np.arange(U)] = -(h * K[None, :] ** 2).sum(1)
    cross = (-h * theta + g).T  # (X, U)
    H[:X, X:] = cross
    H[X:, :X] = cross.T
    return grad, H


def _regauge(x: np.ndarray, X: int, t_ok: np.ndarray) -> tuple[np.ndarray, int]:
    """Rescale (K, t) -> (c K, t / c) so that the largest |t_u| is +1 (theta unchanged);
    returns the new x and that action (the gauge Newton holds fixed)."""
    t = x[X:]
    u_ref = int(np.argmax(np.where(t_ok, np.abs(t), -1.0)))
    c = t[u_ref]
    if c == 0:
        return x, u_ref
    return np.concatenate([x[:X] * c, t / c]), u_ref


def _newton_rank_one(
    n: np.ndarray,
    visited: np.ndarray,
    s: np.ndarray,
    K: np.ndarray,
    t: np.ndarray,
    K_ok: np.ndarray,
    t_ok: np.ndarray,
) -> tuple[bool, int, np.ndarray, np.ndarray]:
    """Damped Newton (Levenberg-style when the Hessian is not negative definite) on the free
    coordinates (K_ok, t_ok minus the gauge action); backtracking on the log-likelihood.

    The gauge is re-chosen before every step as the action with the largest |t_u| (held at
    +1): fixing an action whose t tends to 0 would push the optimum to infinity."""
    X = K.size
    scale = max(float(n.sum()), 1.0)
    x = np.concatenate([K, t])
    ll = _loglik(np.where(visited, np.outer(x[X:], x[:X]), 0.0), n, s)
    idx = np.flatnonzero(np.concatenate([K_ok, t_ok]))
    for it in range(1, MAX_NEWTON_ITER + 1):
        x, u_ref = _regauge(x, X, t_ok)
        free = np.concatenate([K_ok, t_ok])
        free[X + u_ref] = False
        idx = np.flatnonzero(free)
        grad, H = _grad_hess(n, visited, s, x[:X], x[X:])
        g, Hf = grad[idx], H[np.ix_(idx, idx)]
        if np.max(np.abs(g)) / scale < SCORE_TOL:
            return True, it - 1, x[:X], x[X:]
        lam = 0.0
        step = None
        for _ in range(60):
            try:
                L = np.linalg.cholesky(-Hf + lam * np.eye(idx.size))
            except np.linalg.LinAlgError:
                lam = max(2 * lam, 1e-8 * max(1.0, float(np.max(np.abs(np.diag(Hf))))))
                continue
            step = np.linalg.solve(L.T, np.linalg.solve(L, g))
            break
        if step is None:
            return False, it, x[:X], x[X:]
        alpha = 1.0
        while alpha > 1e-12:
            x_new = x.copy()
            x_new[idx] += alpha * step
            ll_new = _loglik(np.where(visited, np.outer(x_new[X:], x_new[:X]), 0.0), n, s)
            if ll_new >= ll - 1e-12 * abs(ll):
                break
            alpha /= 2
        else:
            return False, it, x[:X], x[X:]
        x, ll = x_new, ll_new
    grad, _ = _grad_hess(n, visited, s, x[:X], x[X:])
    return bool(np.max(np.abs(grad[idx])) / scale < SCORE_TOL), MAX_NEWTON_ITER, x[:X], x[X:]


def _standard_errors(
    n: np.ndarray,
    visited: np.ndarray,
    s: np.ndarray,
    K: np.ndarray,
    t: np.ndarray,
    K_ok: np.ndarray,
    t_ok: np.ndarray,
    u_ref: int,
) -> tuple[np.ndarray, np.ndarray]:
    X = K.size
    free = np.concatenate([K_ok, t_ok])
    free[X + u_ref] = False
    idx = np.flatnonzero(free)
    _, H = _grad_hess(n, visited, s, K, t)
    se = np.full(X + t.size, np.nan)
    se[X + u_ref] = 0.0
    try:
        cov = np.linalg.inv(-H[np.ix_(idx, idx)])
        se[idx] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        pass
    return se[:X], se[X:]
