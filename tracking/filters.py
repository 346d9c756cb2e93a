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

from dataclasses import dataclass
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
class PolarEKF:
    """Extended Kalman filter in polar measurement coordinates (r, az[, rdot])."""

    range_rate: RangeRateUse = "update"

    def __post_init__(self) -> None:
        _check_rr(self.range_rate, ("update", "gate", "ignore"))


@dataclass(frozen=True)
class ConvertedKF:
    """Linear Kalman filter on unbiased converted Cartesian positions; rdot gates only."""

    range_rate: Literal["gate", "ignore"] = "gate"

    def __post_init__(self) -> None:
        _check_rr(self.range_rate, ("gate", "ignore"))


MeasurementModel = PolarEKF | ConvertedKF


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
    H[:, 0, pidx[0]] = dx / r                    # dr/dpx
    H[:, 0, pidx[1]] = dy / r                    # dr/dpy
    H[:, 1, pidx[0]] = -dy / r2                  # daz/dpx
    H[:, 1, pidx[1]] = dx / r2                   # daz/dpy
    H[:, 2, pidx[0]] = (dvx - rdot * dx / r) / r  # drdot/dpx
    H[:, 2, pidx[1]] = (dvy - rdot * dy / r) / r  # drdot/dpy
    H[:, 2, vidx[0]] = dx / r                    # drdot/dvx
    H[:, 2, vidx[1]] = dy / r                    # drdot/dvy
    return H


def unbiased_conversion(r, az, sigma_r, sigma_az, sensor_pos):
    """Unbiased converted position and covariance (Longbin et al. 1998).

    r, az, sigma_r, sigma_az : (n,);  sensor_pos : (n, 2).
    Returns z (n, 2) metres and R (n, 2, 2) m^2.
    """
    r, az = np.asarray(r, float), np.asarray(az, float)
    s2a, s2r = np.square(sigma_az), np.square(sigma_r)
    lam = np.exp(-0.5 * s2a)                       # E[cos(n_az)] for Gaussian n_az
    lam4 = lam**4                                  # E[cos(2 n_az)]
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

    z: np.ndarray           # (M, 3) r, az, rdot (rdot 0 where absent)
    R: np.ndarray           # (M, 3, 3) polar covariance (rdot row/col identity where absent)
    has_rr: np.ndarray      # (M,) bool
    sensor_pos: np.ndarray  # (M, 2)
    sensor_vel: np.ndarray  # (M, 2)
    time_s: np.ndarray      # (M,)

    @staticmethod
    def from_measurements(meas: list[Measurement]) -> MeasurementArrays:
        M = len(meas)
        has = np.array([m.range_rate_mps is not None for m in meas], dtype=bool).reshape(M)
        z = np.array([(m.range_m, m.azimuth_rad, m.range_rate_mps or 0.0) for m in meas],
                     dtype=float).reshape(M, 3)
        sig = np.array([(m.sigma_range_m, m.sigma_azimuth_rad, m.sigma_range_rate_mps or 1.0)
                        for m in meas], dtype=float).reshape(M, 3)
        R = np.zeros((M, 3, 3))
        R[:, [0, 1, 2], [0, 1, 2]] = sig**2          # rdot entry 1 where absent
        for k, m in enumerate(meas):
            if m.covariance is not None:
                d = 3 if has[k] else 2
                R[k, :d, :d] = m.covariance
        sp = np.array([m.sensor_position_m for m in meas], dtype=float).reshape(M, 2)
        sv = np.array([m.sensor_velocity_mps for m in meas], dtype=float).reshape(M, 2)
        t = np.array([m.time_s for m in meas], dtype=float)
        return MeasurementArrays(z, R, has, sp, sv, t)

    def cartesian(self) -> tuple[np.ndarray, np.ndarray]:
        """Unbiased converted positions (M, 2) and their covariances (M, 2, 2)."""
        return unbiased_conversion(
            self.z[:, 0], self.z[:, 1], np.sqrt(self.R[:, 0, 0]), np.sqrt(self.R[:, 1, 1]),
            self.sensor_pos,
        )


def uses_rr_in_gate(model: MeasurementModel) -> bool:
    return model.range_rate != "ignore"


def innovations(
    model: MeasurementModel, x: np.ndarray, P: np.ndarray, ma: MeasurementArrays, j: np.ndarray,
    pidx, vidx, *, with_rr: bool,
):
    """Gate-space innovation y (n, m) and covariance S (n, m, m) for pairs (x[k], ma[j[k]]).

    m = 3 when with_rr (every selected measurement must then have range-rate), else 2.
    EKF: y = z - h(x) with the azimuth wrapped. Converted: y = (z_c - p, rdot - h_rdot).
    """
    sp, sv = ma.sensor_pos[j], ma.sensor_vel[j]
    m = 3 if with_rr else 2
    if isinstance(model, PolarEKF):
        hx = polar_h(x, sp, sv, pidx, vidx)[:, :m]
        H = polar_jacobian(x, sp, sv, pidx, vidx)[:, :m]
        y = ma.z[j, :m] - hx
        y[:, 1] = wrap_angle(y[:, 1])
        R = ma.R[j, :m, :m]
    else:
        zc, Rc = unbiased_conversion(
            ma.z[j, 0], ma.z[j, 1], np.sqrt(ma.R[j, 0, 0]), np.sqrt(ma.R[j, 1, 1]), sp
        )
        n, dim_x = x.shape
        H = np.zeros((n, m, dim_x))
        H[:, 0, pidx[0]] = 1.0
        H[:, 1, pidx[1]] = 1.0
        y = np.empty((n, m))
        y[:, 0] = zc[:, 0] - x[:, pidx[0]]
        y[:, 1] = zc[:, 1] - x[:, pidx[1]]
        R = np.zeros((n, m, m))
        R[:, :2, :2] = Rc
        if with_rr:
            hx = polar_h(x, sp, sv, pidx, vidx)
            H[:, 2] = polar_jacobian(x, sp, sv, pidx, vidx)[:, 2]
            y[:, 2] = ma.z[j, 2] - hx[:, 2]
            # cross-covariance of conversion error and rdot noise, linearised:
            # d(z_c)/d(r, az) = [[cos, -r sin], [sin, r cos]] times Cov((r, az), rdot)
            r, az = ma.z[j, 0], ma.z[j, 1]
            Jc = np.stack(
                [np.stack([np.cos(az), -r * np.sin(az)], -1),
                 np.stack([np.sin(az), r * np.cos(az)], -1)], axis=-2
            )
            cross = np.einsum("nab,nb->na", Jc, ma.R[j, :2, 2])
            R[:, :2, 2] = cross
            R[:, 2, :2] = cross
            R[:, 2, 2] = ma.R[j, 2, 2]
    PHt = np.einsum("nij,nkj->nik", P, H)
    S = np.einsum("nij,njk->nik", H, PHt) + R           # S = H P H' + R
    return y, S


def mahalanobis_sq(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    """d^2 = y' S^-1 y for stacked y (n, m), S (n, m, m)."""
    return np.einsum("ni,ni->n", y, np.linalg.solve(S, y[..., None])[..., 0])


# ---------------------------------------------------------------------------------------
# filterpy-backed predict / update of one track


def kf_predict(x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray):
    """x = F x,  P = F P F' + Q  through filterpy's KalmanFilter.predict."""
    kf = KalmanFilter(dim_x=x.shape[0], dim_z=1)
    kf.x = x.copy()
    kf.P = P.copy()
    kf.predict(F=F, Q=Q)
    return kf.x, kf.P


def _ekf_residual(a, b):
    y = np.subtract(a, b)
    y[1] = wrap_angle(y[1])
    return y


def update_one(model: MeasurementModel, x, P, F, Q, meas: Measurement, pidx, vidx):
    """Predict (x = F x, P = F P F' + Q) then update with one measurement; (x, P, y, S).

    EKF path: filterpy ExtendedKalmanFilter.update (Joseph form). Converted path: filterpy
    KalmanFilter.update with H selecting position and R the unbiased conversion covariance.
    """
    sp = np.asarray(meas.sensor_position_m, float)[None]
    sv = np.asarray(meas.sensor_velocity_mps, float)[None]
    if isinstance(model, PolarEKF):
        m = 3 if (meas.has_range_rate and model.range_rate == "update") else 2
        ekf = ExtendedKalmanFilter(dim_x=x.shape[0], dim_z=m)
        ekf.x, ekf.P, ekf.F, ekf.Q = x.copy(), P.copy(), F, Q
        ekf.predict()

        def HJ(xx):
            return polar_jacobian(xx[None], sp, sv, pidx, vidx)[0, :m]

        def Hx(xx):
            return polar_h(xx[None], sp, sv, pidx, vidx)[0, :m]

        ekf.update(meas.z[:m], HJ, Hx, R=meas.R[:m, :m], residual=_ekf_residual)
        return ekf.x, ekf.P, ekf.y, ekf.S
    if meas.covariance is not None and meas.covariance[0, 1] != 0.0:
        raise ValueError(
            "ConvertedKF needs uncorrelated range and azimuth errors, got covariance[0, 1] = "
            f"{meas.covariance[0, 1]!r}"
        )
    zc, Rc = unbiased_conversion(
        np.array([meas.range_m]), np.array([meas.azimuth_rad]),
        np.array([np.sqrt(meas.R[0, 0])]), np.array([np.sqrt(meas.R[1, 1])]), sp,
    )
    H = np.zeros((2, x.shape[0]))
    H[0, pidx[0]] = H[1, pidx[1]] = 1.0
    kf = KalmanFilter(dim_x=x.shape[0], dim_z=2)
    kf.x, kf.P = x.copy(), P.copy()
    kf.predict(F=F, Q=Q)
    kf.update(zc[0], R=Rc[0], H=H)
    return kf.x, kf.P, kf.y, kf.S


def update_batch(
    model: MeasurementModel, xp: np.ndarray, Pp: np.ndarray, ma: MeasurementArrays,
    j: np.ndarray, pidx, vidx,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Update predicted tracks xp (k, dx), Pp (k, dx, dx) with measurements ma[j] (k,).

    The same filterpy update as :func:`update_one` (one reused filter object per
    measurement size), with h(x) and its Jacobian evaluated for all k pairs at once.
    Returns [(x, P, y, S)] per pair.
    """
    k, dim_x = xp.shape
    sp, sv = ma.sensor_pos[j], ma.sensor_vel[j]
    out = []
    if isinstance(model, PolarEKF):
        hx = polar_h(xp, sp, sv, pidx, vidx)
        Hs = polar_jacobian(xp, sp, sv, pidx, vidx)
        use_rr = ma.has_rr[j] & (model.range_rate == "update")
        filters = {m: ExtendedKalmanFilter(dim_x=dim_x, dim_z=m) for m in (2, 3)}
        for q in range(k):
            m = 3 if use_rr[q] else 2
            ekf = filters[m]
            ekf.x, ekf.P = xp[q].copy(), Pp[q].copy()
            H, h = Hs[q, :m], hx[q, :m]
            ekf.update(ma.z[j[q], :m], lambda _x, H=H: H, lambda _x, h=h: h,
                       R=ma.R[j[q], :m, :m], residual=_ekf_residual)
            out.append((ekf.x, ekf.P, ekf.y, ekf.S))
        return out
    zc, Rc = unbiased_conversion(
        ma.z[j, 0], ma.z[j, 1], np.sqrt(ma.R[j, 0, 0]), np.sqrt(ma.R[j, 1, 1]), sp
    )
    H = np.zeros((2, dim_x))
    H[0, pidx[0]] = H[1, pidx[1]] = 1.0
    kf = KalmanFilter(dim_x=dim_x, dim_z=2)
    for q in range(k):
        kf.x, kf.P = xp[q].copy(), Pp[q].copy()
        kf.update(zc[q], R=Rc[q], H=H)
        out.append((kf.x, kf.P, kf.y, kf.S))
    return out
