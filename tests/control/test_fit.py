"""Fitting the paper's parametric model (eq:Cost, eq:TransProb) to an MDP: control.fit.

References are independent of the fitting code: the paper's model as built by
control.paper_model (log-softmax), exact expected counts (the MLE must then reproduce the
generating parameters exactly), per-row Fisher information n Var_theta(s) computed here
from the true P, and Monte Carlo spreads for the standard errors.
"""

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from control import PaperModelConfig, fit_costs, fit_paper_model, fit_transitions, paper_model

CFG = PaperModelConfig()
S = CFG.bin_sinr_db()
K_TRUE = np.asarray(CFG.K_i)
T_TRUE = np.asarray(CFG.t_u)
THETA_TRUE = np.outer(T_TRUE, K_TRUE)  # (U, X)


def _sample_counts(P: np.ndarray, n_per_row: int, rng: np.random.Generator) -> np.ndarray:
    U, X, _ = P.shape
    return np.stack([[rng.multinomial(n_per_row, P[u, i]) for i in range(X)] for u in range(U)])


def test_expected_counts_recover_paper_parameters_exactly():
    # noise-free data: counts = N * P0, so the ML fit of the true model family is the truth
    P0 = paper_model(CFG).P
    fit = fit_transitions(1000.0 * P0, S, t_max=T_TRUE.max())
    assert fit.converged
    np.testing.assert_allclose(fit.theta, THETA_TRUE, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.t, T_TRUE, rtol=1e-6)
    np.testing.assert_allclose(fit.K, K_TRUE, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(fit.P, P0, rtol=1e-5, atol=1e-12)
    assert fit.deviance < 1e-6 and fit.positive
    np.testing.assert_allclose(fit.tv, 0.0, atol=1e-6)


def test_normalisation_is_max_t_and_only_products_are_identified():
    P0 = paper_model(CFG).P
    a = fit_transitions(500.0 * P0, S)  # default: max t = 1
    b = fit_transitions(500.0 * P0, S, t_max=3.0)
    assert np.nanmax(a.t) == pytest.approx(1.0) and np.nanmax(b.t) == pytest.approx(3.0)
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(a.K, 3.0 * b.K, rtol=1e-8, atol=1e-12)
    # a uniform shift of the bin SINRs cancels in eq:TransProb
    c = fit_transitions(500.0 * P0, S + 7.0)
    np.testing.assert_allclose(c.theta, a.theta, rtol=1e-7, atol=1e-10)


def test_sampled_counts_recover_K_t_within_statistical_bounds():
    rng = np.random.default_rng(20261213)
    P0 = paper_model(CFG).P
    n = 400
    fit = fit_transitions(_sample_counts(P0, n, rng), S, t_max=T_TRUE.max())
    assert fit.converged and fit.positive
    # per-row information for theta is n Var_theta(s); the rank-one MLE pools rows, so its
    # error is at most the single-row SE. 5 sigma over 40 entries: false-failure < 3e-5.
    var = (P0 * S**2).sum(-1) - ((P0 * S).sum(-1)) ** 2
    row_se = 1.0 / np.sqrt(n * var)
    assert np.all(np.abs(fit.theta - THETA_TRUE) < 5 * row_se)
    # K (up to the stated normalisation max t = max t_true) within 5 reported SE + t's
    assert np.all(np.abs(fit.K - K_TRUE) < 5 * fit.K_se + 1e-12)
    assert np.all(np.abs(fit.t - T_TRUE) < 5 * fit.t_se + 1e-12)
    # under the true model the saturated-model G test should not reject
    assert fit.p_value > 1e-3 and fit.rank_one_p_value > 1e-3


def test_standard_errors_match_monte_carlo_spread():
    rng = np.random.default_rng(7)
    cfg = replace(CFG, n_states=6, K_i=(0.02, 0.05, 0.1, 0.15, 0.2, 0.25))
    s = cfg.bin_sinr_db()
    P0 = paper_model(cfg).P
    reps = 150
    Ks = np.empty((reps, 6))
    for r in range(reps):
        Ks[r] = fit_transitions(_sample_counts(P0, 200, rng), s, t_max=max(cfg.t_u)).K
    se = fit_transitions(200.0 * P0, s, t_max=max(cfg.t_u)).K_se  # information at the truth
    # the sample std of 150 draws has relative SE ~ 1/sqrt(2*149) = 5.8 %; allow 25 % (4 SE)
    np.testing.assert_allclose(Ks.std(axis=0, ddof=1), se, rtol=0.25)


def test_misspecified_transitions_are_rejected():
    rng = np.random.default_rng(3)
    # rows that peak in the middle of the SINR range are not of the form exp(-theta s_j)
    X = S.size
    logits = -0.5 * ((np.arange(X)[None, :] - np.arange(X)[:, None]) / 1.0) ** 2
    P = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    P = np.broadcast_to(P, (4, X, X))
    fit = fit_transitions(_sample_counts(P, 300, rng), S)
    assert fit.p_value < 1e-10
    assert np.nanmean(fit.tv) > 0.2
    # the G statistic equals 2 sum n log(n / (n_row P_fit)) computed directly
    n = _sample_counts(P, 300, np.random.default_rng(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        G = 2 * np.nansum(np.where(n > 0, n * np.log(n / (300 * fit.P)), 0.0))
    assert fit.deviance == pytest.approx(G, rel=1e-9)
    assert fit.df == 40 * (X - 1) - (X + 4 - 1)
    assert fit.p_value == pytest.approx(stats.chi2.sf(G, fit.df), rel=1e-6, abs=1e-300)


def test_unvisited_rows_states_and_actions():
    rng = np.random.default_rng(11)
    P0 = paper_model(CFG).P
    n = _sample_counts(P0, 300, rng).astype(float)
    n[2] = 0.0  # action 2 never used
    n[:, 4] = 0.0  # state 4 never left
    fit = fit_transitions(n, S, t_max=T_TRUE.max())
    assert np.isnan(fit.t[2]) and np.isnan(fit.K[4])
    assert not fit.visited[2].any() and not fit.visited[:, 4].any()
    assert np.isnan(fit.tv[2]).all() and np.isfinite(fit.tv[0, 0])
    assert fit.df == 27 * (S.size - 1) - (9 + 3 - 1)


def test_costs_recovered_exactly_and_r2():
    for chi in (5.0, 10.0, 20.0):
        c0 = paper_model(CFG, chi=chi).c
        fit = fit_costs(c0, S)
        assert fit.chi_db == pytest.approx(chi, rel=1e-6)
        np.testing.assert_allclose(fit.C_u, CFG.C_u, rtol=1e-6)
        assert fit.r2 == pytest.approx(1.0, abs=1e-10) and not fit.at_bound


def test_cost_standard_errors_match_monte_carlo_spread():
    rng = np.random.default_rng(5)
    c0 = paper_model(CFG).c
    sigma = 0.02
    chis = np.array([fit_costs(c0 + rng.normal(0, sigma, c0.shape), S).chi_db for _ in range(200)])
    se = fit_costs(c0 + rng.normal(0, sigma, c0.shape), S).chi_se_db
    # the std of 200 draws has relative SE 5 %; the plug-in SE varies by ~1/sqrt(2*35); 30 %
    assert chis.std(ddof=1) == pytest.approx(se, rel=0.3)
    assert abs(chis.mean() - CFG.chi) < 4 * chis.std(ddof=1) / np.sqrt(200) + 0.05


def test_fit_paper_model_weights_costs_by_visits():
    rng = np.random.default_rng(2)
    mdp = paper_model(CFG)
    counts = _sample_counts(mdp.P, 100, rng)
    res = fit_paper_model(counts, mdp.c, S, t_max=T_TRUE.max())
    assert res.costs.chi_db == pytest.approx(CFG.chi, rel=1e-6)
    summary = res.summary()
    assert len(summary["K"]) == 10 and summary["chi_db"] == pytest.approx(CFG.chi, rel=1e-6)


def test_fit_to_dict_keeps_every_array_with_its_shape_and_nan_as_none():
    rng = np.random.default_rng(4)
    mdp = paper_model(CFG)
    counts = _sample_counts(mdp.P, 50, rng)
    counts[1, 3] = 0.0  # an unvisited row (u = 1, i = 3): its tv is NaN
    res = fit_paper_model(counts, mdp.c, S, t_max=T_TRUE.max())
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    tr, co = d["transitions"], d["costs"]
    for name in ("K", "t", "theta", "P", "tv", "visited", "K_se", "t_se"):
        assert np.shape(tr[name]) == getattr(res.transitions, name).shape, name
    for name in ("C_u", "c", "C_u_se"):
        assert np.shape(co[name]) == getattr(res.costs, name).shape, name
    assert tr["tv"][1][3] is None and tr["visited"][1][3] is False
    np.testing.assert_array_equal(np.array(tr["P"]), res.transitions.P)
    assert tr["converged"] is res.transitions.converged and co["chi_db"] == res.costs.chi_db
    summary = json.loads(json.dumps(res.summary(), allow_nan=False))
    assert summary["tv_mean"] == pytest.approx(np.nanmean(res.transitions.tv), rel=1e-12)
    assert np.shape(summary["C_u"]) == (4,)


@pytest.mark.parametrize(
    ("counts", "sinr", "match"),
    [
        (np.ones((4, 10)), S, "counts must have shape"),
        (np.ones((4, 10, 10)), S[:5], "sinr_db must have shape"),
        (-np.ones((4, 10, 10)), S, r"counts\[0, 0, 0\] = -1.0"),
        (np.zeros((4, 10, 10)), S, "all zero"),
        (np.ones((4, 10, 10)), np.zeros(10), "must not be constant"),
    ],
)
def test_bad_transition_input_errors(counts, sinr, match):
    with pytest.raises(ValueError, match=match):
        fit_transitions(counts, sinr)


def test_bad_cost_input_errors():
    with pytest.raises(ValueError, match="t_max"):
        fit_transitions(np.ones((4, 10, 10)), S, t_max=0.0)
    with pytest.raises(ValueError, match="c must be"):
        fit_costs(np.ones((5, 4)), S)
    with pytest.raises(ValueError, match="chi_bounds_db"):
        fit_costs(np.ones((10, 4)), S, chi_bounds_db=(5.0, 1.0))


def test_converges_when_the_most_visited_action_has_t_near_zero():
    # regression: holding the most visited action's t fixed at 1 sent the optimum to
    # infinity when that t is ~0 (uniform rows); the gauge now follows the largest |t|
    t = np.array([0.0, 0.413, 0.590, 0.928])
    cfg = replace(CFG, t_u=tuple(t))
    P = paper_model(cfg).P
    weights = np.array([4000.0, 500.0, 500.0, 500.0])[:, None, None]
    fit = fit_transitions(weights * P, S, t_max=t.max())
    assert fit.converged and fit.n_iter < 50
    np.testing.assert_allclose(fit.theta, np.outer(t, K_TRUE), rtol=1e-6, atol=1e-9)
