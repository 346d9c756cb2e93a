"""The cheap fidelity's law for a cell whose training cells hold another target
(physical.contaminated_draw) against the full CPI (physical.process_window) on the same
layout: one target at the window's centre, a second target in its training cells.

Seeded two-sample tests (as tests/physical/test_shortcut.py): detection probabilities by a
two-proportion z-test at |z| < 3.5, SINR losses by a two-sample KS test at p > 1e-3. The
SMI detectors and weights are exact (Bartlett + Woodbury); the low-rank path is the
approximation of the module doc, tested where its rank rule is clear (a contaminant well
above the rank threshold, or far below it). Bartlett's factor against an independent law:
1 / (e^H W^-1 e) ~ Gamma(dof - n + 1, 1) for W ~ CW_n(dof, I).
"""

import math

import numpy as np
import pytest
from scipy.stats import gamma, ks_2samp, kstest

import physical as ph

N, M = 4, 4
NM = N * M
PFA = 1e-3
TRIALS = 300
G = 2


def _scene():
    return ph.Scene(
        array=ph.ArrayConfig(n_elements=N),
        waveform=ph.WaveformConfig(n_pulses=M),
        platform=ph.PlatformConfig(velocity_mps=50.0),
        clutter=ph.ClutterConfig(gamma_db=-10.0, n_patches=90),
    )


def _targets(s, entry, rng, rcs, rcs_c, vel_c):
    kw = dict(range_m=30e3, method="optimal", covariances=[entry], matched=True, rng=rng)
    t = ph.target_sinr(s, azimuth_deg=5.0, radial_velocity_mps=40.0, rcs_m2=rcs, **kw)
    c = ph.target_sinr(s, azimuth_deg=3.0, radial_velocity_mps=vel_c, rcs_m2=rcs_c, **kw)
    return t, c


def _wt(t, b):
    return ph.WindowTarget(
        b, t.signal[0], t.signal[0], t.steering[0], float(t.spatial_freq), float(t.doppler)
    )


def full_cpi(detector, adaptive, K, rcs, rcs_c, vel_c, seed):
    s = _scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(seed)
    half = ph.window_bins(K, G, 0)
    det, loss = [], []
    for _ in range(TRIALS):
        t, c = _targets(s, entry, rng, rcs, rcs_c, vel_c)
        (o, _), _ = ph.process_window(
            entry,
            2 * half + 1,
            [_wt(t, half), _wt(c, half + G + 3)],  # c in t's training cells
            n_elements=N,
            n_pulses=M,
            training_cells=K,
            guard_cells=G,
            margin=0,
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


def shortcut(detector, adaptive, K, rcs, rcs_c, vel_c, seed):
    s = _scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(seed)
    det, loss = [], []
    for _ in range(TRIALS):
        t, c = _targets(s, entry, rng, rcs, rcs_c, vel_c)
        d = ph.contaminated_draw(
            entry,
            detector=detector,
            adaptive=adaptive,
            steering=t.steering[0],
            echo=t.signal[0],
            mean_signal=t.signal[0],
            training_echoes=c.signal,
            K=K,
            rank="auto",
            fluctuation=1.0,
            rng=rng,
        )
        rank = d.rank if detector == "lr-anmf" else None
        det.append(d.statistic > ph.detection_threshold(detector, PFA, NM, K, rank=rank))
        loss.append(d.sinr / t.optimal_sinr)
    return np.array(det), np.array(loss)


def two_proportion_z(a, b):
    p = (a.sum() + b.sum()) / (a.size + b.size)
    se = math.sqrt(max(p * (1 - p), 1e-12) * (1 / a.size + 1 / b.size))
    return (a.mean() - b.mean()) / se


# (detector, adaptive, K, rcs, contaminant rcs, its radial velocity): the target's optimal
# SINR 11.5 dB (rcs 0.5) or 9.2 dB (0.3); the contaminant 30.6 dB at another Doppler
# (-20 m/s), 31.5 dB at the target's (40 m/s: the weights null the target), or -46 dB
CASES = [
    (d, "smi", K, rcs, rc, vc)
    for d in ("kelly", "amf", "anmf")
    for K, rcs, rc, vc in ((32, 0.5, 50.0, -20.0), (64, 0.3, 50.0, -20.0), (32, 0.5, 50.0, 40.0))
] + [
    ("lr-anmf", "low-rank", K, rcs, rc, vc)
    for K, rcs, rc, vc in ((32, 0.5, 50.0, -20.0), (64, 0.3, 50.0, -20.0), (32, 0.5, 1e-6, -20.0))
]


@pytest.mark.parametrize("detector,adaptive,K,rcs,rcs_c,vel_c", CASES)
def test_contaminated_law_matches_the_full_cpi(detector, adaptive, K, rcs, rcs_c, vel_c):
    d_full, l_full = full_cpi(detector, adaptive, K, rcs, rcs_c, vel_c, seed=1)
    d_cut, l_cut = shortcut(detector, adaptive, K, rcs, rcs_c, vel_c, seed=2)
    assert abs(two_proportion_z(d_full, d_cut)) < 3.5, (d_full.mean(), d_cut.mean())
    assert ks_2samp(l_full, l_cut).pvalue > 1e-3, (l_full.mean(), l_cut.mean())


def test_a_contaminant_at_the_targets_doppler_costs_more_than_one_elsewhere():
    """Physics, not only agreement: the SMI weights null a training-cell target at the
    target's own angle-Doppler (self-nulling), not one at another Doppler."""
    _, same = shortcut("kelly", "smi", 32, 0.5, 50.0, 40.0, seed=3)
    _, other = shortcut("kelly", "smi", 32, 0.5, 50.0, -20.0, seed=3)
    assert np.mean(same) < 0.1 < 0.4 < np.mean(other)


def test_bartlett_factor_has_the_wishart_law():
    rng = np.random.default_rng(0)
    n, dof = 6, 9
    q = []
    for _ in range(2000):
        T = ph.bartlett_wishart_factor(n, dof, rng)
        u = np.linalg.solve(T, np.eye(n)[:, 2])  # e^H W^-1 e = |T^-1 e|^2
        q.append(1.0 / np.sum(np.abs(u) ** 2))
    assert kstest(q, gamma(dof - n + 1).cdf).pvalue > 1e-3
    with pytest.raises(ValueError, match="dof >= n"):
        ph.bartlett_wishart_factor(5, 4, rng)


def _qr_block(K, r, c, rng):
    """The reference: the cells' block of I - P from a K x r Gaussian's QR (P onto its span)."""
    G = rng.standard_normal((K, r)) + 1j * rng.standard_normal((K, r))
    Gq, _ = np.linalg.qr(G)
    return np.eye(c) - Gq[:c] @ Gq[:c].conj().T


def _functionals(M):
    f = {"m00": M[0, 0].real, "det": float(np.linalg.det(M).real)}
    if M.shape[0] > 1:
        e = np.array([1.0, 1j, -0.5][: M.shape[0]])
        f |= {
            "re_m01": M[0, 1].real,
            "abs2_m01": abs(M[0, 1]) ** 2,
            "e^H M e": float(np.real(e.conj() @ M @ e)),
        }
    return f


@pytest.mark.parametrize("K, r, c", [(64, 10, 2), (40, 2, 3), (50, 7, 1), (30, 0, 2)])
def test_cells_complement_factor_has_the_law_of_the_qr_projection(K, r, c):
    """R^H R (the O(c^3) draw) against the QR of a K x r Gaussian: a two-sample KS test per
    functional (entries, a fixed quadratic form, the determinant), and both against the
    closed forms M_00 ~ Beta(K - r, r) and det M ~ prod_i Beta(K - r - i, r), i < c (complex
    Wilks' Lambda); every test at p > 1e-3 (30 tests over the three cases with r > 0:
    family-wise size <= 3 %; seeded, so a pass is reproducible); r = 0 gives I."""
    from scipy.stats import beta

    rng = np.random.default_rng(11)
    if r == 0:  # nothing projected: I (to rounding)
        assert np.allclose(_gram(ph.cells_complement_factor(K, r, c, rng)), np.eye(c))
        return
    n_draws = 3000
    new = [_functionals(_gram(ph.cells_complement_factor(K, r, c, rng))) for _ in range(n_draws)]
    ref = [_functionals(_qr_block(K, r, c, rng)) for _ in range(n_draws)]
    for key in new[0]:
        a, b = np.array([d[key] for d in new]), np.array([d[key] for d in ref])
        assert ks_2samp(a, b).pvalue > 1e-3, key
    for draws in (new, ref):
        m00 = np.array([d["m00"] for d in draws])
        assert kstest(m00, beta(K - r, r).cdf).pvalue > 1e-3
        det = np.array([d["det"] for d in draws])
        wilks = np.prod([rng.beta(K - r - i, r, size=20000) for i in range(c)], axis=0)
        assert ks_2samp(det, wilks).pvalue > 1e-3


def _gram(R):
    return R.conj().T @ R
