"""The default masking solver against independent references: exhaustive edge enumeration
(the paper's concave form) and the paper-style SLSQP multistart."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import control
from control.masking import MaskingProblem
from control.masking.edges import enumerate_edges
from control.masking.multistart import masking_multistart as multistart


def _no_worse(f, f_ref):
    """The issue's target: never worse than the reference by more than 1e-6 max(1, |f|)."""
    return f <= f_ref + 1e-6 * max(1.0, abs(f_ref))


@pytest.mark.slow
def test_paper_form_matches_edge_enumeration_on_the_10x4_model():
    # eq:detFIM1 is concave in pi, so on each cost slice its minimum is where an edge of
    # the occupation polytope crosses the slice (or a cheaper vertex): enumerating the 4^10
    # deterministic plans and the 15.7 M edges between plans that differ in one state
    # gives the global optimum, independently of the CCP and the local edge search.
    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    prob = MaskingProblem(mdp, pi0, form="paper")
    budgets = np.array([0.01, 0.1, 0.3, 0.6])
    ref = enumerate_edges(mdp, prob.dc, (1 + budgets) * prob.cost0)
    assert ref.n_plans == 4**10 and ref.n_edges == 10 * 6 * 4**9
    for b, v_ref in zip(budgets, ref.values, strict=True):
        res = prob.solve_budget(b)
        v = res.logdet - prob.dc.kappa
        assert res.converged, res.status
        assert abs(v - v_ref) <= 1e-6 * max(1.0, abs(v_ref)), (b, v, v_ref)
    # and the unconstrained minimiser (b_max) is the best vertex
    free = enumerate_edges(mdp, prob.dc, np.array([10.0]))
    np.testing.assert_allclose(
        prob.unconstrained.logdet - prob.dc.kappa, free.values[0], rtol=1e-12
    )


def test_paper_form_matches_edge_enumeration_on_a_random_model():
    mdp = control.random_mdp(6, 3, np.random.default_rng(3))
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi, form="paper")
    budgets = prob.b_max * np.array([0.05, 0.3, 0.7])
    ref = enumerate_edges(mdp, prob.dc, (1 + budgets) * prob.cost0)
    for b, v_ref in zip(budgets, ref.values, strict=True):
        v = prob.solve_budget(b).logdet - prob.dc.kappa
        assert abs(v - v_ref) <= 1e-6 * max(1.0, abs(v_ref)), (b, v, v_ref)


@pytest.mark.parametrize("form", ["exact", "paper", "structured"])
def test_default_solver_no_worse_than_slsqp_multistart_best(form):
    mdp = control.random_mdp(5, 3, np.random.default_rng(11))
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi, form=form, block="policy")
    for b in prob.b_max * np.array([0.1, 0.5]):
        ours = prob.solve_budget(b)
        ms = multistart(prob, rng=np.random.default_rng(5), budget=b, n_starts=15)
        assert ours.converged
        # SLSQP's accepted runs may exceed the budget by up to 1e-6 relative (FEAS_TOL), and
        # that slack alone lowers f by ~lambda * 1e-6 (here 1.9e-6 relative): compare at the
        # cost SLSQP reached
        b_ms = min(max(ms.best.cost_perturbation, b), prob.b_max)
        f = prob.solve_budget(b_ms, warm_start=ours.pi).objective if b_ms > b else ours.objective
        assert _no_worse(f, ms.best.objective), (b, f, ms.best.objective)
        # the averaged policy of the runs is no optimum: never better than the best run
        assert ms.averaged.objective >= ms.best.objective - 1e-9 * abs(ms.best.objective) or (
            ms.averaged.cost_perturbation > b
        )


def test_default_solver_no_worse_than_slsqp_on_the_paper_model():
    mdp = control.paper_model()
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi, form="exact")
    ours = prob.solve_budget(0.2)
    # about 1 in 5 SLSQP runs is accepted here (bench_masking.py: 31-46 of 200), so 20
    # starts leave all failing with probability ~0.8^20 = 1 %; the seed is fixed
    ms = multistart(prob, rng=np.random.default_rng(2), budget=0.2, n_starts=20)
    assert _no_worse(ours.objective, ms.best.objective)
    assert ms.n_converged >= 1


def test_gamma_form_no_worse_than_slsqp():
    mdp = control.random_mdp(5, 3, np.random.default_rng(12))
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi, form="exact")
    for gamma in (1e-4, 1e-2):
        ours = prob.solve_gamma(gamma)
        ms = multistart(prob, rng=np.random.default_rng(6), gamma=gamma, n_starts=15)
        assert ours.converged and ours.kkt_residual <= 1e-8
        assert _no_worse(ours.objective, ms.best.objective), (
            gamma,
            ours.objective,
            ms.best.objective,
        )


def test_multistart_rejects_bad_arguments():
    mdp = control.random_mdp(4, 2, np.random.default_rng(1))
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="exactly one of budget and gamma"):
        multistart(prob, rng=rng)
    with pytest.raises(ValueError, match="gamma = 0.0 must be > 0"):
        multistart(prob, rng=rng, gamma=0.0)
    with pytest.raises(ValueError, match="n_starts = 0"):
        multistart(prob, rng=rng, budget=0.5 * prob.b_max, n_starts=0)


def test_gamma_form_paper_matches_brute_force_over_all_edges():
    # eq:ECCMLog1 with the concave paper form: at fixed cost the quadratic is constant, so
    # the minimiser lies on an edge. Reference: every edge of a 5x3 model (3^5 plans) on a
    # 4001-point grid, then bounded Brent on the best edges -- no CCP, no local search.

    mdp = control.random_mdp(5, 3, np.random.default_rng(12))
    prob = MaskingProblem(mdp, control.solve_plan(mdp).pi, form="paper")
    a, cost0 = prob.dc.a, prob.cost0
    D = np.array(np.meshgrid(*[range(3)] * 5, indexing="ij")).reshape(5, -1).T
    pis = np.array([control.stationary_occupation(mdp.P, np.eye(3)[d]) for d in D])
    code = {tuple(d): k for k, d in enumerate(D)}
    pairs = [
        (k, code[tuple(np.where(np.arange(5) == s, v, d))])
        for k, d in enumerate(D)
        for s in range(5)
        for v in range(d[s] + 1, 3)
    ]
    A, B = np.array(pairs).T
    t = np.linspace(0, 1, 4001)
    for gamma in (1e-4, 1e-3, 1e-2):

        def phi(tt, i, j, gamma=gamma):
            pi = (1 - tt) * pis[i] + tt * pis[j]
            return (np.sum(mdp.c * pi) - cost0) ** 2 + gamma * a * np.sum(np.log(pi.sum(1)))

        cost = np.einsum("kiu,iu->k", pis, mdp.c)
        px = pis.sum(axis=2)
        grid = ((1 - t)[None] * cost[A, None] + t[None] * cost[B, None] - cost0) ** 2 + (
            gamma
            * a
            * np.sum(
                np.log((1 - t)[None, :, None] * px[A, None] + t[None, :, None] * px[B, None]),
                axis=2,
            )
        )
        best = np.inf
        for e in np.argsort(grid.min(axis=1))[:5]:
            t0 = t[np.argmin(grid[e])]
            r = minimize_scalar(
                phi,
                bounds=(max(0, t0 - 1e-3), min(1, t0 + 1e-3)),
                args=(A[e], B[e]),
                method="bounded",
                options={"xatol": 1e-14},
            )
            best = min(best, r.fun, grid[e].min())
        ours = prob.solve_gamma(gamma)
        f = ours.objective - gamma * prob.dc.kappa
        assert ours.converged
        assert abs(f - best) <= 1e-6 * max(1.0, abs(best)), (gamma, f, best)
