"""Algorithm 1 (alg:BCD) for eq:ECCMLogCost: the c-step against a QP solver, monotone
decrease on the iterates' own objective values, stationarity by finite differences."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import null_space

import control
from control.masking.common import polytope
from control.masking.cost import cost_step


@pytest.fixture(scope="module")
def paper():
    mdp = control.paper_model()
    return mdp, control.solve_plan(mdp)


def _J(mdp, pi0, c, pi, g1, g2, fisher):
    """eq:ECCMLogCost written out here (not through the code under test): exact form
    log det F = -sum log pi + X U^2 sum log pi_X - U sum log P; literal: sum log pi_X."""
    X, U = mdp.n_states, mdp.n_actions
    d = np.sum(c * pi) - np.sum(mdp.c * pi0)
    if fisher == "exact":
        T = -np.sum(np.log(pi)) + X * U * U * np.sum(np.log(pi.sum(1))) - U * np.sum(np.log(mdp.P))
    else:
        T = np.sum(np.log(pi.sum(1)))
    return d * d + g1 * np.sum((c - mdp.c) ** 2) + g2 * T


def test_cost_step_equals_the_qp_solution():
    rng = np.random.default_rng(0)
    pi = rng.dirichlet(np.ones(12)).reshape(4, 3)
    c0 = rng.uniform(0.2, 1.0, (4, 3))
    for g1 in (1e-3, 0.5, 20.0):
        c = cp.Variable((4, 3))
        t = 0.3
        cp.Problem(
            cp.Minimize(cp.square(cp.sum(cp.multiply(c, pi)) - t) + g1 * cp.sum_squares(c - c0))
        ).solve(solver=cp.CLARABEL)
        np.testing.assert_allclose(cost_step(pi, c0, t, g1), c.value, atol=1e-7)


def test_cost_step_with_a_floor_equals_the_constrained_qp():
    rng = np.random.default_rng(4)
    pi = rng.dirichlet(np.ones(12)).reshape(4, 3)
    c0 = rng.uniform(0.01, 0.2, (4, 3))
    for g1, t in ((1e-2, 0.01), (1e-1, 0.02), (1.0, 0.5)):  # targets below and above c0.pi
        c = cp.Variable((4, 3))
        cp.Problem(
            cp.Minimize(cp.square(cp.sum(cp.multiply(c, pi)) - t) + g1 * cp.sum_squares(c - c0)),
            [c >= 0],
        ).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        ours = cost_step(pi, c0, t, g1, floor=0.0)
        # interior point stops ~1e-8 inside the bound; the root-finding answer sits on it
        np.testing.assert_allclose(ours, c.value, atol=1e-7)
        assert ours.min() >= 0.0

        def f(x, t=t, g1=g1):
            return (np.sum(x * pi) - t) ** 2 + g1 * np.sum((x - c0) ** 2)

        assert f(ours) <= f(np.clip(c.value, 0.0, None)) + 1e-12


def test_cost_floor_keeps_costs_nonnegative_and_descent(paper):
    mdp, plan = paper
    free = control.mask_costs(mdp, plan.pi, gamma1=0.01, gamma2=1e-3)
    assert free.c.min() < 0  # as printed, c is free and goes negative for small gamma1
    r = control.mask_costs(mdp, plan.pi, gamma1=0.01, gamma2=1e-3, cost_floor=0.0)
    assert r.c.min() >= 0.0 and r.converged and r.residual <= 1e-6
    assert np.all(np.diff(r.history) <= 1e-9 * np.abs(r.history[:-1]).clip(1.0))
    with pytest.raises(ValueError, match="cost_floor"):
        control.mask_costs(mdp, plan.pi, gamma1=1.0, gamma2=1.0, cost_floor=1.0)


@pytest.mark.parametrize("fisher", ["exact", "literal"])
def test_objective_decreases_monotonically_on_the_iterates(paper, fisher):
    mdp, plan = paper
    for seed in (1, 2):
        r = control.mask_costs(
            mdp,
            plan.pi,
            gamma1=0.1,
            gamma2=1e-3,
            fisher=fisher,
            init="random",
            rng=np.random.default_rng(seed),
        )
        vals = np.array([_J(mdp, plan.pi, c, pi, 0.1, 1e-3, fisher) for c, pi in r.iterates])
        np.testing.assert_allclose(vals, r.history, rtol=1e-10, atol=1e-12)
        # each step starts from the previous iterate; allow Clarabel's 1e-10 accuracy
        assert np.all(np.diff(vals) <= 1e-9 * np.abs(vals[:-1]).clip(1.0))
        assert vals[-1] < vals[0]
        assert r.converged and r.eps[-1] <= 1e-12, r.status


def test_stops_at_a_stationary_point_exact_form(paper):
    mdp, plan = paper
    g1, g2 = 1.0, 1e-4
    r = control.mask_costs(mdp, plan.pi, gamma1=g1, gamma2=g2)
    assert r.converged and r.residual <= 1e-6
    assert np.all(r.pi > 0)  # exact form: interior answer
    # independent check: central differences of J on the feasible directions of pi
    # (null space of the balance and normalisation rows) and on c
    poly = polytope(mdp)
    A = np.vstack([poly.E, np.ones(poly.n)])
    Z = null_space(A)
    h = 1e-7
    x0 = r.pi.ravel()
    g_pi = [
        (
            _J(mdp, plan.pi, r.c, (x0 + h * z).reshape(r.pi.shape), g1, g2, "exact")
            - _J(mdp, plan.pi, r.c, (x0 - h * z).reshape(r.pi.shape), g1, g2, "exact")
        )
        / (2 * h)
        for z in Z.T
    ]
    scale = g2 * np.max(1.0 / r.pi)  # size of the gradient's largest entry
    assert np.max(np.abs(g_pi)) <= 1e-4 * scale
    E = np.eye(r.c.size)
    g_c = [
        (
            _J(mdp, plan.pi, r.c + h * e.reshape(r.c.shape), r.pi, g1, g2, "exact")
            - _J(mdp, plan.pi, r.c - h * e.reshape(r.c.shape), r.pi, g1, g2, "exact")
        )
        / (2 * h)
        for e in E
    ]
    assert np.max(np.abs(g_c)) <= 1e-6


def test_answer_is_a_fixed_point(paper):
    mdp, plan = paper
    r = control.mask_costs(mdp, plan.pi, gamma1=1.0, gamma2=1e-4)
    again = control.mask_costs(mdp, plan.pi, gamma1=1.0, gamma2=1e-4, c_init=r.c, pi_init=r.pi)
    assert again.iterations <= 2 and again.converged
    np.testing.assert_allclose(again.pi, r.pi, atol=1e-6)


def test_larger_gamma1_perturbs_the_costs_less(paper):
    mdp, plan = paper
    small = control.mask_costs(mdp, plan.pi, gamma1=0.01, gamma2=1e-3)
    large = control.mask_costs(mdp, plan.pi, gamma1=10.0, gamma2=1e-3)
    assert large.cost_change < small.cost_change


def test_bad_input(paper):
    mdp, plan = paper
    with pytest.raises(ValueError, match="gamma1"):
        control.mask_costs(mdp, plan.pi, gamma1=0.0, gamma2=1.0)
    with pytest.raises(ValueError, match="needs rng"):
        control.mask_costs(mdp, plan.pi, gamma1=1.0, gamma2=1.0, init="random")
    with pytest.raises(ValueError, match="unknown Fisher form"):
        control.mask_costs(mdp, plan.pi, gamma1=1.0, gamma2=1.0, fisher="structured")


def test_converged_means_stationary_not_only_a_small_step():
    # The paper-literal term at this weight stops on a small step near a face of the
    # polytope; "converged" is only claimed when the stationarity residual is below KKT_TOL.
    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    r = control.mask_costs(mdp, pi0, gamma1=1.0, gamma2=1e-3, fisher="literal")
    assert r.converged == (r.residual <= control.masking.KKT_TOL), (r.status, r.residual)
    if not r.converged:
        assert r.status.startswith(("stalled", "max_iter")), r.status
