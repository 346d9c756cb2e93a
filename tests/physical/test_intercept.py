"""The intercept receiver against closed forms: the one-way radar equation in a main-lobe
and a sidelobe geometry (full and spoiled apertures), the sensitivity cut, the detection
probability (Marcum Q), and the descriptor noise against its laws (chi-square bounds)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import physical
from physical import ArrayConfig, ReceiverConfig, Scene, WaveformConfig

RX = ReceiverConfig(
    sensitivity_dbm=-70.0, bandwidth_hz=10e6, noise_figure_db=8.0, antenna_gain_db=3.0,
    losses_db=2.0, rise_time_s=50e-9, df_beamwidth_deg=40.0,
)  # fmt: skip


def _scene(n_tx=None):
    return Scene(
        array=ArrayConfig(n_elements=8, spacing_wavelengths=0.5, element_gain_db=5.0),
        waveform=WaveformConfig(carrier_hz=3e9, peak_power_w=50e3, pulse_width_s=50e-6),
        clutter=None,
        tx_elements=n_tx,
    )


def _one_way(scene, gain_t, r):
    """P_t G_t G_r lambda^2 / ((4 pi)^2 R^2 L), typed out by hand."""
    lam = 299_792_458.0 / 3e9
    return 50e3 * gain_t * 10**0.3 * lam**2 / ((4 * math.pi) ** 2 * r**2 * 10**0.2)


def test_main_lobe_power_is_the_one_way_equation():
    # broadside receiver, beam on broadside: f = 1, |AF|^2 / N = N, G_t = N G_e
    for n_tx in (None, 4):
        sc = _scene(n_tx)
        g = physical.transmit_gain(sc, 0.0, 0.0, 0.0)
        n = 8 if n_tx is None else 4
        assert g == pytest.approx(n * 10**0.5, rel=1e-12)
        p = physical.intercepted_power_w(sc, RX, 80e3, g)
        assert p == pytest.approx(_one_way(sc, n * 10**0.5, 80e3), rel=1e-12)


def test_sidelobe_power_is_the_one_way_equation():
    # receiver at 30 deg, beam on broadside: f^2 = cos^2 30, vartheta = 0.5 sin 30 = 0.25,
    # |AF|^2 / N_tx = sin^2(pi N_tx x) / (N_tx sin^2(pi x))
    phi = math.radians(30.0)
    x = 0.5 * math.sin(phi)
    for n_tx in (8, 4, 3):
        sc = _scene(n_tx)
        af = math.sin(math.pi * n_tx * x) ** 2 / (n_tx * math.sin(math.pi * x) ** 2)
        hand = 10**0.5 * math.cos(phi) ** 2 * af
        g = physical.transmit_gain(sc, phi, x, 0.0)
        assert g == pytest.approx(hand, rel=1e-9, abs=1e-15)
        p = physical.intercepted_power_w(sc, RX, 120e3, g)
        assert p == pytest.approx(_one_way(sc, hand, 120e3), rel=1e-9, abs=1e-30)
    # off a null (x = 0.3) the 8-element sidelobe is well below the main lobe
    sc = _scene()
    side = physical.transmit_gain(sc, math.asin(0.6), 0.3, 0.0)
    assert 0 < side < 0.1 * physical.transmit_gain(sc, 0.0, 0.0, 0.0)


def test_pattern_gain_is_the_two_way_of_the_same_factors():
    sc = _scene(4)
    az = np.linspace(-1.2, 1.2, 7)
    u = 0.5 * np.sin(az)
    two = physical.pattern_gain(sc, az, u, 0.1)
    one = physical.transmit_gain(sc, az, u, 0.1) / 10**0.5
    f2 = np.cos(az) ** 2
    np.testing.assert_allclose(two, one * f2, rtol=1e-12)


def _dwells(power_w, n=4000, n_pulses=16):
    return dict(
        power_w=np.full(n, power_w),
        n_pulses=np.full(n, n_pulses),
        start_s=np.arange(n) * 0.01,
        pri_s=1 / 3000,
        pulse_width_s=50e-6,
        carrier_hz=3e9,
        aoa_rad=np.full(n, 0.2),
        range_m=np.full(n, 50e3),
    )


def test_sensitivity_cut_and_marcum_q():
    noise = physical.receiver_noise_w(RX)
    assert noise == pytest.approx(1.380649e-23 * 290 * 10e6 * 10**0.8)
    rng = np.random.default_rng(1)
    s = RX.sensitivity_w
    high = physical.intercept_pulses(RX, **_dwells(100 * s, n=50), rng=rng)
    assert high.detected.all()
    low = physical.intercept_pulses(RX, **_dwells(s / 1000, n=50), rng=rng)
    assert not low.detected.any() and np.isnan(low.toa_s).all()
    # at the sensitivity: P_d = Q_1(sqrt(2 SNR), sqrt(2 S / N)), binomial 5-sigma bound
    snr = s / noise
    pd = stats.ncx2.sf(2 * s / noise, 2, 2 * snr)
    out = physical.intercept_pulses(RX, **_dwells(s, n=2000), rng=rng)
    n = out.detected.size
    assert abs(out.detected.mean() - pd) < 5 * math.sqrt(pd * (1 - pd) / n)
    assert 0.3 < pd < 0.7  # the check is not vacuous
    assert np.array_equal(out.received_per_dwell(2000), out.detected.reshape(2000, 16).sum(1))


def test_descriptor_noise_follows_its_laws():
    rng = np.random.default_rng(7)
    p = 30 * RX.sensitivity_w
    out = physical.intercept_pulses(RX, **_dwells(p, n=500), rng=rng)
    assert out.detected.all()
    snr = p / physical.receiver_noise_w(RX)
    sd = physical.descriptor_std(RX, snr, 50e-6)
    dw = out.dwell
    idx = np.arange(dw.size) % 16
    t_true = dw * 0.01 + idx / 3000 + 50e3 / 299_792_458.0
    errs = {
        "toa_s": out.toa_s - t_true,
        "pw_s": out.pw_s - 50e-6,
        "freq_hz": out.freq_hz - 3e9,
        "aoa_rad": out.aoa_rad - 0.2,
    }
    n = dw.size
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], n)
    for k, e in errs.items():
        # zero-mean Gaussian errors: sum(e^2) / sigma^2 ~ chi2(n)
        q = float(np.sum(e**2) / float(sd[k]) ** 2)
        assert lo < q < hi, (k, q, lo, hi)
    # PRI: difference of consecutive TOAs, variance 2 sigma_TOA^2, first pulse NaN
    pri = out.pri_s.reshape(500, 16)
    assert np.isnan(pri[:, 0]).all()
    d = (pri[:, 1:] - 1 / 3000).ravel()
    assert abs(d.mean()) < 5 * math.sqrt(2) * float(sd["toa_s"]) / math.sqrt(500)
    # adjacent PRIs share a TOA: use every other one (independent)
    q = float(np.sum((pri[:, 1::2] - 1 / 3000) ** 2))
    m = pri[:, 1::2].size
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], m)
    assert lo < q / (2 * float(sd["toa_s"]) ** 2) < hi
    # amplitude: the envelope's power, mean N (SNR + 1)
    pm = 1e-3 * 10 ** (out.amplitude_dbm / 10)
    noise = physical.receiver_noise_w(RX)
    assert abs(pm.mean() / noise - (snr + 1)) < 5 * math.sqrt(2 * snr + 1) / math.sqrt(n)


def test_bad_receiver_input_is_named():
    with pytest.raises(ValueError, match="bandwidth_hz"):
        ReceiverConfig(bandwidth_hz=0.0)
    with pytest.raises(ValueError, match="losses_db"):
        ReceiverConfig(losses_db=-1.0)
    with pytest.raises(ValueError, match="power_w"):
        physical.intercept_pulses(
            RX, **{**_dwells(1e-9, n=2), "power_w": [np.nan, 1.0]}, rng=np.random.default_rng()
        )
