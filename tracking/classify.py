r"""Bayesian classification of tracks by RCS and speed (paper Sec. "System Model",
tracking and classification layer; DESIGN §4).

Each :class:`TargetClass` has an RCS model and a speed range. For a track with RCS
estimates sigma_1..sigma_n (one per associated detection) and current speed estimate
s_hat with variance v_s, the class posterior is

    p(c | data) ∝ p(c) * prod_k p(sigma_k | c) * p(s_hat | c)

* RCS: Swerling I/II (exponential, mean sigma_bar):  p = exp(-sigma/sigma_bar)/sigma_bar;
  Swerling III/IV (chi^2, 4 degrees of freedom): p = 4 sigma/sigma_bar^2 exp(-2 sigma/sigma_bar);
  log-normal (median sigma_50, log-std in dB):         ln sigma ~ N(ln sigma_50, (s_dB ln10/10)^2).
  (Skolnik, *Introduction to Radar Systems*, 3rd ed., Sec. 2.8.) Detections are treated as
  independent looks (scan-to-scan decorrelation, Swerling II/IV between dwells), and the
  RCS estimate is taken as the target's RCS at that look (its SINR-estimation noise is not
  modelled separately).
* Speed: uniform on [v_min, v_max] convolved with the Gaussian error of the estimate,
      p(s_hat | c) = [Phi((v_max - s_hat)/sd) - Phi((v_min - s_hat)/sd)] / (v_max - v_min).
  Only the *current* speed estimate enters (it summarises all kinematic data; multiplying
  per-update speed likelihoods would count the same information many times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.special import log_ndtr, logsumexp

RcsModel = Literal["swerling1", "swerling3", "lognormal"]


@dataclass(frozen=True)
class TargetClass:
    """A target class.

    name : unique label
    rcs_m2 : mean (Swerling) or median (log-normal) RCS [m^2], > 0
    speed_min_mps, speed_max_mps : the class's speed range [m/s], 0 <= min < max
    rcs_model : "swerling1" (exponential, default), "swerling3" (chi^2_4) or "lognormal"
    rcs_log_std_db : log-normal spread [dB] (used by "lognormal" only), > 0
    prior : prior weight (normalised over the classifier's classes), > 0
    """

    name: str
    rcs_m2: float
    speed_min_mps: float
    speed_max_mps: float
    rcs_model: RcsModel = "swerling1"
    rcs_log_std_db: float = 5.0
    prior: float = 1.0

    def __post_init__(self) -> None:
        if self.rcs_model not in ("swerling1", "swerling3", "lognormal"):
            raise ValueError(
                f"rcs_model must be swerling1/swerling3/lognormal, got {self.rcs_model!r}"
            )
        for name in ("rcs_m2", "rcs_log_std_db", "prior"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} of class {self.name!r} must be finite and > 0, got {v!r}")
        lo, hi = self.speed_min_mps, self.speed_max_mps
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ValueError(
                f"class {self.name!r} needs 0 <= speed_min_mps < speed_max_mps, got {lo!r}, {hi!r}"
            )

    def rcs_log_likelihood(self, rcs_m2: np.ndarray) -> np.ndarray:
        s = np.asarray(rcs_m2, dtype=float)
        m = self.rcs_m2
        if self.rcs_model == "swerling1":
            return -np.log(m) - s / m
        if self.rcs_model == "swerling3":
            return np.log(4.0) + np.log(s) - 2.0 * np.log(m) - 2.0 * s / m
        sd = self.rcs_log_std_db * math.log(10.0) / 10.0
        u = (np.log(s) - math.log(m)) / sd
        return -0.5 * u * u - np.log(s * sd * math.sqrt(2.0 * math.pi))

    def speed_log_likelihood(self, speed_mps: float, speed_std_mps: float) -> float:
        sd = max(float(speed_std_mps), 1e-9)
        a = (self.speed_min_mps - speed_mps) / sd
        b = (self.speed_max_mps - speed_mps) / sd
        # log(Phi(b) - Phi(a)) computed stably from the upper or lower tail
        if a > 0:  # both in the upper tail: Phi(b) - Phi(a) = Phi(-a) - Phi(-b)
            la, lb = log_ndtr(-a), log_ndtr(-b)
        else:
            la, lb = log_ndtr(b), log_ndtr(a)
        diff = la + np.log1p(-np.exp(min(lb - la, 0.0))) if lb < la else -np.inf
        return float(diff - math.log(self.speed_max_mps - self.speed_min_mps))


def default_classes() -> tuple[TargetClass, ...]:
    """Illustrative aircraft / UAV / missile classes (order-of-magnitude values, equal priors)."""
    return (
        TargetClass("aircraft", rcs_m2=10.0, speed_min_mps=60.0, speed_max_mps=320.0),
        TargetClass("uav", rcs_m2=0.05, speed_min_mps=0.0, speed_max_mps=60.0),
        TargetClass("missile", rcs_m2=0.5, speed_min_mps=250.0, speed_max_mps=1200.0),
    )


@dataclass(frozen=True)
class BayesClassifier:
    """Class posterior over ``classes`` from RCS looks and the current speed estimate."""

    classes: tuple[TargetClass, ...] = ()

    def __post_init__(self) -> None:
        if not self.classes:
            object.__setattr__(self, "classes", default_classes())
        names = [c.name for c in self.classes]
        if len(set(names)) != len(names):
            raise ValueError(f"class names must be unique, got {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes)

    @property
    def log_prior(self) -> np.ndarray:
        p = np.array([c.prior for c in self.classes])
        return np.log(p / p.sum())

    def rcs_log_likelihood(self, rcs_m2: float) -> np.ndarray:
        """(C,) log p(rcs | c) for one look."""
        return np.array([float(c.rcs_log_likelihood(rcs_m2)) for c in self.classes])

    def speed_log_likelihood(self, speed_mps: float, speed_std_mps: float) -> np.ndarray:
        return np.array([c.speed_log_likelihood(speed_mps, speed_std_mps) for c in self.classes])

    def posterior(
        self,
        rcs_log_likelihood_sum: np.ndarray,
        velocity_mps: np.ndarray,
        velocity_cov: np.ndarray,
    ) -> np.ndarray:
        """(C,) posterior from the summed RCS log-likelihoods and a velocity estimate.

        velocity_mps (2,), velocity_cov (2, 2): the speed variance is u' P_v u along the
        estimated heading u (the delta method; isotropic trace/2 when the speed is ~0).
        """
        v = np.asarray(velocity_mps, float)
        s = float(np.hypot(v[0], v[1]))
        if s > 1e-9:
            u = v / s
            var = float(u @ velocity_cov @ u)
        else:
            var = float(np.trace(velocity_cov)) / 2.0
        lp = self.log_prior + rcs_log_likelihood_sum + self.speed_log_likelihood(s, math.sqrt(var))
        if not np.any(np.isfinite(lp)):
            return np.full(len(self.classes), 1.0 / len(self.classes))
        return np.exp(lp - logsumexp(lp))
