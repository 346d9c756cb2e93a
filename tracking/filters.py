r"""Measurement models and the Kalman updates built on filterpy.

Two ways for a polar detection to enter the filter (DESIGN §4, issue 7 scope 1):

* :class:`PolarEKF` (default): filterpy ``ExtendedKalmanFilter`` on
  h(x) = [r, az, rdot] with r = |p - s|, az = atan2(p_y - s_y, p_x - s_x),
  rdot = (p - s)·(v - v_s)/r (s, v_s the sensor position and velocity). Range-rate enters
  the update (``range_rate="update"``, default), only the gate (``"gate"``) or nothing
  (``"ignore"``). The azimuth residual is wrapped to (-pi, pi].
* :class:`ConvertedKF`: filterpy ``KalmanFilter`` on the *unbiased converted measurement*
  (Mo Longbin, Song Xiaoquan, Zhou Yiyu, Sun Zhong Kang, Y. Bar-Shalom, "Unbiased converted
  measurements for tracking", IEEE Trans. AES 34(3), 1998): z_c = s + r/lambda (cos az,
  sin az) with lambda = exp(-sigma_az^2/2), and the covariance in the measured-value form of
  Duan, Han & Li ("Comments on 'Unbiased converted measurements for tracking'", IEEE Trans.
  AES 40(4), 2004),

      R11 = (lambda^-2 - 2) r^2 cos^2 az + (r^2 + sigma_r^2)(1 + lambda^4 cos 2az)/2
      R22 = (lambda^-2 - 2) r^2 sin^2 az + (r^2 + sigma_r^2)(1 - lambda^4 cos 2az)/2
      R12 = (lambda^-2 - 2) r^2 cos az sin az + (r^2 + sigma_r^2) lambda^4 sin 2az / 2.

  Range-rate is used for gating only (``"gate"``, default) or ignored; it never enters the
  linear update. The formula assumes uncorrelated range and azimuth errors: a measurement
  covariance with an r–az cross term is refused in this mode.

Array shapes: states x (n, dx), covariances P (n, dx, dx); measurement quantities are
stacked per pair (n, m) with m = 2 or 3.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from .measurement import Measurement

RangeRateUse = Literal["update", "gate", "ignore"]


def wrap_angle(a):
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def _check_rr(value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"range_rate must be one of {allowed}, got {value!r}")


@dataclass(frozen=True)
class KalmanUpdate:
    """One track's Kalman update: posterior x (dx,), P (dx, dx); innovation y (m,), S (m, m)."""

    x: np.ndarray
    P: np.ndarray
    y: np.ndarray
    S: np.ndarray


class MeasurementModel(ABC):
    r"""How a polar detection enters the filter: gate-space innovations and the update.

    Subclasses (frozen dataclasses with a ``range_rate`` setting) give the linearised
    measurement equation of stacked pairs, :meth:`linearise`, and the filterpy updates;
    the gate quantity S = H P H' + R is common to both.
    """

    range_rate: str

    @property
    def gates_range_rate(self) -> bool:
        """Whether a measured range-rate enters the chi^2 gate."""
        return self.range_rate != "ignore"

    def check_measurement(self, meas: Measurement, k: int) -> None:  # noqa: B027 (optional)
        """Refuse measurement k (raise ValueError) if this model cannot use it."""

    @abstractmethod
    def linearise(
        self, x: np.ndarray, ma: MeasurementArrays, j: np.ndarray, pidx, vidx, m: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Innovation y (n, m), Jacobian H (n, m, dx) and noise R (n, m, m) of pairs (x, ma[j])."""

    def innovations(
        self,
        x: np.ndarray,
        P: np.ndarray,
        ma: MeasurementArrays,
        j: np.ndarray,
        pidx,
        vidx,
        *,
        with_rr: bool,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gate-space innovation y (n, m) and covariance S (n, m, m) for pairs (x[k], ma[j[k]]).

        m = 3 when with_rr (every selected measurement must then have range-rate), else 2.
        """
        y, H, R = self.linearise(x, ma, j, pidx, vidx, 3 if with_rr else 2)
        PHt = np.einsum("nij,nkj->nik", P, H)
        S = np.einsum("nij,njk->nik", H, PHt) + R  # S = H P H' + R
        return y, S

    @abstractmethod
    def update_one(self, x, P, F, Q, meas: Measurement, pidx, vidx) -> KalmanUpdate:
        """Predict (x = F x, P = F P F' + Q) then update with one measurement."""

    @abstractmethod
    def update_batch(
        self, xp: np.ndarray, Pp: np.ndarray, ma: MeasurementArrays, j: np.ndarray, pidx, vidx
    ) -> list[KalmanUpdate]:
        """Update predicted tracks xp (k, dx), Pp (k, dx, dx) with measurements ma[j] (k,).

        The same filterpy update as :meth:`update_one` (one reused filter object per
        measurement size), with h(x) and its Jacobian evaluated for all k pairs at once.
        """


# ---------------------------------------------------------------------------------------
# polar measurement function and Jacobian, vectorised over a leading axis


def polar_h(x: np.ndarray, sensor_pos: np.ndarray, sensor_vel: np.ndarray, pidx, vidx):
    """h(x) = (r, az, rdot); x (n, dx), sensor_pos/vel (n, 2). Returns (n, 3)."""
    dx = x[:, pidx[0]] - sensor_pos[:, 0]
    dy = x[:, pidx[1]] - sensor_pos[:, 1]
    dvx = x[:, vidx[0]] - sensor_vel[:, 0]
    dvy = x[:, vidx[1]] - sensor_vel[:, 1]
    r = np.hypot(dx, dy)
    return np.stack([r, np.arctan2(dy, dx), (dx * dvx + dy * dvy) / r], axis=-1)


def polar_jacobian(x: np.ndarray, sensor_pos: np.ndarray, sensor_vel: np.ndarray, pidx, vidx):
    """Jacobian dh/dx of :func:`polar_h`, (n, 3, dx)."""
    n, dim_x = x.shape
    dx = x[:, pidx[0]] - sensor_pos[:, 0]
    dy = x[:, pidx[1]] - sensor_pos[:, 1]
    dvx = x[:, vidx[0]] - sensor_vel[:, 0]
    dvy = x[:, vidx[1]] - sensor_vel[:, 1]
    r2 = dx * dx + dy * dy
    r = np.sqrt(r2)
    rdot = (dx * dvx + dy * dvy) / r
    H = np.zeros((n, 3, dim_x))
    H[:, 0, pidx[0]] = dx / r  # dr/dpx
    H[:, 0, pidx[1]] = dy / r  # dr/dpy
    H[:, 1, pidx[0]] = -dy / r2  # daz/dpx
    H[:, 1, pidx[1]] = dx / r2  # daz/dpy
    H[:, 2, pidx[0]] = (dvx - rdot * dx / r) / r  # drdot/dpx
    H[:, 2, pidx[1]] = (dvy - rdot * dy / r) / r  # drdot/dpy
    H[:, 2, vidx[0]] = dx / r  # drdot/dvx
    H[:, 2, vidx[1]] = dy / r  # drdot/dvy
    return H


def unbiased_conversion(r, az, sigma_r, sigma_az, sensor_pos):
    """Unbiased converted position and covariance (Longbin et al. 1998).

    r, az, sigma_r, sigma_az : (n,);  sensor_pos : (n, 2).
    Returns z (n, 2) metres and R (n, 2, 2) m^2.
    """
    r, az = np.asarray(r, float), np.asarray(az, float)
    s2a, s2r = np.square(sigma_az), np.square(sigma_r)
    lam = np.exp(-0.5 * s2a)  # E[cos(n_az)] for Gaussian n_az
    lam4 = lam**4  # E[cos(2 n_az)]
    u = np.stack([np.cos(az), np.sin(az)], axis=-1)
    z = np.asarray(sensor_pos, float) + (r / lam)[:, None] * u
    # The published form cancels terms of size r^2 to leave ~ r^2 sigma_az^2. Rewritten
    # with cos 2az = 2 cos^2 az - 1 it is exactly
    #   R = (alpha r^2 + lambda^4 sigma_r^2) u u' + (r^2 + sigma_r^2)(1 - lambda^4)/2 I,
    # alpha = lambda^-2 - 2 + lambda^4 = expm1(s2a) + expm1(-2 s2a)  (no cancellation).
    alpha = np.expm1(s2a) + np.expm1(-2.0 * s2a)
    iso = 0.5 * (r * r + s2r) * -np.expm1(-2.0 * s2a)
    R = (alpha * r * r + lam4 * s2r)[:, None, None] * (u[:, :, None] * u[:, None, :])
    R[:, 0, 0] += iso
    R[:, 1, 1] += iso
    return z, R


# ---------------------------------------------------------------------------------------
# stacked per-pair measurement space


@dataclass(frozen=True)
class MeasurementArrays:
    """Measurements of one step stacked into arrays (M of them)."""

    z: np.ndarray  # (M, 3) r, az, rdot (rdot 0 where absent)
    R: np.ndarray  # (M, 3, 3) polar covariance (rdot row/col identity where absent)
    has_rr: np.ndarray  # (M,) bool
    sensor_pos: np.ndarray  # (M, 2)
    sensor_vel: np.ndarray  # (M, 2)
    time_s: np.ndarray  # (M,)

    @staticmethod
    def from_measurements(meas: list[Measurement]) -> MeasurementArrays:
        M = len(meas)
        has = np.array([m.range_rate_mps is not None for m in meas], dtype=bool).reshape(M)
        z = np.array(
            [(m.range_m, m.azimuth_rad, m.range_rate_mps or 0.0) for m in meas], dtype=float
        ).reshape(M, 3)
        sig = np.array(
            [(m.sigma_range_m, m.sigma_azimuth_rad, m.sigma_range_rate_mps or 1.0) for m in meas],
            dtype=float,
        ).reshape(M, 3)
        R = np.zeros((M, 3, 3))
        R[:, [0, 1, 2], [0, 1, 2]] = sig**2  # rdot entry 1 where absent
        for k, m in enumerate(meas):
            if m.covariance is not None:
                d = 3 if has[k] else 2
                R[k, :d, :d] = m.covariance
        sp = np.array([m.sensor_position_m for m in meas], dtype=float).reshape(M, 2)
        sv = np.array([m.sensor_velocity_mps for m in meas], dtype=float).reshape(M, 2)
        t = np.array([m.time_s for m in meas], dtype=float)
        return MeasurementArrays(z, R, has, sp, sv, t)

    @functools.cached_property
    def _converted(self) -> tuple[np.ndarray, np.ndarray]:
        return unbiased_conversion(
            self.z[:, 0],
            self.z[:, 1],
            np.sqrt(self.R[:, 0, 0]),
            np.sqrt(self.R[:, 1, 1]),
            self.sensor_pos,
        )

    def cartesian(self) -> tuple[np.ndarray, np.ndarray]:
        """Unbiased converted positions (M, 2) and their covariances (M, 2, 2); computed
        once per stack (the check, the gate and the converted-measurement update use it)."""
        return self._converted

    def take(self, j) -> MeasurementArrays:
        """The measurements at indices j, stacked the same way (the conversion, elementwise,
        is sliced rather than recomputed)."""
        sub = MeasurementArrays(*(getattr(self, f.name)[j] for f in fields(self)))
        if "_converted" in self.__dict__:
            zc, Rc = self._converted
            sub.__dict__["_converted"] = (zc[j], Rc[j])
        return sub

    def check(self, meas: list[Measurement]) -> None:
        """Re-check stacked measurements (a frozen dataclass can still be forced)."""
        ok = np.isfinite(self.z).all(1) & np.isfinite(self.R).all((1, 2))
        ok &= np.isfinite(self.sensor_pos).all(1) & np.isfinite(self.sensor_vel).all(1)
        ok &= self.z[:, 0] > 0
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            raise ValueError(f"measurement {bad} has a non-finite or invalid value: {meas[bad]!r}")
        R = self.R
        sym = np.abs(R - np.swapaxes(R, 1, 2)).max((1, 2)) <= 1e-9 * np.abs(R).max((1, 2))
        pd = np.linalg.eigvalsh(0.5 * (R + np.swapaxes(R, 1, 2)))[:, 0] > 0
        if not (sym & pd).all():
            bad = int(np.flatnonzero(~(sym & pd))[0])
            raise ValueError(
                f"measurement {bad} covariance must be symmetric positive definite, got "
                f"{meas[bad].R!r}"
            )
        # the gate and the initiator use the unbiased converted position: a finite polar
        # measurement can still convert to inf/nan (sigma_az >~ 38 rad underflows
        # exp(-sigma_az^2 / 2); a range near the float limit overflows)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            zc, Rc = self.cartesian()
        okc = np.isfinite(zc).all(1) & np.isfinite(Rc).all((1, 2))
        if not okc.all():
            bad = int(np.flatnonzero(~okc)[0])
            raise ValueError(
                f"measurement {bad} converts to a non-finite Cartesian position {zc[bad]!r} "
                f"(range_m={meas[bad].range_m!r}, sigma_azimuth_rad="
                f"{meas[bad].sigma_azimuth_rad!r}): {meas[bad]!r}"
            )


def mahalanobis_sq(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """d^2 = y' S^-1 y for stacked y (n, m), S (n, m, m)."""
    return np.einsum("ni,ni->n", y, np.linalg.solve(S, y[..., None])[..., 0])


# ---------------------------------------------------------------------------------------
# the two measurement models


def _ekf_residual(a, b):
    y = np.subtract(a, b)
    y[1] = wrap_angle(y[1])
    return y


def _position_selector(n: int, m: int, dim_x: int, pidx) -> np.ndarray:
    """H (n, m, dim_x) with rows 0, 1 selecting the position (x, y); other rows zero."""
    H = np.zeros((n, m, dim_x))
    H[:, 0, pidx[0]] = 1.0
    H[:, 1, pidx[1]] = 1.0
    return H


@dataclass(frozen=True)
class PolarEKF(MeasurementModel):
    """Extended Kalman filter in polar measurement coordinates (r, az[, rdot]).

    z = h(x) + v, h(x) = (r, az, rdot) (:func:`polar_h`), H = dh/dx (:func:`polar_jacobian`),
    azimuth residual wrapped to (-pi, pi]; filterpy ``ExtendedKalmanFilter`` (Joseph form).
    range_rate : "update" (default; rdot in the gate and the update), "gate", or "ignore".
    """

    range_rate: RangeRateUse = "update"

    def __post_init__(self) -> None:
        _check_rr(self.range_rate, ("update", "gate", "ignore"))

    def linearise(self, x, ma, j, pidx, vidx, m):
        """EKF: y = z - h(x) with the azimuth wrapped, H = dh/dx, R the polar covariance."""
        sp, sv = ma.sensor_pos[j], ma.sensor_vel[j]
        hx = polar_h(x, sp, sv, pidx, vidx)[:, :m]
        H = polar_jacobian(x, sp, sv, pidx, vidx)[:, :m]
        y = ma.z[j, :m] - hx
        y[:, 1] = wrap_angle(y[:, 1])
        return y, H, ma.R[j, :m, :m]

    def update_one(self, x, P, F, Q, meas, pidx, vidx):
        """filterpy ExtendedKalmanFilter predict and update (Joseph form)."""
        sp = np.asarray(meas.sensor_position_m, float)[None]
        sv = np.asarray(meas.sensor_velocity_mps, float)[None]
        m = 3 if (meas.has_range_rate and self.range_rate == "update") else 2
        ekf = ExtendedKalmanFilter(dim_x=x.shape[0], dim_z=m)
        ekf.x, ekf.P, ekf.F, ekf.Q = x.copy(), P.copy(), F, Q
        ekf.predict()

        def HJ(xx):
            return polar_jacobian(xx[None], sp, sv, pidx, vidx)[0, :m]

        def Hx(xx):
            return polar_h(xx[None], sp, sv, pidx, vidx)[0, :m]

        ekf.update(meas.z[:m], HJ, Hx, R=meas.R[:m, :m], residual=_ekf_residual)
        return KalmanUpdate(ekf.x, ekf.P, ekf.y, ekf.S)

    def update_batch(self, xp, Pp, ma, j, pidx, vidx):
        k, dim_x = xp.shape
        sp, sv = ma.sensor_pos[j], ma.sensor_vel[j]
        hx = polar_h(xp, sp, sv, pidx, vidx)
        Hs = polar_jacobian(xp, sp, sv, pidx, vidx)
        use_rr = ma.has_rr[j] & (self.range_rate == "update")
        filters = {m: ExtendedKalmanFilter(dim_x=dim_x, dim_z=m) for m in (2, 3)}
        out = []
        for q in range(k):
            m = 3 if use_rr[q] else 2
            ekf = filters[m]
            ekf.x, ekf.P = xp[q].copy(), Pp[q].copy()
            H, h = Hs[q, :m], hx[q, :m]
            ekf.update(
                ma.z[j[q], :m],
                lambda _x, H=H: H,
                lambda _x, h=h: h,
                R=ma.R[j[q], :m, :m],
                residual=_ekf_residual,
            )
            out.append(KalmanUpdate(ekf.x, ekf.P, ekf.y, ekf.S))
        return out


@dataclass(frozen=True)
class ConvertedKF(MeasurementModel):
    """Linear Kalman filter on unbiased converted Cartesian positions; rdot gates only.

    z_c = H x + v with H selecting the position and R the unbiased conversion covariance
    (:func:`unbiased_conversion`); filterpy ``KalmanFilter``. Needs uncorrelated range and
    azimuth errors. range_rate : "gate" (default; rdot in the chi^2 gate) or "ignore".
    """

    range_rate: Literal["gate", "ignore"] = "gate"

    def __post_init__(self) -> None:
        _check_rr(self.range_rate, ("gate", "ignore"))

    def check_measurement(self, meas, k):
        if meas.covariance is not None and meas.covariance[0, 1] != 0.0:
            raise ValueError(
                f"measurement {k}: ConvertedKF needs uncorrelated range and azimuth errors, "
                f"got covariance[0, 1] = {meas.covariance[0, 1]!r}"
            )

    def linearise(self, x, ma, j, pidx, vidx, m):
        """y = (z_c - p, rdot - h_rdot); the rdot row linearised, with its cross-covariance."""
        zc, Rc = ma.take(j).cartesian()
        n, dim_x = x.shape
        H = _position_selector(n, m, dim_x, pidx)
        y = np.empty((n, m))
        y[:, 0] = zc[:, 0] - x[:, pidx[0]]
        y[:, 1] = zc[:, 1] - x[:, pidx[1]]
        R = np.zeros((n, m, m))
        R[:, :2, :2] = Rc
        if m == 3:
            sp, sv = ma.sensor_pos[j], ma.sensor_vel[j]
            hx = polar_h(x, sp, sv, pidx, vidx)
            H[:, 2] = polar_jacobian(x, sp, sv, pidx, vidx)[:, 2]
            y[:, 2] = ma.z[j, 2] - hx[:, 2]
            # cross-covariance of conversion error and rdot noise, linearised:
            # d(z_c)/d(r, az) = [[cos, -r sin], [sin, r cos]] times Cov((r, az), rdot)
            r, az = ma.z[j, 0], ma.z[j, 1]
            Jc = np.stack(
                [
                    np.stack([np.cos(az), -r * np.sin(az)], -1),
                    np.stack([np.sin(az), r * np.cos(az)], -1),
                ],
                axis=-2,
            )
            cross = np.einsum("nab,nb->na", Jc, ma.R[j, :2, 2])
            R[:, :2, 2] = cross
            R[:, 2, :2] = cross
            R[:, 2, 2] = ma.R[j, 2, 2]
        return y, H, R

    def update_one(self, x, P, F, Q, meas, pidx, vidx):
        """filterpy KalmanFilter predict and update on the converted position."""
        self.check_measurement(meas, 0)
        out = self._update(
            x[None],
            P[None],
            MeasurementArrays.from_measurements([meas]),
            np.array([0]),
            pidx,
            predict=(F, Q),
        )
        return out[0]

    def update_batch(self, xp, Pp, ma, j, pidx, vidx):
        return self._update(xp, Pp, ma, j, pidx)

    def _update(self, xs, Ps, ma, j, pidx, *, predict=None) -> list[KalmanUpdate]:
        k, dim_x = xs.shape
        zc, Rc = ma.take(j).cartesian()
        H = _position_selector(1, 2, dim_x, pidx)[0]
        kf = KalmanFilter(dim_x=dim_x, dim_z=2)
        out = []
        for q in range(k):
            kf.x, kf.P = xs[q].copy(), Ps[q].copy()
            if predict is not None:
                kf.predict(F=predict[0], Q=predict[1])
            kf.update(zc[q], R=Rc[q], H=H)
            out.append(KalmanUpdate(kf.x, kf.P, kf.y, kf.S))
        return out
