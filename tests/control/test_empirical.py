"""control.empirical and control.markov against independent references: the Markov-order
G test against scipy's log-likelihood contingency test and a hand-computed 2 x 2 table, the
empirical MDP against direct counting and the Dirichlet closed form, the state grid and C_rho
against their closed forms."""

import inspect
import math

import numpy as np
import pytest
from scipy import special, stats

import adversary
import control
from control import (
    StateGrid,
    c_rho,
    estimate_empirical_mdp,
    markov_order_test,
    reachable_bins,
)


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
        rej += [
            markov_order_test(s, a, 5, 4).p_value < 0.01,
            markov_order_test(s, a, 5, 4, previous=prev, n_previous=4).p_value < 0.01,
        ]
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


def test_reachable_bins_adjacent_rule_merges_runs_of_bins_into_intervals():
    # 100 visits per state; the least visited group short of it joins its less visited
    # neighbour: bin 5 (0) -> {4, 5} (100); bin 0 (1) -> {0, 1} (101); bin 3 (2) -> {2, 3}
    # (5, its neighbours 3 and 100); {2, 3} -> {2, 3, 4, 5} (100 < 101)
    v = np.array([1, 100, 3, 2, 100, 0])
    reach, bmap = reachable_bins(v, 2, 50, rule="adjacent")
    np.testing.assert_array_equal(bmap, [0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(reach, [1, 4])
    for g in np.unique(bmap):
        members = np.flatnonzero(bmap == g)
        assert np.all(np.diff(members) == 1)  # an interval of the grid
        assert v[members].sum() >= 100
        assert reach[g] == members[np.argmax(v[members])]
    assert reach.size == 2
    # a grid whose every bin holds enough keeps every bin
    reach, bmap = reachable_bins(np.full(5, 200), 4, 50, rule="adjacent")
    np.testing.assert_array_equal(reach, np.arange(5))
    np.testing.assert_array_equal(bmap, np.arange(5))
    with pytest.raises(ValueError, match="longer exploration"):
        reachable_bins(np.array([1, 2]), 2, 50, rule="adjacent")
    with pytest.raises(ValueError, match="rule"):
        reachable_bins(v, 2, 50, rule="x")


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


def test_fitted_prior_falls_back_when_the_fit_is_at_a_bound():
    # a deterministic chain 0 -> 1 -> 0 ...: every row one cell, the fit goes to alpha -> 0
    n = 200
    bins = np.arange(n + 1) % 2
    acts = (np.arange(n + 1) // 2) % 2
    kw = dict(n_bins=2, action_labels=("a", "b"), min_pair_visits=5)
    emp = estimate_empirical_mdp(
        bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha="fitted", fallback_alpha=0.7, **kw
    )
    assert emp.alpha_fit.at_bound and emp.alpha == 0.7
    # a fixed alpha is used as given and records no fit
    emp2 = estimate_empirical_mdp(bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha=0.7, **kw)
    assert emp2.alpha_fit is None
    np.testing.assert_allclose(emp.P, emp2.P)
    for bad in (True, "fit", 0.0):
        with pytest.raises(ValueError, match="alpha"):
            estimate_empirical_mdp(bins, acts, np.full(n, 10.0), np.full(n, 0.1), alpha=bad, **kw)
    # one reachable state: every row is one cell, nothing to fit; P is 1 whatever alpha
    one = estimate_empirical_mdp(
        np.zeros(n + 1, int), acts, np.full(n, 10.0), np.full(n, 0.1), alpha="fitted",
        fallback_alpha=0.7, **kw,
    )  # fmt: skip
    assert one.n_states == 1 and one.alpha_fit is None and one.alpha == 0.7
    np.testing.assert_array_equal(one.P, 1.0)


def test_markov_test_on_a_hand_computed_table():
    """U = 1, labels h_k given: state 1 always goes to 0 (one next state: no parameter), and
    the (h, j) table of state 0 is [[2, 1], [1, 2]] with expected counts 1.5 each, so
    G = 2 sum O ln(O / E) = 8 ln(4/3) + 4 ln(2/3) on 1 degree of freedom."""
    s = np.array([0, 0, 1, 0, 1, 0, 1, 0, 0, 0, 0])
    h = np.array([0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 0])  # h[1:-1] pairs with (s[k], s[k+1])
    res = markov_order_test(s, np.zeros_like(s), 2, 1, previous=h, n_previous=2)
    G = 8 * math.log(4 / 3) + 4 * math.log(2 / 3)
    assert res.statistic == pytest.approx(G, rel=1e-13)
    assert res.dof == 1 and res.n_transitions == 9
    assert res.p_value == pytest.approx(special.erfc(math.sqrt(G / 2)), rel=1e-12)  # chi2_1


def test_empirical_mdp_intervals_are_the_beta_marginals_and_labels_are_checked():
    rng = np.random.default_rng(7)
    n, nb = 600, 3
    bins = rng.integers(nb, size=n + 1)
    acts = np.arange(n + 1) % 2
    kw = dict(n_bins=nb, action_labels=("a", "b"), alpha=0.5, level=0.9, min_pair_visits=20)
    emp = estimate_empirical_mdp(bins, acts, np.full(n, 5.0), np.full(n, 0.2), **kw)
    N = emp.counts
    a = N + 0.5
    b = N.sum(2, keepdims=True) + nb * 0.5 - a
    np.testing.assert_allclose(emp.P_lower, stats.beta.ppf(0.05, a, b), rtol=1e-10)
    np.testing.assert_allclose(emp.P_upper, stats.beta.ppf(0.95, a, b), rtol=1e-10)
    mdp = emp.mdp()
    assert mdp.P.shape == (2, nb, nb) and mdp.state_labels == ("bin0", "bin1", "bin2")
    bad = acts.copy()
    bad[5] = -1
    with pytest.raises(ValueError, match="actions must lie in 0..1"):
        estimate_empirical_mdp(bins, bad, np.full(n, 5.0), np.full(n, 0.2), **kw)
    with pytest.raises(ValueError, match="bins must lie in 0..2"):
        estimate_empirical_mdp(bins + 1, acts, np.full(n, 5.0), np.full(n, 0.2), **kw)


def test_every_public_parameter_of_the_moved_functions_is_documented():
    missing = []
    for f in (
        control.StateGrid.bin,
        c_rho,
        reachable_bins,
        estimate_empirical_mdp,
        markov_order_test,
        control.dirichlet_posterior,
        control.dirichlet_draws,
        control.fit_dirichlet_concentration,
        control.dirichlet_log_marginal,
        control.EmpiricalMDP.draw_P,
        control.EmpiricalMDP.draw_alpha,
    ):
        doc = inspect.getdoc(f) or ""
        missing += [
            f"{f.__name__}({p})"
            for p in inspect.signature(f).parameters
            if p != "self" and p not in doc
        ]
    assert not missing, missing


def test_adjacent_groups_with_pair_counts_give_every_action_its_tries():
    """A group's total of min_pair_visits * |U| does not give every action min_pair_visits
    tries (a round robin restarts in each bin): bins 0 and 1 hold 200 visits but only 49 of
    action 3. With the (bin, action) counts the group must take bin 2 as well."""
    pairs = np.array([[26, 25, 25, 25], [25, 25, 25, 24], [60, 60, 60, 60]])
    reach_tot, map_tot = reachable_bins(pairs.sum(axis=1), 4, 50, rule="adjacent")
    assert map_tot.tolist() == [0, 0, 1]  # by totals: 200 visits, yet a pair with 49
    reach, bmap = reachable_bins(pairs, 4, 50, rule="adjacent")
    assert bmap.tolist() == [0, 0, 0] and reach.tolist() == [2]
    rng = np.random.default_rng(7)
    for _ in range(200):  # round-robin counts with random offsets: no pair short, ever
        v = rng.integers(0, 160, size=8)
        off = rng.integers(0, 4, size=8)
        c = np.array(
            [[(n + (a - o) % 4) // 4 for a in range(4)] for n, o in zip(v, off, strict=True)]
        )
        if c.sum(axis=0).min() < 50:  # not even one state: refused (tested above)
            continue
        _, m = reachable_bins(c, 4, 50, rule="adjacent")
        for g in np.unique(m):
            assert c[m == g].sum(axis=0).min() >= 50
