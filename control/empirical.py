r"""The empirical MDP: P_ij(u) and c(i,u) estimated from simulated epochs (DESIGN §2, §5).

The design card's "the control layer discretises SINR into states and derives c(i,u) and
P_ij(u) empirically". From an exploration run (x_k, u_k, x_{k+1}, cost_k), k = 0..n-1:

* **state grid** (:class:`StateGrid`): the measured SINR rho_k (dB) binned uniformly
  (default 10 bins over 0-35 dB, the paper's Sec. V), values outside clipped to the end bins;
* **reachable states** (:func:`reachable_bins`): a bin is *reachable* when the exploration
  visited it at least ``min_pair_visits * |U|`` times (with round-robin exploration that is
  at least ``min_pair_visits`` tries of every action there). Rarely visited bins are merged
  into the nearest reachable bin (their counts are reported separately), so the solved MDP
  is closed and every estimate rests on at least ``min_pair_visits`` transitions;
* **transitions**: the Dirichlet posterior of each row P_i.(u) with symmetric
  concentration ``alpha`` (every entry > 0, as the Fisher forms need), its mean and
  equal-tailed credible intervals from the Beta marginals (:func:`control.dirichlet_posterior`,
  the same code as the adversary's Bayesian estimator); ``alpha`` fixed or fitted by type-II
  maximum likelihood (:func:`control.fit_dirichlet_concentration`);
* **cost** (eq:Cost): c(i,u) = mean over the epochs with (x_k, u_k) = (i, u) of
  C_rho(rho_k) C_u,k, with C_rho(rho) = 1 - tanh(rho_dB / chi) (:func:`c_rho`) evaluated on
  the epoch's measured SINR and C_u,k the epoch's measured resource use; its standard error
  and the means of C_rho and C_u are kept;
* the counts behind every estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .dirichlet import (
    ConcentrationFit,
    dirichlet_draws,
    dirichlet_posterior,
    fit_dirichlet_concentration,
)
from .mdp import MDP


@dataclass(frozen=True)
class StateGrid:
    """Uniform SINR bins: ``n_bins`` over [lo_db, hi_db]; ``representative`` is the bin
    centre (the paper does not say which SINR represents a bin; DESIGN §5)."""

    n_bins: int = 10
    lo_db: float = 0.0
    hi_db: float = 35.0

    def __post_init__(self) -> None:
        if self.n_bins < 2 or not self.hi_db > self.lo_db:
            raise ValueError(
                f"StateGrid: need n_bins >= 2 and hi_db > lo_db, got "
                f"n_bins = {self.n_bins!r}, [{self.lo_db!r}, {self.hi_db!r}] dB"
            )

    @property
    def edges_db(self) -> np.ndarray:
        return np.linspace(self.lo_db, self.hi_db, self.n_bins + 1)

    @property
    def centres_db(self) -> np.ndarray:
        e = self.edges_db
        return 0.5 * (e[:-1] + e[1:])

    def bin(self, sinr_db: np.ndarray | float) -> np.ndarray:
        """Bin index (int array) of ``sinr_db``; clipped to 0..n_bins-1."""
        w = (self.hi_db - self.lo_db) / self.n_bins
        k = np.floor((np.asarray(sinr_db, dtype=float) - self.lo_db) / w)
        return np.clip(k, 0, self.n_bins - 1).astype(int)


def c_rho(sinr_db: np.ndarray | float, chi: float) -> np.ndarray:
    """C_rho = 1 - tanh(rho_dB / chi) (eq:Cost) of ``sinr_db`` (rho in dB, any shape); chi > 0
    (dB). Returns an array of the shape of ``sinr_db``."""
    if not chi > 0:
        raise ValueError(f"c_rho: chi = {chi!r} must be > 0")
    return 1.0 - np.tanh(np.asarray(sinr_db, dtype=float) / chi)


def reachable_bins(
    bin_visits: np.ndarray, n_actions: int, min_pair_visits: int, *, rule: str = "nearest"
) -> tuple[np.ndarray, np.ndarray]:
    """(reachable bin indices (X,), map bin -> effective state (n_bins,)).

    bin_visits : (n_bins,) visits of each SINR bin, or (n_bins, n_actions) visits of each
    (bin, action) pair; n_actions : |U|.
    Reachable: visited >= min_pair_visits * n_actions times.
    rule : how the other bins join the states. "nearest": each maps to the nearest
    reachable bin (ties to the lower one). "adjacent": runs of adjacent bins are merged
    into groups until every group has min_pair_visits * n_actions visits — with (bin,
    action) counts, until every action was tried min_pair_visits times in every group (a
    group's total does not guarantee it when a round robin restarts in each bin) —
    (repeatedly, the least visited group short of it joins the less visited of its
    neighbours; ties to the lower one), each group represented by its most visited bin — a
    state is then an interval of the grid, never a far bin folded into a reachable one
    (with "nearest" a no-detection epoch at 0 dB and a 12 dB epoch can share a state), and
    the grid's ends keep states of their own when they hold the visits.
    Raises ValueError if no bin is reachable ("nearest") or the bins together hold fewer
    visits than one state needs ("adjacent").
    """
    counts = np.asarray(bin_visits)
    bin_visits = counts.sum(axis=1) if counts.ndim == 2 else counts
    need = min_pair_visits * n_actions
    if rule == "adjacent":
        # a group's fewest tries of an action against min_pair_visits (bin totals: one column)
        cols = counts if counts.ndim == 2 else counts[:, None]
        need_g = min_pair_visits if counts.ndim == 2 else need

        def score(g: list[int]) -> int:
            return int(cols[g].sum(axis=0).min())

        if score(list(range(bin_visits.size))) < need_g:
            raise ValueError(
                f"the SINR bins hold {counts.tolist()} visits, fewer than one state needs "
                f"(min_pair_visits = {min_pair_visits} of each of |U| = {n_actions} "
                "actions); run a longer exploration"
            )
        groups = [[b] for b in range(bin_visits.size)]
        while True:
            tot = [score(g) for g in groups]
            low = [i for i in range(len(groups)) if tot[i] < need_g]
            if not low:
                break
            i = min(low, key=lambda i: (tot[i], i))
            j = min((j for j in (i - 1, i + 1) if 0 <= j < len(groups)), key=lambda j: (tot[j], j))
            a, b = min(i, j), max(i, j)
            groups[a : b + 1] = [groups[a] + groups[b]]
        bmap = np.zeros(bin_visits.size, dtype=int)
        for k, g in enumerate(groups):
            bmap[g] = k
        reach = np.array([g[int(np.argmax(bin_visits[g]))] for g in groups])
        return reach, bmap
    if rule != "nearest":
        raise ValueError(f"reachable_bins: rule = {rule!r} not 'nearest' or 'adjacent'")
    reach = np.flatnonzero(bin_visits >= need)
    if reach.size == 0:
        raise ValueError(
            f"no SINR bin was visited min_pair_visits * |U| = {need} "
            f"times (visits per bin {bin_visits.tolist()}); run a longer exploration"
        )
    b = np.arange(bin_visits.size)
    nearest = np.argmin(np.abs(b[:, None] - reach[None, :]) * 2 + (b[:, None] < reach), axis=1)
    return reach, nearest


@dataclass(frozen=True, eq=False)
class EmpiricalMDP:
    """The estimated MDP on the reachable states (X = len(bins)).

    bins : (X,) reachable bin indices; bin_map (n_bins,) bin -> state; bin_visits (n_bins,)
    counts : (U, X, X) transition counts N[u, i, j]; pair_counts (X, U)
    P, P_lower, P_upper : (U, X, X) posterior mean and credible bounds at ``level``
    cost, cost_se : (X, U) mean cost c(i,u) and its standard error
    c_rho_mean, c_u_mean, sinr_mean_db : (X, U) means of C_rho, C_u and rho over the pair
    cost_samples : per pair (X*U lists) the observed costs (for predictive simulation)
    alpha, level, chi : the prior concentration, credible level and eq:Cost's chi
    alpha_fit : the type-II ML fit that gave alpha (:class:`ConcentrationFit`),
        or None for a fixed alpha
    """

    bins: np.ndarray
    bin_map: np.ndarray
    bin_visits: np.ndarray
    counts: np.ndarray
    pair_counts: np.ndarray
    P: np.ndarray
    P_lower: np.ndarray
    P_upper: np.ndarray
    cost: np.ndarray
    cost_se: np.ndarray
    c_rho_mean: np.ndarray
    c_u_mean: np.ndarray
    sinr_mean_db: np.ndarray
    cost_samples: tuple[np.ndarray, ...]
    alpha: float
    level: float
    chi: float
    action_labels: tuple[str, ...]
    alpha_fit: ConcentrationFit | None = None

    @property
    def n_states(self) -> int:
        return int(self.bins.size)

    @property
    def n_actions(self) -> int:
        return int(self.P.shape[0])

    def mdp(self) -> MDP:
        """The :class:`control.MDP` (posterior-mean P, mean cost)."""
        return MDP(self.P, self.cost, tuple(f"bin{b}" for b in self.bins), self.action_labels)

    def draw_P(
        self, rng: np.random.Generator, size: int, alpha: np.ndarray | None = None
    ) -> np.ndarray:
        """(size, U, X, X) draws from the Dirichlet posterior of every row, with ``rng``;
        ``alpha`` (size,) gives each draw its own concentration (default: ``self.alpha``)."""
        return dirichlet_draws(self.counts, self.alpha if alpha is None else alpha, rng, size)

    def draw_alpha(self, rng: np.random.Generator, size: int) -> np.ndarray | None:
        """(size,) draws with ``rng`` of a fitted alpha from its approximate posterior
        (log-normal, log alpha ~ N(log alpha_hat, (se / alpha_hat)^2) by the delta method), or
        None when alpha is fixed or the fit fell back."""
        f = self.alpha_fit
        if f is None or f.at_bound or not np.isfinite(f.std_error):
            return None
        return np.exp(np.log(f.alpha) + f.std_error / f.alpha * rng.standard_normal(size))

    def to_dict(self) -> dict:
        return {
            "bins": self.bins.tolist(),
            "bin_map": self.bin_map.tolist(),
            "bin_visits": self.bin_visits.tolist(),
            "counts": self.counts.tolist(),
            "pair_counts": self.pair_counts.tolist(),
            "P": self.P.tolist(),
            "P_lower": self.P_lower.tolist(),
            "P_upper": self.P_upper.tolist(),
            "cost": self.cost.tolist(),
            "cost_se": self.cost_se.tolist(),
            "c_rho_mean": self.c_rho_mean.tolist(),
            "c_u_mean": self.c_u_mean.tolist(),
            "sinr_mean_db": self.sinr_mean_db.tolist(),
            "alpha": self.alpha,
            "level": self.level,
            "chi": self.chi,
            "action_labels": list(self.action_labels),
            "alpha_fit": None if self.alpha_fit is None else self.alpha_fit.to_dict(),
        }


def estimate_empirical_mdp(
    bins_seq: np.ndarray,
    actions: np.ndarray,
    sinr_db: np.ndarray,
    resource_cost: np.ndarray,
    *,
    n_bins: int,
    action_labels: tuple[str, ...],
    alpha: float | Literal["fitted"] = 0.5,
    level: float = 0.99,
    fallback_alpha: float = 1.0,
    chi: float = 10.0,
    min_pair_visits: int = 50,
) -> EmpiricalMDP:
    """Estimate the empirical MDP from an exploration run.

    bins_seq : (n+1,) int, SINR bin of x_0..x_n (x_{k+1} = bin of epoch k's rho_k)
    actions : (n+1,) int, u_0..u_n (u_n labels the last state only; it has no transition)
    sinr_db : (n,) rho_k, resource_cost : (n,) C_u,k of epoch k (run with u_k at x_k)
    n_bins : bins of the state grid; action_labels : (U,) names of the actions
    min_pair_visits : reachability threshold of :func:`reachable_bins`
    level : credible level of ``P_lower``/``P_upper``; chi : eq:Cost's chi (dB) of C_rho
    alpha : the Dirichlet concentration of every row of P, or "fitted" for the type-II
        maximum-likelihood value on the transition counts
        (:func:`control.fit_dirichlet_concentration`);
        ``fallback_alpha`` is used instead when that fit is at a bound of its range (the
        result's ``alpha_fit`` says so) or when one state is reachable (no fit: each row
        has one cell, ``alpha_fit`` None)
    """
    bins_seq = np.asarray(bins_seq, dtype=int)
    actions = np.asarray(actions, dtype=int)
    sinr_db = np.asarray(sinr_db, dtype=float)
    resource_cost = np.asarray(resource_cost, dtype=float)
    n = bins_seq.size - 1
    U = len(action_labels)
    if actions.shape != bins_seq.shape or sinr_db.shape != (n,) or resource_cost.shape != (n,):
        raise ValueError(
            f"estimate_empirical_mdp: shapes bins {bins_seq.shape}, actions "
            f"{actions.shape}, sinr {sinr_db.shape}, cost {resource_cost.shape} "
            "must be (n+1,), (n+1,), (n,), (n,)"
        )
    for name, labels, size in (("bins", bins_seq, n_bins), ("actions", actions, U)):
        if labels.size and not (labels.min() >= 0 and labels.max() < size):
            raise ValueError(
                f"estimate_empirical_mdp: {name} must lie in 0..{size - 1}, got "
                f"{labels.min()}..{labels.max()}"
            )
    fitted = isinstance(alpha, str) and alpha == "fitted"
    if not fitted and (
        isinstance(alpha, bool) or not isinstance(alpha, int | float | np.floating) or not alpha > 0
    ):
        raise ValueError(f"estimate_empirical_mdp: alpha = {alpha!r} must be > 0 or 'fitted'")
    if min_pair_visits < 2:
        raise ValueError(
            f"estimate_empirical_mdp: min_pair_visits = {min_pair_visits!r} must "
            "be >= 2 (a cost standard error needs two observations)"
        )
    bin_visits = np.bincount(bins_seq[:-1], minlength=n_bins)
    bins, bmap = reachable_bins(bin_visits, U, min_pair_visits)
    X = bins.size
    states = bmap[bins_seq]
    counts = np.zeros((U, X, X))
    np.add.at(counts, (actions[:-1], states[:-1], states[1:]), 1)
    fit = None
    if fitted and X < 2:  # one reachable state: each row has one cell, alpha is unidentified
        alpha = fallback_alpha
    elif fitted:
        fit = fit_dirichlet_concentration(counts)
        alpha = fallback_alpha if fit.at_bound else fit.alpha
    P, P_iv = dirichlet_posterior(counts, alpha, level=level)
    # P in the memory layout of the (X, U, X) counts transposed, as when it came from
    # adversary.estimate_bayes: later reductions over it then round exactly as they did
    P = np.ascontiguousarray(P.transpose(1, 0, 2)).transpose(1, 0, 2)
    pair = counts.sum(axis=2).T
    crho = c_rho(sinr_db, chi)
    cost_k = crho * resource_cost
    cost = np.zeros((X, U))
    se = np.zeros((X, U))
    crm, cum, srm = np.zeros((X, U)), np.zeros((X, U)), np.zeros((X, U))
    samples = []
    for i in range(X):
        for u in range(U):
            sel = (states[:-1] == i) & (actions[:-1] == u)
            vals = cost_k[sel]
            samples.append(vals.copy())
            if vals.size == 0:  # only possible for merged-away pairs; unreachable
                raise ValueError(f"pair (state {i}, action {u}) has no observation")
            cost[i, u] = vals.mean()
            se[i, u] = vals.std(ddof=1) / np.sqrt(vals.size) if vals.size > 1 else 0.0
            crm[i, u], cum[i, u] = crho[sel].mean(), resource_cost[sel].mean()
            srm[i, u] = sinr_db[sel].mean()
    return EmpiricalMDP(
        bins=bins,
        bin_map=bmap,
        bin_visits=bin_visits,
        counts=counts,
        pair_counts=pair,
        P=P,
        P_lower=P_iv[0],
        P_upper=P_iv[1],
        cost=cost,
        cost_se=se,
        c_rho_mean=crm,
        c_u_mean=cum,
        sinr_mean_db=srm,
        cost_samples=tuple(samples),
        alpha=float(alpha),
        level=float(level),
        chi=float(chi),
        action_labels=action_labels,
        alpha_fit=fit,
    )
