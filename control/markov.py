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


@dataclass(frozen=True)
class MarkovPower:
    """Power of :func:`markov_order_test` at the data's length against the higher-order
    model fitted to the same data (:func:`markov_power`): the rejection rate at ``alpha``
    over ``n_sims`` sequences simulated from that model, with its binomial standard error."""

    power: float
    std_error: float
    alpha: float
    n_sims: int

    def to_dict(self) -> dict:
        return {
            "power": self.power,
            "std_error": self.std_error,
            "alpha": self.alpha,
            "n_sims": self.n_sims,
        }


def simulate_conditional(
    P2: np.ndarray,
    x0: int,
    x1: int,
    actions: np.ndarray,
    n_actions: int,
    n_sims: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(n_sims, n+1) state sequences with x_{k+1} ~ P2[h_k, x_k, u_k] for k >= 1, h_k =
    x_{k-1} * n_actions + u_{k-1}; x_0, x_1 and the actions (n+1,) as given (exogenous, as
    in an exploration). P2 : (n_states * n_actions, n_states, n_actions, n_states)."""
    a = np.asarray(actions, dtype=int)
    cdf = np.cumsum(P2, axis=-1)
    cdf[..., -1] = 1.0
    x = np.empty((n_sims, a.size), dtype=int)
    x[:, 0], x[:, 1] = x0, x1
    for k in range(1, a.size - 1):
        h = x[:, k - 1] * n_actions + a[k - 1]
        c = cdf[h, x[:, k], a[k]]  # (n_sims, n_states)
        x[:, k + 1] = (c < rng.random((n_sims, 1))).sum(axis=1)
    return x


def markov_power(
    states: np.ndarray,
    actions: np.ndarray,
    n_states: int,
    n_actions: int,
    *,
    alpha: float = 0.01,
    n_sims: int = 200,
    rng: np.random.Generator,
) -> MarkovPower:
    """Power of the joint test (h_k = (x_{k-1}, u_{k-1})) at this length against the
    second-order model fitted to these data (DESIGN §2: a test that does not reject is
    evidence only if it had power). The model: the relative frequencies of x_{k+1} given
    (h_k, x_k, u_k); contexts never observed fall back to the first-order frequencies given
    (x_k, u_k), and those to uniform. The actions are replayed as observed."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    h = s[:-2] * n_actions + a[:-2]
    N2 = np.zeros((n_states * n_actions, n_states, n_actions, n_states))
    np.add.at(N2, (h, s[1:-1], a[1:-1], s[2:]), 1)
    n2 = N2.sum(axis=-1, keepdims=True)
    P2 = np.where(n2 > 0, N2 / np.maximum(n2, 1), first_order_model(s, a, n_states, n_actions))
    sims = simulate_conditional(P2, int(s[0]), int(s[1]), a, n_actions, n_sims, rng)
    rejected = sum(joint_test(x, a, n_states, n_actions).p_value < alpha for x in sims)
    p = rejected / n_sims
    return MarkovPower(float(p), float(np.sqrt(p * (1 - p) / n_sims)), float(alpha), int(n_sims))


def first_order_model(states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int):
    """(n_states * n_actions, n_states, n_actions, n_states): the relative frequencies of
    x_{k+1} given (x_k, u_k) (uniform where never observed), the same for every h_k — the
    null model of the joint test, in the layout of :func:`simulate_conditional`."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    N1 = np.zeros((n_states, n_actions, n_states))
    np.add.at(N1, (s[:-1], a[:-1], s[1:]), 1)
    n1 = N1.sum(axis=-1, keepdims=True)
    P1 = np.where(n1 > 0, N1 / np.maximum(n1, 1), 1.0 / n_states)
    return np.broadcast_to(P1, (n_states * n_actions, *P1.shape)).copy()


def joint_test(states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int):
    """:func:`markov_order_test` with h_k = (x_{k-1}, u_{k-1}): order 1 against order 2 and,
    jointly, against the previous action."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    h = np.concatenate([[0], s[:-1] * n_actions + a[:-1]])
    return markov_order_test(s, a, n_states, n_actions, previous=h, n_previous=n_states * n_actions)


def bootstrap_p_value(
    states: np.ndarray,
    actions: np.ndarray,
    n_states: int,
    n_actions: int,
    *,
    n_sims: int = 200,
    rng: np.random.Generator,
) -> float:
    """Parametric-bootstrap p-value of :func:`joint_test`: (1 + #{G* >= G}) / (n_sims + 1)
    with G* the statistic of sequences simulated from the fitted first-order model (actions
    replayed as observed). The chi^2 approximation of G is liberal on sparse tables — a
    first-order 4-state, 2-action chain of 3000 steps was rejected at 5 % of runs at the
    nominal 1 % (tests/control/test_state_design.py) — the bootstrap holds its level."""
    s, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    G = joint_test(s, a, n_states, n_actions).statistic
    sims = simulate_conditional(
        first_order_model(s, a, n_states, n_actions),
        int(s[0]),
        int(s[1]),
        a,
        n_actions,
        n_sims,
        rng,
    )
    exceed = sum(joint_test(x, a, n_states, n_actions).statistic >= G for x in sims)
    return float((1 + exceed) / (n_sims + 1))
