r"""Motion models: constant velocity (default; discrete or continuous white-noise
acceleration) and nearly constant acceleration, 2-D.

State ordering follows filterpy's ``order_by_dim=True`` with ``block_size=2``:

* :class:`ConstantVelocity`             x = [x, vx, y, vy]            (m, m/s)
* :class:`ContinuousConstantVelocity`   the same state, continuous white-noise acceleration
* :class:`NearlyConstantAcceleration`   x = [x, vx, ax, y, vy, ay]    (m, m/s, m/s^2)

Process noise is filterpy's ``Q_discrete_white_noise`` (piecewise-constant white noise,
Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*,
2001, Sec. 6.3.3 (CV, "discrete white noise acceleration", p. 273) and Sec. 6.3.3/6.3.4
(CA, "discrete Wiener process acceleration", p. 274)): per axis Q = G G^T q with
G = [dt^2/2, dt] (CV, q = accel variance) or G = [dt^2/2, dt, 1] (CA, q = variance of the
acceleration increment per step). Its ``var`` argument is a variance (filterpy 2.0 keeps
the 1.x signature ``Q_discrete_white_noise(dim, dt, var, block_size, order_by_dim)``).

:class:`ContinuousConstantVelocity` has the continuous white-noise acceleration Q instead
(ibid., Sec. 6.2.2), which is time-consistent.

Irregular revisits: the discrete models are not time-consistent (two predictions of dt/2
do not give one of dt), so the tracker always predicts from a track's last update straight
to the measurement time, one interval, never chaining coast predictions.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from filterpy.common import Q_continuous_white_noise, Q_discrete_white_noise


def _check_dts(dts) -> np.ndarray:
    dts = np.asarray(dts, dtype=float)
    if dts.ndim != 1 or not np.all(np.isfinite(dts)) or np.any(dts <= 0.0):
        raise ValueError(f"dt must be finite and > 0, got {dts!r}")
    return dts


@lru_cache(maxsize=4)
def _unit_Q(dim: int) -> np.ndarray:
    return Q_discrete_white_noise(dim=dim, dt=1.0, var=1.0, block_size=1)


def _batch_Q(dim: int, dts: np.ndarray, var: float, powers: np.ndarray) -> np.ndarray:
    """Q(dt) for many dt: filterpy's per-axis coefficients at dt = 1 times dt**powers.

    Every entry of Q_discrete_white_noise is (coefficient) * dt**(power) * var, so this
    equals the direct call (tests check it to rounding) without a block_diag per track.
    """
    coef = _unit_Q(dim)
    blk = var * coef[None] * dts[:, None, None] ** powers[None]
    out = np.zeros((len(dts), 2 * dim, 2 * dim))
    out[:, :dim, :dim] = blk
    out[:, dim:, dim:] = blk
    return out


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    return dt


class MotionModel(ABC):
    r"""A linear-Gaussian motion model  x(t + dt) = F(dt) x(t) + w,  w ~ N(0, Q(dt)).

    Subclasses (frozen dataclasses) give the state layout (``dim_x``, ``position_index``,
    ``velocity_index``), F and Q for one dt and batched over many; this base class
    predicts with them and builds the state a track starts from.
    """

    dim_x: int
    position_index: tuple[int, int]
    velocity_index: tuple[int, int]

    @abstractmethod
    def F(self, dt: float) -> np.ndarray:
        """(dx, dx) transition matrix over dt > 0 [s]."""

    @abstractmethod
    def Q(self, dt: float) -> np.ndarray:
        """(dx, dx) process-noise covariance over dt > 0 [s] (filterpy's direct call)."""

    @abstractmethod
    def F_batch(self, dts) -> np.ndarray:
        """(n, dx, dx) transition matrices for dt (n,)."""

    @abstractmethod
    def Q_batch(self, dts) -> np.ndarray:
        """(n, dx, dx) process-noise covariances for dt (n,)."""

    def predict_batch(
        self, X: np.ndarray, P: np.ndarray, dts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """States X (n, dx) and covariances P (n, dx, dx) predicted over dt (n,) each."""
        F = self.F_batch(dts)
        X = np.einsum("nij,nj->ni", F, X)  # x = F x
        P = F @ P @ np.swapaxes(F, 1, 2) + self.Q_batch(dts)  # P = F P F' + Q
        return X, P

    def from_position_velocity(self, pos, vel) -> np.ndarray:
        """State (dx,) with position (2,) and velocity (2,), other components zero."""
        x = np.zeros(self.dim_x)
        x[list(self.position_index)] = pos
        x[list(self.velocity_index)] = vel
        return x

    def initial_state(
        self, pos: np.ndarray, pos_cov: np.ndarray, vel: np.ndarray, vel_cov: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (k, dx) and covariances (k, dx, dx) from position (k, 2) and velocity (k, 2)
        estimates with covariances (k, 2, 2); position and velocity are uncorrelated and
        the other components zero (a subclass adds its prior on them)."""
        k, dx = len(pos), self.dim_x
        pi, vi = list(self.position_index), list(self.velocity_index)
        X = np.zeros((k, dx))
        X[:, pi] = pos
        X[:, vi] = vel
        P = np.zeros((k, dx, dx))
        P[:, [[pi[0]], [pi[1]]], pi] = pos_cov
        P[:, [[vi[0]], [vi[1]]], vi] = vel_cov
        return X, P


class _ConstantVelocityKinematics(MotionModel):
    """x = [x, vx, y, vy] and its transition; the subclasses differ in Q only."""

    dim_x = 4
    position_index = (0, 2)
    velocity_index = (1, 3)

    def F(self, dt: float) -> np.ndarray:
        dt = _check_dt(dt)
        f = np.array([[1.0, dt], [0.0, 1.0]])
        return np.kron(np.eye(2), f)

    def F_batch(self, dts) -> np.ndarray:
        """(n, 4, 4) transition matrices for dt (n,)."""
        dts = _check_dts(dts)
        F = np.tile(np.eye(4), (len(dts), 1, 1))
        F[:, 0, 1] = F[:, 2, 3] = dts
        return F


@dataclass(frozen=True)
class ConstantVelocity(_ConstantVelocityKinematics):
    """Nearly-constant-velocity model with discrete white-noise acceleration (piecewise
    constant over each interval), x = [x, vx, y, vy], accel_std_mps2 = sqrt(q)."""

    accel_std_mps2: float = 5.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.accel_std_mps2) or self.accel_std_mps2 < 0:
            raise ValueError(f"accel_std_mps2 must be finite and >= 0, got {self.accel_std_mps2!r}")

    def Q(self, dt: float) -> np.ndarray:
        dt = _check_dt(dt)
        return Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_std_mps2**2, block_size=2)

    def Q_batch(self, dts) -> np.ndarray:
        """(n, 4, 4) Q_discrete_white_noise(2, dt, q, block_size=2) for dt (n,)."""
        powers = np.array([[4.0, 3.0], [3.0, 2.0]])  # G = [dt^2/2, dt]
        return _batch_Q(2, _check_dts(dts), self.accel_std_mps2**2, powers)


@dataclass(frozen=True)
class ContinuousConstantVelocity(_ConstantVelocityKinematics):
    r"""Nearly-constant-velocity model with continuous white-noise acceleration (CWNA) of
    power spectral density q = q_density_m2ps3 [m^2/s^3] per axis, x = [x, vx, y, vy].

    Per axis Q(dt) = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] (Bar-Shalom, Li & Kirubarajan
    2001, Sec. 6.2.2, eq. 6.2.2-12; filterpy ``Q_continuous_white_noise``; Stone Soup's
    ``ConstantVelocity``). Unlike the discrete model this one is time-consistent:
    predicting over a then b equals predicting over a + b, so irregular revisits need no
    special care. The velocity random walk grows as q dt.
    """

    q_density_m2ps3: float = 1.0

    def __post_init__(self) -> None:
        q = self.q_density_m2ps3
        if not math.isfinite(q) or q < 0:
            raise ValueError(f"q_density_m2ps3 must be finite and >= 0, got {q!r}")

    def Q(self, dt: float) -> np.ndarray:
        dt = _check_dt(dt)
        return Q_continuous_white_noise(
            dim=2, dt=dt, spectral_density=self.q_density_m2ps3, block_size=2
        )

    def Q_batch(self, dts) -> np.ndarray:
        """(n, 4, 4) Q_continuous_white_noise(2, dt, q, block_size=2) for dt (n,)."""
        dts = _check_dts(dts)
        blk = self.q_density_m2ps3 * np.stack(
            [
                np.stack([dts**3 / 3.0, dts**2 / 2.0], -1),
                np.stack([dts**2 / 2.0, dts], -1),
            ],
            -2,
        )
        out = np.zeros((len(dts), 4, 4))
        out[:, :2, :2] = blk
        out[:, 2:, 2:] = blk
        return out


@dataclass(frozen=True)
class NearlyConstantAcceleration(MotionModel):
    """Nearly-constant-acceleration model, x = [x, vx, ax, y, vy, ay].

    accel_increment_std_mps2 : sqrt(q), std of the acceleration change over one interval.
    accel_std_mps2 : prior std of the acceleration at track initiation.
    """

    accel_increment_std_mps2: float = 2.0
    accel_std_mps2: float = 20.0

    dim_x = 6
    position_index = (0, 3)
    velocity_index = (1, 4)

    def __post_init__(self) -> None:
        for name in ("accel_increment_std_mps2", "accel_std_mps2"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")

    def F(self, dt: float) -> np.ndarray:
        dt = _check_dt(dt)
        f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        return np.kron(np.eye(2), f)

    def Q(self, dt: float) -> np.ndarray:
        dt = _check_dt(dt)
        return Q_discrete_white_noise(
            dim=3, dt=dt, var=self.accel_increment_std_mps2**2, block_size=2
        )

    def F_batch(self, dts) -> np.ndarray:
        """(n, 6, 6) transition matrices for dt (n,)."""
        dts = _check_dts(dts)
        F = np.tile(np.eye(6), (len(dts), 1, 1))
        for o in (0, 3):
            F[:, o, o + 1] = F[:, o + 1, o + 2] = dts
            F[:, o, o + 2] = 0.5 * dts * dts
        return F

    def Q_batch(self, dts) -> np.ndarray:
        """(n, 6, 6) Q_discrete_white_noise(3, dt, q, block_size=2) for dt (n,)."""
        powers = np.array([[4.0, 3.0, 2.0], [3.0, 2.0, 1.0], [2.0, 1.0, 0.0]])  # G=[dt^2/2,dt,1]
        return _batch_Q(3, _check_dts(dts), self.accel_increment_std_mps2**2, powers)

    def initial_state(self, pos, pos_cov, vel, vel_cov):
        """As :meth:`MotionModel.initial_state`, with acceleration std ``accel_std_mps2``."""
        X, P = super().initial_state(pos, pos_cov, vel, vel_cov)
        P[:, 2, 2] = P[:, 5, 5] = self.accel_std_mps2**2
        return X, P
