r"""EM (Baum–Welch) estimate of mu and P when the adversary misreads states or actions.

With a confusion matrix the observed sequence o_k is a hidden Markov model: the hidden
y_k = (x_k, u_k) follows A(theta)[(i,u),(j,u')] = mu(u'|j) P_ij(u) (eq:AugTrans) and emits
o_k with probability B[y_k, o_k] = Cs[x_k, x~_k] Ca[u_k, u~_k] (known). The count MLE on o_k
is biased (it estimates the chain of the misread labels); EM maximises the likelihood of
the observed sequence in the structured parameters theta = (mu, P) and an initial law rho:

* E-step: scaled forward–backward (Rabiner 1989, eqs. 92–93), expected transition counts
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


def forward_backward(
    A: np.ndarray, rho: np.ndarray, Bo: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Scaled forward-backward of an HMM with per-step emission likelihoods Bo (n+1, M).

    Returns xi (M, M) = sum_k P(y_k=m, y_{k+1}=n | o), gamma_0 (M,) and log p(o).
    """
    T, M = Bo.shape
    alpha = np.empty((T, M))
    c = np.empty(T)
    a = rho * Bo[0]
    c[0] = a.sum()
    alpha[0] = a / c[0]
    for k in range(1, T):
        a = (alpha[k - 1] @ A) * Bo[k]
        c[k] = a.sum()
        alpha[k] = a / c[k]
    beta = np.empty((T, M))
    beta[-1] = 1.0
    for k in range(T - 2, -1, -1):
        beta[k] = A @ (Bo[k + 1] * beta[k + 1]) / c[k + 1]
    xi = A * (alpha[:-1].T @ (Bo[1:] * beta[1:] / c[1:, None]))
    return xi, alpha[0] * beta[0], float(np.log(c).sum())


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
    naive = transition_counts(observed, n_states, n_actions)
    N_P, N_mu = marginal_counts(naive, n_states, n_actions)
    P = 0.5 * _normalise_rows(N_P) + 0.5 / n_states
    mu = 0.5 * _normalise_rows(N_mu) + 0.5 / n_actions
    rho = np.full(M, 1.0 / M)
    Bo = B[:, observed.augmented(n_actions)].T  # (n+1, M) likelihood of o_k given y_k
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
        P_new = xP / xP.sum(axis=2, keepdims=True)
        mu_new = xmu / xmu.sum(axis=1, keepdims=True)
        change = max(np.abs(P_new - P).max(), np.abs(mu_new - mu).max())
        P, mu, rho = P_new, mu_new, gamma0 / gamma0.sum()
        if change < tol:
            converged = True
            break
    est = estimate_from_counts(
        xi,
        n_states,
        n_actions,
        method="em",
        info={"iterations": it, "log_likelihood": loglik_prev, "converged": converged, "tol": tol},
    )
    # the structured estimates are the EM fixed point; A is the structured A(mu, P)
    return Estimate(
        method="em",
        n_states=n_states,
        n_actions=n_actions,
        n_transitions=observed.n_transitions,
        transition_counts=xi,
        A=_structured_A(mu, P),
        P=P,
        policy=mu,
        occupation=est.occupation,
        A_row_counts=est.A_row_counts,
        policy_row_counts=est.policy_row_counts,
        info=est.info,
    )
