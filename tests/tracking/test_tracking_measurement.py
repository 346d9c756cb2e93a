"""Measurements: SINR-driven accuracies, validation, the unbiased converted measurement."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import tracking

SPEED_OF_LIGHT_MPS = 299_792_458.0  # exact, by the SI definition of the metre


def test_accuracies_follow_resolution_over_sqrt_two_sinr():
    rho = 10 ** (13.0 / 10)  # 13 dB
    m = tracking.measurement_from_detection(
        range_m=30e3,
        azimuth_rad=0.2,
        time_s=1.0,
        sinr_linear=rho,
        bandwidth_hz=2e6,
        beamwidth_rad=0.05,
        wavelength_m=0.03,
        cpi_s=0.02,
        range_rate_mps=-120.0,
    )
    # closed forms: c/(2B sqrt(2 rho)), theta/sqrt(2 rho), lambda/(2 T sqrt(2 rho))
    assert m.sigma_range_m == pytest.approx(SPEED_OF_LIGHT_MPS / (2 * 2e6) / math.sqrt(2 * rho))
    assert m.sigma_azimuth_rad == pytest.approx(0.05 / math.sqrt(2 * rho))
    assert m.sigma_range_rate_mps == pytest.approx(0.03 / (2 * 0.02) / math.sqrt(2 * rho))
    assert m.sinr_db == pytest.approx(13.0)
    np.testing.assert_allclose(
        np.diag(m.R),
        np.square([m.sigma_range_m, m.sigma_azimuth_rad, m.sigma_range_rate_mps]),
        rtol=1e-15,
    )


def test_beamwidth_from_uniform_array_matches_sinc_half_power_point():
    # independent reference: solve |sin(N psi/2) / (N sin(psi/2))|^2 = 1/2, psi = 2 pi d/lam sin th
    N, d, lam = 16, 0.015, 0.03

    def af(th):
        psi = 2 * np.pi * d / lam * np.sin(th)
        return (np.sin(N * psi / 2) / (N * np.sin(psi / 2))) ** 2 - 0.5

    half = brentq(af, 1e-6, 0.2)
    bw = tracking.array_beamwidth_rad(n_elements=N, spacing_m=d, wavelength_m=lam)
    assert bw == pytest.approx(2 * half, rel=0.01)  # 0.886 is the large-N constant
    m = tracking.measurement_from_detection(
        range_m=1e3,
        azimuth_rad=0.0,
        time_s=0.0,
        sinr_linear=50.0,
        bandwidth_hz=1e6,
        n_elements=N,
        element_spacing_m=d,
        wavelength_m=lam,
    )
    assert m.sigma_azimuth_rad == pytest.approx(bw / 10.0)
    assert not m.has_range_rate


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"range_m": float("nan")}, "range_m"),
        ({"azimuth_rad": float("inf")}, "azimuth_rad"),
        ({"sigma_range_m": 0.0}, "sigma_range_m"),
        ({"range_rate_mps": 3.0}, "range_rate_mps and sigma_range_rate_mps"),
        ({"sensor_position_m": (0.0, float("nan"))}, "sensor_position_m"),
        ({"covariance": np.array([[1.0, 2.0], [2.0, 1.0]])}, "positive definite"),
        ({"covariance": np.array([[1.0, 0.1], [0.0, 1.0]])}, "symmetric"),
        ({"covariance": np.eye(3)}, r"shape \(2, 2\)"),
    ],
)
def test_bad_measurement_is_refused_with_the_field_named(kwargs, match):
    base = dict(range_m=1e3, azimuth_rad=0.0, time_s=0.0, sigma_range_m=5.0, sigma_azimuth_rad=1e-3)
    with pytest.raises(ValueError, match=match):
        tracking.Measurement(**{**base, **kwargs})


def test_detection_without_array_or_beamwidth_is_refused():
    with pytest.raises(ValueError, match="beamwidth_rad"):
        tracking.measurement_from_detection(
            range_m=1e3, azimuth_rad=0.0, time_s=0.0, sinr_linear=10.0, bandwidth_hz=1e6
        )
    with pytest.raises(ValueError, match="cpi_s"):
        tracking.measurement_from_detection(
            range_m=1e3,
            azimuth_rad=0.0,
            time_s=0.0,
            sinr_linear=10.0,
            bandwidth_hz=1e6,
            beamwidth_rad=0.1,
            range_rate_mps=1.0,
        )
    with pytest.raises(ValueError, match="sinr_linear"):
        tracking.measurement_from_detection(
            range_m=1e3,
            azimuth_rad=0.0,
            time_s=0.0,
            sinr_linear=-1.0,
            bandwidth_hz=1e6,
            beamwidth_rad=0.1,
        )


def test_unbiased_conversion_is_unbiased_and_its_covariance_matches_monte_carlo():
    # Large azimuth noise so the classical conversion's bias (factor lambda) is visible.
    rng = np.random.default_rng(7)
    r0, az0, sr, sa = 10e3, 0.7, 20.0, 0.15
    n = 400_000
    r = r0 + sr * rng.standard_normal(n)
    az = az0 + sa * rng.standard_normal(n)
    z, R = tracking.unbiased_conversion(r, az, np.full(n, sr), np.full(n, sa), np.zeros((n, 2)))
    truth = r0 * np.array([np.cos(az0), np.sin(az0)])
    err = z - truth
    C = np.cov(err.T)
    # CLT: the standard error of the mean is sqrt(diag(C)/n); 5 sigma two-sided.
    assert np.all(np.abs(err.mean(0)) < 5 * np.sqrt(np.diag(C) / n))
    classical = r[:, None] * np.stack([np.cos(az), np.sin(az)], -1)
    assert np.linalg.norm(classical.mean(0) - truth) > 20 * np.sqrt(C.trace() / n)
    # Averaged over measurements, the measured-value covariance equals the true one up to
    # r^2 (1 - lambda^4)^2 / 2 per entry (expand E[r_m^2 cos^2], E[cos 2 az_m] = lambda^4 cos 2az);
    # plus the sampling error of C (5 standard errors, sqrt((C00 C11 + C01^2)/n)).
    lam4 = np.exp(-2 * sa**2)
    se = np.sqrt((C[0, 0] * C[1, 1] + C[0, 1] ** 2) / n)
    atol = 0.5 * r0**2 * (1 - lam4) ** 2 * 1.05 + 5 * se
    np.testing.assert_allclose(R.mean(0), C, rtol=0.0, atol=atol)
