"""The filterpy-backed filters against hand-written Kalman filters (algebra: 1e-12)."""

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise, Q_discrete_white_noise

import tracking
from tracking.filters import MeasurementArrays, polar_h, polar_jacobian, wrap_angle


def assert_cov_close(A, B, tol=1e-12):
    """|A_ij - B_ij| <= tol sqrt(B_ii B_jj): relative to the scale of each entry."""
    d = np.sqrt(np.abs(np.diag(B)))
    np.testing.assert_array_less(np.abs(A - B), tol * np.outer(d, d) + 1e-300)


def _meas(r, az, t, *, rr=None, sensor=(0.0, 0.0), svel=(0.0, 0.0)):
    return tracking.Measurement(
        range_m=r,
        azimuth_rad=az,
        time_s=t,
        sigma_range_m=15.0,
        sigma_azimuth_rad=4e-3,
        range_rate_mps=rr,
        sigma_range_rate_mps=None if rr is None else 0.7,
        sensor_position_m=sensor,
        sensor_velocity_mps=svel,
    )


def test_cv_and_nca_process_noise_match_bar_shalom_closed_forms():
    dt, q = 0.37, 2.5**2
    Q = tracking.ConstantVelocity(accel_std_mps2=2.5).Q(dt)
    blk = q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])  # BLK (6.3.3-5)
    np.testing.assert_allclose(Q, np.kron(np.eye(2), blk), rtol=1e-14)
    Qa = tracking.NearlyConstantAcceleration(accel_increment_std_mps2=1.5).Q(dt)
    g = np.array([dt**2 / 2, dt, 1.0])  # Wiener accel.
    np.testing.assert_allclose(Qa, np.kron(np.eye(2), 1.5**2 * np.outer(g, g)), rtol=1e-14)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="dt must be"):
            tracking.ConstantVelocity().F(bad)


def test_continuous_white_noise_cv_matches_closed_form_and_filterpy():
    dt, q = 0.37, 2.5
    Q = tracking.ContinuousConstantVelocity(q_density_m2ps3=q).Q(dt)
    blk = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])  # BLK (6.2.2-12)
    np.testing.assert_allclose(Q, np.kron(np.eye(2), blk), rtol=1e-14)
    m = tracking.ContinuousConstantVelocity(q_density_m2ps3=q)
    dts = np.array([0.01, 0.4, 1.0, 3.3, 17.0])
    Qb, Fb = m.Q_batch(dts), m.F_batch(dts)
    for k, d in enumerate(dts):
        ref = Q_continuous_white_noise(dim=2, dt=d, spectral_density=q, block_size=2)
        np.testing.assert_allclose(Qb[k], ref, rtol=1e-14)
        np.testing.assert_array_equal(Fb[k], tracking.ConstantVelocity().F(d))
    with pytest.raises(ValueError, match="q_density_m2ps3"):
        tracking.ContinuousConstantVelocity(q_density_m2ps3=-1.0)


def _two_step_cov(motion, P, a, b):
    """P predicted over a, then over b, and over a + b in one interval."""
    Pa = motion.F(a) @ P @ motion.F(a).T + motion.Q(a)
    return motion.F(b) @ Pa @ motion.F(b).T + motion.Q(b), motion.F(a + b) @ P @ motion.F(
        a + b
    ).T + motion.Q(a + b)


def test_continuous_model_is_time_consistent_and_the_discrete_one_is_not():
    P = np.diag([100.0, 4.0, 100.0, 4.0])
    two, one = _two_step_cov(tracking.ContinuousConstantVelocity(1.3), P, 0.7, 1.9)
    np.testing.assert_allclose(two, one, rtol=1e-13)
    two, one = _two_step_cov(tracking.ConstantVelocity(np.sqrt(1.3)), P, 0.7, 1.9)
    assert np.abs(two - one).max() > 0.1  # piecewise-constant noise: not time-consistent


def test_converted_filter_matches_hand_written_kalman_filter():
    rng = np.random.default_rng(3)
    motion = tracking.ConstantVelocity(accel_std_mps2=3.0)
    model = tracking.ConvertedKF()
    x = np.array([12e3, -150.0, 4e3, 60.0])
    A = rng.standard_normal((4, 4))
    P = A @ A.T + np.diag([400.0, 100.0, 400.0, 100.0])
    for dt in (0.5, 1.7, 0.05):  # irregular intervals
        m = _meas(12.5e3 + rng.normal() * 20, 0.32 + rng.normal() * 1e-3, 0.0)
        F, Q = motion.F(dt), motion.Q(dt)
        u = model.update_one(x, P, F, Q, m, (0, 2), (1, 3))
        xf, Pf, yf, Sf = u.x, u.P, u.y, u.S
        # hand-written: predict, unbiased conversion, update in the simple form
        xp = F @ x
        Pp = F @ P @ F.T + Q
        sa, sr = m.sigma_azimuth_rad, m.sigma_range_m
        lam = np.exp(-(sa**2) / 2)
        c, s = np.cos(m.azimuth_rad), np.sin(m.azimuth_rad)
        z = m.range_m / lam * np.array([c, s])
        a, b = (lam**-2 - 2) * m.range_m**2, 0.5 * (m.range_m**2 + sr**2)
        l4, c2, s2 = lam**4, np.cos(2 * m.azimuth_rad), np.sin(2 * m.azimuth_rad)
        # Duan et al. (2004) as published; its r^2-sized terms cancel to ~1e-11 relative
        R_pub = np.array(
            [
                [a * c * c + b * (1 + l4 * c2), a * c * s + b * l4 * s2],
                [a * c * s + b * l4 * s2, a * s * s + b * (1 - l4 * c2)],
            ]
        )
        # the same written without cancellation (alpha = lam^-2 - 2 + lam^4)
        al = np.expm1(sa**2) + np.expm1(-2 * sa**2)
        u = np.array([c, s])
        R = (al * m.range_m**2 + l4 * sr**2) * np.outer(u, u) + b * -np.expm1(-2 * sa**2) * np.eye(
            2
        )
        assert_cov_close(R, R_pub, tol=1e-9)
        H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
        y = z - H @ xp
        S = H @ Pp @ H.T + R
        K = Pp @ H.T @ np.linalg.inv(S)
        xh = xp + K @ y
        IKH = np.eye(4) - K @ H
        Ph = IKH @ Pp @ IKH.T + K @ R @ K.T  # Joseph form
        np.testing.assert_allclose(xf, xh, rtol=1e-12, atol=1e-12 * np.abs(xh).max())
        assert_cov_close(Pf, Ph)
        assert_cov_close(Sf, S)
        # the simple form (I - KH) P agrees to rounding amplified by the conditioning of S
        assert_cov_close(Pf, (np.eye(4) - K @ H) @ Pp, tol=1e-9)
        np.testing.assert_allclose(yf, y, rtol=1e-12)
        x, P = xf, 0.5 * (Pf + Pf.T)


def test_polar_ekf_matches_hand_written_ekf_with_moving_sensor_and_range_rate():
    motion = tracking.ConstantVelocity(accel_std_mps2=1.0)
    model = tracking.PolarEKF()
    # predicted line of sight 5e-4 rad below +pi (target almost due -x of the sensor)
    x = np.array([-9e3, 80.0, -1979.0, -20.0])
    P = np.diag([300.0, 40.0, 300.0, 40.0]) ** 2 / 100
    sensor, svel = np.array([1e3, -2e3]), np.array([150.0, 10.0])
    dt = 0.8
    F, Q = motion.F(dt), motion.Q(dt)
    xp, Pp = F @ x, F @ P @ F.T + Q
    d = xp[[0, 2]] - sensor
    r = np.hypot(*d)
    # the measurement lies 2e-3 rad further on, across the +-pi cut, and is reported wrapped
    # (near -pi): the residual must be wrapped back to +2e-3, not read as -2 pi + 2e-3
    az_m = float(wrap_angle(np.arctan2(d[1], d[0]) + 2e-3))
    assert az_m < -3.0
    m = _meas(r + 10, az_m, 0.0, rr=5.0, sensor=sensor, svel=svel)
    u = model.update_one(x, P, F, Q, m, (0, 2), (1, 3))
    xf, Pf, Sf = u.x, u.P, u.S
    dv = xp[[1, 3]] - svel
    h = np.array([r, np.arctan2(d[1], d[0]), d @ dv / r])
    H = np.array(
        [
            [d[0] / r, 0, d[1] / r, 0],
            [-d[1] / r**2, 0, d[0] / r**2, 0],
            [
                dv[0] / r - d[0] * (d @ dv) / r**3,
                d[0] / r,
                dv[1] / r - d[1] * (d @ dv) / r**3,
                d[1] / r,
            ],
        ]
    )
    y = m.z - h
    y[1] = (y[1] + np.pi) % (2 * np.pi) - np.pi
    S = H @ Pp @ H.T + m.R
    K = Pp @ H.T @ np.linalg.inv(S)
    IKH = np.eye(4) - K @ H
    Ph = IKH @ Pp @ IKH.T + K @ m.R @ K.T  # Joseph form
    np.testing.assert_allclose(xf, xp + K @ y, rtol=1e-12)
    assert_cov_close(Pf, Ph)
    assert_cov_close(Sf, S)


def test_polar_jacobian_matches_central_differences():
    rng = np.random.default_rng(11)
    x = rng.normal(size=(5, 4)) * [3e3, 100, 3e3, 100]
    sp, sv = rng.normal(size=(5, 2)) * 500, rng.normal(size=(5, 2)) * 50
    H = polar_jacobian(x, sp, sv, (0, 2), (1, 3))
    for k in range(4):
        e = np.zeros(4)
        e[k] = 1e-5 * max(1.0, np.abs(x[:, k]).max())
        fd = polar_h(x + e, sp, sv, (0, 2), (1, 3)) - polar_h(x - e, sp, sv, (0, 2), (1, 3))
        fd[:, 1] = wrap_angle(fd[:, 1])
        np.testing.assert_allclose(H[:, :, k], fd / (2 * e[k]), rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize("model", [tracking.PolarEKF(), tracking.ConvertedKF()])
def test_batched_gating_innovation_equals_filterpy_update_innovation(model):
    motion = tracking.ConstantVelocity()
    x = np.array([7e3, -100.0, -3e3, 50.0])
    P = np.diag([900.0, 400.0, 900.0, 400.0])
    m = _meas(7.7e3, -0.41, 0.0, rr=-80.0)
    F, Q = motion.F(1.0), motion.Q(1.0)
    u1 = model.update_one(x, P, F, Q, m, (0, 2), (1, 3))
    y1, S1 = u1.y, u1.S
    ma = MeasurementArrays.from_measurements([m])
    xp, Pp = (F @ x)[None], (F @ P @ F.T + Q)[None]
    y2, S2 = model.innovations(
        xp, Pp, ma, np.array([0]), (0, 2), (1, 3), with_rr=isinstance(model, tracking.PolarEKF)
    )
    k = len(y1)
    np.testing.assert_allclose(y2[0, :k], y1, rtol=1e-12)
    assert_cov_close(S2[0, :k, :k], S1)


@pytest.mark.parametrize(
    "motion, dim",
    [
        (tracking.ConstantVelocity(accel_std_mps2=1.7), 2),
        (tracking.NearlyConstantAcceleration(accel_increment_std_mps2=0.6), 3),
    ],
)
def test_batched_models_equal_direct_filterpy_calls(motion, dim):
    dts = np.array([0.01, 0.4, 1.0, 3.3, 17.0])
    var = (motion.accel_std_mps2 if dim == 2 else motion.accel_increment_std_mps2) ** 2
    Qb, Fb = motion.Q_batch(dts), motion.F_batch(dts)
    for k, dt in enumerate(dts):
        np.testing.assert_allclose(
            Qb[k], Q_discrete_white_noise(dim=dim, dt=dt, var=var, block_size=2), rtol=1e-14
        )
        np.testing.assert_allclose(Qb[k], motion.Q(dt), rtol=1e-14)
        np.testing.assert_array_equal(Fb[k], motion.F(dt))
    with pytest.raises(ValueError, match="dt must be"):
        motion.Q_batch(np.array([1.0, 0.0]))


@pytest.mark.parametrize(
    "model", [tracking.PolarEKF(), tracking.PolarEKF(range_rate="gate"), tracking.ConvertedKF()]
)
def test_tracker_batch_update_equals_single_track_filterpy_path(model):
    rng = np.random.default_rng(9)
    motion = tracking.ConstantVelocity(accel_std_mps2=2.0)
    k = 6
    xs = rng.normal(size=(k, 4)) * [8e3, 100, 8e3, 100] + [20e3, 0, 0, 0]
    Ps = np.array([np.diag(rng.uniform(50, 500, 4)) for _ in range(k)])
    dts = rng.uniform(0.2, 3.0, k)
    meas = [
        _meas(
            float(np.hypot(x[0], x[2])) + 30,
            float(np.arctan2(x[2], x[0])) + 1e-3,
            0.0,
            rr=None if q % 2 else 12.0,
            sensor=(100.0, -50.0),
            svel=(30.0, 5.0),
        )
        for q, x in enumerate(xs)
    ]
    F, Q = motion.F_batch(dts), motion.Q_batch(dts)
    xp = np.einsum("nij,nj->ni", F, xs)
    Pp = F @ Ps @ np.swapaxes(F, 1, 2) + Q
    ma = MeasurementArrays.from_measurements(meas)
    got = model.update_batch(xp, Pp, ma, np.arange(k), (0, 2), (1, 3))
    for q in range(k):
        ref = model.update_one(xs[q], Ps[q], F[q], Q[q], meas[q], (0, 2), (1, 3))
        np.testing.assert_allclose(got[q].x, ref.x, rtol=1e-12)
        assert_cov_close(got[q].P, ref.P)
        np.testing.assert_allclose(got[q].y, ref.y, rtol=1e-9, atol=1e-9)
        assert_cov_close(got[q].S, ref.S)


def test_tracker_updates_at_the_measurement_time_and_predicts_to_the_step_time():
    motion = tracking.ConstantVelocity(accel_std_mps2=2.0)
    model = tracking.PolarEKF()
    tr = tracking.Tracker(
        motion=motion,
        measurement_model=model,
        management=tracking.TrackManagement(confirm_m=1, confirm_n=1),
    )
    (t1,) = tr.step([_meas(10e3, 0.3, 1.0, rr=-50.0)], 1.0)
    m2 = _meas(10e3 - 40, 0.3005, 1.7, rr=-49.0)  # dwell at 1.7 inside (1, 2.5]
    (t2,) = tr.step([m2], 2.5)
    u = model.update_one(t1.x, t1.P, motion.F(0.7), motion.Q(0.7), m2, (0, 2), (1, 3))
    x, P = u.x, u.P
    F, Q = motion.F(0.8), motion.Q(0.8)  # then coast 1.7 -> 2.5
    assert t2.last_update_s == 1.7 and t2.time_s == 2.5
    np.testing.assert_allclose(t2.x, F @ x, rtol=1e-12)
    assert_cov_close(t2.P, F @ P @ F.T + Q)
