r"""chi^2 gating and global-nearest-neighbour (GNN) association.

A track-measurement pair (i, j) is *gated* when its Mahalanobis distance
d^2_ij = y' S^-1 y is below gamma_m = chi2.ppf(P_G, m), m the gate dimension (2 or 3)
(Bar-Shalom et al. 2001, Sec. 5.4.2; Blackman & Popoli, *Design and Analysis of Modern
Tracking Systems*, 1999, Sec. 6.3). GNN picks the assignment (each track and measurement
used at most once) that maximises sum over assigned pairs of (gamma_m - d^2_ij), i.e. the
classical "assign with cost d^2, leave unassigned with cost gamma" problem. It is solved
with ``scipy.optimize.linear_sum_assignment`` on the cost min(d^2 - gamma, 0); pairs with
cost 0 are not assignments. The problem splits into connected components of the gating
graph, solved independently (exactly the same optimum, much faster for many targets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.stats import chi2

#: Safety factor on the Cartesian pre-gate radius (covers linearisation differences).
PREGATE_FACTOR = 1.5


@lru_cache(maxsize=64)
def _chi2_ppf(p: float, dim: int) -> float:
    return float(chi2.ppf(p, dim))


@dataclass(frozen=True)
class GNNAssociator:
    """Global nearest neighbour with a chi^2 gate of probability gate_probability.

    confirmed_first : assign confirmed tracks first and let tentative tracks compete only
        for the measurements they left (the tracker passes the ranks to :meth:`assign`).
        d^2 alone compares pairs whose S differ by orders of magnitude: a tentative track's
        wide gate gives a small d^2 to anything near it, so in one joint assignment it can
        take a target's detection from the target's confirmed track (a break, and a
        duplicate track). Stone Soup's MultiTargetTracker does the same (its initiator
        sees only the detections its tracks left).
    """

    gate_probability: float = 0.999
    confirmed_first: bool = True

    def __post_init__(self) -> None:
        p = self.gate_probability
        if not (math.isfinite(p) and 0.0 < p < 1.0):
            raise ValueError(f"gate_probability must lie in (0, 1), got {p!r}")

    def threshold(self, dim: int) -> float:
        """gamma = chi2.ppf(gate_probability, dim)."""
        return _chi2_ppf(self.gate_probability, int(dim))

    def assign(
        self,
        n_tracks: int,
        n_meas: int,
        i: np.ndarray,
        j: np.ndarray,
        d2: np.ndarray,
        dims: np.ndarray,
        *,
        rank: np.ndarray | None = None,
    ) -> list[tuple[int, int]]:
        """Optimal GNN assignment over candidate pairs.

        i, j : (K,) track and measurement indices of candidate pairs (unique pairs)
        d2 : (K,) squared Mahalanobis distances;  dims : (K,) gate dimension of each pair
        rank : optional (n_tracks,) integers: tracks of the lowest rank are assigned first,
            the next rank then competes for the measurements left, and so on.
        Returns the assigned (track, measurement) pairs sorted by track index.
        """
        i = np.asarray(i, dtype=np.intp)
        j = np.asarray(j, dtype=np.intp)
        d2 = np.asarray(d2, dtype=float)
        if rank is not None:
            rank = np.asarray(rank)
            if rank.shape != (n_tracks,):
                raise ValueError(f"rank must have shape ({n_tracks},), got {rank.shape}")
            out: list[tuple[int, int]] = []
            used = np.zeros(n_meas, dtype=bool)
            for level in np.unique(rank[i]):
                sel = (rank[i] == level) & ~used[j]
                got = self.assign(n_tracks, n_meas, i[sel], j[sel], d2[sel], np.asarray(dims)[sel])
                used[[m for _, m in got]] = True
                out += got
            return sorted(out)
        u, inv = np.unique(np.asarray(dims, dtype=int), return_inverse=True)
        gam = np.array([self.threshold(int(m)) for m in u])[inv]
        keep = d2 < gam
        i, j, cost = i[keep], j[keep], (d2 - gam)[keep]
        if len(i) == 0:
            return []
        if len(np.unique(i)) == len(i) and len(np.unique(j)) == len(j):
            # no track or measurement in two gated pairs: every pair is its own component
            return sorted(zip(i.tolist(), j.tolist(), strict=True))
        g = coo_matrix((np.ones(len(i)), (i, n_tracks + j)), shape=(n_tracks + n_meas,) * 2)
        _, labels = connected_components(g, directed=False)
        comp = labels[i]
        order = np.argsort(comp, kind="stable")
        out: list[tuple[int, int]] = []
        bounds = np.flatnonzero(np.diff(comp[order])) + 1
        for sel in np.split(order, bounds):
            ti, mj, c = i[sel], j[sel], cost[sel]
            if len(sel) == 1:
                out.append((int(ti[0]), int(mj[0])))
                continue
            ut, ri = np.unique(ti, return_inverse=True)
            um, ci = np.unique(mj, return_inverse=True)
            C = np.zeros((len(ut), len(um)))
            C[ri, ci] = c
            rows, cols = linear_sum_assignment(C)
            for r, k in zip(rows, cols, strict=True):
                if C[r, k] < 0.0:
                    out.append((int(ut[r]), int(um[k])))
        out.sort()
        return out


def pregate(
    pos: np.ndarray, pos_cov: np.ndarray, zc: np.ndarray, lam_R: float, gmax: float
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs (track i, measurement j) whose Cartesian distance is inside a
    conservative radius PREGATE_FACTOR sqrt(gamma (lambda_max(P_pos) + lambda_max(R_c))).

    pos (n, 2), pos_cov (n, 2, 2) predicted; zc (J, 2) converted measurements [m].
    """
    lam_P = np.linalg.eigvalsh(pos_cov)[:, -1]
    radius = PREGATE_FACTOR * np.sqrt(gmax * (lam_P + lam_R))
    hits = cKDTree(zc).query_ball_point(pos, r=radius)
    ii = np.repeat(np.arange(len(pos)), [len(h) for h in hits])
    if len(ii) == 0:
        return ii, ii
    return ii, np.concatenate([np.asarray(h, dtype=np.intp) for h in hits])
