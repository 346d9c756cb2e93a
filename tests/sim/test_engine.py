"""Engine pieces against independent references: the Markov-order G test against scipy's
log-likelihood contingency test, the empirical MDP against direct counting, the dwell
physics against closed forms (noise-only SINR = NM * SNR, Reed-Mallett-Brennan loss)."""

import math

import numpy as np
import pytest
from scipy import stats

import adversary
import control
from sim import load_scenario
from control import (
    StateGrid,
    c_rho,
    estimate_empirical_mdp,
    markov_order_test,
    reachable_bins,
)
from sim.engine.engine import Engine

SMALL = "scenarios/test-small.toml"


def _reference_G(s, a, X, U):
    """Sum over (i,u) of scipy's G statistic of the (previous state x next state) table."""
    G, dof = 0.0, 0
    for i in range(X):
        for u in range(U):
            sel = (s[1:-1] == i) & (a[1:-1] == u)
            tab = np.zeros((X, X))
            np.add.at(tab, (s[:-2][sel], s[2:][sel]), 1)
            tab = tab[tab.sum(1) > 0][:, tab.sum(0) > 0]
            if min(tab.shape) < 2:
                continue
            g, _, d, _ = stats.chi2_contingency(tab, correction=False, lambda_="log-likelihood")
            G += g
            dof += d
    return G, dof


def test_markov_test_matches_contingency_reference_and_accepts_a_markov_chain():
    rng = np.random.default_rng(3)
    mdp = control.random_mdp(4, 2, rng, concentration=2.0)
    traj = adversary.sample_trajectory(mdp, np.full((4, 2), 0.5), 4000, rng)
    res = markov_order_test(traj.states, traj.actions, 4, 2)
    G, dof = _reference_G(traj.states, traj.actions, 4, 2)
    assert res.statistic == pytest.approx(G, rel=1e-9)
    assert res.dof == dof
    # a true first-order chain: p is uniform under H0; with this seed it is not below 1 %
    assert res.p_value > 0.01


def test_markov_test_keeps_its_level_on_first_order_chains():
    """Size of the G tests (h = x_(k-1) and h = u_(k-1)) under H0, on tables of the engine's
    size (5 states, 4 actions, 2000 transitions; a sparse random MDP, uniform actions). The
    chi^2 reference is only asymptotic: measured here 30 and 33 rejections at 1 % in 2000
    chains (sizes 1.5 % and 1.65 %, slightly liberal). Asserted: at most 56, i.e. the size is
    below 2 % with high confidence (P(Binomial(2000, 0.02) >= 57) = 0.006; a size of 4 %
    passes with probability 0.0025). A liberal test makes the engine's non-rejections
    (docs/engine.md) stronger, not weaker."""
    rng = np.random.default_rng(11)
    mdp = control.random_mdp(5, 4, rng, concentration=0.5)
    rej = np.zeros(2, dtype=int)
    for _ in range(2000):
        traj = adversary.sample_trajectory(mdp, np.full((5, 4), 0.25), 2000, rng)
        s, a = traj.states, traj.actions
        prev = np.concatenate([[0], a[:-1]])
        rej += [markov_order_test(s, a, 5, 4).p_value < 0.01,
                markov_order_test(s, a, 5, 4, previous=prev, n_previous=4).p_value < 0.01]
    assert rej.max() <= 56, rej


def test_markov_test_rejects_a_second_order_chain():
    rng = np.random.default_rng(4)
    n = 3000
    s = np.zeros(n, dtype=int)
    s[:2] = 0, 1
    for k in range(2, n):  # x_k repeats x_{k-2} with probability 0.8
        s[k] = s[k - 2] if rng.random() < 0.8 else rng.integers(3)
    res = markov_order_test(s, np.zeros(n, dtype=int), 3, 1)
    assert res.p_value < 1e-6


def test_state_grid_and_cost_closed_forms():
    g = StateGrid(10, 0.0, 35.0)
    np.testing.assert_allclose(g.centres_db, 1.75 + 3.5 * np.arange(10))
    np.testing.assert_array_equal(g.bin([-5.0, 0.0, 3.49, 3.5, 34.9, 40.0]), [0, 0, 0, 1, 9, 9])
    np.testing.assert_allclose(c_rho([0.0, 10.0], 10.0), [1.0, 1.0 - math.tanh(1.0)])
    with pytest.raises(ValueError, match="chi"):
        c_rho(1.0, 0.0)


def test_reachable_bins_merge_rare_bins_into_the_nearest():
    reach, bmap = reachable_bins(np.array([1, 100, 3, 2, 100, 0]), 2, 50)
    np.testing.assert_array_equal(reach, [1, 4])
    np.testing.assert_array_equal(bmap, [0, 0, 0, 1, 1, 1])  # bin 2 ties -> lower
    with pytest.raises(ValueError, match="longer exploration"):
        reachable_bins(np.array([1, 2]), 2, 50)


def test_empirical_mdp_counts_posterior_and_costs_match_direct_computation():
    rng = np.random.default_rng(5)
    n, U, nb = 3000, 2, 4
    bins = rng.integers(nb, size=n + 1)
    acts = np.arange(n + 1) % U
    sinr = rng.uniform(0, 30, n)
    cu = rng.uniform(0.1, 1, n)
    emp = estimate_empirical_mdp(
        bins,
        acts,
        sinr,
        cu,
        n_bins=nb,
        action_labels=("a", "b"),
        alpha=0.5,
        level=0.9,
        chi=10.0,
        min_pair_visits=50,
    )
    N = np.zeros((U, nb, nb))
    for k in range(n):
        N[acts[k], bins[k], bins[k + 1]] += 1
    np.testing.assert_array_equal(emp.counts, N)
    np.testing.assert_allclose(emp.P, (N + 0.5) / (N.sum(2, keepdims=True) + 2.0), rtol=1e-12)
    assert np.all((emp.P_lower <= emp.P) & (emp.P <= emp.P_upper))
    sel = (bins[:-1] == 2) & (acts[:-1] == 1)
    ref = np.mean((1 - np.tanh(sinr[sel] / 10.0)) * cu[sel])
    assert emp.cost[2, 1] == pytest.approx(ref, rel=1e-12)
    assert emp.pair_counts[2, 1] == sel.sum()
    draws = emp.draw_P(rng, 4000)  # Dirichlet draws: mean = posterior mean
    se = np.sqrt(emp.P * (1 - emp.P) / (N.sum(2, keepdims=True) + 2.0) / 4000)
    assert np.all(np.abs(draws.mean(0) - emp.P) < 5 * se + 1e-12)


@pytest.fixture(scope="module")
def engine():
    return Engine(load_scenario(SMALL))


def test_noise_only_optimal_sinr_is_nm_times_snr():
    scn = load_scenario(
        SMALL, overrides=["environment.clutter.enabled=false", "environment.jammers=[]"]
    )
    eng = Engine(scn)
    st = eng.scene.state()
    from sim.engine.dwell import target_geometry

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
def test_adaptive_loss_follows_reed_mallett_brennan(engine, fidelity):
    """Mean rho_SMI / rho_opt = (K - NM + 2) / (K + 1); the full-CPI mode computes it from
    simulated training data, the cheap mode draws it: both must agree with the closed form
    (std of the Beta loss / sqrt(n), 5 sigma)."""
    from sim.engine.dwell import target_geometry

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


def test_markov_test_with_previous_action_labels_detects_action_memory():
    """x_{k+1} depends on u_{k-1} (not on x_{k-1}): the u_{k-1} variant rejects; its G
    equals the contingency reference built from u_{k-1}."""
    rng = np.random.default_rng(6)
    n = 3000
    a = rng.integers(2, size=n)
    s = rng.integers(3, size=n)
    for k in range(2, n):
        s[k] = 2 * a[k - 2] if rng.random() < 0.7 else rng.integers(3)
    res = markov_order_test(s, a, 3, 2, previous=np.concatenate([[0], a[:-1]]), n_previous=2)
    assert res.p_value < 1e-6
    G = 0.0
    for i in range(3):
        for u in range(2):
            sel = (s[1:-1] == i) & (a[1:-1] == u)
            tab = np.zeros((2, 3))
            np.add.at(tab, (a[:-2][sel], s[2:][sel]), 1)
            tab = tab[tab.sum(1) > 0][:, tab.sum(0) > 0]
            if min(tab.shape) >= 2:
                G += stats.chi2_contingency(tab, correction=False, lambda_="log-likelihood")[0]
    assert res.statistic == pytest.approx(G, rel=1e-9)
    with pytest.raises(ValueError, match="previous"):
        markov_order_test(s, a, 3, 2, previous=a[:-1], n_previous=2)


def test_epoch_options_are_validated():
    from sim.engine.epoch import EpochConfig

    with pytest.raises(ValueError, match="state_task = 'x'"):
        EpochConfig(state_task="x")
    with pytest.raises(ValueError, match="track_maintenance = 'x'"):
        EpochConfig(track_maintenance="x", background_mode=1)
    with pytest.raises(ValueError, match="needs a background_mode"):
        EpochConfig(track_maintenance="background")


@pytest.mark.parametrize("maintenance", ["action", "background"])
def test_track_maintenance_decides_which_measurements_reach_the_tracker(maintenance):
    eng = Engine(load_scenario(SMALL), background="coarse_scan",
                 epoch_options={"track_maintenance": maintenance, "state_task": "random"})
    fed = []
    orig = eng.tracker.step

    def step(meas, t, **kw):
        fed.append(len(meas))
        return orig(meas, t, **kw)

    eng.tracker.step = step
    results = []
    eng.on_epoch = lambda phase, k, sb, a, res: results.append(res)
    for k in range(12):
        eng.step(k % eng.n_actions, "warmup")
    n_bg = [sum(d.background for d in r.detections) for r in results]
    n_all = [len(r.detections) for r in results]
    assert fed == (n_bg if maintenance == "background" else n_all)
    assert sum(n_all) > sum(n_bg) > 0                 # both kinds of detection happened
    # state_task = "random": rho_k is one of the epoch's per-task SINRs, not their mean
    for r in results:
        if eng.modes[r.action].kind == "scan":
            vals = [d.sinr_db for d in r.detections if d.target_id >= 0 and not d.background]
            assert (not vals and r.sinr_db == 0.0) or any(
                math.isclose(r.sinr_db, v) for v in vals)


def test_fitted_prior_falls_back_when_the_fit_is_at_a_bound():
    # a deterministic chain 0 -> 1 -> 0 ...: every row one cell, the fit goes to alpha -> 0
    n = 200
    bins = np.arange(n + 1) % 2
    acts = (np.arange(n + 1) // 2) % 2
    kw = dict(n_bins=2, action_labels=("a", "b"), min_pair_visits=5)
    emp = estimate_empirical_mdp(bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha="fitted",
                                 fallback_alpha=0.7, **kw)
    assert emp.alpha_fit.at_bound and emp.alpha == 0.7
    # a fixed alpha is used as given and records no fit
    emp2 = estimate_empirical_mdp(bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha=0.7, **kw)
    assert emp2.alpha_fit is None
    np.testing.assert_allclose(emp.P, emp2.P)
    for bad in (True, "fit", 0.0):
        with pytest.raises(ValueError, match="alpha"):
            estimate_empirical_mdp(bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha=bad, **kw)
