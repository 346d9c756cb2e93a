"""The cheap fidelity's shortcut against the full CPI it stands for (issue 16, part 2).

For each detector, seeded two-sample tests at several SINRs and training sizes: the
shortcut (:func:`physical.target_sinr` with a ``*-beta`` method and
:func:`physical.detector_statistic_draw`) against :func:`physical.process_window` (data
drawn from CN(0, R_u), :func:`physical.process_cpi`, the weights' SINR on the true R_u),
one target, target-free training. Detection probabilities: two-proportion z-test at
|z| < 3.5 (each check); SINR losses: two-sample Kolmogorov-Smirnov at p > 1e-3.
"""

import math

import numpy as np
import pytest
from scipy.stats import ks_2samp

import physical as ph

N, M = 4, 4
NM = N * M
PFA = 1e-3
TRIALS = 300


def scene():
    return ph.Scene(
        array=ph.ArrayConfig(n_elements=N),
        waveform=ph.WaveformConfig(n_pulses=M),
        platform=ph.PlatformConfig(velocity_mps=50.0),
        clutter=ph.ClutterConfig(gamma_db=-10.0, n_patches=90),
    )


def _target(s, entry, rng, rcs):
    kw = dict(range_m=30e3, azimuth_deg=5.0, radial_velocity_mps=40.0, rcs_m2=rcs, rng=rng)
    return ph.target_sinr(s, method="optimal", covariances=[entry], matched=True, **kw), kw


def full_cpi(detector, adaptive, K, rcs, seed):
    s = scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(seed)
    det, loss = [], []
    G, mg = 2, 0
    half = ph.window_bins(K, G, mg)
    for _ in range(TRIALS):
        t, _ = _target(s, entry, rng, rcs)
        wt = ph.WindowTarget(
            half, t.signal[0], t.signal[0], t.steering[0], float(t.spatial_freq), float(t.doppler)
        )
        (o,), _ = ph.process_window(
            entry,
            2 * half + 1,
            [wt],
            n_elements=N,
            n_pulses=M,
            training_cells=K,
            guard_cells=G,
            margin=mg,
            detector=detector,
            adaptive=adaptive,
            rank="auto",
            loading=0.0,
            pfa=PFA,
            rng=rng,
        )
        det.append(o.detected)
        loss.append(o.sinr / t.optimal_sinr)
    return np.array(det), np.array(loss)


def shortcut(detector, adaptive, K, rcs, seed):
    s = scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(seed)
    method = {"smi": "smi-beta", "low-rank": "low-rank-beta"}[adaptive]
    kw = dict(
        range_m=np.full(TRIALS, 30e3),
        azimuth_deg=5.0,
        radial_velocity_mps=40.0,
        rcs_m2=rcs,
        rng=rng,
        training_cells=K,
        covariances=[entry] * TRIALS,
        matched=True,
    )
    t = ph.target_sinr(s, method=method, **kw)
    lr = t if adaptive == "low-rank" else ph.target_sinr(s, method="low-rank-beta", **kw)
    if detector == "lr-anmf":
        rank = np.minimum(lr.rank, NM - 2)
        stat = ph.detector_statistic_draw(detector, lr.adaptive_sinr, n=NM, K=K, rng=rng, rank=rank)
        thr = np.array([ph.detection_threshold("lr-anmf", PFA, NM, K, rank=int(r)) for r in rank])
    else:
        stat = ph.detector_statistic_draw(detector, t.optimal_sinr, n=NM, K=K, rng=rng)
        thr = ph.detection_threshold(detector, PFA, NM, K)
    return stat > thr, t.adaptive_sinr / t.optimal_sinr


def two_proportion_z(a, b):
    p = (a.sum() + b.sum()) / (a.size + b.size)
    se = math.sqrt(max(p * (1 - p), 1e-12) * (1 / a.size + 1 / b.size))
    return (a.mean() - b.mean()) / se


CASES = [  # (detector, adaptive, K, rcs): optimal SINR 11.5 and 9.3 dB, K = 2NM and 4NM
    (d, a, K, rcs)
    for d, a in (("kelly", "smi"), ("amf", "smi"), ("anmf", "smi"), ("lr-anmf", "low-rank"))
    for K, rcs in ((32, 0.5), (64, 0.3))
]


@pytest.mark.parametrize("detector,adaptive,K,rcs", CASES)
def test_shortcut_matches_the_full_cpi(detector, adaptive, K, rcs):
    d_full, l_full = full_cpi(detector, adaptive, K, rcs, seed=1)
    d_cut, l_cut = shortcut(detector, adaptive, K, rcs, seed=2)
    assert abs(two_proportion_z(d_full, d_cut)) < 3.5, (d_full.mean(), d_cut.mean())
    assert ks_2samp(l_full, l_cut).pvalue > 1e-3, (l_full.mean(), l_cut.mean())
