r"""What the adversary sees: state-action trajectories, sampled or supplied, optionally misread.

Convention (paper Sec. "Fisher Information for an MDP", eq:MLE): the adversary observes
y_k = (x_k, u_k) for k = 0..n, i.e. ``n + 1`` epochs and ``n`` transitions y_k -> y_{k+1} of
the augmented chain A (eq:AugTrans). ``Trajectory.states[k] = x_k`` and
``Trajectory.actions[k] = u_k``; the augmented index is m = x_k * |U| + u_k (pi.ravel()
order, as in :mod:`control.fisher`).

Sampling is vectorised. Given x_k the pair (u_k, x_{k+1}) is drawn jointly by inverse CDF
from the row T[x_k] of the joint table T[i, u*X + j] = mu(u|i) P_ij(u), with one uniform per
step (a guide table in front of the cumulative table draws from mixed rows in one pass). The
sequential dependence is broken into B blocks of L ~ sqrt(n)/8 steps: pass 1 runs every
block from every start state at once; walkers sharing uniforms coalesce, after which the
block's path no longer depends on its start and is recorded directly. The block starts are
then chained (B scalar steps) and pass 2 replays each block from its true start up to its
coalescence time (blocks that never coalesce, e.g. periodic chains, are replayed in full).
The result is identical, draw for draw, to the sequential inverse-CDF sampler fed the same
uniforms (tests check this).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control import MDP
from control.fisher import stationary_distribution

#: Rows of a policy or confusion matrix must sum to one within this tolerance.
ROW_SUM_TOL = 1e-8


@dataclass(frozen=True, eq=False)
class Trajectory:
    """An observed state-action sequence y_k = (x_k, u_k), k = 0..n.

    states : (n+1,) int, x_k in 0..|X|-1
    actions : (n+1,) int, u_k in 0..|U|-1
    The arrays are copied to int64 and made read-only.
    """

    states: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        for name in ("states", "actions"):
            raw = np.asarray(getattr(self, name))
            if raw.ndim != 1:
                raise ValueError(f"Trajectory: {name} must be 1-D, got shape {raw.shape}")
            if raw.size and not np.issubdtype(raw.dtype, np.integer):
                if not np.all(np.equal(np.mod(raw, 1), 0)):
                    raise ValueError(f"Trajectory: {name} must hold integers, got {raw.dtype}")
            arr = np.array(raw, dtype=np.int64, copy=True)
            if arr.size and arr.min() < 0:
                k = int(np.argmin(arr))
                raise ValueError(f"Trajectory: {name}[{k}] = {arr[k]} is negative")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.states.shape != self.actions.shape:
            raise ValueError(
                f"Trajectory: states {self.states.shape} and actions {self.actions.shape} "
                "must have the same length n+1"
            )
        if self.states.size < 1:
            raise ValueError("Trajectory: needs at least one epoch (n + 1 >= 1)")

    @property
    def n_transitions(self) -> int:
        """n, the number of observed transitions y_k -> y_{k+1}."""
        return self.states.size - 1

    def augmented(self, n_actions: int) -> np.ndarray:
        """(n+1,) int, m_k = x_k * |U| + u_k."""
        check_labels(self, None, n_actions)
        return self.states * n_actions + self.actions

    def to_dict(self) -> dict:
        """JSON-ready form {"states": [...], "actions": [...]}."""
        return {"states": self.states.tolist(), "actions": self.actions.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Trajectory:
        """Inverse of :meth:`to_dict`."""
        return cls(np.asarray(d["states"]), np.asarray(d["actions"]))


def check_labels(traj: Trajectory, n_states: int | None, n_actions: int | None) -> None:
    """Raise ValueError when a state or action label is out of range."""
    for name, arr, n in (("states", traj.states, n_states), ("actions", traj.actions, n_actions)):
        if n is None:
            continue
        if n < 1:
            raise ValueError(f"n_{name} must be >= 1, got {n}")
        if arr.max() >= n:
            k = int(np.argmax(arr))
            raise ValueError(f"Trajectory: {name}[{k}] = {arr[k]} is out of range 0..{n - 1}")


@dataclass(frozen=True, eq=False)
class Confusion:
    """How the adversary misreads what it sees: C[true, observed], rows stochastic.

    states : (X, X) or None (states read correctly)
    actions : (U, V) with V >= U, or None (actions read correctly); V > U adds observed
        outcomes that are no action, e.g. the intercept receiver's "not intercepted"
        (docs/intercept.md): observed action labels then run over 0..V-1
    State and action errors are independent of each other and across epochs.
    """

    states: np.ndarray | None = None
    actions: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("states", "actions"):
            C = getattr(self, name)
            if C is None:
                continue
            C = _check_stochastic(f"Confusion.{name}", C)
            if name == "states" and C.shape[0] != C.shape[1]:
                raise ValueError(f"Confusion.{name} must be square, got shape {C.shape}")
            if name == "actions" and C.shape[1] < C.shape[0]:
                raise ValueError(
                    f"Confusion.{name} must be (U, V) with V >= U, got shape {C.shape}"
                )
            object.__setattr__(self, name, C)

    def n_observed_actions(self, n_actions: int) -> int:
        """V, the number of observed action labels (U without an action confusion)."""
        return n_actions if self.actions is None else int(self.actions.shape[1])

    def emission(self, n_states: int, n_actions: int) -> np.ndarray:
        """(M, X*V) B[(i,u), (i',u')] = Cs[i,i'] Ca[u,u'], M = X*U, augmented order (the
        observed index is x~ * V + u~, :meth:`observed_index`; V = U for a square Ca)."""
        Cs = np.eye(n_states) if self.states is None else self.states
        Ca = np.eye(n_actions) if self.actions is None else self.actions
        if Cs.shape != (n_states, n_states) or Ca.shape[0] != n_actions:
            raise ValueError(
                f"Confusion shapes {Cs.shape}, {Ca.shape} do not match X = {n_states}, "
                f"U = {n_actions}"
            )
        return np.kron(Cs, Ca)

    def observed_index(self, observed: Trajectory, n_actions: int) -> np.ndarray:
        """(n+1,) int, the column of :meth:`emission` of each observed (x~_k, u~_k)."""
        return observed.augmented(self.n_observed_actions(n_actions))


def _check_stochastic(name: str, C: np.ndarray) -> np.ndarray:
    C = np.array(C, dtype=float, copy=True)
    if C.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got shape {C.shape}")
    if not np.all(np.isfinite(C)) or np.any(C < 0):
        i, j = (int(k) for k in np.argwhere(~np.isfinite(C) | (C < 0))[0])
        raise ValueError(f"{name}[{i}, {j}] = {C[i, j]!r} is not a probability")
    err = np.abs(C.sum(axis=1) - 1.0)
    if np.any(err > ROW_SUM_TOL):
        i = int(np.argmax(err))
        raise ValueError(f"{name} row {i} sums to {C[i].sum():.12g}, not 1")
    C.setflags(write=False)
    return C


class _RowSampler:
    """Inverse-CDF draws from rows of a stochastic matrix W (R, K), vectorised over rows.

    ``draw(r, v)`` is the first outcome k with cumsum(W[r])[k] > v, i.e.
    ``np.searchsorted(np.cumsum(W[r]), v, side="right")``, with the cumulative sum set to
    exactly 1 from the last positive entry on (so zero-probability outcomes are never
    drawn). It starts from a guide table (Chen & Asau 1974: the answer for v = b/K, b = 0..K-1)
    and steps forward; the expected number of steps is below 2.
    """

    def __init__(self, W: np.ndarray) -> None:
        W = np.asarray(W, dtype=float)
        n_rows, K = W.shape
        cum = np.cumsum(W, axis=1)
        last = K - 1 - np.argmax(W[:, ::-1] > 0, axis=1)  # last outcome with W > 0
        cum[np.arange(K)[None, :] >= last[:, None]] = 1.0
        # guide[r, b] <= the answer for every v >= b/K, even when v*K rounds up to b
        grid = np.arange(K) / K * (1.0 - 1e-9)
        guide = np.array([np.searchsorted(c, grid, side="right") for c in cum])
        self.cum = cum.ravel()
        self.guide = guide.ravel()
        self.K = K
        self.last = last

    def draw(self, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
        rows, v = np.broadcast_arrays(rows, v)
        shape = rows.shape
        rows = rows.ravel()
        v = v.ravel()
        K = self.K
        base = rows * K
        bucket = np.minimum((v * K).astype(np.int64), K - 1)
        idx = self.guide[base + bucket]
        todo = np.flatnonzero(self.cum[base + idx] <= v)
        while todo.size:  # terminates: cum = 1 > v at the last positive outcome
            idx[todo] += 1
            todo = todo[self.cum[base[todo] + idx[todo]] <= v[todo]]
        return idx.reshape(shape)


def _check_policy(policy: np.ndarray, n_states: int, n_actions: int) -> np.ndarray:
    mu = _check_stochastic("policy", policy)
    if mu.shape != (n_states, n_actions):
        raise ValueError(f"policy must have shape (X, U) = {(n_states, n_actions)}, got {mu.shape}")
    return mu


def sample_trajectory(
    mdp: MDP,
    policy: np.ndarray,
    n: int,
    rng: np.random.Generator,
    *,
    initial_state: int | None = None,
) -> Trajectory:
    """Sample y_0..y_n of the MDP under the stationary randomised plan mu(u|i).

    mdp : control.MDP with P (U, X, X).
    policy : (X, U) row-stochastic mu(u|i) (e.g. control.fisher.policy_from_occupation(pi)).
    n : number of transitions (the trajectory has n + 1 epochs), n >= 0.
    rng : the only source of randomness; exactly n + 2 uniforms are drawn,
        v[0] for x_0 (unused when ``initial_state`` is given), v[1..n] for the pairs
        (u_{k-1}, x_k), v[n+1] for u_n.
    initial_state : x_0; default a draw from the stationary law of the state chain
        P_mu[i, j] = sum_u mu(u|i) P_ij(u), so the trajectory starts in steady state.
    """
    if not isinstance(mdp, MDP):
        raise TypeError(f"mdp must be a control.MDP, got {type(mdp).__name__}")
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ValueError(f"n (number of transitions) must be an integer >= 0, got {n!r}")
    n = int(n)
    X, U = mdp.n_states, mdp.n_actions
    mu = _check_policy(policy, X, U)
    # joint table T[i, u*X + j] = mu(u|i) P_ij(u)
    T = (mu[:, :, None] * np.transpose(mdp.P, (1, 0, 2))).reshape(X, U * X)
    joint = _RowSampler(T)
    v = rng.random(n + 2)
    if initial_state is None:
        P_mu = np.einsum("iu,uij->ij", mu, mdp.P)
        law = _RowSampler(stationary_distribution(P_mu)[None, :])
        x0 = int(law.draw(np.zeros(1, dtype=np.int64), v[:1])[0])
    else:
        if int(initial_state) != initial_state or not 0 <= initial_state < X:
            raise ValueError(f"initial_state must be in 0..{X - 1}, got {initial_state!r}")
        x0 = int(initial_state)
    outcomes = _walk(joint, x0, v[1 : n + 1], X)
    states = np.empty(n + 1, dtype=np.int64)
    actions = np.empty(n + 1, dtype=np.int64)
    states[0] = x0
    states[1:] = outcomes % X
    actions[:n] = outcomes // X
    actions[n] = _RowSampler(mu).draw(states[n : n + 1], v[n + 1 :])[0]
    return Trajectory(states, actions)


def _walk(joint: _RowSampler, x0: int, v: np.ndarray, X: int) -> np.ndarray:
    """Outcomes o_k = u_k*X + x_{k+1}, k = 0..n-1, of the chain started at x0 (blocked).

    Pass 1 runs, per block, one walker from every start state. Walkers of a block share
    their uniforms, so once they meet (checked every 4 steps) they move together (coupling):
    from then on the block's path does not depend on its start, is recorded, and is followed
    by one walker. Pass 2 replays each block from its true start only up to that meeting
    time. Blocks that never coalesce (e.g. periodic chains) keep all X walkers and are
    replayed in full, so the result never depends on coalescence, only the cost does.
    """
    n = v.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    L = max(1, math.isqrt(n) // 8)  # block length; B = ceil(n / L) blocks
    B = -(-n // L)
    vb = np.zeros(B * L)
    vb[:n] = v
    vt = np.ascontiguousarray(vb.reshape(B, L).T)  # (L, B); padding is never output
    out = np.empty((L, B), dtype=np.int64)
    tau = np.full(B, L, dtype=np.int64)  # steps of block b that depend on its start
    ends = np.empty((B, X), dtype=np.int64)  # block start state -> end state
    open_idx = np.arange(B)
    walkers = np.broadcast_to(np.arange(X), (B, X)).copy()
    met_idx = np.zeros(0, dtype=np.int64)
    met_state = np.zeros(0, dtype=np.int64)
    for t in range(L):
        if met_state.size:
            o = joint.draw(met_state, vt[t][met_idx])
            out[t, met_idx] = o
            met_state = o % X
        if open_idx.size:
            walkers = joint.draw(walkers, vt[t][open_idx][:, None]) % X
            if t % 4 == 3 and t < L - 1:
                met = np.all(walkers == walkers[:, :1], axis=1)
                if met.any():
                    tau[open_idx[met]] = t + 1
                    met_idx = np.concatenate([met_idx, open_idx[met]])
                    met_state = np.concatenate([met_state, walkers[met, 0]])
                    open_idx, walkers = open_idx[~met], walkers[~met]
    ends[open_idx] = walkers
    ends[met_idx] = met_state[:, None]
    # chain the block start states
    starts = np.empty(B, dtype=np.int64)
    s = x0
    ends_list = ends.tolist()
    for b in range(B):
        starts[b] = s
        s = ends_list[b][s]
    # pass 2: replay each block from its true start for its first tau_b steps
    order = np.argsort(-tau, kind="stable")
    n_active = np.searchsorted(-tau[order], -np.arange(L), side="left")  # tau_b > t
    cur = starts[order]
    for t in range(int(tau.max())):
        act = order[: n_active[t]]
        o = joint.draw(cur[: n_active[t]], vt[t][act])
        out[t, act] = o
        cur[: n_active[t]] = o % X
    return out.T.ravel()[:n]


def observe(
    trajectory: Trajectory,
    confusion: Confusion | None = None,
    rng: np.random.Generator | None = None,
) -> Trajectory:
    """What the adversary records: each x_k and u_k misread through ``confusion``.

    confusion : None (perfect observation: the trajectory is returned as is) or a
        :class:`Confusion`; observed x~_k ~ Cs[x_k, :], u~_k ~ Ca[u_k, :], independently.
    rng : required when confusion is given; draws 2 (n+1) uniforms (states, then actions).
    """
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if confusion is None:
        return trajectory
    if not isinstance(confusion, Confusion):
        raise TypeError(f"confusion must be a Confusion or None, got {type(confusion).__name__}")
    if rng is None:
        raise ValueError("observe: rng is required when a confusion matrix is given")
    size = trajectory.states.size
    v = rng.random((2, size))
    out = []
    for arr, C, vk in (
        (trajectory.states, confusion.states, v[0]),
        (trajectory.actions, confusion.actions, v[1]),
    ):
        if C is None:
            out.append(arr)
            continue
        if arr.max() >= C.shape[0]:
            raise ValueError(
                f"observe: label {int(arr.max())} is out of range of a {C.shape} confusion matrix"
            )
        out.append(_RowSampler(C).draw(arr, vk))
    return Trajectory(out[0], out[1])
