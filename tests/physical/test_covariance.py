"""Covariances and SINR against closed forms (Brennan's rule, SINR notch, RMB, radar eq.)."""

import math

import numpy as np
import pytest

import physical as ph
from physical.config import K_BOLTZMANN, T0_K


def scene_with_beta(beta, *, n=8, m=6, crab_deg=0.0, clutter=None, jammers=()):
    base = ph.Scene(array=ph.ArrayConfig(n_elements=n), waveform=ph.WaveformConfig(n_pulses=m))
    v = 50.0 * beta / base.beta  # base.beta is proportional to velocity
    return ph.Scene(
        array=base.array,
        waveform=base.waveform,
        platform=ph.PlatformConfig(velocity_mps=v, crab_deg=crab_deg),
        clutter=clutter if clutter is not None else ph.ClutterConfig(),
        jammers=jammers,
    )


def test_steering_vector_is_pulse_major_with_element_fastest():
    v = ph.steering_vector(0.13, -0.31, n_elements=3, n_pulses=4)
    for m in range(4):
        for n in range(3):
            expected = np.exp(2j * np.pi * (-0.31 * m + 0.13 * n))
            assert abs(v[m * 3 + n] - expected) < 1e-12
    assert ph.steering_vector(np.zeros(5), 0.2, n_elements=3, n_pulses=4).shape == (5, 12)


@pytest.mark.parametrize("beta", [1, 2])
def test_noise_free_clutter_rank_follows_brennan_for_integer_beta(beta):
    s = scene_with_beta(beta)
    assert abs(s.beta - beta) < 1e-12
    lam = np.linalg.eigvalsh(ph.clutter_covariance(s, 30e3))[::-1]
    r = ph.brennan_rank(8, 6, beta)
    assert r == min(48, 8 + beta * 5)
    # eigenvalue r is far above round-off, eigenvalue r+1 is round-off (1e-16 relative)
    assert lam[r - 1] / lam[0] > 1e-8
    assert lam[r] / lam[0] < 1e-12


def test_crab_and_icm_spread_the_clutter_spectrum_beyond_brennan():
    r = ph.brennan_rank(8, 6, 1)
    for s in (
        scene_with_beta(1, crab_deg=10.0),
        scene_with_beta(1, clutter=ph.ClutterConfig(icm="gaussian", icm_velocity_std_mps=0.5)),
    ):
        lam = np.linalg.eigvalsh(ph.clutter_covariance(s, 30e3))[::-1]
        assert lam[r] / lam[0] > 1e-9


@pytest.mark.parametrize("look_deg", [-35.0, 20.0])
def test_sinr_loss_notch_is_at_the_clutter_ridge_doppler(look_deg):
    s = scene_with_beta(1, n=8, m=8)
    rng_m = 30e3
    R = ph.interference_covariance(s, rng_m, look_azimuth_deg=look_deg)
    el = -math.asin(s.platform.altitude_m / rng_m)
    th = ph.spatial_frequency(s, math.radians(look_deg), el)
    om_c = ph.clutter_doppler(s, math.radians(look_deg), el)
    grid = np.linspace(-0.5, 0.5, 2001)
    loss = ph.sinr_loss(R, ph.steering_vector(th, grid, n_elements=8, n_pulses=8))
    om_min = grid[np.argmin(loss)]
    dist = abs((om_min - om_c + 0.5) % 1.0 - 0.5)
    assert dist <= 1.0 / 8
    assert loss.min() < 1e-2 and loss.max() > 0.5  # a deep notch, white-noise-like elsewhere


def test_optimal_sinr_closed_forms_white_noise_and_jammer():
    n, m = 4, 5
    v = ph.steering_vector(0.1, 0.2, n_elements=n, n_pulses=m)
    np.testing.assert_allclose(ph.optimal_sinr(np.eye(n * m), v, target_power=3.0), 3.0 * n * m)
    # one jammer: R = I + xi I_M kron a a^H; v^H R^{-1} v = M (N - xi |a^H a_t|^2/(1 + xi N))
    jam = ph.JammerConfig(azimuth_deg=25.0, jnr_db=30.0)
    s = ph.Scene(
        array=ph.ArrayConfig(n_elements=n),
        waveform=ph.WaveformConfig(n_pulses=m),
        clutter=None,
        jammers=(jam,),
    )
    R = ph.interference_covariance(s, 20e3)
    aj = np.exp(2j * np.pi * 0.5 * math.sin(math.radians(25.0)) * np.arange(n))
    at = np.exp(2j * np.pi * 0.1 * np.arange(n))
    xi = 1e3
    expected = m * (n - xi * abs(np.vdot(aj, at)) ** 2 / (1 + xi * n))
    np.testing.assert_allclose(ph.optimal_sinr(R, v), expected, rtol=1e-10)
    lam = np.linalg.eigvalsh(ph.jammer_covariance(s))
    np.testing.assert_allclose(lam[-m:], xi * n, rtol=1e-12)
    np.testing.assert_allclose(lam[:-m], 0.0, atol=1e-9)


def test_adaptive_sinr_of_optimal_weights_equals_optimal_sinr():
    s = scene_with_beta(1, n=4, m=4)
    R = ph.interference_covariance(s, 25e3)
    v = ph.steering_vector(0.05, 0.3, n_elements=4, n_pulses=4)
    w = np.linalg.solve(R, v) * (2 - 1j)
    np.testing.assert_allclose(ph.adaptive_sinr(R, w, v), ph.optimal_sinr(R, v), rtol=1e-10)
    assert ph.adaptive_sinr(R, v, v) < ph.optimal_sinr(R, v)  # non-adaptive is worse


@pytest.mark.slow
def test_average_smi_loss_follows_reed_mallett_brennan():
    """Mean and variance of the SMI loss from actual sample covariances vs Beta(K-n+2, n-1)."""
    n_el, m, K, trials = 4, 4, 32, 3000
    n = n_el * m
    s = scene_with_beta(1, n=n_el, m=m, jammers=(ph.JammerConfig(azimuth_deg=-40, jnr_db=25),))
    R = ph.interference_covariance(s, 25e3, look_azimuth_deg=10.0)
    L = np.linalg.cholesky(R)
    v = ph.steering_vector(0.08, 0.27, n_elements=n_el, n_pulses=m)
    rng = np.random.default_rng(1)
    W = (rng.standard_normal((trials, K, n)) + 1j * rng.standard_normal((trials, K, n))) / np.sqrt(
        2
    )
    Z = W @ L.T
    w = ph.smi_weights(ph.sample_covariance(Z), np.broadcast_to(v, (trials, n)))
    loss = ph.adaptive_sinr(R, w, v) / ph.optimal_sinr(R, v)
    a, b = K - n + 2, n - 1
    mean, var = a / (a + b), a * b / ((a + b) ** 2 * (a + b + 1))
    assert abs(mean - ph.smi_loss_mean(n, K)) < 1e-15
    # CLT: 4 standard errors of the mean; the variance within 15 % (its SE is ~3 % here)
    assert abs(loss.mean() - mean) < 4 * math.sqrt(var / trials)
    assert abs(loss.var() / var - 1) < 0.15
    draws = ph.smi_loss_draw(n, K, rng=rng, size=trials)
    assert abs(draws.mean() - mean) < 4 * math.sqrt(var / trials)


def test_target_snr_matches_the_radar_equation_at_broadside():
    s = ph.Scene()
    wf, ar = s.waveform, s.array
    R, rcs = 40e3, 5.0
    ge = 10 ** (ar.element_gain_db / 10)
    loss = 10 ** ((wf.noise_figure_db + wf.system_losses_db) / 10)
    expected = (
        wf.peak_power_w
        * wf.pulse_width_s
        * ge
        * ar.n_elements
        * ge
        * wf.wavelength_m**2
        * rcs
        / ((4 * math.pi) ** 3 * K_BOLTZMANN * T0_K * loss * R**4)
    )
    got = ph.target_snr(s, range_m=R, rcs_m2=rcs, azimuth_deg=0.0, elevation_deg=0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_clutter_cnr_scales_with_gamma_and_counts_range_ambiguities():
    s = ph.Scene(array=ph.ArrayConfig(n_elements=4), waveform=ph.WaveformConfig(n_pulses=4))
    p0 = ph.clutter_patches(s, 30e3)
    s3 = ph.Scene(array=s.array, waveform=s.waveform, clutter=ph.ClutterConfig(gamma_db=0.0))
    np.testing.assert_allclose(ph.clutter_patches(s3, 30e3).cnr, p0.cnr * 10**0.3, rtol=1e-12)
    hi = ph.Scene(array=s.array, waveform=ph.WaveformConfig(n_pulses=4, prf_hz=3000.0))
    ru = hi.waveform.unambiguous_range_m
    expected_rings = int((hi.horizon_m - 30e3) // ru) + 1
    assert ph.clutter_patches(hi, 30e3).cnr.size == 360 * expected_rings
    one = ph.Scene(array=s.array, waveform=hi.waveform, clutter=ph.ClutterConfig(n_ambiguities=0))
    assert ph.clutter_patches(one, 30e3).cnr.size == 360


def test_covariance_cache_hits_by_range_ring():
    s = scene_with_beta(1, n=4, m=4)
    cache = ph.CovarianceCache(s, maxsize=2)
    a = cache.get(30e3)
    b = cache.get(30e3 + 0.3 * s.waveform.range_resolution_m)
    assert a is b and cache.hits == 1 and cache.misses == 1
    np.testing.assert_allclose(a.cholesky @ a.cholesky.conj().T, a.covariance, atol=1e-8)
    np.testing.assert_allclose(a.covariance, ph.interference_covariance(s, a.range_m), rtol=1e-12)


def test_covariance_caches_of_equal_scenes_share_their_entries():
    """A second cache of an equal scene reuses the first's entry (counted as its own miss);
    another scene, or another look, does not; the shared entry is the computed R_u."""
    s = scene_with_beta(1, n=4, m=4)
    first, second = ph.CovarianceCache(s), ph.CovarianceCache(scene_with_beta(1, n=4, m=4))
    a, b = first.get(31e3, look_azimuth_deg=2.0), second.get(31e3, look_azimuth_deg=2.0)
    assert a is b and second.misses == 1 and second.hits == 0
    other = ph.CovarianceCache(scene_with_beta(2, n=4, m=4)).get(31e3, look_azimuth_deg=2.0)
    assert other is not a and not np.allclose(other.covariance, a.covariance)
    assert second.get(31e3, look_azimuth_deg=3.0) is not a
    np.testing.assert_array_equal(
        b.covariance, ph.interference_covariance(s, b.range_m, look_azimuth_deg=2.0)
    )


def test_target_sinr_methods_are_consistent():
    s = scene_with_beta(1, n=4, m=4)
    kw = dict(range_m=30e3, azimuth_deg=5.0, radial_velocity_mps=15.0, rcs_m2=1.0)
    rng = np.random.default_rng(3)
    opt = ph.target_sinr(s, method="optimal", rng=rng, **kw)
    assert abs(opt.adaptive_sinr / opt.optimal_sinr - 1) < 1e-9  # ideal array, Swerling 0
    for method, extra in (
        ("smi-beta", {}),
        ("smi", {}),
        ("loaded", {"loading": 1.0}),
        ("low-rank", {}),
    ):
        r = ph.target_sinr(s, method=method, training_cells=48, rng=rng, **kw, **extra)
        assert 0 < r.adaptive_sinr <= r.optimal_sinr * (1 + 1e-12)
    with pytest.raises(ValueError, match="K >= NM"):
        ph.target_sinr(s, method="smi", training_cells=8, rng=rng, **kw)


def test_bad_input_gets_clear_errors():
    with pytest.raises(ValueError, match="n_elements"):
        ph.ArrayConfig(n_elements=0)
    with pytest.raises(ValueError, match="prf_hz"):
        ph.WaveformConfig(prf_hz=-1.0)
    with pytest.raises(ValueError, match="gain_errors_db"):
        ph.ArrayConfig(n_elements=4, gain_errors_db=(0.1, 0.2))
    with pytest.raises(ValueError, match="icm"):
        ph.ClutterConfig(icm="weibull")
    bad = np.diag([1.0, -1.0, 2.0])
    with pytest.raises(ValueError, match="not positive definite"):
        ph.optimal_sinr(bad, np.ones(3))
    with pytest.raises(ValueError, match="last dimension 3"):
        ph.optimal_sinr(np.eye(3), np.ones(4))
    with pytest.raises(ValueError, match="K = 3 training cells < NM = 4"):
        ph.sample_covariance(np.ones((3, 4)))


def test_rank_estimated_from_the_sample_spectrum():
    """White noise: no eigenvalue of R_hat clears 1.5 x the Marchenko-Pastur edge; strong
    integer-beta clutter: exactly Brennan's count does; with a jammer, the true rank (the
    jammer adds up to M dimensions, fewer where its subspace overlaps the clutter's)."""
    rng = np.random.default_rng(7)
    n_el, m, K = 4, 6, 200
    n = n_el * m

    def draws(R):
        W = (rng.standard_normal((K, n)) + 1j * rng.standard_normal((K, n))) / np.sqrt(2)
        return W @ np.linalg.cholesky(R).T

    lam = np.linalg.eigvalsh(ph.sample_covariance(draws(np.eye(n))))
    assert ph.estimate_rank(lam, K=K) == 0
    s = scene_with_beta(1, n=n_el, m=m, clutter=ph.ClutterConfig(gamma_db=10.0))
    lam = np.linalg.eigvalsh(ph.sample_covariance(draws(ph.interference_covariance(s, 20e3))))
    assert ph.estimate_rank(lam, K=K) == ph.brennan_rank(n_el, m, 1) == 9
    sj = scene_with_beta(1, n=n_el, m=m, clutter=ph.ClutterConfig(gamma_db=10.0),
                         jammers=(ph.JammerConfig(azimuth_deg=-60.0, jnr_db=30.0),))  # fmt: skip
    Rj = ph.interference_covariance(sj, 20e3)
    true_rank = int(np.sum(np.linalg.eigvalsh(Rj) > 1 + 1e-6))  # 14: jammer and clutter overlap
    assert 9 < true_rank <= 9 + m
    lam = np.linalg.eigvalsh(ph.sample_covariance(draws(Rj)))
    assert ph.estimate_rank(lam, K=K) == true_rank
