"""Type-II ML concentration of a symmetric Dirichlet (adversary.fit_dirichlet_concentration)
against simulation (recovery within the asymptotic standard error), the digamma gradient (a
second formula), a brute-force grid and the Beta-binomial closed form."""

import math

import numpy as np
import pytest
from scipy import stats

from adversary import dirichlet_log_marginal, fit_dirichlet_concentration
from adversary.prior_fit import (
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
    assert fit.std_error < 0.2 * alpha0          # the data do pin alpha down


def test_curvature_closed_form_matches_a_difference_of_the_gradient():
    rng = np.random.default_rng(8)
    N = _draw(0.8, 30, 5, 40, rng)
    for a in (0.05, 0.8, 20.0):
        h = 1e-6 * a
        fd = (dirichlet_log_marginal_grad(N, a + h) - dirichlet_log_marginal_grad(N, a - h)) \
            / (2 * h)
        assert dirichlet_log_marginal_curvature(N, a) == pytest.approx(fd, rel=1e-5)


def test_maximiser_is_a_zero_of_the_digamma_gradient_and_beats_a_grid():
    rng = np.random.default_rng(6)
    N = _draw(0.5, 60, 4, 80, rng).reshape(3, 20, 4)        # any leading shape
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
    ref = sum(stats.betabinom.logpmf(k, k + m, a, a) - math.log(math.comb(k + m, k))
              for k, m in N)
    assert dirichlet_log_marginal(N, a) == pytest.approx(ref, rel=1e-12)


def test_degenerate_rows_go_to_the_bounds_and_bad_input_is_refused():
    point = np.array([[20, 0, 0], [0, 0, 15], [0, 9, 0]])       # every row one cell
    fit = fit_dirichlet_concentration(point)
    assert fit.at_bound and fit.alpha == ALPHA_BOUNDS[0]
    assert math.isnan(fit.std_error)
    even = np.array([[100, 100, 100]] * 50)              # less spread than multinomial
    fit = fit_dirichlet_concentration(even)
    assert fit.at_bound and fit.alpha == ALPHA_BOUNDS[1]
    # equal rows that are *not* uniform: a symmetric prior needs a finite alpha for them
    skew = fit_dirichlet_concentration(np.array([[200, 100, 0]] * 50))
    assert not skew.at_bound and 0.05 < skew.alpha < 1.0
    with pytest.raises(ValueError, match="not identified"):
        fit_dirichlet_concentration(np.eye(4, dtype=int))     # one count per row: L flat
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
