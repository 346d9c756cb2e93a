r"""The adversary's estimates against the Cramér–Rao bound (eq:CLT, eq:CRB; DESIGN §5–§6).

The Fisher information comes from :func:`control.fisher.fim` (per transition, per sample);
this module only arranges estimates in its parameter order and runs the Monte Carlo:

* params="A": theta = A[m, n], n = 0..M-2, index m*(M-1) + n;
* params="structured": theta = (mu(u|j), u = 0..U-2; P_ij(u), j = 0..X-2), index
  j*(U-1) + u, then X(U-1) + (i*U + u)*(X-1) + j.

By eq:CLT (with sqrt(N), not the paper's sqrt(N^{-1})) the MLE from N transitions has
sqrt(N)(theta_hat - theta) -> Normal(0, F^{-1}), so N*Cov(theta_hat) -> F^{-1}.

Statistic (:func:`crb_comparison`): with R independent runs and Cov_hat their sample
covariance,

    t = tr(F * N * Cov_hat) / p,        E t -> 1 when the MLE attains the bound.

t is the mean over runs of q_r = N (theta_r - theta_bar)^T F (theta_r - theta_bar) / p
* R/(R-1), so its sampling interval is t +- z * sd(q_r)/sqrt(R) (CLT over runs, no
normality assumed); under exact normality (R-1) p t ~ chi2_{p(R-1)}, also reported. Per entry
(R-1) N Cov_hat_kk / [F^{-1}]_kk ~ chi2_{R-1}; entries outside Bonferroni-corrected bounds
(level alpha / p) are counted.

Error against sample size (:func:`error_curve`): the Monte Carlo mean of
||theta_hat - theta||^2 against tr(F^{-1})/N (the CRB, exact to first order), and of the
summed TV against the delta-method (half-normal) prediction: every entry e of a row
(including the dependent last one, variance 1^T Sigma_row 1) is ~ Normal(0, s_e^2/N), so
E|e| ~ s_e sqrt(2/(pi N)) and E[tv_sum] ~ 1/2 sqrt(2/(pi N)) sum_e s_e. Both predictions are
first-order: they ignore rows that are unvisited at small N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, stats

from control import MDP, stationary_occupation
from control.fisher import fim

from .error import TrueModel, estimation_error
from .estimate import estimate_bayes, estimate_mle
from .trajectory import _check_policy, sample_trajectory

PARAMS = ("A", "structured")
#: expected visits of every row above which the first-order (delta-method) predictions of
#: :func:`error_curve` are drawn as valid: the multinomial of a row with n visits is then
#: close to its normal limit (n p >= 5 for the rarer outcomes of a row with p ~ 0.5)
PREDICTION_MIN_VISITS = 10
COMPONENTS = ("A", "P", "policy")


def parameter_vector(model, params: str = "A") -> np.ndarray:
    """theta in the order of control.fisher.fim (module docstring).

    model : anything with ``A`` (M, M), ``P`` (U, X, X) and ``policy`` (X, U), e.g. an
        :class:`Estimate` or a :class:`TrueModel`.
    params : "A" (M(M-1) entries) or "structured" (X(U-1) + XU(X-1) entries).
    """
    if params == "A":
        return np.asarray(model.A)[:, :-1].ravel()
    if params == "structured":
        mu = np.asarray(model.policy)[:, :-1].ravel()
        P = np.transpose(np.asarray(model.P), (1, 0, 2))[:, :, :-1].ravel()  # [i, u, j]
        return np.concatenate([mu, P])
    raise ValueError(f"unknown parameterisation {params!r}; expected one of {PARAMS}")


def _component_slice(component: str, n_states: int, n_actions: int) -> tuple[str, slice]:
    if component == "A":
        return "A", slice(None)
    n_mu = n_states * (n_actions - 1)
    if component == "policy":
        return "structured", slice(0, n_mu)
    if component == "P":
        return "structured", slice(n_mu, None)
    raise ValueError(f"unknown component {component!r}; expected one of {COMPONENTS}")


@dataclass(frozen=True, eq=False)
class CRBComparison:
    """N * Cov of the MLE over Monte Carlo runs against F^{-1} for one parameterisation.

    params : "A" or "structured"; n_params : p; n_steps : N; n_runs : R
    fim : (p, p) per-transition FIM (control.fisher.fim); crb : (p, p) F^{-1}
    n_cov : (p, p) N * Cov_hat; bias : (p,) mean(theta_hat) - theta
    trace_ratio : t = tr(F N Cov_hat)/p; trace_ratio_interval : (lo, hi) CLT interval of E t
    trace_ratio_chi2_interval : interval where t falls with prob. ``level`` if the bound is
        attained and theta_hat is normal
    entry_ratio : (p,) N Cov_hat_kk / crb_kk; entry_bounds : Bonferroni (lo, hi);
    n_entries_outside : entries outside entry_bounds
    runs_with_unvisited_rows : runs where some row had no visit (asymptotics not reached)
    min_expected_count : smallest expected count N pi_m a_mn behind any parameter; the
        normal approximation behind F^{-1} needs it >> 1 (rare transitions such as the
        paper model's P ~ 1e-11 entries never reach it)
    """

    params: str
    n_params: int
    n_steps: int
    n_runs: int
    level: float
    fim: np.ndarray
    crb: np.ndarray
    n_cov: np.ndarray
    bias: np.ndarray
    trace_ratio: float
    trace_ratio_interval: tuple[float, float]
    trace_ratio_chi2_interval: tuple[float, float]
    entry_ratio: np.ndarray
    entry_bounds: tuple[float, float]
    n_entries_outside: int
    runs_with_unvisited_rows: int
    min_expected_count: float

    @property
    def consistent(self) -> bool:
        """True when 1 lies in the CLT interval of the trace ratio."""
        lo, hi = self.trace_ratio_interval
        return lo <= 1.0 <= hi

    def to_dict(self) -> dict:
        return {
            "params": self.params,
            "n_params": self.n_params,
            "n_steps": self.n_steps,
            "n_runs": self.n_runs,
            "level": self.level,
            "trace_ratio": self.trace_ratio,
            "trace_ratio_interval": list(self.trace_ratio_interval),
            "trace_ratio_chi2_interval": list(self.trace_ratio_chi2_interval),
            "entry_bounds": list(self.entry_bounds),
            "n_entries_outside": self.n_entries_outside,
            "runs_with_unvisited_rows": self.runs_with_unvisited_rows,
            "min_expected_count": self.min_expected_count,
            "max_abs_bias": float(np.abs(self.bias).max()),
            "consistent": bool(self.consistent),
        }


def _check_run_args(n_steps: int, n_runs: int, level: float) -> None:
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    if int(n_runs) != n_runs or n_runs < 2:
        raise ValueError(f"n_runs must be an integer >= 2, got {n_runs!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")


def _truth(mdp: MDP, policy: np.ndarray) -> tuple[TrueModel, np.ndarray]:
    if not isinstance(mdp, MDP):
        raise TypeError(f"mdp must be a control.MDP, got {type(mdp).__name__}")
    mu = _check_policy(policy, mdp.n_states, mdp.n_actions)
    return TrueModel(mdp.P, mu), stationary_occupation(mdp.P, mu)


def crb_comparison(
    mdp: MDP,
    policy: np.ndarray,
    *,
    n_steps: int,
    n_runs: int,
    rng: np.random.Generator,
    params: tuple[str, ...] = PARAMS,
    level: float = 0.95,
) -> dict[str, CRBComparison]:
    """Monte Carlo N * Cov of the count MLE against F^{-1} (module docstring).

    mdp, policy : the radar's MDP and an interior plan mu (X, U) (every entry > 0, P > 0:
        the FIM matrix exists only there).
    n_steps : N transitions per run; n_runs : R independent runs (each started in steady
        state); rng : source of every run; params : which parameterisations to compare.
    level : level of the sampling intervals (e.g. 0.95).
    Returns {params: CRBComparison}.
    """
    _check_run_args(n_steps, n_runs, level)
    for p in params:
        if p not in PARAMS:
            raise ValueError(f"unknown parameterisation {p!r}; expected one of {PARAMS}")
    truth, pi = _truth(mdp, policy)
    X, U = mdp.n_states, mdp.n_actions
    thetas = {p: [] for p in params}
    unvisited = 0
    for _ in range(n_runs):
        est = estimate_mle(sample_trajectory(mdp, truth.policy, n_steps, rng), X, U)
        unvisited += bool(np.any(est.A_row_counts == 0) or np.any(est.policy_row_counts == 0))
        for p in params:
            thetas[p].append(parameter_vector(est, p))
    z = stats.norm.ppf(0.5 + level / 2.0)
    # expected counts behind each parameter: N pi_m A_mn (A); N pi_X mu and N pi P (theta)
    expected = {
        "A": n_steps * pi.ravel()[:, None] * truth.A,
        "structured": np.concatenate(
            [
                (n_steps * pi).ravel(),
                (n_steps * pi[:, :, None] * np.transpose(mdp.P, (1, 0, 2))).ravel(),
            ]
        ),
    }
    out = {}
    for p in params:
        F = fim(pi, mdp.P, params=p)
        theta = parameter_vector(truth, p)
        th = np.asarray(thetas[p])
        R, k = th.shape
        dev = th - th.mean(axis=0)
        n_cov = n_steps * (dev.T @ dev) / (R - 1)
        Lc = linalg.cholesky(F, lower=True)  # F = L L^T
        w = np.sqrt(n_steps) * dev @ Lc  # rows: L^T (theta_r - theta_bar) sqrt(N)
        q = np.sum(w * w, axis=1) / k * R / (R - 1)
        t = float(q.mean())
        se = float(q.std(ddof=1) / np.sqrt(R))
        dof = k * (R - 1)
        chi2_iv = (
            stats.chi2.ppf((1 - level) / 2, dof) / dof,
            stats.chi2.ppf((1 + level) / 2, dof) / dof,
        )
        crb = linalg.cho_solve((Lc, True), np.eye(k))
        ratio = np.diag(n_cov) / np.diag(crb)
        a = (1 - level) / (2 * k)  # Bonferroni over k entries, two-sided
        bounds = (stats.chi2.ppf(a, R - 1) / (R - 1), stats.chi2.ppf(1 - a, R - 1) / (R - 1))
        outside = int(np.sum((ratio < bounds[0]) | (ratio > bounds[1])))
        out[p] = CRBComparison(
            params=p,
            n_params=k,
            n_steps=int(n_steps),
            n_runs=R,
            level=level,
            fim=F,
            crb=crb,
            n_cov=n_cov,
            bias=th.mean(axis=0) - theta,
            trace_ratio=t,
            trace_ratio_interval=(float(t - z * se), float(t + z * se)),
            trace_ratio_chi2_interval=(float(chi2_iv[0]), float(chi2_iv[1])),
            entry_ratio=ratio,
            entry_bounds=(float(bounds[0]), float(bounds[1])),
            n_entries_outside=outside,
            runs_with_unvisited_rows=int(unvisited),
            min_expected_count=float(expected[p].min()),
        )
    return out


@dataclass(frozen=True, eq=False)
class ErrorCurve:
    """Error of the MLE against sample size, Monte Carlo and CRB prediction.

    component : "A", "P" or "policy"; unvisited : convention of the TV sums
    n_steps : (K,) sample sizes N; n_runs : R per size
    sq_error_mean, sq_error_se : (K,) mean and standard error of ||theta_hat - theta||^2
    sq_error_crb : (K,) tr(F^{-1}_component) / N
    tv_sum_mean, tv_sum_se : (K,) mean and s.e. of the summed TV (l1 sum = 2x)
    tv_sum_crb : (K,) delta-method half-normal prediction (module docstring)
    mean_unvisited : (K,) mean number of unvisited rows of the component
    tv_sum_crb_capped : (K,) the same prediction with every row's term capped at 1 (a
        row's TV cannot exceed it; unvisited rows at small N saturate there)
    valid_fraction : (K,) share of ``tv_sum_crb`` that comes from rows expecting at least
        :data:`PREDICTION_MIN_VISITS` visits (N pi_r; rows: (i, u) pairs for "A" and "P",
        states for "policy"): the first-order prediction is trustworthy where it is ~1
    tv_slope : least-squares slope of log tv_sum_mean on log N (-1/2 when consistent at
        the CRB rate; NaN when the error is exactly 0, e.g. a deterministic policy)
    estimator : "mle" or "bayes" (with ``prior``)
    crb_available : False when the FIM matrix does not exist (a zero in pi or P, e.g. a
        deterministic or partly deterministic plan); the CRB predictions are then NaN and
        ``crb_reason`` says why
    """

    component: str
    unvisited: str
    n_steps: np.ndarray
    n_runs: int
    sq_error_mean: np.ndarray
    sq_error_se: np.ndarray
    sq_error_crb: np.ndarray
    tv_sum_mean: np.ndarray
    tv_sum_se: np.ndarray
    tv_sum_crb: np.ndarray
    mean_unvisited: np.ndarray
    tv_sum_crb_capped: np.ndarray
    valid_fraction: np.ndarray
    tv_slope: float
    estimator: str = "mle"
    prior: float | None = None
    crb_available: bool = True
    crb_reason: str = ""

    def to_dict(self) -> dict:
        """JSON-ready; NaN becomes None."""

        def clean(v):
            if isinstance(v, np.ndarray):
                return [clean(x) for x in v.tolist()]
            if isinstance(v, float) and not np.isfinite(v):
                return None
            return v

        return {k: clean(v) for k, v in self.__dict__.items()}


def _row_sigmas(crb: np.ndarray, n_rows: int, row_len: int) -> np.ndarray:
    """Asymptotic s.d. (per sqrt(N)) of every entry of every row, incl. the dependent one."""
    k = row_len - 1
    out = np.empty((n_rows, row_len))
    for r in range(n_rows):
        S = crb[r * k : (r + 1) * k, r * k : (r + 1) * k]
        out[r, :k] = np.sqrt(np.diag(S))
        out[r, k] = np.sqrt(S.sum())  # e_last = -sum of the free errors
    return out


def _crb_rows(pi: np.ndarray, P: np.ndarray, component: str) -> tuple[float, str, np.ndarray]:
    """tr(F^{-1}) of ``component``, why there is no FIM ("" if there is), and per row the
    sum of its entries' asymptotic s.d. (NaN rows when pi or P has a zero)."""
    X, U = pi.shape
    params, sl = _component_slice(component, X, U)
    n_rows, row_len = {"A": (X * U, X * U), "P": (X * U, X), "policy": (X, U)}[component]
    try:
        crb = np.linalg.inv(fim(pi, P, params=params))[sl, sl]
    except ValueError as exc:  # a zero in pi or P: no FIM matrix
        return float("nan"), str(exc), np.full(n_rows, np.nan)
    return float(np.trace(crb)), "", _row_sigmas(crb, n_rows, row_len).sum(axis=1)


def crb_tv_mean(mdp: MDP, policy: np.ndarray, n_steps: int, component: str = "P") -> float:
    """The CRB-implied mean TV error per row of ``component`` ("A", "P" or "policy") after
    ``n_steps`` observed transitions: the delta-method prediction of :func:`error_curve`
    (module doc), each row's capped at 1 (a TV cannot exceed it; rows visited too rarely
    for the first-order law to hold reach the cap), averaged over rows; NaN when the FIM
    matrix does not exist (a zero in the plan or in P). Comparable across models of
    different size: it is an error, in TV.

    mdp, policy : the radar's MDP and the plan mu (X, U) the adversary watches.
    n_steps : N, the number of observed transitions (>= 1).
    component : "A", "P" or "policy".
    """
    _check_run_args(int(n_steps), 2, 0.5)
    _, pi = _truth(mdp, policy)
    _, _, row_sigma = _crb_rows(pi, mdp.P, component)
    return float(np.mean(np.minimum(0.5 * np.sqrt(2.0 / (np.pi * n_steps)) * row_sigma, 1.0)))


def error_curve(
    mdp: MDP,
    policy: np.ndarray,
    n_steps,
    *,
    n_runs: int,
    rng: np.random.Generator,
    component: str = "P",
    unvisited: str = "uniform",
    estimator: str = "mle",
    prior: float = 1.0,
) -> ErrorCurve:
    """Monte Carlo estimation error at each N against the CRB prediction.

    mdp, policy : the radar's MDP and plan mu (X, U).
    n_steps : sequence of sample sizes N (transitions); n_runs : runs per N; rng : source
        of every run.
    component : "A" (free entries of A), "P" or "policy" (blocks of the structured theta).
    unvisited : convention of the TV sums (see :func:`estimation_error`).
    estimator : "mle" (the bound applies) or "bayes" (Dirichlet ``prior``; biased, shown
        against the same first-order prediction). Plans with zeros (masked or
        deterministic) are allowed: the Monte Carlo runs, the CRB prediction is NaN.
    """
    raw = np.asarray(n_steps)
    if raw.ndim == 1 and raw.size and np.any(raw.astype(int) != raw):  # 1.5 is no N
        raise ValueError(f"n_steps must be a 1-D sequence of integers >= 1, got {n_steps!r}")
    ns = raw.astype(int)
    if ns.ndim != 1 or ns.size < 1 or np.any(ns < 1):
        raise ValueError(f"n_steps must be a 1-D sequence of integers >= 1, got {n_steps!r}")
    _check_run_args(int(ns[0]), n_runs, 0.5)
    truth, pi = _truth(mdp, policy)
    X, U = mdp.n_states, mdp.n_actions
    params, sl = _component_slice(component, X, U)
    if estimator not in ("mle", "bayes"):
        raise ValueError(f"estimator must be 'mle' or 'bayes', got {estimator!r}")
    if unvisited not in ("uniform", "exclude"):
        raise ValueError(f"unvisited must be 'uniform' or 'exclude', got {unvisited!r}")
    row_pi = np.asarray(pi).sum(axis=1) if component == "policy" else np.asarray(pi).ravel()
    trace, reason, row_sigma = _crb_rows(pi, mdp.P, component)
    rows_tv = 0.5 * np.sqrt(2.0 / (np.pi * ns))[:, None] * row_sigma  # (K, rows)
    enough = ns[:, None] * row_pi >= PREDICTION_MIN_VISITS
    theta = parameter_vector(truth, params)[sl]
    sq, sq_se, tv, tv_se, unv = [], [], [], [], []
    for N in ns:
        e2, e_tv, e_unv = [], [], []
        for _ in range(n_runs):
            traj = sample_trajectory(mdp, truth.policy, int(N), rng)
            if estimator == "mle":
                est = estimate_mle(traj, X, U)
            else:
                est = estimate_bayes(traj, X, U, prior=prior)
            e2.append(float(np.sum((parameter_vector(est, params)[sl] - theta) ** 2)))
            err = getattr(estimation_error(est, truth, unvisited), component)
            e_tv.append(err.tv_sum)
            e_unv.append(err.n_unvisited)
        sq.append(np.mean(e2))
        sq_se.append(np.std(e2, ddof=1) / np.sqrt(n_runs))
        tv.append(np.mean(e_tv))
        tv_se.append(np.std(e_tv, ddof=1) / np.sqrt(n_runs))
        unv.append(np.mean(e_unv))
    tv = np.asarray(tv)
    slope = float("nan")
    if ns.size > 1 and np.all(tv > 0):
        slope = float(np.polyfit(np.log(ns), np.log(tv), 1)[0])
    return ErrorCurve(
        component=component,
        unvisited=unvisited,
        n_steps=ns,
        n_runs=int(n_runs),
        sq_error_mean=np.asarray(sq),
        sq_error_se=np.asarray(sq_se),
        sq_error_crb=trace / ns,
        tv_sum_mean=tv,
        tv_sum_se=np.asarray(tv_se),
        tv_sum_crb=rows_tv.sum(axis=1),
        mean_unvisited=np.asarray(unv),
        tv_sum_crb_capped=np.minimum(rows_tv, 1.0).sum(axis=1),
        valid_fraction=np.where(enough, rows_tv, 0.0).sum(axis=1) / rows_tv.sum(axis=1),
        tv_slope=slope,
        estimator=estimator,
        prior=prior if estimator == "bayes" else None,
        crb_available=not reason,
        crb_reason=reason,
    )
