"""control.support_prior against closed forms and a process with structural zeros."""

from __future__ import annotations

import numpy as np
import pytest

from control.dirichlet import dirichlet_log_marginal, fit_dirichlet_concentration
from control.support_prior import (
    compare_priors,
    counts_of,
    cv_log_score,
    fit_support_alpha,
    log_marginal,
    support,
)


def _chain(rng, P, n):
    U, X, _ = P.shape
    s = np.empty(n + 1, dtype=int)
    a = rng.integers(U, size=n + 1)
    s[0] = 0
    for k in range(n):
        s[k + 1] = rng.choice(X, p=P[a[k], s[k]])
    return s, a


def _structural(rng, X=6, U=2):
    """Action 0 reaches only states 0..2, action 1 only 3..5 (a coarse mode cannot reach
    a fine mode's SINR bins)."""
    P = np.zeros((U, X, X))
    P[0, :, :3] = rng.dirichlet(np.ones(3), size=X)
    P[1, :, 3:] = rng.dirichlet(np.ones(3), size=X)
    return P


def test_log_marginal_is_the_symmetric_closed_form_for_a_constant_prior():
    rng = np.random.default_rng(0)
    N = rng.integers(0, 9, size=(2, 4, 4)).astype(float)
    assert log_marginal(N, np.full(N.shape, 0.7)) == pytest.approx(dirichlet_log_marginal(N, 0.7))


def test_without_structural_zeros_the_support_prior_is_the_symmetric_one():
    rng = np.random.default_rng(1)
    P = rng.dirichlet(np.ones(4) * 3, size=(2, 4))
    s, a = _chain(rng, P, 3000)
    N = counts_of(s, a, 4, 2)
    assert support(N).all()
    # leak = alpha: the same prior, the same ML alpha as the symmetric fit
    assert fit_support_alpha(N, 1.0) == pytest.approx(
        fit_dirichlet_concentration(N).alpha, rel=1e-5
    )
    sym = cv_log_score(s, a, 4, 2, "symmetric")
    sup = cv_log_score(s, a, 4, 2, "support", leak_rel=1.0)
    assert sup == pytest.approx(sym, abs=1e-6)


def test_with_structural_zeros_the_support_prior_predicts_better_and_leaks_little():
    rng = np.random.default_rng(2)
    P = _structural(rng)
    s, a = _chain(rng, P, 2000)
    cmp = compare_priors(s, a, 6, 2)
    assert cmp.better == "support" and cmp.support > cmp.symmetric
    assert cmp.leak_rel <= 1e-3  # the off-support transitions never happen
    # the symmetric prior's mass on impossible transitions, against the support prior's
    N = counts_of(s, a, 6, 2)
    alpha_sym = fit_dirichlet_concentration(N).alpha
    off = ~support(N)
    mass_sym = (alpha_sym / (N.sum(-1, keepdims=True) + 6 * alpha_sym)) * off
    prior = np.where(support(N), cmp.alpha, cmp.leak_rel * cmp.alpha)
    mass_sup = (prior / (N + prior).sum(-1, keepdims=True)) * off
    assert mass_sup.sum() < 1e-2 * mass_sym.sum()


def test_bad_prior_name_is_refused():
    s = np.array([0, 1, 0, 1, 1, 0])
    with pytest.raises(ValueError, match="prior = 'x'"):
        cv_log_score(s, np.zeros(6, dtype=int), 2, 1, "x")
