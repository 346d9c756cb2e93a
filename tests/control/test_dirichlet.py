"""control.dirichlet: the posterior of transition rows (mean and Beta-marginal intervals
against scipy.stats.beta and the closed-form quantiles of Beta(1, n + 1); draws against the
mean and against one-at-a-time sampling) and the type-II ML concentration of a symmetric
Dirichlet against simulation (recovery within the asymptotic standard error), the digamma
gradient (a second formula), a brute-force grid and the Beta-binomial closed form."""

import math

import numpy as np
import pytest
from scipy import stats

from control import (
    dirichlet_draws,
    dirichlet_log_marginal,
    dirichlet_mean,
    dirichlet_posterior,
    fit_dirichlet_concentration,
)
from control.dirichlet import (
    ALPHA_BOUNDS,
    dirichlet_log_marginal_curvature,
    dirichlet_log_marginal_grad,
)


def _draw(alpha, rows, K, n, rng):
    p = rng.dirichlet(np.full(K, alpha), size=rows)
    return np.array([rng.multinomial(n, pi) for pi in p])


@pytest.mark.parametrize("alpha0", [0.2, 3.0])
def test_recovers_the_generating_alpha_within_its_standard_error(alpha0):
    # 400 rows x 300 counts over K = 5: the MLE is asymptotically normal; 4 standard errors
    # bound a two-sided miss at 6e-5 per case
    rng = np.random.default_rng(5)
    fit = fit_dirichlet_concentration(_draw(alpha0, 400, 5, 300, rng))
    assert not fit.at_bound and fit.n_rows == 400
    assert abs(fit.alpha - alpha0) < 4 * fit.std_error
    assert fit.std_error < 0.2 * alpha0  # the data do pin alpha down


def test_curvature_closed_form_matches_a_difference_of_the_gradient():
    rng = np.random.default_rng(8)
    N = _draw(0.8, 30, 5, 40, rng)
    for a in (0.05, 0.8, 20.0):
        h = 1e-6 * a
        fd = (dirichlet_log_marginal_grad(N, a + h) - dirichlet_log_marginal_grad(N, a - h)) / (
            2 * h
        )
        assert dirichlet_log_marginal_curvature(N, a) == pytest.approx(fd, rel=1e-5)


def test_maximiser_is_a_zero_of_the_digamma_gradient_and_beats_a_grid():
    rng = np.random.default_rng(6)
    N = _draw(0.5, 60, 4, 80, rng).reshape(3, 20, 4)  # any leading shape
    fit = fit_dirichlet_concentration(N)
    g = dirichlet_log_marginal_grad(N, fit.alpha)
    assert abs(g) * fit.alpha < 1e-5 * abs(fit.log_likelihood)
    grid = np.exp(np.linspace(math.log(0.05), math.log(5.0), 4001))
    best = max(dirichlet_log_marginal(N, a) for a in grid)
    assert fit.log_likelihood >= best - 1e-9
    assert fit.log_likelihood == pytest.approx(dirichlet_log_marginal(N, fit.alpha))


def test_log_marginal_equals_the_beta_binomial_closed_form():
    # K = 2: each row's Polya likelihood of its ordered sequence is the Beta-binomial pmf
    # divided by the binomial coefficient
    N = np.array([[3, 7], [0, 5], [10, 0], [4, 4]])
    a = 0.7
    ref = sum(stats.betabinom.logpmf(k, k + m, a, a) - math.log(math.comb(k + m, k)) for k, m in N)
    assert dirichlet_log_marginal(N, a) == pytest.approx(ref, rel=1e-12)


def test_degenerate_rows_go_to_the_bounds_and_bad_input_is_refused():
    point = np.array([[20, 0, 0], [0, 0, 15], [0, 9, 0]])  # every row one cell
    fit = fit_dirichlet_concentration(point)
    assert fit.at_bound and fit.alpha == ALPHA_BOUNDS[0]
    assert math.isnan(fit.std_error)
    even = np.array([[100, 100, 100]] * 50)  # less spread than multinomial
    fit = fit_dirichlet_concentration(even)
    assert fit.at_bound and fit.alpha == ALPHA_BOUNDS[1]
    # equal rows that are *not* uniform: a symmetric prior needs a finite alpha for them
    skew = fit_dirichlet_concentration(np.array([[200, 100, 0]] * 50))
    assert not skew.at_bound and 0.05 < skew.alpha < 1.0
    with pytest.raises(ValueError, match="not identified"):
        fit_dirichlet_concentration(np.eye(4, dtype=int))  # one count per row: L flat
    with pytest.raises(ValueError, match="non-negative integers"):
        fit_dirichlet_concentration(np.array([[1, -1]]))
    with pytest.raises(ValueError, match="non-negative integers"):
        fit_dirichlet_concentration(np.array([[1.5, 2]]))
    with pytest.raises(ValueError, match="every row is empty"):
        fit_dirichlet_concentration(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="length >= 2"):
        fit_dirichlet_concentration(np.array([[3], [4]]))
    with pytest.raises(ValueError, match="alpha"):
        dirichlet_log_marginal(point, 0.0)


def test_posterior_mean_and_intervals_are_the_beta_marginals():
    rng = np.random.default_rng(12)
    N = rng.integers(0, 30, size=(2, 3, 4)).astype(float)
    N[1, 2] = 0.0  # an unvisited row: the prior
    alpha, level = 0.7, 0.9
    mean, iv = dirichlet_posterior(N, alpha, level=level)
    assert iv.shape == (2, *N.shape)
    K = N.shape[-1]
    for idx in np.ndindex(N.shape):
        n_j, n = N[idx], N[idx[:-1]].sum()
        a, b = n_j + alpha, (n - n_j) + (K - 1) * alpha  # Beta marginal of entry j
        assert mean[idx] == pytest.approx(a / (a + b), rel=1e-14)
        assert iv[(0, *idx)] == pytest.approx(stats.beta(a, b).ppf(0.05), rel=1e-10)
        assert iv[(1, *idx)] == pytest.approx(stats.beta(a, b).ppf(0.95), rel=1e-10)
    np.testing.assert_allclose(mean[1, 2], 1.0 / K, rtol=1e-15)


def test_posterior_intervals_of_a_row_with_one_cell_have_closed_forms():
    # K = 2, alpha = 1, counts (0, n): entry 0 ~ Beta(1, n + 1), F(x) = 1 - (1 - x)^(n + 1);
    # entry 1 ~ Beta(n + 1, 1), F(x) = x^(n + 1)
    n, level = 40, 0.95
    mean, iv = dirichlet_posterior(np.array([[0.0, n]]), 1.0, level=level)
    q_lo, q_hi = (1 - level) / 2, (1 + level) / 2
    np.testing.assert_allclose(mean[0], [1 / (n + 2), (n + 1) / (n + 2)], rtol=1e-15)
    np.testing.assert_allclose(
        iv[:, 0, 0], [1 - (1 - q) ** (1 / (n + 1)) for q in (q_lo, q_hi)], rtol=1e-10
    )
    np.testing.assert_allclose(iv[:, 0, 1], [q ** (1 / (n + 1)) for q in (q_lo, q_hi)], rtol=1e-10)


def test_posterior_refuses_a_bad_level_or_alpha():
    with pytest.raises(ValueError, match="level"):
        dirichlet_posterior(np.ones((2, 2)), 1.0, level=1.0)
    with pytest.raises(ValueError, match="alpha"):
        dirichlet_posterior(np.ones((2, 2)), 0.0, level=0.9)
    with pytest.raises(ValueError, match="alpha"):
        dirichlet_draws(np.ones((2, 2)), np.array([1.0, -1.0]), np.random.default_rng(0), 2)


def test_draws_average_to_the_posterior_mean():
    rng = np.random.default_rng(13)
    N = rng.integers(0, 20, size=(3, 5)).astype(float)
    alpha, D = 0.5, 20000
    draws = dirichlet_draws(N, alpha, rng, D)
    assert draws.shape == (D, 3, 5)
    np.testing.assert_allclose(draws.sum(-1), 1.0, rtol=1e-12)
    mean, _ = dirichlet_posterior(N, alpha, level=0.5)
    tot = N.sum(-1, keepdims=True) + 5 * alpha
    se = np.sqrt(mean * (1 - mean) / (tot + 1) / D)  # Dirichlet variance / D
    assert np.all(np.abs(draws.mean(0) - mean) < 5 * se)


def test_draws_with_one_alpha_per_draw_equal_drawing_them_one_at_a_time():
    N = np.arange(12.0).reshape(2, 2, 3)
    alpha = np.array([0.1, 1.0, 10.0])
    batch = dirichlet_draws(N, alpha, np.random.default_rng(4), 3)
    rng = np.random.default_rng(4)
    single = np.concatenate([dirichlet_draws(N, float(a), rng, 1) for a in alpha])
    np.testing.assert_array_equal(batch, single)


def test_dirichlet_mean_is_the_closed_form_and_the_posterior_mean():
    counts = np.array([[3.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    a = 0.5
    expected = np.array([[3.5 / 5.5, 0.5 / 5.5, 1.5 / 5.5], [1 / 3, 1 / 3, 1 / 3]])
    np.testing.assert_allclose(dirichlet_mean(counts, a), expected, rtol=1e-15)
    mean, _ = dirichlet_posterior(counts, a, level=0.9)
    np.testing.assert_array_equal(dirichlet_mean(counts, a), mean)
