"""The engine runs physical's radar physics and the scenario's processor (issue 16, 1-2).

* the per-target SNR and optimal SINR of a dwell are physical.target_snr and
  s^H R_u^-1 s of physical.interference_covariance, off broadside, for the full and the
  spoiled (N_tx = N/2) transmit aperture; the spoiled beam's on-look SNR is N_tx/N of the
  full one (closed form of the two-way pattern);
* in the full-CPI fidelity the statistics each dwell logs are physical.process_cpi's on the
  dwell's data (recomputed here by its plain loop, a second algorithm), and the named
  detector is the one that ran: "kelly" and "lr-anmf" give different runs.
"""

import functools
import math

import numpy as np
import pytest

import physical
from sim import load_scenario
from sim.engine.engine import Engine
from sim.engine.targets import target_geometry
from sim.log.run_topics import EpochLogger

SMALL = "scenarios/test-small.toml"


def _engine(*overrides):
    return Engine(load_scenario(SMALL, overrides=list(overrides)))


def _lit(eng, mode, fidelity="cheap", seed=0):
    """(state, geometry, [(look, return)]) for every target a beam of ``mode`` lights."""
    st = eng.scene.state()
    g = target_geometry(st, eng.radar)
    out = []
    for look in eng.physics.beam_grid(mode):
        rets, _ = eng.physics.dwell(
            st,
            g,
            mode=mode,
            look_rad=float(look),
            range_window_m=None,
            fidelity=fidelity,
            rng=np.random.default_rng(seed),
        )
        out += [(float(look), r) for r in rets]
    return st, g, out


@pytest.mark.parametrize("mode_name", ["fine_scan", "coarse_scan"])
def test_snr_and_optimal_sinr_are_physicals(mode_name):
    eng = _engine()
    mode = eng.action_labels.index(mode_name)
    st, g, lit = _lit(eng, mode)
    assert lit
    scene = eng.physics.scenes[mode]
    assert scene.n_tx == eng.modes[mode].tx_elements
    off = 0
    for look, r in lit:
        k = r.index
        snr = physical.target_snr(
            scene,
            range_m=g.range_m[k],
            rcs_m2=st.target_rcs_m2[k],
            azimuth_deg=math.degrees(g.azimuth_rad[k]),
            look_azimuth_deg=math.degrees(look),
            elevation_deg=math.degrees(g.elevation_rad[k]),
        )
        assert r.snr == pytest.approx(snr, rel=1e-12)
        off += abs(math.degrees(look - g.azimuth_rad[k])) > 1.0
        # optimal SINR from R_u built here, matched steering (ideal array)
        ring = max(
            round(g.range_m[k] / eng.radar.ring_spacing_m) * eng.radar.ring_spacing_m,
            1.05 * eng.radar.scene.platform.altitude_m,
        )
        cache = eng.physics._cache(
            mode,
            eng.physics._gamma_db(ring, look),
            tuple(
                (round(float(a), 1), float(j))
                for a, j, on in zip(
                    st.jammer_azimuth_deg, st.jammer_jnr_db, st.jammer_on, strict=True
                )
                if on
            ),
        )
        sc = cache.scene
        ring_m = cache.get(ring, look_azimuth_deg=math.degrees(look)).range_m
        R = physical.interference_covariance(sc, ring_m, look_azimuth_deg=math.degrees(look))
        om = physical.radial_velocity_to_doppler(sc, -g.range_rate_mps[k])
        v = physical.steering_vector(
            g.spatial_freq[k], om, n_elements=8, n_pulses=eng.modes[mode].n_pulses
        )
        assert r.sinr_opt == pytest.approx(
            float(physical.optimal_sinr(R, v, target_power=snr)), rel=1e-6
        )
    assert off > 0  # some returns are off the look direction (pattern loss exercised)


def test_spoiled_beam_has_n_tx_over_n_of_the_on_look_gain():
    eng = _engine()
    fine, coarse = (
        eng.physics.scenes[eng.action_labels.index(m)] for m in ("fine_scan", "coarse_scan")
    )
    kw = dict(range_m=30e3, rcs_m2=1.0, azimuth_deg=20.0, look_azimuth_deg=20.0)
    p_ratio = coarse.waveform.peak_power_w / fine.waveform.peak_power_w
    ratio = physical.target_snr(coarse, **kw) / physical.target_snr(fine, **kw) / p_ratio
    assert ratio == pytest.approx(coarse.n_tx / fine.n_tx, rel=1e-12)
    # first null of the spoiled pattern at 1/N_tx from the look
    u0 = float(physical.look_spatial_frequency(coarse, 30e3, 0.0))
    null = physical.pattern_gain(coarse, np.array(0.0), np.array(u0 + 1 / coarse.n_tx), u0)
    assert float(null) < 1e-20


@pytest.fixture(scope="module")
def full_runs():
    out = {}
    for det in ("lr-anmf", "kelly"):
        eng = _engine(f'radar.processing.detector="{det}"', 'run.fidelity="full_cpi"')
        eng.physics.keep_cpi_data = True
        st, g, lit = _lit(eng, 0, fidelity="full", seed=4)
        out[det] = (eng, lit, list(eng.physics.last_windows))
    return out


def test_logged_statistics_are_process_cpis_on_the_same_data(full_runs):
    eng, _, _ = full_runs["lr-anmf"]
    n_el, K, G = eng.radar.n_elements, eng.radar.training_cells, eng.radar.guard_cells
    # every window of the last dwell, processed again by process_cpi's plain loop
    checked = 0  # (the windows kept are those of the last dwell that lit a target)
    for det in ("lr-anmf", "kelly"):
        eng, lit, windows = full_runs[det]
        assert windows
        for data, outs in windows:
            for tid, o in outs:
                ret = next(r for _, r in lit if r.target_id == tid and r.cpi is o)
                ref = physical.process_cpi(
                    data,
                    n_elements=n_el,
                    n_pulses=eng.modes[0].n_pulses,
                    spatial_freq=_u(eng, ret),
                    training_cells=K,
                    guard_cells=G,
                    bins=o.bins,
                    dopplers=np.array([_om(eng, ret)]),
                    detectors=(det,),
                    rank="auto",
                    pfa=eng.radar.pfa,
                    fast=False,
                )
                np.testing.assert_allclose(o.statistics, ref.statistics[det][:, 0], rtol=1e-7)
                g = target_geometry(eng.scene.state(), eng.radar)
                res = eng.radar.scene.waveform.range_resolution_m
                at = list(o.bins).index(round(g.range_m[ret.index] / res) - ret.cpi_first_bin)
                assert o.detected == bool(o.statistics[at] > o.thresholds[at])
                assert ret.detected == o.detected and ret.sinr == o.sinr
                checked += 1
    assert checked >= 2


def _u(eng, ret):
    st = eng.scene.state()
    return float(target_geometry(st, eng.radar).spatial_freq[ret.index])


def _om(eng, ret):
    st = eng.scene.state()
    g = target_geometry(st, eng.radar)
    rdot = -g.range_rate_mps[ret.index]
    return float(physical.radial_velocity_to_doppler(eng.physics.scenes[0], rdot))


def test_the_named_detector_runs_kelly_differs_from_lr_anmf(full_runs):
    a = [(r.target_id, r.detected, round(r.sinr, 9)) for _, r in full_runs["lr-anmf"][1]]
    b = [(r.target_id, r.detected, round(r.sinr, 9)) for _, r in full_runs["kelly"][1]]
    assert a != b
    for det in ("lr-anmf", "kelly"):
        assert all(r.cpi.detector == det for _, r in full_runs[det][1])
    assert any(r.cpi.ranks.max() > 0 for _, r in full_runs["lr-anmf"][1])  # estimated rank


class _Rec:
    def __init__(self):
        self.msgs = []

    def write(self, topic, msg, time_s=None):
        self.msgs.append((topic, msg))


def test_full_cpi_epochs_log_per_bin_statistics():
    eng = _engine('run.fidelity="full_cpi"')
    rec = _Rec()
    eng.observers = (EpochLogger(rec, eng.action_labels),)
    r = eng.step(0, "warmup")
    cells = [m for t, m in rec.msgs if t == "/physical/cpi"]
    assert len(cells) == 1
    logged = cells[0]["cells"]
    want = [(i, tid, o) for i, d in enumerate(r.result.dwells) for tid, _, o in d.cpi]
    assert len(logged) == len(want) > 0
    for c, (i, tid, o) in zip(logged, want, strict=True):
        assert c["dwell"] == i and c["target"] == tid and c["detector"] == "lr-anmf"
        np.testing.assert_allclose(c["statistics"], o.statistics, rtol=1e-15)


@functools.cache
def _cheap_trace(*overrides):
    eng = _engine(*overrides)
    out = []
    for k in range(2):
        r = eng.step(k % eng.n_actions, "warmup").result
        out.append([(tuple(d.sinr_db), tuple(d.detected)) for d in r.dwells])
    return out


@pytest.mark.parametrize(
    "overrides",
    [
        ['radar.processing.detector="kelly"'],
        ['radar.processing.detector="anmf"'],
        ['radar.processing.detector="amf"'],
        ['radar.processing.adaptive="smi"'],
        ['radar.processing.adaptive="loaded_smi"', "radar.processing.diagonal_loading=1.0"],
        ['radar.processing.rank="brennan"'],
        ['radar.processing.rank="fixed"', "radar.processing.fixed_rank=10"],
    ],
)
def test_every_processing_key_changes_the_cheap_dwells(overrides):
    """Same seed, one processing key changed: the dwells' SINRs or detections change."""
    assert _cheap_trace(*overrides) != _cheap_trace()
