"""physical.angle_doppler_spectrum against closed forms: white noise, a point source and
the clutter ridge omega = beta * vartheta of a side-looking array (Ward 1994, eq. 41)."""

import numpy as np
import pytest

import physical as ph
from tests.physical.test_covariance import scene_with_beta

N, M = 6, 5


@pytest.mark.parametrize("method", ph.SPECTRUM_METHODS)
def test_white_noise_is_flat_at_sigma2_over_nm(method):
    s = ph.angle_doppler_spectrum(3.0 * np.eye(N * M), n_elements=N, n_pulses=M, method=method)
    np.testing.assert_allclose(s.power, 3.0 / (N * M), rtol=1e-12)
    assert s.power.shape == (s.doppler.size, s.spatial_freq.size)


@pytest.mark.parametrize("method", ph.SPECTRUM_METHODS)
def test_point_source_peak_is_one_plus_cnm_over_nm(method):
    # R = I + c v0 v0^H: both estimators give (1 + c NM) / NM at v0 (Sherman-Morrison)
    th0, om0, c = 0.2, -0.3, 40.0
    v0 = ph.steering_vector(th0, om0, n_elements=N, n_pulses=M)
    R = np.eye(N * M) + c * np.outer(v0, v0.conj())
    s = ph.angle_doppler_spectrum(
        R, n_elements=N, n_pulses=M, n_spatial=11, n_doppler=11, method=method
    )
    i, j = np.argmin(abs(s.doppler - om0)), np.argmin(abs(s.spatial_freq - th0))
    assert s.doppler[i] == pytest.approx(om0) and s.spatial_freq[j] == pytest.approx(th0)
    assert s.power[i, j] == pytest.approx((1 + c * N * M) / (N * M), rel=1e-10)
    assert np.unravel_index(np.argmax(s.power), s.power.shape) == (i, j)


def test_mvdr_ridge_follows_beta_times_spatial_frequency():
    beta = 1.0
    sc = scene_with_beta(beta, n=N, m=M)
    R = ph.interference_covariance(sc, 20e3)
    s = ph.angle_doppler_spectrum(R, n_elements=N, n_pulses=M, n_spatial=41, n_doppler=201)
    inner = np.abs(s.spatial_freq) <= 0.4
    ridge = s.doppler[np.argmax(s.power[:, inner], axis=0)]
    np.testing.assert_allclose(ridge, beta * s.spatial_freq[inner], atol=0.5 / 200 + 1e-12)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="method"):
        ph.angle_doppler_spectrum(np.eye(4), n_elements=2, n_pulses=2, method="music")
    with pytest.raises(ValueError, match=r"expected \(6, 6\)"):
        ph.angle_doppler_spectrum(np.eye(4), n_elements=2, n_pulses=3)
