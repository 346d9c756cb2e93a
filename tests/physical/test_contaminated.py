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


@pytest.mark.parametrize("upper", [False, True])
def test_bartlett_factor_orientations_have_the_wishart_law(upper):
    """Both factors (lower, and the upper one the low-rank law multiplies with LAPACK's
    triangular product) against closed forms of W = T T^H ~ CW_n(dof, I): the first and the
    last diagonal entries ~ Gamma(dof), 1 / (e^H W^-1 e) ~ Gamma(dof - n + 1); KS p > 1e-3
    (6 tests)."""
    rng = np.random.default_rng(5)
    n, dof = 6, 9
    w00, wnn, q = [], [], []
    for _ in range(2000):
        T = ph.bartlett_wishart_factor(n, dof, rng, upper=upper)
        tri = np.triu(T) if upper else np.tril(T)
        assert np.array_equal(T, tri) and (T.flags.f_contiguous or not upper)
        W = T @ T.conj().T
        w00.append(W[0, 0].real)
        wnn.append(W[-1, -1].real)
        q.append(1.0 / np.linalg.inv(W)[2, 2].real)
    assert kstest(w00, gamma(dof).cdf).pvalue > 1e-3
    assert kstest(wnn, gamma(dof).cdf).pvalue > 1e-3
    assert kstest(q, gamma(dof - n + 1).cdf).pvalue > 1e-3


def _reference_low_rank(entry, v, s, E, K, rng):
    """The low-rank law of the module doc drawn the direct way: the complement's K - r0 - c
    echo-free cells as Gaussian data, the contaminated cells mixed by a square root of
    (I - P)[cells, cells] from the QR of a K x r0 Gaussian, R_hat from the data, its
    eigenvectors above the rank threshold, the weights' SINR on the true R_u (the
    unwhitened formula) times the Beta(K - r0 + 1, r0) loss. Returns (SINR, rank)."""
    from physical.adaptive import rank_threshold

    lam, U, _ = entry.eigen()
    n, c = v.size, E.shape[0]
    r0 = min(ph.asymptotic_rank(lam, K), n - 2)
    m = n - r0
    Un, d = U[:, :m], np.sqrt(lam[:m])
    M = _qr_block(K, r0, c, rng)
    Rm = np.linalg.cholesky(M).conj().T  # Rm^H Rm = M
    cn = lambda *shape: (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / 2**0.5  # noqa: E731
    X = np.column_stack(
        [d[:, None] * cn(m, K - r0 - c), Un.conj().T @ (Rm @ E).T + d[:, None] * cn(m, c)]
    )
    mu, Vc = np.linalg.eigh(X @ X.conj().T / K)
    spikes = Un @ Vc[:, mu > rank_threshold(n, K)]
    r = min(r0 + spikes.shape[1], n - 2)
    Q = np.column_stack([U[:, n - r0 :], spikes])[:, :r]
    w = v - Q @ (Q.conj().T @ v)
    sinr = abs(np.vdot(w, s)) ** 2 / np.vdot(w, entry.covariance @ w).real
    return sinr * rng.beta(K - r0 + 1, r0), r


@pytest.mark.parametrize("c, amp", [(1, 3.7), (2, 2.7)])
def test_batched_low_rank_law_matches_the_direct_draw(c, amp):
    """physical.contaminated_draws (all cells' draws together: upper Bartlett factors,
    LAPACK's triangular product, the Cholesky inertia test) against the direct draw of the
    same law (_reference_low_rank), 1500 cells a side at NM = 16, K = 32, contaminants near
    the target's angle-Doppler at an amplitude per element that makes a sample spike about
    as likely as not: the frequency of a spike (two-proportion |z| < 3.5), the rank's mean
    (|z| < 3.5) and the SINR's law (KS p > 1e-3)."""
    s = _scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(7)
    t, _ = _targets(s, entry, rng, 0.5, 1.0, -20.0)
    v, sig = t.steering[0], t.signal[0]
    k = np.arange(NM)
    E = amp * np.exp(2j * np.pi * (0.07 * k[None, :] + rng.uniform(0, 1, (c, 1))))
    K, trials = 32, 1500
    ref = [_reference_low_rank(entry, v, sig, E, K, rng) for _ in range(trials)]
    d = ph.contaminated_draws(
        [entry] * trials,
        detector="lr-anmf",
        adaptive="low-rank",
        steering=np.tile(v, (trials, 1)),
        echo=np.tile(sig, (trials, 1)),
        mean_signal=np.tile(sig, (trials, 1)),
        training_echoes=[E] * trials,
        K=K,
        rank="auto",
        fluctuation=np.ones(trials),
        rng=rng,
    )
    r0 = min(ph.asymptotic_rank(entry.eigen()[0], K), NM - 2)
    ref_rank = np.array([r for _, r in ref])
    spike_ref, spike_new = ref_rank > r0, d.rank > r0
    assert 0.2 < spike_ref.mean() < 0.8, spike_ref.mean()  # the case has power
    assert abs(two_proportion_z(spike_ref, spike_new)) < 3.5
    se = math.sqrt((ref_rank.var() + d.rank.var()) / trials)
    assert abs(ref_rank.mean() - d.rank.mean()) < 3.5 * se
    assert ks_2samp([x for x, _ in ref], d.sinr).pvalue > 1e-3
