r"""Closed-form Fisher information of a listening adversary that reads the radar's state
exactly and its action through a memoryless confusion Ca (issue 19, item 4).

The adversary observes (x_k, u~_k) with u~_k ~ Ca[u_k, .] (Ca: U x K, rows stochastic; K may
exceed U, e.g. a "not intercepted" outcome). Given x_k = i, the pair (u_k, x_{k+1}) has the
law w_i(u, j) = mu(u|i) P_ij(u), and the future depends on the past only through x_{k+1}. So
the observed pairs form a Markov chain in x with, per transition, the joint law

    q_i(j, u~) = sum_u mu(u|i) Ca[u, u~] P_ij(u),

and u~_k conditionally independent of everything else given (x_k, x_{k+1}). The likelihood of
(x_0, u~_0, ..., x_n, u~_n) is pi(x_0) prod_k q_{x_k}(x_{k+1}, u~_k) r(u~_n | x_n), and the
per-transition Fisher information about theta = (mu, P) is that of the categorical law q_i
averaged over the stationary state law pi_X of P_mu:

    F_int = sum_i pi_X(i) G_i,    G_i = sum_{j, u~} grad q_i(j,u~) grad q_i(j,u~)^T / q_i(j,u~).

Row i of (mu, P) enters q_i only, so F_int is block diagonal over states, with block i of size
d = (U-1) + U(X-1) = UX - 1, and

    log det F_int = (UX - 1) sum_i log pi_X(i) + sum_i log det G_i(mu(.|i)).

With Ca = I it is the label adversary's structured FIM (``control.fisher.fim(params=
"structured")``: q_i = w_i and the blocks are those of eq:AugTrans's factorisation). G_i
depends on the plan only through mu(.|i) (q is linear in mu), so log det F_int is a smooth
function of the occupation measure pi with the gradient of :func:`intercept_logdet_grad`
(the masking form "intercept" of :mod:`control.masking.intercept`). Parameter order: that
of ``control.fisher.fim(params="structured")``: mu(u|j) (u < U-1) at j(U-1) + u, then
P_ij(u) (j < X-1) at X(U-1) + (i U + u)(X-1) + j. A rank-deficient Ca (two modes read
alike; an out-of-range receiver that reads "not intercepted" always) makes some G_i singular:
log det is -inf and the plan's rows cannot be learnt.
"""

from __future__ import annotations

import numpy as np

from .fisher import _as_pi_P, policy_from_occupation


def _check_confusion(Ca: np.ndarray, U: int) -> np.ndarray:
    Ca = np.asarray(Ca, dtype=float)
    if Ca.ndim != 2 or Ca.shape[0] != U or Ca.shape[1] < 1:
        raise ValueError(f"action_confusion must have shape (U, K) with U = {U}, got {Ca.shape}")
    if not np.all(np.isfinite(Ca)) or Ca.min() < 0 or np.abs(Ca.sum(axis=1) - 1).max() > 1e-8:
        raise ValueError("action_confusion must be row stochastic (C[true, observed])")
    return Ca


def _blocks(mu: np.ndarray, P: np.ndarray, Ca: np.ndarray):
    """q (X, X*K), its gradient g (X, X*K, d) per state's parameters, and the
    mu-derivative of g, h (X, U, X*K, d) and of q, cq (X, U, X*K) (module doc)."""
    U, X, _ = P.shape
    K = Ca.shape[1]
    d = (U - 1) + U * (X - 1)
    Pt = P.transpose(1, 0, 2)  # [i, u, j]
    c = Pt[:, :, :, None] * Ca[None, :, None, :]  # c[i, u, j, k] = P_ij(u) Ca[u, k]
    q = np.einsum("iu,iujk->ijk", mu, c).reshape(X, X * K)
    cq = c.reshape(X, U, X * K)
    g = np.zeros((X, X, K, d))
    # mu(v|i), v < U-1: c[i, v] - c[i, U-1]
    g[..., : U - 1] = (c[:, : U - 1] - c[:, U - 1 : U]).transpose(0, 2, 3, 1)
    # P_ij'(v), j' < X-1: mu_v Ca[v, k] ([j = j'] - [j = X-1])
    sel = np.zeros((X, X - 1))
    sel[: X - 1] = np.eye(X - 1)
    sel[X - 1] = -1.0
    h = np.zeros((X, U, X, K, d))
    for v in range(U):
        cols = slice(U - 1 + v * (X - 1), U - 1 + (v + 1) * (X - 1))
        h[:, v, :, :, cols] = Ca[v][None, None, :, None] * sel[None, :, None, :]
    g += np.einsum("iv,ivjkd->ijkd", mu, h)
    return q, g.reshape(X, X * K, d), h.reshape(X, U, X * K, d), cq


def _G(q, g):
    w = np.where(q > 0, 1.0 / np.where(q > 0, q, 1.0), 0.0)
    return np.einsum("ios,io,iot->ist", g, w, g)


def _global_index(X: int, U: int) -> np.ndarray:
    """(X, d): the structured-order index of state i's d local parameters."""
    idx = np.empty((X, (U - 1) + U * (X - 1)), dtype=np.int64)
    for i in range(X):
        idx[i, : U - 1] = i * (U - 1) + np.arange(U - 1)
        idx[i, U - 1 :] = X * (U - 1) + i * U * (X - 1) + np.arange(U * (X - 1))
    return idx


def intercept_fim(pi: np.ndarray, P: np.ndarray, action_confusion: np.ndarray) -> np.ndarray:
    """F_int (r, r), r = X(U-1) + XU(X-1), per transition (module doc).

    pi : (X, U) occupation measure of the plan (every state visited); P : (U, X, X);
    action_confusion : (U, K) Ca[true, read]."""
    pi, P = _as_pi_P(pi, P)
    U, X, _ = P.shape
    Ca = _check_confusion(action_confusion, U)
    pX = pi.sum(axis=1)
    if pX.min() <= 0:
        raise ValueError(f"state {int(np.argmin(pX))} is never visited: its rows have no FIM")
    q, g, _, _ = _blocks(policy_from_occupation(pi), P, Ca)
    G = _G(q, g) * pX[:, None, None]
    idx = _global_index(X, U)
    r = X * (U - 1) + X * U * (X - 1)
    F = np.zeros((r, r))
    for i in range(X):
        F[np.ix_(idx[i], idx[i])] = G[i]
    return F


BLOCKS = ("both", "policy")


def _local_sets(X: int, U: int, block: str):
    """Index sets of state i's d local parameters: (kept, nuisance) for log det of the
    efficient information of the kept ones, log det G - log det G[nuisance]."""
    d = (U - 1) + U * (X - 1)
    if block == "both":
        return np.arange(d), np.arange(0)
    if block == "policy":
        return np.arange(U - 1), np.arange(U - 1, d)
    raise ValueError(f"block must be one of {BLOCKS}, got {block!r}")


def _dlogdet(q, g, h, cq, S):
    """d log det G[S, S] / d mu_v, (X, U) (the formula of :func:`intercept_logdet_grad`)."""
    if S.size == 0:
        return np.zeros(cq.shape[:2])
    gS, hS = g[..., S], h[..., S]
    Ginv = np.linalg.inv(_G(q, gS))
    w = np.where(q > 0, 1.0 / np.where(q > 0, q, 1.0), 0.0)
    Gg = np.einsum("ist,iot->ios", Ginv, gS)
    quad = np.einsum("ios,ios->io", gS, Gg)
    return 2 * np.einsum("ios,ivos,io->iv", Gg, hS, w) - np.einsum("io,ivo,io->iv", quad, cq, w**2)


def intercept_logdet(
    pi: np.ndarray, P: np.ndarray, action_confusion: np.ndarray, block: str = "both"
) -> float:
    """log det F_int (module doc); -inf when a block is singular.

    pi : (X, U) occupation measure; P : (U, X, X); action_confusion : (U, K) Ca;
    block : "both" (theta = (mu, P)) or "policy" — the efficient information about mu with
    P a nuisance, F_mumu - F_muP F_PP^-1 F_Pmu (the inverse of the plan's CRB block;
    log det F - log det F_PP, per state), which equals ``control.fisher.logdet(pi, P,
    "structured", "policy")`` when Ca = I (there F is block diagonal in mu and P)."""
    pi, P = _as_pi_P(pi, P)
    U, X, _ = P.shape
    Ca = _check_confusion(action_confusion, U)
    keep, nuis = _local_sets(X, U, block)
    pX = pi.sum(axis=1)
    if pX.min() <= 0:
        return -np.inf
    q, g, _, _ = _blocks(policy_from_occupation(pi), P, Ca)
    G = _G(q, g)
    sign, ld = np.linalg.slogdet(G)
    if np.any(sign <= 0):
        return -np.inf
    if nuis.size:
        sn, ldn = np.linalg.slogdet(G[:, nuis][:, :, nuis])
        if np.any(sn <= 0):
            return -np.inf
        ld = ld - ldn
    return float(keep.size * np.log(pX).sum() + ld.sum())


def intercept_logdet_grad(
    pi: np.ndarray, P: np.ndarray, action_confusion: np.ndarray, block: str = "both"
) -> np.ndarray:
    """d log det F_int / d pi (X, U) (module doc): through pi_X(i) and mu(.|i) = pi(i,.)/pi_X(i),

    d log det G_i / d mu_v = sum_o [2 g_o' G_i^-1 h_vo / q_o - (g_o' G_i^-1 g_o) c_vo / q_o^2]

    with g_o = grad q_i(o), h_vo = d g_o / d mu_v and c_vo = d q_o / d mu_v (for "policy" the
    same formula on the nuisance sub-block is subtracted).
    pi : (X, U) occupation measure (interior rows); P : (U, X, X); action_confusion : Ca;
    block : as in :func:`intercept_logdet`."""
    pi, P = _as_pi_P(pi, P)
    U, X, _ = P.shape
    Ca = _check_confusion(action_confusion, U)
    keep, nuis = _local_sets(X, U, block)
    pX = pi.sum(axis=1)
    mu = policy_from_occupation(pi)
    q, g, h, cq = _blocks(mu, P, Ca)
    dmu = _dlogdet(q, g, h, cq, np.arange(g.shape[-1])) - _dlogdet(q, g, h, cq, nuis)
    # mu_w = pi_w / pi_X: d mu_w / d pi_u = ([w = u] - mu_w) / pi_X
    grad = (dmu - (dmu * mu).sum(axis=1, keepdims=True)) / pX[:, None]
    return grad + (keep.size / pX)[:, None]
