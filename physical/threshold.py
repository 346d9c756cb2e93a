"""Detection thresholds: closed forms, and a fitted-tail calibration down to Pfa = 1e-6.

Closed forms for Gaussian noise with K i.i.d. target-free training cells, n = NM,
L = K - n + 1 (valid for every R: the detectors are CFAR), for the statistics of
:mod:`physical.detect` (R_hat = S/K):

* Kelly (Kelly 1986):           Pfa = (1 - eta)^L
* ANMF / ACE (Kraut, Scharf & Butler 2005; Conte et al. 1995):
                                Pfa = (1 - eta)^L 2F1(L, L + 1; K + 1; eta)
* AMF (Robey et al. 1992):      Pfa = E_rho[(1 + rho eta/K)^-L], rho ~ Beta(L + 1, n - 1)
                                    = 2F1(L, L + 1; K + 1; -eta/K)
  (eta on R_hat = S/K; eta/K is the threshold on Robey's form with S). Both are
  evaluated as the Beta averages E[(1 + c u)^-L] by quadrature (see _beta_average);
* LR-ANMF with the clutter subspace known (rank r, white noise outside it):
                                Pfa = (1 - eta)^(n - r - 1)
  It holds approximately with an estimated subspace when K >= 5r and the rank is right.

Derivation used for ANMF and AMF: with rho the loss factor and F = rho T_AMF(S),
P(F > f) = (1 + f)^-L independently of rho (Kelly 1986; Richmond 2000), T_ACE =
F / (1 - rho + F); averaging over rho gives the hypergeometric forms.

Where no closed form exists (diagonal loading, non-Gaussian clutter, a calibrated
estimated-subspace LR-ANMF), :func:`calibrate_threshold` fits a generalised Pareto tail.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import betaln
from scipy.stats import genpareto

from ._checks import check_pfa


def _check_nk(detector: str, n: int, K: int, rank: int | None) -> None:
    if not isinstance(n, int | np.integer) or n < 2:
        raise ValueError(f"detection_threshold: n = NM must be an int >= 2, got {n!r}")
    if detector == "lr-anmf":
        if rank is None or not isinstance(rank, int | np.integer) or not 0 <= rank <= n - 2:
            raise ValueError(f"detection_threshold: lr-anmf needs rank in [0, n-2], got {rank!r}")
        return
    if not isinstance(K, int | np.integer) or K < n:
        raise ValueError(
            f"detection_threshold: {detector} needs K >= n = NM (K = {K!r}, n = {n}); "
            f"use loading and calibrate_threshold otherwise"
        )


def false_alarm_probability(
    detector: str, eta: np.ndarray, *, n: int, K: int | None = None, rank: int | None = None
) -> np.ndarray:
    """Closed-form Pfa of ``detector`` at threshold(s) ``eta`` (see the module docstring)."""
    eta = np.asarray(eta, dtype=float)
    if detector == "lr-anmf":
        _check_nk(detector, n, K or n, rank)
        return (1.0 - np.clip(eta, 0, 1)) ** (n - rank - 1)
    _check_nk(detector, n, K, rank)
    L = K - n + 1
    if detector == "kelly":
        return (1.0 - np.clip(eta, 0, 1)) ** L
    if detector == "anmf":  # u = 1 - rho ~ Beta(n - 1, L + 1), c = eta / (1 - eta)
        e = np.clip(eta, 0, 1 - 1e-16)
        return np.vectorize(lambda z: _beta_average(n - 1, L + 1, z / (1 - z), L))(e)
    if detector == "amf":  # rho ~ Beta(L + 1, n - 1), c = eta / K
        e = np.maximum(eta, 0)
        return np.vectorize(lambda z: _beta_average(L + 1, n - 1, z / K, L))(e)
    raise ValueError(f"unknown detector {detector!r}; expected one of anmf, amf, kelly, lr-anmf")


def _beta_average(a: float, b: float, c: float, L: int) -> float:
    """E[(1 + c u)^-L] for u ~ Beta(a, b), by adaptive quadrature of the log-integrand
    (relative accuracy ~1e-12; stable where scipy's hyp2f1 overflows for n, K in the
    hundreds). Equals 2F1(L, a; a + b; -c)."""
    lb = betaln(a, b)

    def f(u: float) -> float:
        if u <= 0.0 or u >= 1.0:
            return 0.0
        return math.exp((a - 1) * math.log(u) + (b - 1) * math.log1p(-u) - lb
                        - L * math.log1p(c * u))  # fmt: skip

    mode = min(max((a - 1) / (a + b - 2), 1e-6), 1 - 1e-6) if a + b > 2 else 0.5
    sd = math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
    lo, hi = max(0.0, mode - 60 * sd), min(1.0, mode + 60 * sd)  # Beta mass beyond: < 1e-25
    val = quad(f, lo, mode, limit=200, epsabs=0.0, epsrel=1e-11)[0]
    return val + quad(f, mode, hi, limit=200, epsabs=0.0, epsrel=1e-11)[0]


def detection_threshold(
    detector: str, pfa: float, n: int, K: int | None, rank: int | None = None
) -> float:
    """Threshold eta with Pfa(eta) = pfa from the closed form (module docstring).

    detector : "anmf", "amf", "kelly" or "lr-anmf"; pfa in (0, 1); n = NM; K training
    cells (K >= n for anmf/amf/kelly); rank r for "lr-anmf". Kelly and LR-ANMF invert
    exactly; ANMF and AMF by Brent's method on log Pfa (relative accuracy 1e-12).
    """
    pfa = check_pfa(pfa)
    if detector == "lr-anmf":
        _check_nk(detector, n, K or n, rank)
        return 1.0 - pfa ** (1.0 / (n - rank - 1))
    _check_nk(detector, n, K, rank)
    L = K - n + 1
    if detector == "kelly":
        return 1.0 - pfa ** (1.0 / L)

    def f(e: float) -> float:
        p = float(false_alarm_probability(detector, e, n=n, K=K))
        return (math.log(p) if p > 0 else -1e4) - math.log(pfa)  # p = 0: underflow, far below

    if detector == "anmf":
        gap = 1e-3
        while f(1.0 - gap) > 0:  # Pfa -> 0 as eta -> 1 like (1 - eta)^(n - 1)
            gap *= 1e-3
            if gap < 1e-15:
                raise ValueError(f"detection_threshold: pfa = {pfa} is below what anmf resolves")
        return brentq(f, 0.0, 1.0 - gap, xtol=1e-15, rtol=1e-13)
    if detector == "amf":
        hi = 1.0
        while f(hi) > 0:
            hi *= 2.0
        return brentq(f, 0.0, hi, xtol=1e-14, rtol=1e-13)
    raise ValueError(f"unknown detector {detector!r}; expected one of anmf, amf, kelly, lr-anmf")


@dataclass(frozen=True)
class CalibratedThreshold:
    """A threshold from :func:`calibrate_threshold`.

    threshold : eta; ci_low, ci_high : its bootstrap interval (``ci_level``); pfa : target;
    pfa_ci : the Pfa range implied by the interval under the fitted tail (lower, upper);
    n_samples, n_exceedances : Monte Carlo sizes; shape, scale : the GPD fit xi, sigma
    of y = -log(1 - t) (bounded statistics) or y = t above the tail's start.
    """

    threshold: float
    ci_low: float
    ci_high: float
    pfa: float
    pfa_ci: tuple[float, float]
    n_samples: int
    n_exceedances: int
    shape: float
    scale: float


def _tail_quantile(
    y: np.ndarray, u: float, p_u: float, pfa: float, model: str
) -> tuple[float, float, float]:
    exc = y[y > u] - u
    if model == "exponential":
        xi, sigma = 0.0, float(np.mean(exc))  # MLE of the exponential scale
    else:
        xi, _, sigma = genpareto.fit(exc, floc=0.0)
    if abs(xi) < 1e-9:
        q = u + sigma * math.log(p_u / pfa)
    else:
        q = u + sigma / xi * ((p_u / pfa) ** xi - 1)
    return q, xi, sigma


def calibrate_threshold(
    sample_h0: Callable[[np.random.Generator, int], np.ndarray],
    pfa: float,
    *,
    rng: np.random.Generator,
    n_samples: int = 200_000,
    tail_fraction: float = 0.01,
    bounded: bool = True,
    n_bootstrap: int = 100,
    tail_model: str = "gpd",
    ci_level: float = 0.95,
) -> CalibratedThreshold:
    """Threshold for a small Pfa (down to ~1e-6) from H0 samples and a fitted tail.

    Method (peaks over threshold, Pickands-Balkema-de Haan): draw ``n_samples`` statistics
    under H0 with ``sample_h0(rng, size)``; map bounded statistics t in [0, 1) to
    y = -log(1 - t) (for Kelly and the LR-ANMF y is exactly exponential); take u, the
    (1 - tail_fraction) empirical quantile, fit a generalised Pareto law to the excesses
    y - u by maximum likelihood, and solve p_u (1 + xi (y - u)/sigma)^(-1/xi) = pfa.
    The error is stated as a ``ci_level`` bootstrap interval (resampling the H0 draws), and as
    the Pfa range that interval implies under the fitted tail. ``tail_model="exponential"``
    fixes xi = 0 (exact for Kelly and the known-subspace LR-ANMF, whose y is exponential;
    asymptotically right for ANMF), which removes the shape's uncertainty. With the
    defaults the tail starts at 1e-2 and holds 2000 points; extrapolated four decades to
    1e-6 the achieved Pfa is within a factor ~1.3 (exponential) or ~2-3 (GPD) of the target
    (tests/physical/test_detect.py checks both against closed forms).
    """
    pfa = check_pfa(pfa)
    if tail_model not in ("gpd", "exponential"):
        raise ValueError(
            f"calibrate_threshold: tail_model must be 'gpd' or 'exponential', got {tail_model!r}"
        )
    if not 0 < ci_level < 1:
        raise ValueError(f"calibrate_threshold: ci_level must lie in (0, 1), got {ci_level!r}")
    if not 0 < tail_fraction < 1 or pfa >= tail_fraction:
        raise ValueError(
            f"calibrate_threshold: need 0 < pfa < tail_fraction < 1, got pfa={pfa}, "
            f"tail_fraction={tail_fraction}"
        )
    t = np.asarray(sample_h0(rng, n_samples), dtype=float).ravel()
    if t.size != n_samples or not np.all(np.isfinite(t)):
        raise ValueError(f"calibrate_threshold: sample_h0 must return {n_samples} finite values")
    y = -np.log1p(-np.clip(t, 0, 1 - 1e-16)) if bounded else t
    u = float(np.quantile(y, 1 - tail_fraction))
    p_u = float(np.mean(y > u))
    q, xi, sigma = _tail_quantile(y, u, p_u, pfa, tail_model)
    boots = []
    for _ in range(n_bootstrap):
        yb = y[rng.integers(0, y.size, y.size)]
        ub = float(np.quantile(yb, 1 - tail_fraction))
        boots.append(_tail_quantile(yb, ub, float(np.mean(yb > ub)), pfa, tail_model)[0])
    lo, hi = np.quantile(boots, [(1 - ci_level) / 2, (1 + ci_level) / 2])

    def surv(yq: float) -> float:
        z = max(1 + xi * (yq - u) / sigma, 0.0)
        return p_u * (math.exp(-(yq - u) / sigma) if abs(xi) < 1e-9 else z ** (-1 / xi))

    inv = (lambda z: -math.expm1(-z)) if bounded else (lambda z: z)
    return CalibratedThreshold(
        threshold=inv(q), ci_low=inv(lo), ci_high=inv(hi), pfa=pfa,
        pfa_ci=(surv(hi), surv(lo)), n_samples=n_samples, n_exceedances=int(np.sum(y > u)),
        shape=float(xi), scale=float(sigma),
    )  # fmt: skip


@lru_cache(maxsize=4096)
def cached_detection_threshold(
    detector: str, pfa: float, n: int, K: int | None, rank: int | None = None
) -> float:
    """:func:`detection_threshold`, memoised (ANMF and AMF invert a quadrature, ~0.1 s)."""
    return detection_threshold(detector, pfa, n, K, rank=rank)
