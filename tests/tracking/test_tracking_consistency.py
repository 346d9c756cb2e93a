"""Single-target Monte Carlo filter consistency (NEES and NIS), through the whole Tracker.

Truth follows the filter's own model (discrete white-noise acceleration, Q from filterpy)
at irregular intervals dt ~ U(0.3, 2.0) s; measurements carry the stated polar noise.
For each time step the mean over N runs of NEES (dim 4, or 6 for NCA) and NIS (dim m) must
lie in the two-sided 95 % chi^2 band  [chi2.ppf(.025, N n)/N, chi2.ppf(.975, N n)/N]
(Bar-Shalom et al. 2001, Sec. 5.4.2). A consistent filter leaves each step outside the
band with probability 0.05, so over K steps the count outside is Binomial(K, 0.05); we
accept up to its 0.999 quantile. The first steps (BURN_IN) are skipped: the initial
cross-range velocity prior (std 300 m/s) is deliberately loose, not drawn from the truth.
"""

import numpy as np
import pytest
from scipy.stats import binom

import tracking

N_RUNS, K_STEPS, BURN_IN = 40, 60, 15
SIG_R, SIG_AZ, SIG_RR, ACC = 10.0, 1e-3, 0.5, 2.0


def _simulate(model, rng, *, moving_sensor, motion=None):
    motion = motion or tracking.ConstantVelocity(accel_std_mps2=ACC)
    dx = motion.dim_x
    pi, vi = list(motion.position_index), list(motion.velocity_index)
    tr = tracking.Tracker(
        motion=motion,
        measurement_model=model,
        associator=tracking.GNNAssociator(gate_probability=1 - 1e-9),
        management=tracking.TrackManagement(confirm_m=1, confirm_n=1),
    )
    x = motion.from_position_velocity([15e3, 8e3], [-150.0, 50.0])
    t = 0.0
    nees, nis = [], []
    for k in range(BURN_IN + K_STEPS):
        dt = rng.uniform(0.3, 2.0)
        t += dt
        x = motion.F(dt) @ x + rng.multivariate_normal(np.zeros(dx), motion.Q(dt))
        s = np.array([200.0 * t, 0.0]) if moving_sensor else np.zeros(2)
        sv = np.array([200.0, 0.0]) if moving_sensor else np.zeros(2)
        d, dv = x[pi] - s, x[vi] - sv
        r = np.hypot(*d)
        m = tracking.Measurement(
            range_m=r + SIG_R * rng.standard_normal(),
            azimuth_rad=np.arctan2(d[1], d[0]) + SIG_AZ * rng.standard_normal(),
            range_rate_mps=d @ dv / r + SIG_RR * rng.standard_normal(),
            time_s=t,
            sigma_range_m=SIG_R,
            sigma_azimuth_rad=SIG_AZ,
            sigma_range_rate_mps=SIG_RR,
            sensor_position_m=s,
            sensor_velocity_mps=sv,
        )
        (trk,) = tr.step([m], t)
        assert trk.track_id == 1 and trk.updated == (k > 0)  # step 0 starts the track
        nees.append(float(tracking.nees(x, trk.x, trk.P)))
        nis.append(trk.nis if k else np.nan)
    return np.array(nees[BURN_IN:]), np.array(nis[BURN_IN:])


NCA = tracking.NearlyConstantAcceleration(accel_increment_std_mps2=0.5, accel_std_mps2=5.0)
CWNA = tracking.ContinuousConstantVelocity(q_density_m2ps3=ACC**2)


@pytest.mark.slow
@pytest.mark.parametrize(
    "model, nis_dim, moving, motion",
    [
        (tracking.PolarEKF(), 3, True, None),
        (tracking.PolarEKF(range_rate="gate"), 2, False, None),
        (tracking.ConvertedKF(), 2, False, None),
        (tracking.PolarEKF(), 3, True, NCA),
        (tracking.PolarEKF(range_rate="ignore"), 2, False, CWNA),
    ],
    ids=[
        "ekf-rdot-moving-sensor",
        "ekf-rdot-gate-only",
        "converted",
        "nca-ekf-rdot",
        "cwna-ekf-no-rdot",
    ],
)
def test_monte_carlo_nees_and_nis_lie_in_chi_square_bands(model, nis_dim, moving, motion):
    rng = np.random.default_rng(20261213)
    runs = [_simulate(model, rng, moving_sensor=moving, motion=motion) for _ in range(N_RUNS)]
    dx = (motion or tracking.ConstantVelocity()).dim_x
    nees = np.array([r[0] for r in runs]).mean(0)  # (K,) run averages per step
    nis = np.array([r[1] for r in runs]).mean(0)
    allowed = binom.ppf(0.999, K_STEPS, 0.05)
    for avg, dim in ((nees, dx), (nis, nis_dim)):
        lo, hi = tracking.chi2_band(dim, N_RUNS)
        outside = int(np.sum((avg < lo) | (avg > hi)))
        assert outside <= allowed, (dim, outside, allowed, avg.mean())
        # and the grand mean is not biased beyond its own 99.9 % band
        glo, ghi = tracking.chi2_band(dim, N_RUNS * K_STEPS, probability=0.999)
        # (steps are correlated within a run, so this band is only a sanity bound: widen x3)
        assert dim - 3 * (dim - glo) < avg.mean() < dim + 3 * (ghi - dim), avg.mean()
