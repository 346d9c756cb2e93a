"""Maximum-entropy plans at a budget (Savas et al. 2020), checked against feasible plans."""

import numpy as np
import pytest

import control
from control.masking import MaskingProblem
from control.masking.maxent import entropy, max_entropy_plan


@pytest.fixture(scope="module")
def paper():
    mdp = control.paper_model()
    return mdp, control.solve_plan(mdp).pi


@pytest.mark.parametrize("kind", ["occupation", "rate"])
def test_max_entropy_plan_sits_at_its_budget_and_beats_feasible_plans(paper, kind):
    mdp, pi0 = paper
    b = 0.2
    res = max_entropy_plan(mdp, pi0, b, kind=kind)
    assert res.budget_active and abs(res.cost_perturbation - b) <= 1e-3 * b
    # every plan that meets the budget has no more entropy: the masked plan, and random
    # mixtures of the max-entropy plan with random stationary plans, scaled into the budget
    masked = MaskingProblem(mdp, pi0).solve_budget(b)
    assert entropy(masked.pi, mdp.P, kind) <= res.entropy + 1e-7
    rng = np.random.default_rng(4)
    cost0 = float(np.sum(mdp.c * pi0))
    for _ in range(30):
        other = control.stationary_occupation(mdp.P, rng.dirichlet(np.ones(4), size=10))
        # largest t with cost of (1-t) pi0 + t other <= (1+b) cost0
        t = min(1.0, b * cost0 / max(np.sum(mdp.c * other) - cost0, 1e-12))
        cand = 0.5 * (res.pi + (1 - t) * pi0 + t * other)
        assert np.sum(mdp.c * cand) <= (1 + b) * cost0 * (1 + 1e-9)
        assert entropy(cand, mdp.P, kind) <= res.entropy + 1e-7


def test_entropy_rate_is_that_of_the_state_action_chain(paper):
    # direct route: entropy rate of the Markov chain A (eq:AugTrans) with stationary law pi,
    # H = -sum_m pi_m sum_n A_mn log A_mn
    mdp, _ = paper
    pi = control.stationary_occupation(
        mdp.P, np.random.default_rng(1).dirichlet(np.ones(4), size=10)
    )
    A = control.fisher.augmented_chain(pi, mdp.P).A
    with np.errstate(divide="ignore", invalid="ignore"):
        H = -np.sum(pi.ravel()[:, None] * np.where(A > 0, A * np.log(A), 0.0))
    np.testing.assert_allclose(entropy(pi, mdp.P, "rate"), H, rtol=1e-10)


def test_unconstrained_occupation_entropy_of_a_doubly_stochastic_mdp_is_log_xu():
    # with doubly stochastic P under every action the uniform pi is stationary: max entropy
    # log(X U) exactly
    X, U = 4, 2
    P = np.stack([np.full((X, X), 1 / X), np.roll(np.eye(X), 1, axis=1) * 0.5 + 0.125])
    mdp = control.MDP(P, np.arange(X * U, dtype=float).reshape(X, U) + 1.0)
    res = max_entropy_plan(mdp, control.solve_plan(mdp).pi, None)
    np.testing.assert_allclose(res.entropy, np.log(X * U), rtol=1e-7)


def test_bad_budget_and_kind(paper):
    mdp, pi0 = paper
    with pytest.raises(ValueError, match=r"budget b = -1 must be > 0"):
        max_entropy_plan(mdp, pi0, -1)
    with pytest.raises(ValueError, match="unknown entropy kind 'gibbs'"):
        max_entropy_plan(mdp, pi0, 0.2, kind="gibbs")
