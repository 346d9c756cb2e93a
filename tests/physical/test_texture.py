"""The cheap fidelity's compound-Gaussian shortcut (physical.textured_draw) against the full
CPI (physical.process_window) with the same clutter texture: one target at the window's
centre, optionally a second in its training cells.

Seeded two-sample tests (as tests/physical/test_contaminated.py): detection probabilities
by a two-proportion z-test at |z| < 3.5, SINR losses by a two-sample KS test at p > 1e-3,
per detector at two SINRs and two training sizes. And physics: a heavy texture (nu = 0.5)
changes the detection probability and the loss law against Gaussian clutter.
"""

import math

import numpy as np
import pytest
from scipy.stats import ks_2samp

import physical as ph

N, M = 4, 4
NM = N * M
PFA = 1e-2
TRIALS = 300
G = 2
LOOK = 5.0


def _scene():
    return ph.Scene(
        array=ph.ArrayConfig(n_elements=N),
        waveform=ph.WaveformConfig(n_pulses=M),
        platform=ph.PlatformConfig(velocity_mps=50.0),
        clutter=ph.ClutterConfig(gamma_db=-10.0, n_patches=90),
    )


def _targets(s, entry, rng, rcs):
    kw = dict(range_m=30e3, method="optimal", covariances=[entry], matched=True, rng=rng)
    t = ph.target_sinr(s, azimuth_deg=LOOK, radial_velocity_mps=40.0, rcs_m2=rcs, **kw)
    c = ph.target_sinr(s, azimuth_deg=3.0, radial_velocity_mps=-20.0, rcs_m2=50.0, **kw)
    return t, c


def _wt(t, b):
    return ph.WindowTarget(
        b, t.signal[0], t.signal[0], t.steering[0], float(t.spatial_freq), float(t.doppler)
    )


def _setup():
    s = _scene()
    return s, ph.CovarianceCache(s).get(30e3, look_azimuth_deg=LOOK)


def full_cpi(detector, adaptive, K, rcs, contaminant, nu, seed):
    s, entry = _setup()
    rng = np.random.default_rng(seed)
    half = ph.window_bins(K, G, 0)
    det, loss = [], []
    for _ in range(TRIALS):
        t, c = _targets(s, entry, rng, rcs)
        wts = [_wt(t, half)] + ([_wt(c, half + G + 3)] if contaminant else [])
        (o, *_), _ = ph.process_window(
            entry, 2 * half + 1, wts, n_elements=N, n_pulses=M, training_cells=K,
            guard_cells=G, margin=0, detector=detector, adaptive=adaptive, rank="auto",
            loading=0.0, pfa=PFA, rng=rng, texture_shape=nu, scene=s, look_azimuth_deg=LOOK,
        )  # fmt: skip
        det.append(o.detected)
        loss.append(o.sinr / t.optimal_sinr)
    return np.array(det), np.array(loss)


def shortcut(detector, adaptive, K, rcs, contaminant, nu, seed):
    s, entry = _setup()
    split = ph.clutter_split(entry, s, LOOK)
    rng = np.random.default_rng(seed)
    det, loss = [], []
    for _ in range(TRIALS):
        t, c = _targets(s, entry, rng, rcs)
        d = ph.textured_draw(
            entry, split, detector=detector, adaptive=adaptive, steering=t.steering[0],
            echo=t.signal[0], mean_signal=t.signal[0],
            training_echoes=c.signal if contaminant else np.zeros((0, NM)), K=K, rank="auto",
            loading=0.0, texture_shape=nu, rng=rng,
        )  # fmt: skip
        rank = d.rank if detector == "lr-anmf" else None
        det.append(d.statistic > ph.detection_threshold(detector, PFA, NM, K, rank=rank))
        loss.append(d.sinr / t.optimal_sinr)
    return np.array(det), np.array(loss)


def two_proportion_z(a, b):
    p = (a.sum() + b.sum()) / (a.size + b.size)
    se = math.sqrt(max(p * (1 - p), 1e-12) * (1 / a.size + 1 / b.size))
    return (a.mean() - b.mean()) / se


# the target's optimal SINR 11.5 dB (rcs 0.5) or 6.9 dB (0.175); the contaminant 30.6 dB
# at another Doppler in the training cells
ADAPTIVE = {"kelly": "smi", "amf": "smi", "anmf": "smi", "lr-anmf": "low-rank"}
CASES = [
    (d, ADAPTIVE[d], K, rcs, cont)
    for d in ADAPTIVE
    for K, rcs, cont in ((32, 0.5, False), (64, 0.175, False), (32, 0.175, True))
]


@pytest.mark.parametrize("detector,adaptive,K,rcs,contaminant", CASES)
def test_textured_shortcut_matches_the_full_cpi(detector, adaptive, K, rcs, contaminant):
    d_full, l_full = full_cpi(detector, adaptive, K, rcs, contaminant, 0.5, seed=1)
    d_cut, l_cut = shortcut(detector, adaptive, K, rcs, contaminant, 0.5, seed=2)
    assert abs(two_proportion_z(d_full, d_cut)) < 3.5, (d_full.mean(), d_cut.mean())
    assert ks_2samp(l_full, l_cut).pvalue > 1e-3, (l_full.mean(), l_cut.mean())


@pytest.mark.parametrize("detector", ["kelly", "lr-anmf"])
def test_a_heavy_texture_changes_detection_and_loss(detector):
    """nu = 0.5 against nu = 1e6 (Gaussian to the test's resolution): the texture acts."""
    d_heavy, l_heavy = shortcut(detector, ADAPTIVE[detector], 32, 0.5, False, 0.5, seed=3)
    d_gauss, l_gauss = shortcut(detector, ADAPTIVE[detector], 32, 0.5, False, 1e6, seed=3)
    print(detector, d_heavy.mean(), d_gauss.mean(), l_heavy.mean(), l_gauss.mean())
    assert abs(two_proportion_z(d_heavy, d_gauss)) > 3.5 or ks_2samp(l_heavy, l_gauss).pvalue < 1e-6


def test_textured_draw_rejects_bad_input():
    s, entry = _setup()
    split = ph.clutter_split(entry, s, LOOK)
    v = np.ones(NM, complex)
    kw = dict(adaptive="smi", steering=v, echo=v, mean_signal=v, training_echoes=np.zeros((0, NM)),
              K=32, rank="auto", loading=0.0, rng=np.random.default_rng(0))  # fmt: skip
    with pytest.raises(ValueError, match="unknown detector"):
        ph.textured_draw(entry, split, detector="glrt", texture_shape=1.0, **kw)
    with pytest.raises(ValueError, match="texture_shape"):
        ph.textured_draw(entry, split, detector="kelly", texture_shape=0.0, **kw)
