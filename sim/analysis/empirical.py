r"""The empirical MDP: P_ij(u) and c(i,u) estimated from simulated epochs (DESIGN §2, §5).

From an exploration run (x_k, u_k, x_{k+1}, cost_k), k = 0..n-1:

* **state grid**: the measured SINR rho_k (dB) binned uniformly (default 10 bins over
  0-35 dB, the paper's Sec. V), values outside clipped to the end bins;
* **reachable states**: a bin is *reachable* when the exploration visited it at least
  ``min_pair_visits * |U|`` times (with round-robin exploration that is at least
  ``min_pair_visits`` tries of every action there). Rarely visited bins are merged into the
  nearest reachable bin (their counts are reported separately), so the solved MDP is
  closed and every estimate rests on at least ``min_pair_visits`` transitions;
* **transitions**: the Dirichlet posterior of each row P_i.(u) with symmetric
  concentration ``alpha`` (every entry > 0, as the Fisher forms need), its mean and
  equal-tailed credible intervals from the Beta marginals — computed by
  :func:`adversary.estimate_bayes`, the same estimator the adversary uses;
* **cost** (eq:Cost): c(i,u) = mean over the epochs with (x_k, u_k) = (i, u) of
  C_rho(rho_k) C_u,k, with C_rho(rho) = 1 - tanh(rho_dB / chi) evaluated on the epoch's
  measured SINR and C_u,k the epoch's measured resource use (:mod:`sim.engine.epoch`); its
  standard error and the means of C_rho and C_u are kept;
* the counts behind every estimate.

:func:`markov_order_test` is the likelihood-ratio (G) test of first- against second-order
dynamics of the controlled state sequence (Anderson & Goodman 1957): H0 P(x_{k+1} | x_k,
u_k), H1 P(x_{k+1} | x_{k-1}, x_k, u_k).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from scipy import stats

import adversary
import control

if TYPE_CHECKING:
    from sim.scenario.model import ControlSection


@dataclass(frozen=True)
class StateGrid:
    """Uniform SINR bins: ``n_bins`` over [lo_db, hi_db]; ``representative`` is the bin
    centre (the paper does not say which SINR represents a bin; DESIGN §5)."""

    n_bins: int = 10
    lo_db: float = 0.0
    hi_db: float = 35.0

    def __post_init__(self) -> None:
        if self.n_bins < 2 or not self.hi_db > self.lo_db:
            raise ValueError(f"StateGrid: need n_bins >= 2 and hi_db > lo_db, got "
                             f"n_bins = {self.n_bins!r}, [{self.lo_db!r}, {self.hi_db!r}] dB")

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
    """C_rho = 1 - tanh(rho_dB / chi) (eq:Cost)."""
    if not chi > 0:
        raise ValueError(f"c_rho: chi = {chi!r} must be > 0")
    return 1.0 - np.tanh(np.asarray(sinr_db, dtype=float) / chi)


def reachable_bins(bin_visits: np.ndarray, n_actions: int, min_pair_visits: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(reachable bin indices (X,), map bin -> effective state (n_bins,)).

    Reachable: visited >= min_pair_visits * n_actions times. Other bins map to the nearest
    reachable bin (ties to the lower one). Raises ValueError if no bin is reachable.
    """
    bin_visits = np.asarray(bin_visits)
    reach = np.flatnonzero(bin_visits >= min_pair_visits * n_actions)
    if reach.size == 0:
        raise ValueError(
            f"no SINR bin was visited min_pair_visits * |U| = {min_pair_visits * n_actions} "
            f"times (visits per bin {bin_visits.tolist()}); run a longer exploration")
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
    alpha_fit : the type-II ML fit that gave alpha (:class:`adversary.ConcentrationFit`),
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
    alpha_fit: adversary.ConcentrationFit | None = None

    @property
    def n_states(self) -> int:
        return int(self.bins.size)

    @property
    def n_actions(self) -> int:
        return int(self.P.shape[0])

    def mdp(self) -> control.MDP:
        """The :class:`control.MDP` (posterior-mean P, mean cost)."""
        return control.MDP(self.P, self.cost, tuple(f"bin{b}" for b in self.bins),
                           self.action_labels)

    def draw_P(self, rng: np.random.Generator, size: int,
               alpha: np.ndarray | None = None) -> np.ndarray:
        """(size, U, X, X) draws from the Dirichlet posterior of every row; ``alpha``
        (size,) gives each draw its own concentration (default: ``self.alpha``)."""
        a = self.alpha if alpha is None else np.asarray(alpha, float)[:, None, None, None]
        g = rng.standard_gamma(np.broadcast_to(self.counts + a, (size, *self.counts.shape)))
        return g / g.sum(axis=-1, keepdims=True)

    def draw_alpha(self, rng: np.random.Generator, size: int) -> np.ndarray | None:
        """(size,) draws of a fitted alpha from its approximate posterior (log-normal,
        log alpha ~ N(log alpha_hat, (se / alpha_hat)^2) by the delta method), or None when
        alpha is fixed or the fit fell back."""
        f = self.alpha_fit
        if f is None or f.at_bound or not np.isfinite(f.std_error):
            return None
        return np.exp(np.log(f.alpha) + f.std_error / f.alpha * rng.standard_normal(size))

    def to_dict(self) -> dict:
        return {
            "bins": self.bins.tolist(), "bin_map": self.bin_map.tolist(),
            "bin_visits": self.bin_visits.tolist(), "counts": self.counts.tolist(),
            "pair_counts": self.pair_counts.tolist(), "P": self.P.tolist(),
            "P_lower": self.P_lower.tolist(), "P_upper": self.P_upper.tolist(),
            "cost": self.cost.tolist(), "cost_se": self.cost_se.tolist(),
            "c_rho_mean": self.c_rho_mean.tolist(), "c_u_mean": self.c_u_mean.tolist(),
            "sinr_mean_db": self.sinr_mean_db.tolist(), "alpha": self.alpha,
            "level": self.level, "chi": self.chi, "action_labels": list(self.action_labels),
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
    alpha : the Dirichlet concentration of every row of P, or "fitted" for the type-II
        maximum-likelihood value on the transition counts (:func:`prior_alpha`);
        ``fallback_alpha`` is used instead when that fit is at a bound of its range (the
        result's ``alpha_fit`` says so)
    """
    bins_seq = np.asarray(bins_seq, dtype=int)
    actions = np.asarray(actions, dtype=int)
    sinr_db = np.asarray(sinr_db, dtype=float)
    resource_cost = np.asarray(resource_cost, dtype=float)
    n = bins_seq.size - 1
    U = len(action_labels)
    if actions.shape != bins_seq.shape or sinr_db.shape != (n,) or resource_cost.shape != (n,):
        raise ValueError(f"estimate_empirical_mdp: shapes bins {bins_seq.shape}, actions "
                         f"{actions.shape}, sinr {sinr_db.shape}, cost {resource_cost.shape} "
                         "must be (n+1,), (n+1,), (n,), (n,)")
    fitted = isinstance(alpha, str) and alpha == "fitted"
    if not fitted and (isinstance(alpha, bool) or not isinstance(alpha, int | float | np.floating)
                       or not alpha > 0):
        raise ValueError(f"estimate_empirical_mdp: alpha = {alpha!r} must be > 0 or 'fitted'")
    if min_pair_visits < 2:
        raise ValueError(f"estimate_empirical_mdp: min_pair_visits = {min_pair_visits!r} must "
                         "be >= 2 (a cost standard error needs two observations)")
    bin_visits = np.bincount(bins_seq[:-1], minlength=n_bins)
    bins, bmap = reachable_bins(bin_visits, U, min_pair_visits)
    X = bins.size
    states = bmap[bins_seq]
    counts = np.zeros((U, X, X))
    np.add.at(counts, (actions[:-1], states[:-1], states[1:]), 1)
    fit = None
    if fitted:
        fit = adversary.fit_dirichlet_concentration(counts)
        alpha = fallback_alpha if fit.at_bound else fit.alpha
    est = adversary.estimate_bayes(adversary.Trajectory(states, actions), X, U,
                                   prior=adversary.DirichletPrior(P=alpha), level=level)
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
            if vals.size == 0:        # only possible for merged-away pairs; unreachable
                raise ValueError(f"pair (state {i}, action {u}) has no observation")
            cost[i, u] = vals.mean()
            se[i, u] = vals.std(ddof=1) / np.sqrt(vals.size) if vals.size > 1 else 0.0
            crm[i, u], cum[i, u] = crho[sel].mean(), resource_cost[sel].mean()
            srm[i, u] = sinr_db[sel].mean()
    return EmpiricalMDP(
        bins=bins, bin_map=bmap, bin_visits=bin_visits, counts=counts, pair_counts=pair,
        P=est.P, P_lower=est.intervals["P"][0], P_upper=est.intervals["P"][1], cost=cost,
        cost_se=se, c_rho_mean=crm, c_u_mean=cum, sinr_mean_db=srm, cost_samples=tuple(samples),
        alpha=float(alpha), level=float(level), chi=float(chi), action_labels=action_labels,
        alpha_fit=fit)


def prior_alpha(control_section: ControlSection) -> float | Literal["fitted"]:
    """The ``alpha`` argument of :func:`estimate_empirical_mdp` for a scenario's
    ``[control]``: "fitted" or the fixed ``dirichlet_prior`` (which is also the fit's
    fall-back)."""
    if control_section.dirichlet_prior_mode == "fitted":
        return "fitted"
    return float(control_section.dirichlet_prior)


@dataclass(frozen=True)
class MarkovTest:
    """G test of order 1 (H0) against order 2 (H1); p_value = chi2.sf(G, dof)."""

    statistic: float
    dof: int
    p_value: float
    n_transitions: int

    def to_dict(self) -> dict:
        return {"statistic": self.statistic, "dof": self.dof, "p_value": self.p_value,
                "n_transitions": self.n_transitions}


def markov_order_test(states: np.ndarray, actions: np.ndarray, n_states: int,
                      n_actions: int, *, previous: np.ndarray | None = None,
                      n_previous: int | None = None) -> MarkovTest:
    """Likelihood-ratio test of P(x_{k+1}|x_k,u_k) against P(x_{k+1}|h_k,x_k,u_k).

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
            raise ValueError(f"markov_order_test: previous must have shape {s.shape} and "
                             f"n_previous must be given, got {prev.shape}, {n_previous!r}")
        h, n_h = prev[1:-1], int(n_previous)
    N = np.zeros((n_h, n_states, n_actions, n_states))   # h, i, u, j
    np.add.at(N, (h, s[1:-1], a[1:-1], s[2:]), 1)
    n_hiu = N.sum(axis=3, keepdims=True)
    n_iuj = N.sum(axis=0, keepdims=True)
    n_iu = N.sum(axis=(0, 3), keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(N > 0, N * np.log(N * n_iu / (n_hiu * n_iuj)), 0.0)
    G = 2.0 * float(term.sum())
    r = (n_hiu[..., 0] > 0).sum(axis=0)                       # (i, u)
    c = (n_iuj[0] > 0).sum(axis=2)
    dof = int(np.sum(np.maximum(r - 1, 0) * np.maximum(c - 1, 0)))
    p = float(stats.chi2.sf(G, dof)) if dof > 0 else 1.0
    return MarkovTest(G, dof, p, int(s.size - 2))
