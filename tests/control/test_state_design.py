"""control.select_state on synthetic processes with a known answer.

The process: a slow hidden variable z (a range class: 3 levels, kept with probability
0.97 per epoch), actions uniform, and the next SINR bin drawn from a law that depends on the
action and on z. The SINR bin alone is then not Markov (s_{k-1} carries information about
z); with z observed as a feature it is. Candidates: z itself ("range"), an i.i.d. label
("noise") and the previous bin ("previous_bin", a real but insufficient memory). Size and
power of the procedure come from repeated seeded trials with binomial bounds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from control.markov import (
    bootstrap_p_value,
    joint_test,
    markov_order_test,
    markov_power,
    simulate_conditional,
)
from control.state_design import (
    Feature,
    core_bic,
    core_cv_deviance,
    lump_states,
    select_state,
)

N_CORE, N_ACT, N_EPOCHS = 4, 2, 3000


def _process(rng, *, effect: float, n=N_EPOCHS, n_z=3, z_effect=None):
    """(core, actions, z): s_{k+1} ~ softmax over bins of -(j - m(u, z))^2 / 2 scaled; z's
    levels move the mean bin by ``effect`` each (``z_effect`` overrides per level)."""
    z = np.empty(n + 1, dtype=int)
    z[0] = rng.integers(n_z)
    for k in range(n):
        z[k + 1] = z[k] if rng.random() < 0.97 else rng.integers(n_z)
    u = rng.integers(N_ACT, size=n + 1)
    shift = np.arange(n_z) * effect if z_effect is None else np.asarray(z_effect)
    s = np.empty(n + 1, dtype=int)
    s[0] = rng.integers(N_CORE)
    j = np.arange(N_CORE)
    for k in range(n):
        m = 0.8 + 0.9 * u[k] + 0.4 * s[k] / (N_CORE - 1) + shift[z[k]]
        p = np.exp(-((j - m) ** 2) / 1.2)
        s[k + 1] = rng.choice(N_CORE, p=p / p.sum())
    return s, u, z


def _candidates(s, z, rng, n_z=3):
    return [
        Feature("noise", rng.integers(2, size=s.size), 2),
        Feature("range", z, n_z),
        Feature("previous_bin", np.concatenate([[0], s[:-1]]), N_CORE),
    ]


def test_the_sinr_bin_alone_is_second_order_and_range_makes_it_first_order():
    rng = np.random.default_rng(1)
    s, u, z = _process(rng, effect=0.9)
    d = select_state(s, u, N_CORE, N_ACT, _candidates(s, z, rng))
    assert d.steps[0].test.p_value < 1e-6  # SINR-only state rejected
    assert d.features == ("range",)
    assert d.markov_ok and d.n_states <= N_CORE * 3
    # the CV deviance picked range over the weaker memory of the previous bin and over
    # noise, and noise does not predict held-out bins better than no feature
    first = d.steps[0].score
    assert d.steps[0].criterion == "cv"
    assert first["range"] < d.steps[0].score_current
    assert first["range"] < min(first["previous_bin"], first["noise"])
    assert first["noise"] > d.steps[0].score_current
    # the labels the design gives reproduce its own Markov test
    x = d.labels(s, {"range": z})
    assert (x >= 0).all() and x.max() == d.n_states - 1
    assert d.to_dict()["features"] == ["range"]


@pytest.mark.slow
def test_size_and_power_of_the_selection_over_seeded_trials():
    trials = 30
    power_hits, size_hits, spurious = 0, 0, 0
    for seed in range(trials):
        rng = np.random.default_rng(100 + seed)
        s, u, z = _process(rng, effect=0.9)
        d = select_state(s, u, N_CORE, N_ACT, _candidates(s, z, rng))
        power_hits += d.features == ("range",)
        spurious += "noise" in d.features
        rng = np.random.default_rng(500 + seed)
        s, u, z = _process(rng, effect=0.0)  # z has no effect: s is first-order Markov
        d = select_state(s, u, N_CORE, N_ACT, _candidates(s, z, rng))
        size_hits += bool(d.features)
    # size: a feature is added only when the level-0.01 test rejects a true first-order
    # chain; allow the binomial 99.9 % quantile at twice the nominal level (the chi^2
    # approximation of sparse G tables)
    assert size_hits <= stats.binom.ppf(0.999, trials, 0.02), size_hits
    # power: the true feature alone at >= 90 %, one-sided binomial bound at 0.1 %
    assert power_hits >= stats.binom.ppf(0.001, trials, 0.9), power_hits
    assert spurious == 0


def test_lumping_merges_levels_with_the_same_law_and_keeps_different_ones():
    rng = np.random.default_rng(7)
    # z levels 1 and 2 move the SINR identically: the selected (bin, range) state should
    # lump them, within every bin, and keep level 0 apart
    s, u, z = _process(rng, effect=0.0, n=6000, z_effect=[0.0, 1.2, 1.2])
    d = select_state(s, u, N_CORE, N_ACT, [Feature("range", z, 3)])
    assert d.features == ("range",)
    width = 3
    for b in range(N_CORE):
        lab = d.lump[b * width : (b + 1) * width]
        if (lab >= 0).all():
            assert lab[1] == lab[2] and lab[0] != lab[1], (b, lab)
    assert d.n_states < N_CORE * 3 and d.markov_ok


def test_lump_states_never_merges_across_sinr_bins_and_needs_evidence():
    # two states of different bins with identical rows stay apart; of one bin they merge
    rng = np.random.default_rng(3)
    x = rng.integers(4, size=4000)
    a = np.zeros(4000, dtype=int)
    lump, merges = lump_states(x, a, 2, (2,), 1, alpha=0.05)
    assert lump[0] == lump[1] and lump[2] == lump[3] and lump[0] != lump[2]
    assert [m[0] for m in merges] == ["level:0"] and merges[0][3] >= 0.05


def test_core_bic_against_a_direct_count():
    rng = np.random.default_rng(5)
    s = rng.integers(3, size=501)
    u = rng.integers(2, size=501)
    N = np.zeros((3, 2, 3))
    np.add.at(N, (s[:-1], u[:-1], s[1:]), 1)
    p = N / N.sum(axis=2, keepdims=True)
    ll = np.sum(N[N > 0] * np.log(p[N > 0]))
    assert core_bic(s, u, s, 2) == pytest.approx(-2 * ll + 6 * 2 * np.log(500))


def test_core_cv_deviance_against_a_direct_leave_one_block_out_loop():
    rng = np.random.default_rng(6)
    s = rng.integers(3, size=401)
    u = rng.integers(2, size=401)
    x = np.concatenate([[0], s[:-1]]) * 3 + s  # a state finer than its SINR core
    folds = np.array_split(np.arange(400), 4)
    ref = 0.0
    for held in folds:
        train = np.setdiff1d(np.arange(400), held)
        N = np.zeros((9, 2, 3))
        np.add.at(N, (x[train], u[train], s[train + 1]), 1)
        for k in held:
            row = N[x[k], u[k]]
            ref += np.log((row[s[k + 1]] + 0.5) / (row.sum() + 1.5))
    assert core_cv_deviance(x, u, s, 2, n_folds=4) == pytest.approx(-2 * ref)
    with pytest.raises(ValueError, match="n_folds"):
        core_cv_deviance(x, u, s, 2, n_folds=1)


def test_the_joint_test_is_the_markov_order_test_with_previous_state_and_action():
    rng = np.random.default_rng(2)
    s, u, _ = _process(rng, effect=0.0, n=800)
    d = select_state(s, u, N_CORE, N_ACT, [])
    h = np.concatenate([[0], s[:-1] * N_ACT + u[:-1]])
    ref = markov_order_test(s, u, N_CORE, N_ACT, previous=h, n_previous=N_CORE * N_ACT)
    assert d.test.statistic == pytest.approx(ref.statistic) and d.test.dof == ref.dof
    assert d.features == () and d.steps[-1].added is None


def test_bad_input_is_refused_with_the_field_named():
    s = np.zeros(10, dtype=int)
    with pytest.raises(ValueError, match="feature 'f' has shape"):
        select_state(s, s, 2, 1, [Feature("f", np.zeros(5, dtype=int), 2)])
    with pytest.raises(ValueError, match="need n_sims >= 199"):
        select_state(s, s, 2, 1, [], rng=np.random.default_rng(0), n_sims=49)
    with pytest.raises(ValueError, match="labels must be 1-D in 0..1"):
        Feature("g", np.array([0, 2]), 2)


def _first_order_chain(rng, n=3000, X=4, U=2):
    P1 = rng.dirichlet(np.ones(X) * 2, size=(X, U))
    a = rng.integers(U, size=n + 1)
    return np.broadcast_to(P1, (X * U, X, U, X)).copy(), a


def test_the_chi2_g_test_is_liberal_on_sparse_tables_and_the_bootstrap_holds_its_level():
    """A first-order chain (4 states, 2 actions, 3000 steps): the asymptotic joint test
    rejects far above its nominal 1 % (measured 5 %), which is why select_state decides by
    the parametric bootstrap; the bootstrap's rejection rate stays within the binomial
    bound of its level."""
    rng = np.random.default_rng(0)
    P2, a = _first_order_chain(rng)
    sims = simulate_conditional(P2, 0, 1, a, 2, 400, rng)
    asym = np.array([joint_test(x, a, 4, 2).p_value for x in sims])
    assert (asym < 0.01).sum() > stats.binom.ppf(0.999, 400, 0.01)  # liberal
    boot = np.array([bootstrap_p_value(x, a, 4, 2, n_sims=39, rng=rng) for x in sims[:60]])
    assert (boot < 0.1).sum() <= stats.binom.ppf(0.999, 60, 0.1)


def test_power_and_bootstrap_decisions_in_the_selection():
    rng = np.random.default_rng(1)
    s, u, z = _process(rng, effect=0.9)
    # the SINR-only state rejected by the bootstrap too, and the test had power there
    assert bootstrap_p_value(s, u, N_CORE, N_ACT, n_sims=49, rng=rng) == pytest.approx(1 / 50)
    assert markov_power(s, u, N_CORE, N_ACT, n_sims=50, rng=rng).power >= 0.9
    d = select_state(s, u, N_CORE, N_ACT, _candidates(s, z, rng), rng=rng)
    assert d.features == ("range",) and d.markov_ok and d.p_value >= 0.01
    assert d.power is not None and 0.0 <= d.power.power <= 1.0
    again = select_state(
        s,
        u,
        N_CORE,
        N_ACT,
        _candidates(s, z, np.random.default_rng(1)),
        rng=np.random.default_rng(9),
    )
    assert again.features == d.features
