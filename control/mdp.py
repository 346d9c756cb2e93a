"""The MDP model (paper Sec. "MDP based Sensing Plan", DESIGN §5).

Shape conventions follow pymdptoolbox: ``P`` is (U, X, X) with ``P[u, i, j] = P_ij(u)``
and ``c`` is (X, U) with ``c[i, u] = c(i, u)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: Rows of P must sum to one within this absolute tolerance.
ROW_SUM_TOL = 1e-8


@dataclass(frozen=True, eq=False)
class MDP:
    """A finite MDP: transition tensor ``P`` (U, X, X) and cost ``c`` (X, U).

    P : (U, X, X) float, ``P[u, i, j] = P(x_{k+1}=j | x_k=i, u_k=u)``; rows stochastic
        within :data:`ROW_SUM_TOL`, entries >= 0.
    c : (X, U) float, instantaneous cost ``c(i, u)`` (eq:cost), finite.
    state_labels, action_labels : optional names, one per state / action.

    The arrays are copied and made read-only, so an MDP never changes after construction.
    """

    P: np.ndarray
    c: np.ndarray
    state_labels: tuple[str, ...] | None = field(default=None)
    action_labels: tuple[str, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        P = np.array(self.P, dtype=float, copy=True)
        c = np.array(self.c, dtype=float, copy=True)
        if P.ndim != 3 or P.shape[1] != P.shape[2]:
            raise ValueError(f"MDP: P must have shape (U, X, X), got {P.shape}")
        n_actions, n_states, _ = P.shape
        if n_states < 1 or n_actions < 1:
            raise ValueError(f"MDP: P must have at least one state and action, got {P.shape}")
        if c.shape != (n_states, n_actions):
            raise ValueError(
                f"MDP: c must have shape (X, U) = ({n_states}, {n_actions}) to match P "
                f"{P.shape}, got {c.shape}"
            )
        _first_bad("P", P, ~np.isfinite(P), "is not finite")
        _first_bad("c", c, ~np.isfinite(c), "is not finite")
        _first_bad("P", P, P < 0, "is negative")
        row_err = np.abs(P.sum(axis=2) - 1.0)
        if np.any(row_err > ROW_SUM_TOL):
            u, i = np.unravel_index(int(np.argmax(row_err)), row_err.shape)
            raise ValueError(
                f"MDP: row P[{u}, {i}, :] sums to {P[u, i].sum():.12g}, not 1 "
                f"(tolerance {ROW_SUM_TOL:g})"
            )
        P.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "c", c)
        for name, n in (("state_labels", n_states), ("action_labels", n_actions)):
            labels = getattr(self, name)
            if labels is not None:
                labels = tuple(str(s) for s in labels)
                if len(labels) != n:
                    raise ValueError(f"MDP: {name} has {len(labels)} entries, expected {n}")
                object.__setattr__(self, name, labels)

    @property
    def n_states(self) -> int:
        """|X|."""
        return self.P.shape[1]

    @property
    def n_actions(self) -> int:
        """|U|."""
        return self.P.shape[0]

    def with_costs(self, c: np.ndarray) -> MDP:
        """The same MDP with cost ``c`` (X, U)."""
        return MDP(self.P, c, self.state_labels, self.action_labels)

    def with_transitions(self, P: np.ndarray) -> MDP:
        """The same MDP with transition tensor ``P`` (U, X, X)."""
        return MDP(P, self.c, self.state_labels, self.action_labels)


def _first_bad(name: str, a: np.ndarray, bad: np.ndarray, what: str) -> None:
    if np.any(bad):
        idx = tuple(int(k) for k in np.argwhere(bad)[0])
        raise ValueError(f"MDP: {name}[{', '.join(map(str, idx))}] = {float(a[idx])!r} {what}")


def random_mdp(
    n_states: int,
    n_actions: int,
    rng: np.random.Generator,
    *,
    concentration: float = 1.0,
    labels: Sequence[str] | None = None,
) -> MDP:
    """A random MDP with Dirichlet(concentration) rows (all entries > 0) and U(0, 1) costs.

    n_states, n_actions : |X| and |U|; rng : the only source of randomness.
    concentration : symmetric Dirichlet parameter of every row of P (> 0).
    labels : optional action labels (|U| of them).
    Every P entry is positive, so the MDP is unichain and every Fisher form is finite; used
    by the tests as a fixture.
    """
    P = rng.dirichlet(np.full(n_states, concentration), size=(n_actions, n_states))
    P = np.maximum(P, 1e-12)
    P /= P.sum(axis=2, keepdims=True)
    c = rng.uniform(size=(n_states, n_actions))
    return MDP(P, c, action_labels=labels)


def feature_state_mdp(
    n_states: int,
    rng: np.random.Generator,
    *,
    n_core: int = 10,
    n_actions: int = 4,
    leak: float = 1e-3,
) -> MDP:
    """A random MDP shaped like a data-chosen feature state's (issue 17, docs/state.md).

    X = n_core SINR bins x L = n_states / n_core levels of a slow feature, x = (bin, level)
    in bin-major order. Under action u from (i, l) the next bin is Dirichlet(1) on the 3
    bins around round(i + (u - (U - 1) / 2) + 2 (l / (L - 1) - 1/2)) (clipped), the level
    stays w.p. 0.95, else steps to a neighbour; every row is mixed with ``leak`` uniform
    (the posterior mean's mass off the observed support). Costs U(0, 1). Sparse and nearly
    decomposable (the levels couple through 0.05 and the leak): the masking benchmark's
    hard case (benchmarks/bench_masking.py --structure state).
    """
    L = n_states // n_core
    if L < 1 or L * n_core != n_states:
        raise ValueError(f"n_states = {n_states} must be a positive multiple of n_core = {n_core}")
    if not 0.0 < leak < 1.0:
        raise ValueError(f"leak = {leak!r} must be in (0, 1)")
    U = n_actions
    Pb = np.zeros((U, n_core, L, n_core))
    for u in range(U):
        for i in range(n_core):
            for lev in range(L):
                shift = (u - (U - 1) / 2) + 2.0 * (lev / max(L - 1, 1) - 0.5)
                m = int(np.clip(round(i + shift), 0, n_core - 1))
                js = np.arange(max(m - 1, 0), min(m + 2, n_core))
                Pb[u, i, lev, js] = rng.dirichlet(np.ones(js.size))
    Pl = np.zeros((L, L))
    for lev in range(L):
        nb = [v for v in (lev - 1, lev + 1) if 0 <= v < L]
        Pl[lev, lev] = 0.95 if nb else 1.0
        for v in nb:
            Pl[lev, v] = 0.05 / len(nb)
    # (bin i, level l) -> (bin j, level l'): Pb[u, i, l, j] * Pl[l, l']
    P = np.einsum("uilj,lm->uiljm", Pb, Pl).reshape(U, n_states, n_states)
    P = (1.0 - leak) * P + leak / n_states
    return MDP(P, rng.uniform(size=(n_states, U)))
