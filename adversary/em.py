r"""EM (Baum–Welch) estimate of mu and P when the adversary misreads states or actions.

With a confusion matrix the observed sequence o_k is a hidden Markov model: the hidden
y_k = (x_k, u_k) follows A(theta)[(i,u),(j,u')] = mu(u'|j) P_ij(u) (eq:AugTrans) and emits
o_k with probability B[y_k, o_k] = Cs[x_k, x~_k] Ca[u_k, u~_k] (known). The count MLE on o_k
is biased (it estimates the chain of the misread labels); EM maximises the likelihood of
the observed sequence in the structured parameters theta = (mu, P) and an initial law rho:

* E-step: scaled forward–backward (Rabiner 1989, Sec. V.A), blocked for small M (see
  :func:`_propagate`), giving the expected transition counts
  xi[m, n] = sum_k P(y_k = m, y_{k+1} = n | o) and gamma_0 = P(y_0 | o);
* M-step: because log A_mn = log mu(u'|j) + log P_ij(u), the expected complete-data
  log-likelihood factorises and P_hat, mu_hat are the row-normalised marginals of xi (as in
  :mod:`adversary.estimate`), rho = gamma_0.

Starts from the naive count estimate mixed half-and-half with the uniform law (so every
entry is interior); stops when the largest change of any entry of (mu, P) is below ``tol``.
The likelihood never decreases (checked every iteration).
"""

from __future__ import annotations

import numpy as np

from .estimate import (
    Estimate,
    _normalise_rows,
    estimate_from_counts,
    marginal_counts,
    transition_counts,
)
from .trajectory import Confusion, Trajectory


def _structured_A(mu: np.ndarray, P: np.ndarray) -> np.ndarray:
    U, X, _ = P.shape
    return np.einsum("uij,jv->iujv", P, mu).reshape(X * U, X * U)


#: Above this many hidden states the blocked products (M^3 per step) cost more than the
#: per-step loop (M^2 per step plus Python overhead) and the loop is used.
BLOCKED_MAX_STATES = 16


def _propagate(start: np.ndarray, A: np.ndarray, w: np.ndarray, transpose: bool) -> np.ndarray:
    """Directions of v_0 = start, v_k = v_{k-1} G_k, each normalised to sum 1.

    G_k = A diag(w_k) (``transpose=False``) or diag(w_k) A^T (``transpose=True``);
    w : (n, M). Returns (n+1, M). For small M the sequence is cut into blocks whose prefix
    products are formed for all blocks at once (batched matmul, rescaled every step), then
    chained, so the Python loop runs over the block length, not over n.
    """
    n, M = w.shape
    out = np.empty((n + 1, M))
    v = start / start.sum()
    out[0] = v
    At = A.T
    if M > BLOCKED_MAX_STATES or n < 64:
        for k in range(n):
            v = (v @ A) * w[k] if not transpose else (v * w[k]) @ At
            v = v / v.sum()
            out[k + 1] = v
        return out
    chunk = max(256, 200_000 // (M * M))  # steps per chunk: ~1.6 MB of products (cache)
    for k0 in range(0, n, chunk):
        wc = w[k0 : k0 + chunk]
        C = wc.shape[0]
        L = max(1, int(np.sqrt(C)))
        B = -(-C // L)
        G = np.broadcast_to(np.eye(M), (B * L, M, M)).copy()  # identity padding
        G[:C] = A[None] * wc[:, None, :] if not transpose else wc[:, :, None] * At[None]
        G = G.reshape(B, L, M, M)
        prod = np.empty((B, L, M, M))
        run = G[:, 0]
        run = run / run.sum(axis=(1, 2), keepdims=True)
        prod[:, 0] = run
        for t in range(1, L):
            run = run @ G[:, t]
            run = run / run.sum(axis=(1, 2), keepdims=True)
            prod[:, t] = run
        starts = np.empty((B, M))
        for b in range(B):
            starts[b] = v
            v = v @ prod[b, L - 1]
            v = v / v.sum()
        dirs = np.einsum("bm,btmn->btn", starts, prod).reshape(B * L, M)[:C]
        out[k0 + 1 : k0 + 1 + C] = dirs / dirs.sum(axis=1, keepdims=True)
    return out


def forward_backward(
    A: np.ndarray, rho: np.ndarray, Bo: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Scaled forward-backward of an HMM with per-step emission likelihoods Bo (n+1, M).

    Rabiner's scaled variables: alpha_hat_k = P(y_k | o_0..o_k), c_k = p(o_k | o_0..o_{k-1}),
    beta_hat_k fixed by sum_m alpha_hat_k(m) beta_hat_k(m) = 1 (his scaling makes it so), so
    beta_hat only needs its direction, propagated backwards like alpha.
    Returns xi (M, M) = sum_k P(y_k=m, y_{k+1}=n | o), gamma_0 (M,) and log p(o).
    """
    alpha, beta, c = posteriors(A, rho, Bo)
    xi = A * (alpha[:-1].T @ (Bo[1:] * beta[1:] / c[1:, None]))
    return xi, alpha[0] * beta[0], float(np.log(c).sum())


def posteriors(
    A: np.ndarray, rho: np.ndarray, Bo: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rabiner's scaled alpha_hat (n+1, M), beta_hat (n+1, M) and c (n+1,) of
    :func:`forward_backward`; alpha_hat * beta_hat is P(y_k | o) (each row sums to 1)."""
    a0 = rho * Bo[0]
    alpha = _propagate(a0, A, Bo[1:], transpose=False)
    c = np.empty(Bo.shape[0])
    c[0] = a0.sum()
    c[1:] = ((alpha[:-1] @ A) * Bo[1:]).sum(axis=1)
    back = _propagate(np.ones(A.shape[0]), A, Bo[1:][::-1], transpose=True)[::-1]
    beta = back / np.sum(alpha * back, axis=1, keepdims=True)
    return alpha, beta, c


def estimate_em(
    observed: Trajectory,
    n_states: int,
    n_actions: int,
    confusion: Confusion,
    *,
    max_iter: int = 500,
    tol: float = 1e-6,
) -> Estimate:
    """EM estimate of (mu, P) from a misread trajectory with a known :class:`Confusion`.

    observed : the misread trajectory (e.g. from :func:`observe`); n_states, n_actions :
    |X| and |U|; confusion : the known confusion matrices; max_iter : iteration cap;
    tol : stop when no entry of (mu, P) changes by more than this.

    Returns an Estimate with method "em": ``transition_counts`` are the expected hidden
    counts xi, ``A`` = A(mu_hat, P_hat) (structured), ``info`` holds iterations,
    log-likelihood and whether it converged. Raises ValueError for a bad confusion shape.
    """
    if not isinstance(confusion, Confusion):
        raise TypeError(f"confusion must be a Confusion, got {type(confusion).__name__}")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    B = confusion.emission(n_states, n_actions)
    M = n_states * n_actions
    V = confusion.n_observed_actions(n_actions)  # V > U: extra outcomes ("not intercepted")
    naive = transition_counts(observed, n_states, V)
    N_P, N_mu = marginal_counts(naive, n_states, V)
    N_P, N_mu = N_P[:n_actions], N_mu[:, :n_actions]
    P = 0.5 * _normalise_rows(N_P) + 0.5 / n_states
    mu = 0.5 * _normalise_rows(N_mu) + 0.5 / n_actions
    rho = np.full(M, 1.0 / M)
    Bo = B[:, confusion.observed_index(observed, n_actions)].T  # (n+1, M) p(o_k | y_k)
    loglik_prev = -np.inf
    converged = False
    it = 0
    for it in range(1, int(max_iter) + 1):  # noqa: B007 (it is reported)
        xi, gamma0, loglik = forward_backward(_structured_A(mu, P), rho, Bo)
        if loglik < loglik_prev - 1e-8 * abs(loglik_prev):
            raise RuntimeError(
                f"EM: log-likelihood decreased at iteration {it} ({loglik_prev} -> {loglik})"
            )
        loglik_prev = loglik
        xP, xmu = marginal_counts(xi, n_states, n_actions)
        # a hidden row with no expected visit (e.g. a state never observed when states are
        # read without error) keeps the uniform guess, as in the count MLE
        P_new = _normalise_rows(xP)
        mu_new = _normalise_rows(xmu)
        change = max(np.abs(P_new - P).max(), np.abs(mu_new - mu).max())
        P, mu, rho = P_new, mu_new, gamma0 / gamma0.sum()
        if change < tol:
            converged = True
            break
    info = {"iterations": it, "log_likelihood": loglik_prev, "converged": converged, "tol": tol}
    return structured_estimate("em", observed.n_transitions, xi, mu, P, info)


def structured_estimate(
    method: str, n_transitions: int, xi: np.ndarray, mu: np.ndarray, P: np.ndarray, info: dict
) -> Estimate:
    """The :class:`Estimate` of an EM fixed point (:func:`estimate_em`, and
    :func:`adversary.em_joint.estimate_em_joint`): mu (X, U) and P (U, X, X) as estimated, A
    the structured A(mu, P) (eq:AugTrans), occupation and row counts from the expected
    transition counts xi (n, n) of the last E-step."""
    n_actions, n_states = P.shape[0], P.shape[1]
    counts = estimate_from_counts(xi, n_states, n_actions, method=method, info=info)
    return Estimate(
        method=method,
        n_states=n_states,
        n_actions=n_actions,
        n_transitions=n_transitions,
        transition_counts=xi,
        A=_structured_A(mu, P),
        P=P,
        policy=mu,
        occupation=counts.occupation,
        A_row_counts=counts.A_row_counts,
        policy_row_counts=counts.policy_row_counts,
        info=counts.info,
    )
