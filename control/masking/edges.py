r"""Edges of the occupation polytope, for the concave (paper's) masking objective.

For a unichain MDP with P > 0 the vertices of the occupation polytope (eq:LPPrim) are the
deterministic plans, and two vertices are adjacent exactly when their plans differ in one
state (a simplex pivot swaps the one basic variable of a state; every state is recurrent).
The points of an edge are the plans that randomise that one state.

With b = 0 and a > 0 (the paper's form eq:detFIM1, or eq:ECCMLog1 as printed) the objective
L(pi) = a sum_j log pi_X(j) is concave, so on the cost slice {c0 . pi <= B} its minimum is
at a vertex of the sliced polytope: a deterministic plan with cost <= B, or the point where
an edge crosses c0 . pi = B. :func:`edge_search` is a local search over such points
(moves: change one state's action of either end, or of both ends); :func:`enumerate_edges`
is the exhaustive reference for small models (U^X plans).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..mdp import MDP
from .common import DC

#: Largest number of deterministic plans :func:`enumerate_edges` accepts.
MAX_ENUMERATED_PLANS = 2**21


def deterministic_occupation(P: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Occupation measures (K, X, U) of deterministic plans D (K, X) (action per state).

    pi(i, D[i]) = p(i), p the stationary law of P_D[i, :] = P[D[i], i, :] (unichain P).
    """
    D = np.asarray(D, dtype=np.intp)
    U, X, _ = P.shape
    rows = P[D, np.arange(X)[None, :], :]  # (K, X, X)
    M = np.swapaxes(np.eye(X)[None] - rows, 1, 2).copy()
    M[:, -1, :] = 1.0
    rhs = np.zeros((D.shape[0], X, 1))
    rhs[:, -1, 0] = 1.0
    p = np.linalg.solve(M, rhs)[..., 0]
    p = np.clip(p, 0.0, None)
    p /= p.sum(axis=1, keepdims=True)
    pi = np.zeros((D.shape[0], X, U))
    np.put_along_axis(pi, D[..., None], p[..., None], axis=2)
    return pi


def near_px_cost(
    P: np.ndarray, c: np.ndarray, bases: list[np.ndarray], D: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """State marginals (K, X) and costs (K,) of deterministic plans D (K, X), each of which
    differs from one of ``bases`` (a list of plans (X,)) in at most one state.

    A change of state r's action changes one row of P_d: P' = P_d + e_r delta^T. With the
    fundamental matrix Z = (I - P_d + 1 p^T)^-1 of the base, the stationary law of P' is
    p' = p + p_r / (1 - (delta^T Z)_r) delta^T Z (Sherman–Morrison; delta 1 = 0, Z 1 = 1),
    O(X^2) per plan after one O(X^3) inverse per base, instead of O(X^3) per plan
    (:func:`deterministic_occupation`).
    """
    D = np.asarray(D, dtype=np.intp)
    X = D.shape[1]
    ar = np.arange(X)
    px = np.empty(D.shape, dtype=float)
    done = np.zeros(D.shape[0], dtype=bool)
    for base in bases:
        diff = D != base[None]
        rows = np.flatnonzero(~done & (diff.sum(axis=1) <= 1))
        if rows.size == 0:
            continue
        p = deterministic_occupation(P, base[None])[0].sum(axis=1)
        Pd = P[base, ar, :]
        Z = np.linalg.inv(np.eye(X) - Pd + np.outer(np.ones(X), p))
        out = np.tile(p, (rows.size, 1))
        changed = diff[rows].any(axis=1)
        k = rows[changed]
        if k.size:
            r = np.argmax(diff[k], axis=1)
            delta = P[D[k, r], r, :] - P[base[r], r, :]  # (k, X)
            dZ = delta @ Z
            coef = p[r] / (1.0 - dZ[np.arange(k.size), r])
            out[changed] = p[None] + coef[:, None] * dZ
        px[rows] = out
        done[rows] = True
    if not done.all():
        raise ValueError("near_px_cost: a plan differs from every base in more than one state")
    px = np.clip(px, 0.0, None)
    px /= px.sum(axis=1, keepdims=True)
    cost = np.sum(px * np.asarray(c, dtype=float)[ar[None, :], D], axis=1)
    return px, cost


def _check_concave(dc: DC) -> None:
    if not (dc.b == 0.0 and dc.a > 0.0):
        raise ValueError(
            f"edge search needs a concave objective with b = 0 and a > 0, got a={dc.a}, b={dc.b}"
        )


def _best_on_edges(
    pxA: np.ndarray, pxB: np.ndarray, cA: np.ndarray, cB: np.ndarray, a: float, B: float
) -> tuple[np.ndarray, np.ndarray]:
    """Best feasible point on each edge [A, B]: returns (value (K,), t (K,)), point (1-t)A+tB.

    Candidates: the ends with cost <= B, and the crossing of c0 . pi = B. value = +inf when
    the edge has no feasible point. pxA, pxB : (K, X) state marginals; cA, cB : (K,) costs.
    """
    lim = B * (1.0 + 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        vA = np.where(cA <= lim, a * np.sum(np.log(pxA), axis=1), np.inf)
        vB = np.where(cB <= lim, a * np.sum(np.log(pxB), axis=1), np.inf)
        cross = (np.minimum(cA, cB) < B) & (np.maximum(cA, cB) > B)
        t = np.where(cross, (B - cA) / np.where(cross, cB - cA, 1.0), 0.0)
        px = (1.0 - t)[:, None] * pxA + t[:, None] * pxB
        vC = np.where(cross, a * np.sum(np.log(px), axis=1), np.inf)
    vals = np.stack([vA, vB, vC])
    ts = np.stack([np.zeros_like(t), np.ones_like(t), t])
    k = np.argmin(vals, axis=0)
    idx = np.arange(vals.shape[1])
    return vals[k, idx], ts[k, idx]


@dataclass(frozen=True, eq=False)
class EdgePoint:
    """A point (1-t) pi_A + t pi_B on the edge between deterministic plans d_A and d_B.

    x : (X*U,) the point; value : objective L(x) - kappa; moves : local-search moves made.
    """

    x: np.ndarray
    value: float
    d_a: np.ndarray
    d_b: np.ndarray
    t: float
    moves: int


def _pairs_around(dA: np.ndarray, dB: np.ndarray | None, U: int) -> tuple[np.ndarray, np.ndarray]:
    X = dA.size
    A_list, B_list = [], []
    bases = [dA] if dB is None else [dA, dB]
    for base in bases:
        for r in range(X):
            for v in range(U):
                if v != base[r]:
                    nb = base.copy()
                    nb[r] = v
                    A_list.append(base)
                    B_list.append(nb)
    if dB is not None:
        s = int(np.flatnonzero(dA != dB)[0])
        for r in range(X):
            if r == s:
                continue
            for v in range(U):
                if v != dA[r]:
                    na, nb = dA.copy(), dB.copy()
                    na[r] = nb[r] = v
                    A_list.append(na)
                    B_list.append(nb)
    return np.array(A_list), np.array(B_list)


def _point_from_x(x: np.ndarray, X: int, U: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Deterministic ends of the edge nearest to x (X*U,): argmax per state, and in the state
    that randomises most, its second action."""
    pi = x.reshape(X, U)
    order = np.argsort(-pi, axis=1)
    dA = order[:, 0].copy()
    px = pi.sum(axis=1)
    second = pi[np.arange(X), order[:, 1]] / px
    s = int(np.argmax(second))
    if second[s] <= 1e-9:
        return dA, None
    dB = dA.copy()
    dB[s] = order[s, 1]
    return dA, dB


def edge_search(
    mdp: MDP,
    dc: DC,
    x_start: np.ndarray,
    *,
    budget_cost: float | None,
    max_moves: int = 500,
    rank_one: bool = True,
) -> EdgePoint:
    """Local search over the vertices of the cost-sliced polytope, from the edge nearest to
    ``x_start`` (X*U,). Steepest descent over the moves of the module doc; stops when no move
    lowers L by more than 1e-13 max(1, |L|). ``budget_cost`` None: no budget (vertices only).
    ``rank_one`` : the candidates' stationary laws by :func:`near_px_cost` (O(X^2) each);
    False: one O(X^3) solve each (:func:`deterministic_occupation`, the Clarabel route's).
    """
    _check_concave(dc)
    X, U = mdp.n_states, mdp.n_actions
    c = np.asarray(mdp.c, dtype=float)
    B = np.inf if budget_cost is None else float(budget_cost)
    dA, dB = _point_from_x(np.asarray(x_start, dtype=float), X, U)
    pair_a = dA[None]
    pair_b = (dA if dB is None else dB)[None]
    cur_val, cur_t = np.inf, 0.0
    moves = 0
    for _ in range(max_moves + 1):
        cand_a, cand_b = _pairs_around(pair_a[0], None if dB is None else pair_b[0], U)
        cand_a = np.vstack([pair_a, cand_a])
        cand_b = np.vstack([pair_b, cand_b])
        if rank_one:
            bases = [pair_a[0]] if dB is None else [pair_a[0], pair_b[0]]
            pxA, cA = near_px_cost(mdp.P, c, bases, cand_a)
            pxB, cB = near_px_cost(mdp.P, c, bases, cand_b)
        else:
            piA = deterministic_occupation(mdp.P, cand_a)
            piB = deterministic_occupation(mdp.P, cand_b)
            pxA, cA = piA.sum(axis=2), np.einsum("kiu,iu->k", piA, c)
            pxB, cB = piB.sum(axis=2), np.einsum("kiu,iu->k", piB, c)
        vals, ts = _best_on_edges(pxA, pxB, cA, cB, dc.a, B)
        if moves == 0:
            cur_val, cur_t = vals[0], ts[0]
        k = int(np.argmin(vals))
        improved = np.isfinite(vals[k]) and (
            not np.isfinite(cur_val) or vals[k] < cur_val - 1e-13 * max(1.0, abs(cur_val))
        )
        if not improved:
            break
        moves += 1
        cur_val, cur_t = vals[k], ts[k]
        if cur_t in (0.0, 1.0):
            d = cand_a[k] if cur_t == 0.0 else cand_b[k]
            pair_a, pair_b, dB, cur_t = d[None], d[None], None, 0.0
        else:
            pair_a, pair_b = cand_a[k][None], cand_b[k][None]
            dB = pair_b[0]
    piA = deterministic_occupation(mdp.P, pair_a)[0]
    piB = deterministic_occupation(mdp.P, pair_b)[0]
    x = ((1.0 - cur_t) * piA + cur_t * piB).ravel()
    return EdgePoint(x, float(cur_val), pair_a[0].copy(), pair_b[0].copy(), float(cur_t), moves)


@dataclass(frozen=True, eq=False)
class EnumeratedFront:
    """Exhaustive optimum of the concave objective at each budget cost.

    values : (K,) min L - kappa over the sliced polytope; x : (K, X*U) a minimiser;
    n_plans, n_edges : how many deterministic plans and edges were searched.
    """

    values: np.ndarray
    x: np.ndarray
    n_plans: int
    n_edges: int


def enumerate_edges(mdp: MDP, dc: DC, budget_costs: np.ndarray) -> EnumeratedFront:
    """Global minimum of a concave L (b = 0, a > 0) on {c0 . pi <= B} for each B in
    ``budget_costs`` (K,), by enumerating all U^X deterministic plans and all edges between
    plans that differ in one state. Refuses more than MAX_ENUMERATED_PLANS plans."""
    _check_concave(dc)
    X, U = mdp.n_states, mdp.n_actions
    n_plans = U**X
    if n_plans > MAX_ENUMERATED_PLANS:
        raise ValueError(
            f"{U}^{X} = {n_plans} deterministic plans exceed MAX_ENUMERATED_PLANS "
            f"= {MAX_ENUMERATED_PLANS}"
        )
    codes = np.arange(n_plans)
    D = (codes[:, None] // U ** np.arange(X)[None, :]) % U  # D[k, i] = digit i of k
    px = np.empty((n_plans, X))
    cost = np.empty(n_plans)
    chunk = 1 << 16
    c = np.asarray(mdp.c, dtype=float)
    for lo in range(0, n_plans, chunk):
        pi = deterministic_occupation(mdp.P, D[lo : lo + chunk])
        px[lo : lo + chunk] = pi.sum(axis=2)
        cost[lo : lo + chunk] = np.einsum("kiu,iu->k", pi, c)
    budgets = np.atleast_1d(np.asarray(budget_costs, dtype=float))
    vertex_val = dc.a * np.sum(np.log(px), axis=1)
    best = np.full(budgets.size, np.inf)
    best_pair = np.zeros((budgets.size, 3))  # (kA, kB, t)
    for q, B in enumerate(budgets):  # the feasible vertices
        ok = np.flatnonzero(cost <= B * (1.0 + 1e-12))
        if ok.size:
            k = ok[np.argmin(vertex_val[ok])]
            best[q], best_pair[q] = vertex_val[k], (k, k, 0.0)
    n_edges = 0
    for s in range(X):
        for u in range(U):
            ka = codes[D[:, s] == u]
            for v in range(u + 1, U):
                kb = ka + (v - u) * U**s
                n_edges += ka.size
                lo, hi = np.minimum(cost[ka], cost[kb]), np.maximum(cost[ka], cost[kb])
                for q, B in enumerate(budgets):  # the crossings of c0 . pi = B
                    e = np.flatnonzero((lo < B) & (hi > B))
                    if e.size == 0:
                        continue
                    a_, b_ = ka[e], kb[e]
                    t = (B - cost[a_]) / (cost[b_] - cost[a_])
                    vals = dc.a * np.sum(
                        np.log((1.0 - t)[:, None] * px[a_] + t[:, None] * px[b_]), axis=1
                    )
                    k = int(np.argmin(vals))
                    if vals[k] < best[q]:
                        best[q] = vals[k]
                        best_pair[q] = (a_[k], b_[k], t[k])
    x = np.zeros((budgets.size, X * U))
    for q in range(budgets.size):
        kA, kB, t = best_pair[q]
        pis = deterministic_occupation(mdp.P, D[[int(kA), int(kB)]])
        x[q] = ((1.0 - t) * pis[0] + t * pis[1]).ravel()
    return EnumeratedFront(best, x, n_plans, n_edges)


#: Grid on each edge for the gamma form's one-dimensional search (refined afterwards).
EDGE_GRID = 65


def _gamma_on_edges(pxA, pxB, cA, cB, a, gamma, cost0, t_grid):
    """min over t of phi(t) = (c(t) - cost0)^2 + gamma a sum log px(t) on each edge, on a
    grid: returns (value (K,), t (K,))."""
    t = t_grid[None, :, None]
    px = (1.0 - t) * pxA[:, None, :] + t * pxB[:, None, :]  # (K, G, X)
    cost = (1.0 - t_grid)[None, :] * cA[:, None] + t_grid[None, :] * cB[:, None]
    with np.errstate(divide="ignore"):
        phi = (cost - cost0) ** 2 + gamma * a * np.sum(np.log(px), axis=2)
    k = np.argmin(phi, axis=1)
    idx = np.arange(phi.shape[0])
    return phi[idx, k], t_grid[k]


def edge_search_gamma(
    mdp: MDP, dc: DC, x_start: np.ndarray, *, gamma: float, cost0: float, max_moves: int = 500
) -> EdgePoint:
    """eq:ECCMLog1 with a concave L: min (c0 . pi - cost0)^2 + gamma L over the edges.

    On a cost slice the quadratic is constant and L concave, so the minimiser lies on an
    edge; on one edge phi(t) is a one-dimensional function, searched on EDGE_GRID points and
    refined by bounded Brent (scipy minimize_scalar). Moves as in :func:`edge_search`.
    ``value`` of the result is phi - gamma kappa.
    """
    _check_concave(dc)
    X, U = mdp.n_states, mdp.n_actions
    c = np.asarray(mdp.c, dtype=float)
    grid = np.linspace(0.0, 1.0, EDGE_GRID)
    dA, dB = _point_from_x(np.asarray(x_start, dtype=float), X, U)
    dB = dA.copy() if dB is None else dB
    cur_val, moves = np.inf, 0
    for _ in range(max_moves + 1):
        cand_a, cand_b = _pairs_around(dA, None if np.array_equal(dA, dB) else dB, U)
        cand_a, cand_b = np.vstack([dA[None], cand_a]), np.vstack([dB[None], cand_b])
        piA, piB = deterministic_occupation(mdp.P, cand_a), deterministic_occupation(mdp.P, cand_b)
        vals, _ = _gamma_on_edges(
            piA.sum(2),
            piB.sum(2),
            np.einsum("kiu,iu->k", piA, c),
            np.einsum("kiu,iu->k", piB, c),
            dc.a,
            gamma,
            cost0,
            grid,
        )
        if moves == 0:
            cur_val = vals[0]
        k = int(np.argmin(vals))
        if not vals[k] < cur_val - 1e-13 * max(1.0, abs(cur_val)):
            break
        moves += 1
        cur_val, dA, dB = vals[k], cand_a[k], cand_b[k]
    piA = deterministic_occupation(mdp.P, dA[None])[0]
    piB = deterministic_occupation(mdp.P, dB[None])[0]

    def phi(t: float) -> float:
        px = ((1.0 - t) * piA + t * piB).sum(axis=1)
        cost = float(np.sum(c * ((1.0 - t) * piA + t * piB)))
        return (cost - cost0) ** 2 + gamma * dc.a * float(np.sum(np.log(px)))

    t0 = float(grid[np.argmin([phi(t) for t in grid])])
    h = 1.0 / (EDGE_GRID - 1)
    lo, hi = max(0.0, t0 - h), min(1.0, t0 + h)
    best_t = t0
    if hi > lo:
        r = minimize_scalar(phi, bounds=(lo, hi), method="bounded", options={"xatol": 1e-14})
        best_t = min((t0, lo, hi, float(r.x)), key=phi)
    x = ((1.0 - best_t) * piA + best_t * piB).ravel()
    return EdgePoint(x, float(phi(best_t)), dA.copy(), dB.copy(), best_t, moves)
