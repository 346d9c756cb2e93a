"""Detectors and their false-alarm control against closed forms (seeded Monte Carlo).

Tolerances: a Monte Carlo false-alarm rate from T independent trials has binomial standard
error sqrt(p (1 - p) / T); we allow 4 of them (two-sided failure probability 6e-5).
"""

import math

import numpy as np
import pytest
from scipy.special import hyp2f1

import physical as ph


def cn(rng, *shape):
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2)


def beta_scene(n_el=4, m=4, *, gamma_db=-3.0, jammers=()):
    base = ph.Scene(array=ph.ArrayConfig(n_elements=n_el), waveform=ph.WaveformConfig(n_pulses=m))
    return ph.Scene(
        array=base.array,
        waveform=base.waveform,
        platform=ph.PlatformConfig(velocity_mps=50.0 / base.beta),  # beta = 1
        clutter=ph.ClutterConfig(gamma_db=gamma_db),
        jammers=jammers,
    )


def binomial_ok(rate, p, trials, k=4.0):
    return abs(rate - p) <= k * math.sqrt(p * (1 - p) / trials)


def test_detectors_match_explicit_formulas_for_shared_and_per_bin_covariances():
    rng = np.random.default_rng(0)
    n, K, B = 8, 20, 5
    Z = cn(rng, B, K, n)
    R = ph.sample_covariance(Z)
    x = cn(rng, B, n)
    V = ph.steering_vector(0.1, np.array([-0.2, 0.0, 0.3]), n_elements=2, n_pulses=4)
    for Rb in (R, R[0]):
        Ri = np.linalg.inv(Rb) if Rb.ndim == 2 else np.linalg.inv(Rb)
        Ri = np.broadcast_to(Ri, (B, n, n))
        qvx = np.einsum("di,bij,bj->bd", V.conj(), Ri, x)
        qvv = np.real(np.einsum("di,bij,dj->bd", V.conj(), Ri, V))
        qxx = np.real(np.einsum("bi,bij,bj->b", x.conj(), Ri, x))[:, None]
        np.testing.assert_allclose(ph.amf(x, Rb, V), abs(qvx) ** 2 / qvv, rtol=1e-10)
        np.testing.assert_allclose(ph.anmf(x, Rb, V), abs(qvx) ** 2 / (qvv * qxx), rtol=1e-10)
        np.testing.assert_allclose(
            ph.kelly_glrt(x, Rb, V, K=K), abs(qvx) ** 2 / (qvv * (K + qxx)), rtol=1e-10
        )
    # Kelly with R_hat = S/K equals Kelly's form with the unnormalised S
    S = R[0] * K
    Si = np.linalg.inv(S)
    t = abs(V[0].conj() @ Si @ x[0]) ** 2 / (
        np.real(V[0].conj() @ Si @ V[0]) * (1 + np.real(x[0].conj() @ Si @ x[0]))
    )
    np.testing.assert_allclose(ph.kelly_glrt(x[:1], R[0], V[:1], K=K)[0, 0], t, rtol=1e-10)
    # LR-ANMF against the explicit projector
    r = 3
    lam, E = np.linalg.eigh(R[0])
    P = np.eye(n) - E[:, -r:] @ E[:, -r:].conj().T
    expect = abs(np.einsum("di,ij,bj->bd", V.conj(), P, x)) ** 2 / (
        np.real(np.einsum("di,ij,dj->d", V.conj(), P, V))[None]
        * np.real(np.einsum("bi,ij,bj->b", x.conj(), P, x))[:, None]
    )
    np.testing.assert_allclose(ph.lr_anmf(x, R[0], V, rank=r), expect, rtol=1e-10)
    U = np.broadcast_to(E[:, -r:], (B, n, r))
    np.testing.assert_allclose(ph.lr_anmf(x, None, V, subspace=U), expect, rtol=1e-10)


def test_closed_form_thresholds_invert_and_agree_with_second_routes():
    for n, K in ((4, 8), (16, 32), (16, 64)):
        L = K - n + 1
        for p in (1e-2, 1e-4, 1e-6):
            for det in ("anmf", "amf", "kelly"):
                eta = ph.detection_threshold(det, p, n, K)
                np.testing.assert_allclose(
                    ph.false_alarm_probability(det, eta, n=n, K=K), p, rtol=1e-9
                )
            eta = ph.detection_threshold("anmf", p, n, K)
            # Kraut-Scharf hypergeometric form, evaluated by scipy (a second route)
            np.testing.assert_allclose((1 - eta) ** L * hyp2f1(L, L + 1, K + 1, eta), p, rtol=1e-8)
            eta = ph.detection_threshold("amf", p, n, K)
            np.testing.assert_allclose(hyp2f1(L, L + 1, K + 1, -eta / K), p, rtol=1e-8)
    # AMF tends to the known-covariance matched filter, Pfa = exp(-eta), as K -> infinity
    eta = ph.detection_threshold("amf", 1e-3, 8, 100_000)
    assert abs(eta / -math.log(1e-3) - 1) < 1e-3
    np.testing.assert_allclose(
        ph.detection_threshold("lr-anmf", 1e-3, 16, None, rank=7), 1 - 1e-3 ** (1 / 8), rtol=1e-14
    )


def _h0_pfa(R, *, K, trials, p, rng, cut_scale=1.0):
    """Monte Carlo Pfa of ANMF, AMF, Kelly under H0 with training CN(0, R), CUT CN(0, s R)."""
    n = R.shape[0]
    L = np.linalg.cholesky(R)
    V = ph.steering_vector(0.1, 0.25, n_elements=4, n_pulses=n // 4)[None]
    eta = {d: ph.detection_threshold(d, p, n, K) for d in ("anmf", "amf", "kelly")}
    hits = dict.fromkeys(eta, 0)
    for _ in range(trials // 2000):
        Z = cn(rng, 2000, K, n) @ L.T
        x = math.sqrt(cut_scale) * cn(rng, 2000, n) @ L.T
        Rh = ph.sample_covariance(Z)
        hits["anmf"] += int(np.sum(ph.anmf(x, Rh, V) > eta["anmf"]))
        hits["amf"] += int(np.sum(ph.amf(x, Rh, V) > eta["amf"]))
        hits["kelly"] += int(np.sum(ph.kelly_glrt(x, Rh, V, K=K) > eta["kelly"]))
    return {d: h / trials for d, h in hits.items()}


@pytest.mark.slow
def test_false_alarm_rates_follow_closed_forms_and_do_not_depend_on_covariance():
    p, K, trials = 1e-2, 32, 12_000
    s = beta_scene(jammers=(ph.JammerConfig(azimuth_deg=40.0, jnr_db=30.0),))
    R_clutter = ph.interference_covariance(s, 20e3, look_azimuth_deg=5.0)  # cond ~ 1e6
    assert np.linalg.cond(R_clutter) > 1e4
    rng = np.random.default_rng(11)
    for R in (np.eye(16), R_clutter):
        rates = _h0_pfa(R, K=K, trials=trials, p=p, rng=rng)
        for d, rate in rates.items():
            assert binomial_ok(rate, p, trials), (d, rate)


@pytest.mark.slow
def test_anmf_keeps_its_false_alarm_rate_when_the_cell_under_test_is_hotter():
    """Partially homogeneous (compound-Gaussian) clutter: CUT ~ CN(0, tau R), training
    ~ CN(0, R), tau = 10. ANMF is invariant to tau; AMF and Kelly are not."""
    p, K, trials = 1e-2, 32, 10_000
    R = ph.interference_covariance(beta_scene(), 20e3)
    rates = _h0_pfa(R, K=K, trials=trials, p=p, rng=np.random.default_rng(12), cut_scale=10.0)
    assert binomial_ok(rates["anmf"], p, trials)
    assert rates["amf"] > 5 * p
    assert rates["kelly"] > 5 * p


@pytest.mark.slow
def test_lr_anmf_false_alarm_rate_with_right_and_too_small_rank():
    """Clutter of exact rank r = N + beta (M - 1) = 7 (beta = 1) at high CNR, K = 5r."""
    n_el = m = 4
    n = n_el * m
    s = beta_scene(n_el, m, gamma_db=10.0)
    R = ph.interference_covariance(s, 20e3)
    lam = np.linalg.eigvalsh(R)[::-1]
    r = ph.brennan_rank(n_el, m, 1)
    assert r == 7 and lam[r - 1] > 100 and abs(lam[r] - 1) < 1e-6  # clean clutter subspace
    K, p, trials = 5 * r, 1e-2, 20_000
    L = np.linalg.cholesky(R)
    # a hypothesis (vartheta, omega) = (0.3, 0.45) partly outside the clutter subspace
    # (|P v|^2 = 0.41 |v|^2) that overlaps the two weakest clutter eigenvectors, which a rank
    # two too small leaves in P: that clutter then crosses the threshold
    V = ph.steering_vector(0.3, 0.45, n_elements=n_el, n_pulses=m)[None]
    rng = np.random.default_rng(13)
    eta = ph.detection_threshold("lr-anmf", p, n, K, rank=r)
    eta_low = ph.detection_threshold("lr-anmf", p, n, K, rank=r - 2)
    hit = hit_low = 0
    for _ in range(trials // 2000):
        Rh = ph.sample_covariance(cn(rng, 2000, K, n) @ L.T)
        x = cn(rng, 2000, n) @ L.T
        lamh, E = np.linalg.eigh(Rh)
        hit += int(np.sum(ph.lr_anmf(x, None, V, subspace=E[:, :, n - r :]) > eta))
        hit_low += int(np.sum(ph.lr_anmf(x, None, V, subspace=E[:, :, n - r + 2 :]) > eta_low))
    assert binomial_ok(hit / trials, p, trials)
    assert hit_low / trials > 10 * p


@pytest.mark.slow
def test_calibrated_threshold_reaches_1e6_against_closed_forms():
    """Fitted-tail calibration at Pfa = 1e-6 for Kelly (exponential tail of -log(1 - t),
    exact for Kelly) and ANMF (generalised Pareto tail), n = 4, K = 8, checked against the
    closed forms: the true threshold lies in the stated 95 % interval and the achieved Pfa
    is within a factor 3 of 1e-6 (the GPD shape's standard error, ~0.02 from 2000
    exceedances, alone allows a factor (1e4)^0.04 ~ 1.4 at two sigma)."""
    n, K = 4, 8
    V = ph.steering_vector(0.0, 0.0, n_elements=2, n_pulses=2)

    def sampler(kind):
        def draw(rng, size):
            Z = cn(rng, size, K, n)
            x = cn(rng, size, n)
            S = np.swapaxes(Z, 1, 2) @ Z.conj()
            Y = np.linalg.solve(S, np.stack([x, np.broadcast_to(V, x.shape)], axis=2))
            qvx = np.einsum("i,bi->b", V.conj(), Y[:, :, 0])
            qvv = np.real(np.einsum("i,bi->b", V.conj(), Y[:, :, 1]))
            qxx = np.real(np.einsum("bi,bi->b", x.conj(), Y[:, :, 0]))
            return abs(qvx) ** 2 / (qvv * ((1 + qxx) if kind == "kelly" else qxx))

        return draw

    for kind, seed, model in (("kelly", 21, "exponential"), ("anmf", 22, "gpd")):
        cal = ph.calibrate_threshold(
            sampler(kind), 1e-6, rng=np.random.default_rng(seed), tail_model=model, n_bootstrap=40
        )
        true_eta = ph.detection_threshold(kind, 1e-6, n, K)
        assert cal.ci_low <= true_eta <= cal.ci_high, (kind, cal, true_eta)
        achieved = float(ph.false_alarm_probability(kind, cal.threshold, n=n, K=K))
        assert 1e-6 / 3 < achieved < 3e-6, (kind, achieved)


def test_bad_detector_input_gets_clear_errors():
    with pytest.raises(ValueError, match=r"false-alarm probability must lie in \(0, 1\)"):
        ph.detection_threshold("anmf", 1.5, 16, 32)
    with pytest.raises(ValueError, match="needs K >= n"):
        ph.detection_threshold("kelly", 1e-3, 16, 8)
    with pytest.raises(ValueError, match="unknown detector"):
        ph.detection_threshold("glrt2", 1e-3, 16, 32)
    with pytest.raises(ValueError, match="not positive definite"):
        ph.anmf(np.ones((1, 3)), np.diag([1.0, 0.0, 1.0]), np.ones((1, 3)))
    with pytest.raises(ValueError, match="last dimension 3"):
        ph.amf(np.ones((2, 4)), np.eye(3), np.ones((1, 3)))
    with pytest.raises(ValueError, match="rank"):
        ph.lr_anmf(np.ones((1, 3)), np.eye(3), np.ones((1, 3)), rank=5)
