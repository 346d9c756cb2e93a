"""physical.process_window: its data are CN(0, R_u) (or compound-Gaussian with the scene's
texture), its statistics are process_cpi's, its SINR is the weights' on the true R_u."""

import numpy as np
import pytest

import physical as ph

N, M = 4, 4
NM = N * M


def _scene(texture=None):
    return ph.Scene(
        array=ph.ArrayConfig(n_elements=N),
        waveform=ph.WaveformConfig(n_pulses=M),
        platform=ph.PlatformConfig(velocity_mps=50.0),
        clutter=ph.ClutterConfig(gamma_db=-10.0, n_patches=90, texture_shape=texture),
        jammers=(ph.JammerConfig(azimuth_deg=30.0, jnr_db=20.0),),
    )


def _window(texture, n_bins, seed):
    s = _scene(texture)
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    kw = dict(
        n_elements=N,
        n_pulses=M,
        training_cells=32,
        guard_cells=2,
        margin=1,
        detector="kelly",
        adaptive="smi",
        rank="auto",
        loading=0.0,
        pfa=1e-3,
        rng=np.random.default_rng(seed),
        texture_shape=texture,
        scene=s,
        look_azimuth_deg=5.0,
    )
    v = ph.steering_vector(0.05, 0.2, n_elements=N, n_pulses=M)
    t = ph.WindowTarget(n_bins // 2, 3 * v, 3 * v, v, 0.05, 0.2)
    return entry, t, ph.process_window(entry, n_bins, [t], **kw)


@pytest.mark.parametrize("texture", [None, 2.0])
def test_whitened_power_has_its_closed_form_mean_and_variance(texture):
    """||L^-1 x||^2 per bin: mean NM; variance E tr((tau C + J)^2) + Var(tau) tr(C)^2 with C, J
    the whitened clutter and jammer-plus-noise covariances (tau = 1 without texture)."""
    entry, t, (_, data) = _window(texture, 20001, seed=3)
    data = np.delete(data, t.bin, axis=0)
    y = np.linalg.solve(entry.cholesky, data.T)
    p = np.sum(np.abs(y) ** 2, axis=0)
    W = np.linalg.inv(entry.cholesky)
    Rc = ph.clutter_covariance(_scene(texture), entry.range_m, look_azimuth_deg=5.0)
    C = W @ Rc @ W.conj().T
    J = np.eye(NM) - C
    e2, var_tau = (1.0, 0.0) if texture is None else (1 + 1 / texture, 1 / texture)
    var = np.real(
        e2 * np.trace(C @ C) + 2 * np.trace(C @ J) + np.trace(J @ J) + var_tau * np.trace(C) ** 2
    )
    assert abs(p.mean() - NM) < 5 * np.sqrt(var / p.size)
    # the variance estimate: relative error ~ sqrt((kurtosis - 1) / n), a few % here
    assert p.var() == pytest.approx(var, rel=0.12)


def test_outcome_is_process_cpis_and_the_weights_sinr():
    entry, t, (outs, data) = _window(None, 101, seed=4)
    (o,) = outs
    ref = ph.process_cpi(
        data,
        n_elements=N,
        n_pulses=M,
        spatial_freq=0.05,
        training_cells=32,
        guard_cells=2,
        bins=o.bins,
        dopplers=np.array([0.2]),
        detectors=("kelly",),
        pfa=1e-3,
        fast=False,
    )
    np.testing.assert_allclose(o.statistics, ref.statistics["kelly"][:, 0], rtol=1e-9)
    assert np.all(o.thresholds == ref.thresholds["kelly"])
    win = ph.training_window(101, t.bin, K=32, guard_cells=2)
    w = ph.smi_weights(ph.sample_covariance(data[win]), t.steering)
    assert o.sinr == pytest.approx(float(ph.adaptive_sinr(entry.covariance, w, t.mean_signal)))
    assert o.detected == bool(o.statistics[1] > o.thresholds[1])


@pytest.mark.parametrize("positions", [(60, 68, 140), (60, 61, 140)])
def test_lr_anmf_targets_of_one_window_get_process_cpis_statistics(positions):
    """Targets with disjoint cuts go through one process_cpi call (S updated between them);
    overlapping cuts (60, 61) one call each: either way each target's statistics, ranks
    and weights' SINR are those of process_cpi's plain loop steered to it alone."""
    s = _scene()
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    targets = []
    for j, b in enumerate(positions):
        u, om = 0.05 + 0.02 * j, 0.2 - 0.1 * j
        v = ph.steering_vector(u, om, n_elements=N, n_pulses=M)
        targets.append(ph.WindowTarget(b, 3 * v, 3 * v, v, u, om))
    kw = dict(n_elements=N, n_pulses=M, training_cells=32, guard_cells=2)
    outs, data = ph.process_window(
        entry, 200, targets, margin=1, detector="lr-anmf", adaptive="low-rank", rank="auto",
        loading=0.0, pfa=1e-3, rng=np.random.default_rng(5), **kw,
    )  # fmt: skip
    for t, o in zip(targets, outs, strict=True):
        ref = ph.process_cpi(
            data, spatial_freq=t.spatial_freq, bins=o.bins, dopplers=np.array([t.doppler]),
            detectors=("lr-anmf",), rank="auto", pfa=1e-3, fast=False, keep_subspaces=True,
            **kw,
        )  # fmt: skip
        np.testing.assert_allclose(o.statistics, ref.statistics["lr-anmf"][:, 0], rtol=1e-9)
        np.testing.assert_array_equal(o.ranks, ref.ranks)
        U = ref.subspaces[list(o.bins).index(t.bin)]
        w = ph.low_rank_weights(None, t.steering, subspace=U)
        assert o.sinr == pytest.approx(
            float(ph.adaptive_sinr(entry.covariance, w, t.mean_signal)), rel=1e-8
        )
