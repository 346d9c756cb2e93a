r"""Markov chains of stationary policies: recurrent classes, stationary laws, gain and bias.

For a stationary policy mu with chain P_mu (X, X) and cost c_mu (X,) (Puterman 1994,
§8.2 and §9.1):

* the *closed classes* of P_mu are its strongly connected components with no edge leaving
  (edges are the entries P_mu(i, j) > 0, exactly: entries as small as 1e-11 are edges);
  every other state is transient. P_mu is *unichain* when it has one closed class;
* the gain g (X,) and a bias h (X,) solve (I - P_mu) g = 0 and g + (I - P_mu) h = c_mu
  (eq. 9.1.2-9.1.3 of Puterman): on a closed class C, g = pi_C c_mu is constant and h
  solves the class's Poisson equation; on the transient states T,
  (I - P_TT) g_T = P_T,rec g_rec and (I - P_TT) h_T = c_T - g_T + P_T,rec h_rec.

These are the evaluation step of policy iteration (``control.policy_iteration``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


def closed_classes(P_mu: np.ndarray) -> list[np.ndarray]:
    """The closed (recurrent) classes of the chain P_mu (X, X), each an int array of states
    in increasing order, the classes ordered by their smallest state."""
    support = np.asarray(P_mu) > 0.0
    if support.all():  # the common case (every entry of an empirical or the paper's P > 0)
        return [np.arange(support.shape[0])]
    n_comp, labels = connected_components(csr_matrix(support), directed=True, connection="strong")
    if n_comp == 1:
        return [np.arange(support.shape[0])]
    leaves = np.any(support & (labels[:, None] != labels[None, :]), axis=1)
    is_open = np.zeros(n_comp, dtype=bool)
    is_open[labels[leaves]] = True
    classes = [np.flatnonzero(labels == k) for k in np.flatnonzero(~is_open)]
    return sorted(classes, key=lambda s: int(s[0]))


def class_stationary_law(P_mu: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Stationary law (X,) of the closed class ``states`` of P_mu: pi_C (I - P_CC) = 0 with
    sum pi_C = 1 (one balance equation, redundant, replaced by the normalisation); exactly 0
    outside the class."""
    P_mu = np.asarray(P_mu, dtype=float)
    sub = P_mu[np.ix_(states, states)]
    lhs = (np.eye(len(states)) - sub).T
    lhs[-1] = 1.0
    rhs = np.zeros(len(states))
    rhs[-1] = 1.0
    law = np.zeros(P_mu.shape[0])
    law[states] = np.linalg.solve(lhs, rhs)
    return law


@dataclass(frozen=True, eq=False)
class ChainValues:
    """Gain and bias of a stationary policy's chain (:func:`evaluate_chain`).

    gain : (X,) average cost from each start state (constant on a closed class).
    bias : (X,) a solution h of g + (I - P_mu) h = c_mu; h[0] = 0 when the chain is
        unichain, else h = 0 at the first state of each closed class.
    classes : the closed classes (:func:`closed_classes`).
    """

    gain: np.ndarray
    bias: np.ndarray
    classes: list[np.ndarray]

    @property
    def unichain(self) -> bool:
        return len(self.classes) == 1


def evaluate_chain(P_mu: np.ndarray, c_mu: np.ndarray) -> ChainValues:
    """Gain and bias of the chain P_mu (X, X) with cost c_mu (X,), any chain structure."""
    P_mu = np.asarray(P_mu, dtype=float)
    c_mu = np.asarray(c_mu, dtype=float)
    n = P_mu.shape[0]
    classes = closed_classes(P_mu)
    eye = np.eye(n)
    if len(classes) == 1:
        # unknowns (h_1..h_{X-1}, g) with h_0 = 0: (I - P_mu) h + g 1 = c_mu; nonsingular
        # for a unichain P_mu whichever state is pinned (pi (I - P) = 0 forces g = 0 in the
        # null space, then h is constant, so 0)
        lhs = np.concatenate([(eye - P_mu)[:, 1:], np.ones((n, 1))], axis=1)
        sol = np.linalg.solve(lhs, c_mu)
        return ChainValues(np.full(n, sol[-1]), np.concatenate([[0.0], sol[:-1]]), classes)
    gain, bias = np.zeros(n), np.zeros(n)
    recurrent = np.zeros(n, dtype=bool)
    for states in classes:
        m = len(states)
        sub = P_mu[np.ix_(states, states)]
        lhs = np.concatenate([(np.eye(m) - sub)[:, 1:], np.ones((m, 1))], axis=1)
        sol = np.linalg.solve(lhs, c_mu[states])
        gain[states] = sol[-1]
        bias[states] = np.concatenate([[0.0], sol[:-1]])
        recurrent[states] = True
    T, R = np.flatnonzero(~recurrent), np.flatnonzero(recurrent)
    if len(T):
        lhs = eye[np.ix_(T, T)] - P_mu[np.ix_(T, T)]  # nonsingular: T is transient
        P_TR = P_mu[np.ix_(T, R)]
        gain[T] = np.linalg.solve(lhs, P_TR @ gain[R])
        bias[T] = np.linalg.solve(lhs, c_mu[T] - gain[T] + P_TR @ bias[R])
    return ChainValues(gain, bias, classes)


def policy_chain(P: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """P_mu (X, X), P_mu[i, j] = sum_u mu(u|i) P_ij(u), of a policy mu (X, U) under P (U, X, X)."""
    return np.einsum("iu,uij->ij", np.asarray(policy, dtype=float), np.asarray(P, dtype=float))


def stationary_occupation(P: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """Occupation measure pi (X, U) of a stationary policy mu (X, U) under P (U, X, X).

    Solves pi_X (I - P_mu) = 0, sum pi_X = 1 with P_mu[i, j] = sum_u mu(u|i) P_ij(u), then
    pi(i,u) = pi_X(i) mu(u|i). Requires P_mu unichain (a unique stationary law); states
    outside its recurrent class get exactly 0.
    """
    policy = np.asarray(policy, dtype=float)
    P_mu = policy_chain(P, policy)
    n_states = P_mu.shape[0]
    lhs = np.vstack([(np.eye(n_states) - P_mu).T, np.ones((1, n_states))])
    rhs = np.zeros(n_states + 1)
    rhs[-1] = 1.0
    pi_x, _, rank, _ = np.linalg.lstsq(lhs, rhs, rcond=None)
    resid = np.abs(lhs @ pi_x - rhs).max()
    if rank < n_states or resid > 1e-9:
        raise ValueError(
            f"stationary_occupation: no unique stationary law (rank {rank} of {n_states}, "
            f"residual {resid:.3g}); the policy's chain is not unichain"
        )
    # Transient states have exactly zero mass: keep only the closed class reachable (through
    # P_mu > 0) from the state with the largest mass, so rounding residue (~1e-16) is not
    # mistaken for a visited state.
    recurrent = np.zeros(n_states, dtype=bool)
    frontier = [int(np.argmax(pi_x))]
    recurrent[frontier] = True
    while frontier:
        reach = np.any(P_mu[frontier] > 0, axis=0) & ~recurrent
        recurrent |= reach
        frontier = list(np.flatnonzero(reach))
    pi_x = np.where(recurrent, np.clip(pi_x, 0.0, None), 0.0)
    pi_x /= pi_x.sum()
    return pi_x[:, None] * policy


def class_occupation(P: np.ndarray, policy: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Occupation pi (X, U) of the closed class ``states`` of a deterministic policy's chain.

    A unichain policy (``states`` is all its recurrent states) goes through
    :func:`stationary_occupation`, so a plan is bit-identical whichever solver found its
    policy (and to the plans of earlier versions: downstream results do not move by
    round-off); a multichain one through :func:`class_stationary_law`.
    """
    policy = np.asarray(policy, dtype=float)
    P_mu = policy_chain(P, policy)
    if len(closed_classes(P_mu)) == 1:
        return stationary_occupation(P, policy)
    return class_stationary_law(P_mu, states)[:, None] * policy


def evaluate_policy(P: np.ndarray, c: np.ndarray, policy: np.ndarray) -> tuple[float, np.ndarray]:
    """Gain g and relative values h (h[0] = 0) of a stationary policy mu (X, U).

    Solves the Poisson equation g + h(i) = c_mu(i) + sum_j P_mu(i,j) h(j) (Puterman 1994,
    §8.2) with c_mu(i) = sum_u mu(u|i) c(i,u) (:func:`evaluate_chain`); requires P_mu
    unichain (ValueError otherwise).
    """
    policy = np.asarray(policy, dtype=float)
    values = evaluate_chain(policy_chain(P, policy), np.sum(policy * np.asarray(c), axis=1))
    if not values.unichain:
        raise ValueError(
            f"evaluate_policy: the policy's chain has {len(values.classes)} closed classes "
            "(not unichain); use evaluate_chain for the gain of each"
        )
    return float(values.gain[0]), values.bias
