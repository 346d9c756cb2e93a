r"""Markov-order test of the controlled state sequence (DESIGN §2).

:func:`markov_order_test` is the likelihood-ratio (G) test of first- against second-order
dynamics (Anderson & Goodman 1957): H0 P(x_{k+1} | x_k, u_k) against H1 P(x_{k+1} | h_k, x_k,
u_k), with h_k = x_{k-1} by default or another label such as the previous action u_{k-1}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class MarkovTest:
    """G test of order 1 (H0) against order 2 (H1); p_value = chi2.sf(G, dof)."""

    statistic: float
    dof: int
    p_value: float
    n_transitions: int

    def to_dict(self) -> dict:
        return {
            "statistic": self.statistic,
            "dof": self.dof,
            "p_value": self.p_value,
            "n_transitions": self.n_transitions,
        }


def markov_order_test(
    states: np.ndarray,
    actions: np.ndarray,
    n_states: int,
    n_actions: int,
    *,
    previous: np.ndarray | None = None,
    n_previous: int | None = None,
) -> MarkovTest:
    """Likelihood-ratio test of P(x_{k+1}|x_k,u_k) against P(x_{k+1}|h_k,x_k,u_k).

    states, actions : (n+1,) int labels x_0..x_n in 0..n_states-1, u_0..u_n in
    0..n_actions-1.
    h_k = x_{k-1} by default (order 1 against order 2); ``previous`` (n+1,) gives other
    labels h_k in 0..n_previous-1, e.g. the previous action u_{k-1} (only h[1:-1] is used).
    G = 2 sum N(h,i,u,j) log[N(h,i,u,j) N(i,u) / (N(h,i,u) N(i,u,j))], asymptotically
    chi^2 with sum over (i,u) of (r_iu - 1)(c_iu - 1) degrees of freedom, r_iu and c_iu the
    numbers of h and of next states j observed with (i,u) (zero margins carry no
    parameter; Anderson & Goodman 1957, Bishop, Fienberg & Holland 1975 §5.4).
    """
    s = np.asarray(states, dtype=int)
    a = np.asarray(actions, dtype=int)
    if s.size < 3:
        raise ValueError(f"markov_order_test: needs >= 3 states, got {s.size}")
    if previous is None:
        h, n_h = s[:-2], n_states
    else:
        prev = np.asarray(previous, dtype=int)
        if prev.shape != s.shape or n_previous is None:
            raise ValueError(
                f"markov_order_test: previous must have shape {s.shape} and "
                f"n_previous must be given, got {prev.shape}, {n_previous!r}"
            )
        h, n_h = prev[1:-1], int(n_previous)
    N = np.zeros((n_h, n_states, n_actions, n_states))  # h, i, u, j
    np.add.at(N, (h, s[1:-1], a[1:-1], s[2:]), 1)
    n_hiu = N.sum(axis=3, keepdims=True)
    n_iuj = N.sum(axis=0, keepdims=True)
    n_iu = N.sum(axis=(0, 3), keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(N > 0, N * np.log(N * n_iu / (n_hiu * n_iuj)), 0.0)
    G = 2.0 * float(term.sum())
    r = (n_hiu[..., 0] > 0).sum(axis=0)  # (i, u)
    c = (n_iuj[0] > 0).sum(axis=2)
    dof = int(np.sum(np.maximum(r - 1, 0) * np.maximum(c - 1, 0)))
    p = float(stats.chi2.sf(G, dof)) if dof > 0 else 1.0
    return MarkovTest(G, dof, p, int(s.size - 2))
