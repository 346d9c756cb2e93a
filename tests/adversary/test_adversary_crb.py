"""N Cov of the MLE against F^{-1} of control.fisher.fim, and error against sample size."""

import json

import numpy as np
import pytest

import adversary as adv
from control import stationary_occupation
from control.fisher import fim, structured_jacobian


def test_parameter_order_is_control_fisher_order(small_mdp, small_policy):
    truth = adv.TrueModel(small_mdp.P, small_policy)
    X, U, M = 3, 2, 6
    a = adv.parameter_vector(truth, "A")
    for m in range(M):
        for n in range(M - 1):
            assert a[m * (M - 1) + n] == truth.A[m, n]
    th = adv.parameter_vector(truth, "structured")
    for j in range(X):
        for u in range(U - 1):
            assert th[j * (U - 1) + u] == small_policy[j, u]
    for i in range(X):
        for u in range(U):
            for j in range(X - 1):
                assert th[X * (U - 1) + (i * U + u) * (X - 1) + j] == small_mdp.P[u, i, j]
    # and the Jacobian of a(theta) that control uses maps our theta's perturbations
    pi = stationary_occupation(small_mdp.P, small_policy)
    J = structured_jacobian(pi, small_mdp.P)
    h = 1e-7
    for k in (0, 4, 10):
        mu, P = small_policy.copy(), small_mdp.P.copy()
        if k < X * (U - 1):
            j, u = divmod(k, U - 1)
            mu[j, u] += h
            mu[j, U - 1] -= h
        else:
            r, j = divmod(k - X * (U - 1), X - 1)
            i, u = divmod(r, U)
            P[u, i, j] += h
            P[u, i, X - 1] -= h
        A2 = np.einsum("uij,jv->iujv", P, mu).reshape(M, M)
        np.testing.assert_allclose((A2[:, :-1].ravel() - a) / h, J[:, k], atol=1e-6)


@pytest.mark.slow
def test_crb_trace_statistic_within_its_sampling_interval(small_mdp, small_policy):
    # R = 300 runs of N = 5000: every row is visited hundreds of times, so the MLE is in its
    # asymptotic regime; E t = 1 and the 99 % CLT interval over runs must contain 1.
    res = adv.crb_comparison(
        small_mdp, small_policy, n_steps=5000, n_runs=300, rng=np.random.default_rng(1), level=0.99
    )
    for params in ("A", "structured"):
        c = res[params]
        assert c.runs_with_unvisited_rows == 0
        assert c.min_expected_count > 20  # rarest transition: ~25 expected counts
        assert c.consistent, (params, c.trace_ratio, c.trace_ratio_interval)
        lo, hi = c.trace_ratio_chi2_interval
        assert lo <= c.trace_ratio <= hi
        assert c.n_entries_outside == 0  # Bonferroni, family-wise level 1 %
        json.dumps(c.to_dict())
    assert res["A"].n_params == 30 and res["structured"].n_params == 15


def test_crb_interval_has_power_against_a_bound_off_by_two(small_mdp, small_policy):
    # Even at R = 100 runs the interval is narrow enough that a Fisher information wrong by
    # a factor of 2 (t = 1/2 or 2) would be rejected.
    res = adv.crb_comparison(
        small_mdp,
        small_policy,
        n_steps=2000,
        n_runs=100,
        rng=np.random.default_rng(2),
        params=("structured",),
    )
    lo, hi = res["structured"].trace_ratio_interval
    assert 0.5 < lo <= 1.0 <= hi < 2.0


@pytest.mark.slow
def test_mle_error_shrinks_like_inverse_sqrt_n(small_mdp, small_policy):
    ns = [1000, 3000, 10000]
    for component in ("P", "policy", "A"):
        c = adv.error_curve(
            small_mdp,
            small_policy,
            ns,
            n_runs=120,
            rng=np.random.default_rng(3),
            component=component,
        )
        # slope of log E[tv_sum] over a decade; its s.e. by the delta method from the
        # end points: sqrt(sum (se/mean)^2) / log(10); accept -1/2 within 4 s.e.
        rel = c.tv_sum_se / c.tv_sum_mean
        se_slope = np.sqrt(rel[0] ** 2 + rel[-1] ** 2) / np.log(10)
        assert abs(c.tv_slope + 0.5) < 4 * se_slope + 0.01, (component, c.tv_slope)
        # the squared error against tr(F^{-1})/N (CRB; first order) within 4 s.e. + 5 %
        # (finite-N terms are O(1/(N pi_min)) ~ 2 % at N = 1000)
        assert np.all(
            np.abs(c.sq_error_mean - c.sq_error_crb) < 4 * c.sq_error_se + 0.05 * c.sq_error_crb
        ), component
        np.testing.assert_allclose(c.tv_sum_mean, c.tv_sum_crb, atol=0, rtol=0.05 + 4 * rel.max())
        assert np.all(c.mean_unvisited == 0)
        json.dumps(c.to_dict())


def test_crb_prediction_uses_control_fim(small_mdp, small_policy):
    c = adv.error_curve(
        small_mdp, small_policy, [500], n_runs=2, rng=np.random.default_rng(0), component="P"
    )
    pi = stationary_occupation(small_mdp.P, small_policy)
    crb = np.linalg.inv(fim(pi, small_mdp.P, params="structured"))[3:, 3:]
    np.testing.assert_allclose(c.sq_error_crb, np.trace(crb) / 500, rtol=1e-12)


def test_bad_arguments(small_mdp, small_policy):
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_runs"):
        adv.crb_comparison(small_mdp, small_policy, n_steps=10, n_runs=1, rng=rng)
    with pytest.raises(ValueError, match="parameterisation"):
        adv.crb_comparison(
            small_mdp, small_policy, n_steps=10, n_runs=2, rng=rng, params=("paper",)
        )
    with pytest.raises(ValueError, match="component"):
        adv.error_curve(small_mdp, small_policy, [10], n_runs=2, rng=rng, component="mu")


def test_error_curve_for_a_plan_with_zeros_reports_no_crb(small_mdp):
    # a deterministic plan (as the LP returns): the FIM matrix does not exist, the Monte
    # Carlo still runs, rows (i, u) of unused actions are unvisited and counted
    mu = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    c = adv.error_curve(
        small_mdp,
        mu,
        [200, 800],
        n_runs=5,
        rng=np.random.default_rng(0),
        component="P",
        unvisited="exclude",
        estimator="bayes",
        prior=0.5,
    )
    assert not c.crb_available and "interior" in c.crb_reason
    assert np.all(np.isnan(c.sq_error_crb)) and np.all(np.isnan(c.tv_sum_crb))
    assert np.all(c.mean_unvisited == 3)  # the 3 unused (state, action) rows
    d = c.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["sq_error_crb"] == [None, None] and d["prior"] == 0.5
    # the policy is learnt exactly from any sample of a deterministic plan
    cp = adv.error_curve(
        small_mdp, mu, [100], n_runs=3, rng=np.random.default_rng(1), component="policy"
    )
    assert cp.tv_sum_mean[0] == 0.0


def test_error_curve_refuses_a_non_integer_sample_size():
    from control import random_mdp

    mdp = random_mdp(2, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_steps must be a 1-D sequence of integers"):
        adv.error_curve(
            mdp, np.full((2, 2), 0.5), [100, 150.5], n_runs=2, rng=np.random.default_rng(1)
        )
