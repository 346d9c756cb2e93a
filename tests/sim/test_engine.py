"""Engine pieces against independent references: the dwell physics against closed forms
(noise-only SINR = NM * SNR, Reed-Mallett-Brennan loss); the scenario's Dirichlet prior
(ControlSection.prior_alpha)
(its own tests: tests/control/test_empirical.py)."""

import math

import numpy as np
import pytest

from sim import load_scenario
from sim.engine.engine import Engine
from sim.scenario.model import ControlSection

SMALL = "scenarios/test-small.toml"


@pytest.fixture(scope="module")
def engine():
    return Engine(load_scenario(SMALL))


@pytest.fixture(scope="module")
def smi_engine():
    return Engine(load_scenario(SMALL, overrides=['radar.processing.adaptive="smi"']))


def test_noise_only_optimal_sinr_is_nm_times_snr():
    scn = load_scenario(
        SMALL, overrides=["environment.clutter.enabled=false", "environment.jammers=[]"]
    )
    eng = Engine(scn)
    st = eng.scene.state()
    from sim.engine.targets import target_geometry

    g = target_geometry(st, eng.radar)
    found = 0
    for look in eng.physics.beam_grid(0):
        rets, _ = eng.physics.dwell(
            st,
            g,
            mode=0,
            look_rad=look,
            range_window_m=None,
            fidelity="cheap",
            rng=np.random.default_rng(0),
        )
        for r in rets:  # v^H I^{-1} v = NM exactly
            nm = eng.radar.n_elements * eng.modes[0].n_pulses
            assert r.sinr_opt == pytest.approx(nm * r.snr, rel=1e-9)
            found += 1
    assert found > 0


@pytest.mark.parametrize("fidelity", ["cheap", "full"])
def test_adaptive_loss_follows_reed_mallett_brennan(smi_engine, fidelity):
    """With adaptive = "smi": mean rho_SMI / rho_opt = (K - NM + 2) / (K + 1); the full-CPI
    mode computes it from simulated training data, the cheap mode draws it: both must agree
    with the closed form (std of the Beta loss / sqrt(n), 5 sigma)."""
    from sim.engine.targets import target_geometry

    engine = smi_engine
    st = engine.scene.state()
    g = target_geometry(st, engine.radar)
    mode = 1
    look = float(engine.physics.snap_look(float(g.azimuth_rad[0])))
    rng = np.random.default_rng(11)
    losses = []
    n = 300 if fidelity == "cheap" else 120
    while len(losses) < n:
        rets, _ = engine.physics.dwell(
            st, g, mode=mode, look_rad=look, range_window_m=None, fidelity=fidelity, rng=rng
        )
        losses += [r.sinr / r.sinr_opt for r in rets if r.index == 0]
    K = engine.radar.training_cells
    nm = engine.radar.n_elements * engine.modes[mode].n_pulses
    a, b = K - nm + 2, nm - 1
    mean, sd = a / (a + b), math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
    assert abs(np.mean(losses) - mean) < 5 * sd / math.sqrt(n)


def test_scene_targets_fly_and_stay_in_the_region(engine):
    from sim.engine.scene import MovingScene

    scn = engine.scenario
    sc = MovingScene(scn, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    env = scn.environment
    for _ in range(300):
        sc.advance(1.0, rng)
        st = sc.state()
        x_rel = st.target_pos_m[:, 0] - st.platform_pos_m[0]
        assert np.all((x_rel >= env.surveillance_x_m[0]) & (x_rel <= env.surveillance_x_m[1]))
        assert np.all(
            (st.target_pos_m[:, 1] >= env.surveillance_y_m[0])
            & (st.target_pos_m[:, 1] <= env.surveillance_y_m[1])
        )
    assert st.platform_pos_m[0] == pytest.approx(300 * scn.platform.velocity_mps)
    assert st.target_id.max() >= len(scn.targets)  # some targets were reborn


def test_engine_rejects_bad_actions(engine):
    with pytest.raises(ValueError, match="action"):
        engine.step(7, "exploration")


def test_epoch_options_are_validated():
    from sim.engine.epoch_types import EpochConfig

    with pytest.raises(ValueError, match="state_task = 'x'"):
        EpochConfig(state_task="x")
    with pytest.raises(ValueError, match="track_maintenance = 'x'"):
        EpochConfig(track_maintenance="x", background_mode=1)
    with pytest.raises(ValueError, match="needs a background_mode"):
        EpochConfig(track_maintenance="background")


@pytest.mark.parametrize("maintenance", ["action", "background"])
def test_track_maintenance_decides_which_measurements_reach_the_tracker(maintenance):
    eng = Engine(
        load_scenario(SMALL),
        background="coarse_scan",
        epoch_options={"track_maintenance": maintenance, "state_task": "random"},
    )
    fed = []
    orig = eng.tracker.step

    def step(meas, t, **kw):
        fed.append(len(meas))
        return orig(meas, t, **kw)

    eng.tracker.step = step
    results = [eng.step(k % eng.n_actions, "warmup").result for k in range(12)]
    n_bg = [sum(d.background for d in r.detections) for r in results]
    n_all = [len(r.detections) for r in results]
    assert fed == (n_bg if maintenance == "background" else n_all)
    assert sum(n_all) > sum(n_bg) > 0  # both kinds of detection happened
    # state_task = "random": rho_k is one of the epoch's per-task SINRs, not their mean
    for r in results:
        if eng.modes[r.action].kind == "scan":
            vals = [d.sinr_db for d in r.detections if d.target_id >= 0 and not d.background]
            assert (not vals and r.sinr_db == 0.0) or any(math.isclose(r.sinr_db, v) for v in vals)


def test_control_section_prior_alpha_and_the_old_empirical_path():
    assert ControlSection().prior_alpha == "fitted"
    fixed = ControlSection(dirichlet_prior_mode="fixed", dirichlet_prior=0.7)
    assert fixed.prior_alpha == 0.7 and isinstance(fixed.prior_alpha, float)
