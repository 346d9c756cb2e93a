"""CPI simulation and processing: data statistics, fast path = plain loop, reports, errors."""

import math

import numpy as np
import pytest

import physical as ph
from physical._fast import _cholqr, _eigh_top, subspace_residual, track_subspace


def scene(n_el=4, m=6, **clutter):
    base = ph.Scene(array=ph.ArrayConfig(n_elements=n_el), waveform=ph.WaveformConfig(n_pulses=m))
    return ph.Scene(
        array=base.array,
        waveform=base.waveform,
        platform=ph.PlatformConfig(velocity_mps=50.0 / base.beta, crab_deg=3.0),
        clutter=ph.ClutterConfig(gamma_db=-15.0, **clutter),
        jammers=(ph.JammerConfig(azimuth_deg=-50.0, jnr_db=20.0),),
    )


def test_simulated_bin_has_the_interference_covariance():
    """Whitened sample covariance of T independent draws of one bin ~ I: every entry within
    5/sqrt(T) (an entry's standard deviation is 1/sqrt(T))."""
    s = scene(4, 4, icm="gaussian", icm_velocity_std_mps=0.3)
    R = ph.interference_covariance(s, 25e3, look_azimuth_deg=10.0)
    L = np.linalg.cholesky(R)
    rng = np.random.default_rng(5)
    T = 3000
    X = np.concatenate([
        ph.simulate_cpi(s, first_range_m=25e3, n_bins=1, rng=rng, look_azimuth_deg=10.0).data
        for _ in range(T)
    ])  # fmt: skip
    W = np.linalg.solve(L, X.T)  # whitened snapshots (NM, T)
    C = W @ W.conj().T / T
    assert np.max(np.abs(C - np.eye(16))) < 5 / math.sqrt(T)


def test_compound_gaussian_texture_has_gamma_moments_and_scales_the_clutter():
    nu = 0.8
    s = scene(4, 4, texture_shape=nu)
    cpi = ph.simulate_cpi(s, first_range_m=25e3, n_bins=4000, rng=np.random.default_rng(8))
    tau = cpi.texture
    # Gamma(nu, 1/nu): mean 1, variance 1/nu; CLT bounds with 5 standard errors
    assert abs(tau.mean() - 1) < 5 * math.sqrt(1 / nu / tau.size)
    assert abs(tau.var() * nu - 1) < 0.25
    # clutter power follows the texture: the hottest decile is far above the coldest
    p = np.sum(np.abs(cpi.data) ** 2, axis=1)
    hot, cold = tau > np.quantile(tau, 0.9), tau < np.quantile(tau, 0.1)
    assert p[hot].mean() > 10 * p[cold].mean()


def test_targets_are_injected_with_their_signal_vector():
    s = scene()
    t = ph.TargetConfig(range_bin=3, azimuth_deg=12.0, doppler=0.2, snr_db=30.0)
    a = ph.simulate_cpi(s, first_range_m=25e3, n_bins=6, rng=np.random.default_rng(1))
    b = ph.simulate_cpi(s, first_range_m=25e3, n_bins=6, rng=np.random.default_rng(1), targets=(t,))
    diff = b.data - a.data
    assert np.allclose(diff[[0, 1, 2, 4, 5]], 0)
    el = -math.asin(s.platform.altitude_m / b.ranges_m[3])
    th = 0.5 * math.cos(el) * math.sin(math.radians(12.0))
    v = ph.steering_vector(th, 0.2, n_elements=4, n_pulses=6)
    # Swerling 0: the injected signal is sqrt(SNR) e^{j phi} v
    c = np.vdot(v, diff[3]) / np.vdot(v, v)
    np.testing.assert_allclose(abs(c), 10**1.5, rtol=1e-12)
    np.testing.assert_allclose(diff[3], c * v, atol=1e-9)


def test_training_window_excludes_guard_cells_and_keeps_k_cells():
    for b in (0, 3, 50, 97, 99):
        w = ph.training_window(100, b, K=20, guard_cells=2)
        assert w.size == 20 and np.unique(w).size == 20
        assert np.all(np.abs(w - b) > 2) and w.min() >= 0 and w.max() < 100
    w = ph.training_window(100, 50, K=20, guard_cells=2)
    assert list(w) == list(range(38, 48)) + list(range(53, 63))
    with pytest.raises(ValueError, match="fewer than K"):
        ph.training_window(20, 10, K=20, guard_cells=2)


@pytest.mark.parametrize("rank, refresh", [("auto", 16), (12, 16), ("auto", 0)])
def test_fast_path_gives_the_plain_loop_statistics(rank, refresh):
    """refresh = 0: no tracking (a full eigendecomposition per bin, S still updated)."""
    s = scene(4, 6)
    rng = np.random.default_rng(2)
    targets = (
        ph.TargetConfig(range_bin=70, azimuth_deg=0.0, doppler=0.25, snr_db=0.0),
        ph.TargetConfig(range_bin=73, azimuth_deg=0.0, doppler=0.25, snr_db=0.0),
    )
    cpi = ph.simulate_cpi(s, first_range_m=25e3, n_bins=160, rng=rng, targets=targets)
    kw = dict(
        n_elements=4, n_pulses=6, spatial_freq=0.0, training_cells=48, bins=np.arange(30, 130),
        detectors=("lr-anmf", "anmf", "amf", "kelly"), rank=rank, refresh=refresh,
    )  # fmt: skip
    fast = ph.process_cpi(cpi.data, fast=True, **kw)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    np.testing.assert_array_equal(fast.ranks, plain.ranks)
    if refresh == 0:
        assert fast.eigendecompositions == kw["bins"].size and fast.fallbacks == 0
    for d in kw["detectors"]:
        scale = np.max(plain.statistics[d]) if d == "amf" else 1.0
        assert np.max(np.abs(fast.statistics[d] - plain.statistics[d])) < 1e-9 * scale, d
    assert {(x.range_bin, x.detector) for x in fast.detections} == {
        (x.range_bin, x.detector) for x in plain.detections
    }


def test_process_cpi_reports_a_strong_target_with_its_sinr():
    s = scene(4, 6)
    rng = np.random.default_rng(4)
    t = ph.TargetConfig(range_bin=80, azimuth_deg=0.0, doppler=0.25, snr_db=5.0)
    cpi = ph.simulate_cpi(s, first_range_m=25e3, n_bins=160, rng=rng, targets=(t,))
    res = ph.process_cpi(
        cpi.data, n_elements=4, n_pulses=6, spatial_freq=0.0, training_cells=96,
        bins=np.arange(60, 100), detectors=("anmf", "lr-anmf"), pfa=1e-6,
        dopplers=np.arange(8) / 8 - 0.5,
    )  # fmt: skip
    hits = [d for d in res.detections if d.range_bin == 80 and abs(d.doppler - 0.25) < 1e-12]
    assert {d.detector for d in hits} == {"anmf", "lr-anmf"}
    # the estimate |w^H x|^2 / (w^H R_hat w) - 1 against the clairvoyant optimal SINR:
    R = ph.interference_covariance(s, float(cpi.ranges_m[80]))
    opt = float(ph.optimal_sinr(R, cpi.target_signals[0]))
    for d in hits:
        assert 0.3 * opt < d.sinr_estimate < 1.5 * opt, (d, opt)


def test_a_target_in_the_training_cells_lowers_the_smi_statistic():
    s = scene(4, 6)
    cut = ph.TargetConfig(range_bin=80, azimuth_deg=0.0, doppler=0.25, snr_db=-5.0)
    others = tuple(
        ph.TargetConfig(range_bin=b, azimuth_deg=0.0, doppler=0.25, snr_db=10.0)
        for b in (70, 75, 86, 90)
    )
    kw = dict(n_elements=4, n_pulses=6, spatial_freq=0.0, training_cells=48, bins=np.array([80]),
              detectors=("anmf",), dopplers=np.array([0.25]))  # fmt: skip
    clean = ph.simulate_cpi(s, first_range_m=25e3, n_bins=160, rng=np.random.default_rng(9),
                            targets=(cut,))  # fmt: skip
    dirty = ph.simulate_cpi(s, first_range_m=25e3, n_bins=160, rng=np.random.default_rng(9),
                            targets=(cut, *others))  # fmt: skip
    a = ph.process_cpi(clean.data, **kw).statistics["anmf"][0, 0]
    b = ph.process_cpi(dirty.data, **kw).statistics["anmf"][0, 0]
    assert b < 0.5 * a  # self-nulling: the weights cancel the target's steering direction


def test_process_cpi_bad_input_gets_clear_errors():
    x = np.zeros((100, 24), complex)
    kw = dict(n_elements=4, n_pulses=6, spatial_freq=0.0)
    with pytest.raises(ValueError, match=r"data must be \(B, NM = 24\)"):
        ph.process_cpi(np.zeros((100, 20)), training_cells=48, **kw)
    with pytest.raises(ValueError, match="K = 16 training cells < NM = 24 without loading"):
        ph.process_cpi(x, training_cells=16, detectors=("anmf",), **kw)
    with pytest.raises(ValueError, match="no closed-form threshold"):
        ph.process_cpi(x, training_cells=16, detectors=("anmf",), loading=1.0, **kw)
    with pytest.raises(ValueError, match="rank must lie"):
        ph.process_cpi(x, training_cells=48, rank=30, **kw)
    with pytest.raises(ValueError, match="krylov_blocks must be an integer >= 1, got 0"):
        ph.process_cpi(x, training_cells=48, krylov_blocks=0, **kw)
    with pytest.raises(ValueError, match="unknown detector"):
        ph.process_cpi(x, training_cells=48, detectors=("glrt",), **kw)
    with pytest.raises(ValueError, match="exactly one of snr_db and rcs_m2"):
        ph.TargetConfig(range_bin=1, azimuth_deg=0.0, doppler=0.1)


def _tracking_case():
    s = scene(8, 8)
    rng = np.random.default_rng(12)
    t = ph.TargetConfig(range_bin=120, azimuth_deg=0.0, doppler=0.25, snr_db=5.0)
    cpi = ph.simulate_cpi(s, first_range_m=25e3, n_bins=260, rng=rng, targets=(t,))
    kw = dict(n_elements=8, n_pulses=8, spatial_freq=0.0, training_cells=128,
              bins=np.arange(68, 190), detectors=("lr-anmf", "anmf", "amf", "kelly"))  # fmt: skip
    win = ph.training_window(260, 68, K=128, guard_cells=2)
    kw["rank"] = ph.estimate_rank(np.linalg.eigvalsh(ph.sample_covariance(cpi.data[win])), K=128)
    return cpi, kw


def _max_diff(fast, plain):
    return max(
        np.max(np.abs(fast.statistics[d] - plain.statistics[d]))
        / (np.max(plain.statistics[d]) if d == "amf" else 1.0)
        for d in plain.statistics
    )


@pytest.mark.parametrize("auto", [False, True])
def test_fast_path_tracks_the_subspace_between_bins_and_matches_the_plain_loop(auto):
    """NM = 64, K = 128: the Krylov-enriched Rayleigh-Ritz basis (r + 32 < NM) is in use
    for almost every bin (a full eigh only at the start, every ``refresh`` bins or on a
    failed residual check), and the statistics agree with the per-bin eigh/Cholesky loop;
    with rank="auto" the rank comes from the Ritz values and equals the plain loop's."""
    cpi, kw = _tracking_case()
    if auto:
        kw["rank"] = "auto"
    fast = ph.process_cpi(cpi.data, fast=True, refresh=50, **kw)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    assert np.max(plain.ranks) + 4 * 8 < 64
    np.testing.assert_array_equal(fast.ranks, plain.ranks)
    assert fast.eigendecompositions <= 3 + fast.fallbacks and fast.fallbacks <= 5
    assert plain.eigendecompositions == kw["bins"].size
    assert _max_diff(fast, plain) < 1e-9
    for d in kw["detectors"]:  # the estimated SINR of the reports too
        np.testing.assert_allclose(fast.sinr_estimates[d], plain.sinr_estimates[d],
                                   rtol=1e-6, atol=1e-9)  # fmt: skip
    assert [(x.range_bin, x.detector, x.doppler) for x in fast.detections] == [
        (x.range_bin, x.detector, x.doppler) for x in plain.detections
    ]


def test_residual_check_falls_back_to_a_full_eigendecomposition():
    """One Krylov block is far too little for the weak clutter eigenvectors: with the check
    disabled (a huge tolerance) the tracked subspace drifts and the LR-ANMF statistics are
    visibly wrong; with the default check every such bin falls back to a full eigh and the
    statistics equal the plain loop's."""
    cpi, kw = _tracking_case()
    kw["detectors"] = ("lr-anmf",)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    loose = ph.process_cpi(cpi.data, fast=True, krylov_blocks=1, subspace_tol=1e6, **kw)
    assert loose.fallbacks == 0 and _max_diff(loose, plain) > 1e-6
    checked = ph.process_cpi(cpi.data, fast=True, krylov_blocks=1, **kw)
    assert checked.fallbacks > 0.5 * kw["bins"].size
    assert _max_diff(checked, plain) < 1e-9


def test_fast_path_with_loading_and_strided_bins_matches_the_plain_loop():
    """Diagonal loading (thresholds given) and every third bin under test: 12 cells change
    between consecutive bins (> max_change: a full eigh each bin) and the SMI chunks are
    halved until each bin's extra cells fit."""
    cpi, kw = _tracking_case()
    kw.update(bins=np.arange(68, 190, 3), loading=2.0,
              thresholds={d: 0.5 for d in kw["detectors"]})  # fmt: skip
    fast = ph.process_cpi(cpi.data, fast=True, **kw)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    assert fast.eigendecompositions == kw["bins"].size
    assert _max_diff(fast, plain) < 1e-9


@pytest.mark.parametrize("extra", [0, 10], ids=["full (inverse iteration)", "ritz (dstevd)"])
def test_eigh_top_matches_a_full_hermitian_eigendecomposition(extra):
    """The tracker's Rayleigh-Ritz eigensolver (zhetrd + tridiagonal eigenvalues + inverse
    iteration and back-transformation of the leading vectors only) against numpy's eigh:
    eigenvalues to rounding, the leading eigenvectors spanning the same subspace, the rank
    rule applied."""
    rng = np.random.default_rng(3)
    m, r = 60, 20
    X = rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m))
    Qr, _ = np.linalg.qr(X)
    lam = np.concatenate([np.geomspace(1e6, 10.0, r), rng.uniform(0.0, 2.0, m - r)])
    H = (Qr * lam) @ Qr.conj().T
    H = 0.5 * (H + H.conj().T)
    ev_ref, E = np.linalg.eigh(H)
    # n = m: a full eigendecomposition; n > m: a Rayleigh-Ritz H (the tridiagonal by dstevd)
    ev, Y = _eigh_top(np.asfortranarray(np.tril(H)), rank=r, K=1, n=m + extra, keep=r)
    np.testing.assert_allclose(ev, ev_ref[::-1], rtol=0, atol=1e-9 * lam.max())
    assert Y.shape == (m, r)
    np.testing.assert_allclose(Y.conj().T @ Y, np.eye(r), atol=1e-13)
    Er = E[:, m - r :]
    # same subspace, to the rounding floor of any backward-stable eigensolver: angles
    # ~ eps ||H|| / gap (gap = 10 - 2 between the r-th and the (r+1)-th eigenvalue)
    floor = np.finfo(float).eps * lam.max() / 8.0
    assert np.linalg.norm(Y - Er @ (Er.conj().T @ Y)) < 10 * floor
    np.testing.assert_allclose(H @ Y, Y * ev[:r], atol=1e-9 * lam.max())
    # rank above the allowed growth: refused
    assert _eigh_top(np.asfortranarray(np.tril(H)), rank=r, K=1, n=m + extra, keep=r - 1)[1] is None


@pytest.mark.parametrize("case", ["one block", "splits", "clustered", "most vectors"])
def test_tridiagonal_top_vectors_match_divide_and_conquer(case):
    """The r leading tridiagonal eigenvectors by inverse iteration (dstein, one block) against
    dstevd's (all vectors): the same vectors up to sign, orthonormal; a T that splits (an
    off-diagonal 0) and a cluster of equal leading eigenvalues (dstein reorthogonalises
    within it; the subspace is what is unique) and r over INVERSE_ITERATION_MAX_SHARE of m
    (dstevd instead) included."""
    from scipy.linalg.lapack import dsterf, dstevd

    from physical._fast import _tridiagonal_top

    rng = np.random.default_rng(11)
    m, r = 90, 60 if case == "most vectors" else 12  # 60 of 90: dstevd's share
    d, e = rng.uniform(-1.0, 1.0, m), rng.uniform(0.1, 1.0, m - 1)
    d[m - r :] += np.geomspace(1e4, 20.0, r)  # a clutter-like top of the spectrum
    d[m - r :] += 30.0 * np.arange(r)  # distinct (no cluster below rounding)
    if case == "splits":
        e[40] = 0.0
    if case == "clustered":  # T = Q diag(lam) Q^T with a 4-fold top eigenvalue, tridiagonalised
        lam = np.concatenate([rng.uniform(0.0, 1.0, m - r), np.geomspace(1e4, 20.0, r)])
        lam[-4:] = 1e4
        Q, _ = np.linalg.qr(rng.standard_normal((m, m)))
        from scipy.linalg import hessenberg

        Tm = hessenberg((Q * lam) @ Q.T)
        d, e = np.diag(Tm).copy(), np.diag(Tm, -1).copy()
    w, _ = dsterf(d, e)
    _, Z, _ = dstevd(d, e, compute_v=1)
    Y = _tridiagonal_top(d, e, w, r)
    Zr = Z[:, m - r :][:, ::-1]
    np.testing.assert_allclose(Y.T @ Y, np.eye(r), atol=1e-12)
    floor = np.finfo(float).eps * 1e4 / 10.0  # eps ||T|| / gap
    assert np.linalg.norm(Y - Zr @ (Zr.T @ Y)) < 10 * floor * r
    if case != "clustered":  # distinct eigenvalues: each vector up to its sign
        np.testing.assert_allclose(np.abs(np.sum(Y * Zr, axis=0)), 1.0, atol=1e-10)


@pytest.mark.parametrize("case", ["plain", "nearly_in_span", "ill_conditioned"])
def test_cholqr_gives_an_orthonormal_basis_orthogonal_to_the_previous_columns(case):
    """Block Lanczos step: one projection pass, a second when a column lost > 90 % of its
    norm, Cholesky QR, Householder when the block is ill-conditioned. Checked: K^H K = I,
    Q^H K = 0 and span K = span of the projected block, to rounding."""
    rng = np.random.default_rng(4)
    n, q, a = 128, 30, 4
    Q, _ = np.linalg.qr(rng.standard_normal((n, q)) + 1j * rng.standard_normal((n, q)))
    Q = np.asfortranarray(Q)
    W0 = rng.standard_normal((n, a)) + 1j * rng.standard_normal((n, a))
    if case == "nearly_in_span":  # 1e-6 of the norm outside span Q
        W0 = Q @ (rng.standard_normal((q, a)) * 1e3) + 1e-3 * W0
    elif case == "ill_conditioned":  # two columns nearly parallel after projection
        W0[:, 3] = W0[:, 2] + 1e-7 * W0[:, 3]
    Qh = Q.conj().T.copy()
    C = Qh @ W0
    Kb = _cholqr(np.array(W0 - Q @ C), C, Q, Qh)
    np.testing.assert_allclose(Kb.conj().T @ Kb, np.eye(a), atol=1e-13)
    assert np.max(np.abs(Qh @ Kb)) < 1e-13
    P = W0 - Q @ (Qh @ W0)  # the block to span, projected exactly (twice)
    P = P - Q @ (Qh @ P)
    Pn = P / np.linalg.norm(P, axis=0)
    # span: to rounding over the smallest singular value of the block (1e-7 when ill-posed)
    tol = 1e-6 if case == "ill_conditioned" else 1e-12
    assert np.linalg.norm(Pn - Kb @ (Kb.conj().T @ Pn)) < tol


def _invariant_case(r, n=64, a=4):
    """S0 with r clutter eigenvalues 1e5 .. 1e3 over unit noise, U its r leading
    eigenvectors (invariant for S0), and S = S0 + A A^H for a cells entering."""
    rng = np.random.default_rng(7)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n)))
    lam = np.concatenate([np.geomspace(1e5, 1e3, r), np.ones(n - r)])
    S0 = (Q * lam) @ Q.conj().T
    A = 0.3 * (rng.standard_normal((n, a)) + 1j * rng.standard_normal((n, a)))
    return S0 + A @ A.conj().T, Q[:, :r], lam[:r], A, np.ones(a)


def test_track_subspace_names_its_outcome():
    """One result type for the three outcomes: tracked (the Ritz pairs of S: its leading
    eigenvalues to 1e-9, the same subspace), no room for a Krylov block, rank leaving the
    tracked range (a fixed rank above r + a)."""
    r = 6
    S, U, theta, A, c = _invariant_case(r)
    step = track_subspace(S, U, theta, A, c, blocks=8, rank=r, K=1)
    assert step.outcome == "tracked" and step.U.shape == (64, r)
    ev, E = np.linalg.eigh(S)
    np.testing.assert_allclose(step.theta, ev[::-1][:r], rtol=1e-9)
    assert step.lam_next <= ev[::-1][r] * (1 + 1e-9)  # Ritz values interlace from below
    Er = E[:, -r:]
    assert np.linalg.norm(Er - step.U @ (step.U.conj().T @ Er)) < 1e-8
    too_wide = track_subspace(S, U, theta, A, c, blocks=8, rank=r + 5, K=1)
    assert too_wide.outcome == "rank-left" and too_wide.U is None
    S, U, theta, A, c = _invariant_case(58)  # (64 - 58) // 4 - 1 = 0 blocks fit
    full = track_subspace(S, U, theta, A, c, blocks=8, rank=58, K=1)
    assert full.outcome == "no-room" and full.U is None and full.lam_next is None


def test_subspace_residual_carries_the_extra_columns_through_the_product_with_s():
    S, _, _, A, _ = _invariant_case(6)
    ev, E = np.linalg.eigh(S)
    U, theta = E[:, ::-1][:, :6], ev[::-1][:6]
    res = subspace_residual(S, U, theta, ev[::-1][6], extra=A)
    assert res.estimate < 1e-12  # exact eigenvectors: nothing above the rounding floor
    np.testing.assert_allclose(res.S_extra, S @ A, rtol=1e-12)
    assert subspace_residual(S, U, theta, ev[::-1][6]).S_extra is None
    empty = subspace_residual(S, U[:, :0], theta[:0], 1.0, extra=A)
    assert empty.estimate == 0.0 and np.allclose(empty.S_extra, S @ A)


@pytest.mark.parametrize("detector", ["lr-anmf", "anmf", "amf", "kelly"])
def test_fast_path_matches_the_plain_loop_for_each_detector_alone(detector):
    """Each detector on its own (the SMI chunks without the LR-ANMF's S, the tracker without
    the SMI path's S_C): statistics, SINR estimates, ranks and reports as the plain loop."""
    cpi, kw = _tracking_case()
    kw["detectors"] = (detector,)
    fast = ph.process_cpi(cpi.data, fast=True, **kw)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    assert _max_diff(fast, plain) < 1e-9
    np.testing.assert_allclose(fast.sinr_estimates[detector], plain.sinr_estimates[detector],
                               rtol=1e-6, atol=1e-9)  # fmt: skip
    if detector == "lr-anmf":
        np.testing.assert_array_equal(fast.ranks, plain.ranks)
        assert fast.eigendecompositions <= 3 + fast.fallbacks
    else:
        assert fast.refactorisations < plain.refactorisations / 10
    assert [(x.range_bin, x.doppler) for x in fast.detections] == [
        (x.range_bin, x.doppler) for x in plain.detections
    ]
    scale = np.max(plain.statistics[detector]) if detector == "amf" else 1.0
    got, ref = ([x.statistic for x in r.detections] for r in (fast, plain))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * scale)


def test_fast_path_with_loading_and_consecutive_bins_tracks_and_matches_the_plain_loop():
    """Loaded SMI (R_hat + 2 I) and the loaded S under the tracker (consecutive bins: the
    subspace is tracked, not re-decomposed), rank "auto"."""
    cpi, kw = _tracking_case()
    kw.update(loading=2.0, rank="auto", thresholds={d: 0.5 for d in kw["detectors"]})
    fast = ph.process_cpi(cpi.data, fast=True, **kw)
    plain = ph.process_cpi(cpi.data, fast=False, **kw)
    np.testing.assert_array_equal(fast.ranks, plain.ranks)
    assert fast.eigendecompositions <= 3 + fast.fallbacks
    assert _max_diff(fast, plain) < 1e-9


def test_closed_form_thresholds_are_the_detectors_and_follow_pfa_and_k():
    """The thresholds process_cpi reports (cached per setting) are detection_threshold's, and
    a change of pfa or K changes them."""
    x = np.random.default_rng(0).standard_normal((120, 24)) + 0j
    kw = dict(n_elements=4, n_pulses=6, spatial_freq=0.0, bins=np.arange(60, 62),
              detectors=("anmf", "amf", "kelly", "lr-anmf"), rank=5)  # fmt: skip
    for pfa, K in ((1e-6, 48), (1e-4, 48), (1e-6, 64), (1e-6, 48)):
        thr = ph.process_cpi(x, training_cells=K, pfa=pfa, **kw).thresholds
        for d in kw["detectors"]:
            ref = ph.detection_threshold(d, pfa, 24, K, rank=5 if d == "lr-anmf" else None)
            assert thr[d] == ref, (d, pfa, K)
