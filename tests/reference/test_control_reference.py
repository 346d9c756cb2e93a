"""Control-layer references: textbook closed forms and exhaustive enumeration."""

import itertools

import numpy as np
import pytest

from control import MDP, fisher, paper_model, relative_value_iteration, solve_plan


def _all_deterministic_costs(mdp: MDP, chunk: int = 4096) -> np.ndarray:
    """Average cost of every deterministic stationary policy (|U|^|X| of them), by solving
    pi_X (I - P_mu) = 0, 1^T pi_X = 1 for each policy in batches."""
    X, U = mdp.n_states, mdp.n_actions
    policies = np.array(list(itertools.product(range(U), repeat=X)), dtype=np.intp)
    costs = np.empty(len(policies))
    rows = np.arange(X)
    for s in range(0, len(policies), chunk):
        act = policies[s : s + chunk]  # (B, X)
        P_mu = mdp.P[act, rows[None, :], :]  # (B, X, X): row i is P[act_i, i, :]
        lhs = np.transpose(np.eye(X) - P_mu, (0, 2, 1)).copy()
        lhs[:, -1, :] = 1.0  # replace one balance equation (redundant) by normalisation
        rhs = np.zeros((len(act), X, 1))
        rhs[:, -1, 0] = 1.0
        pi_x = np.linalg.solve(lhs, rhs)[..., 0]
        costs[s : s + chunk] = np.sum(pi_x * mdp.c[rows[None, :], act], axis=1)
    return costs


@pytest.mark.slow
def test_paper_lp_optimum_is_the_best_of_all_4_pow_10_deterministic_policies():
    mdp = paper_model()
    costs = _all_deterministic_costs(mdp)
    best = int(np.argmin(costs))
    plan = solve_plan(mdp)
    np.testing.assert_allclose(plan.cost, costs[best], rtol=0, atol=1e-10)
    expected_actions = np.array(list(itertools.product(range(4), repeat=10))[best])
    np.testing.assert_array_equal(plan.actions, expected_actions)
    np.testing.assert_allclose(relative_value_iteration(mdp).cost, costs[best], atol=1e-10)


def test_two_state_chain_closed_forms():
    """One action, P = [[1-p, p], [q, 1-q]]: pi = (q, p)/(p+q), g = pi . c, and the FIM of the
    free entries (a_00, a_10) is diag(pi_0/(p(1-p)), pi_1/(q(1-q))) (Billingsley 1961, §2)."""
    p, q = 0.3, 0.15
    P = np.array([[[1 - p, p], [q, 1 - q]]])
    c = np.array([[2.0], [5.0]])
    mdp = MDP(P, c)
    pi = np.array([[q], [p]]) / (p + q)
    plan = solve_plan(mdp)
    np.testing.assert_allclose(plan.pi, pi, atol=1e-14)
    np.testing.assert_allclose(plan.cost, (2.0 * q + 5.0 * p) / (p + q), atol=1e-14)
    F = np.diag([pi[0, 0] / (p * (1 - p)), pi[1, 0] / (q * (1 - q))])
    np.testing.assert_allclose(fisher.fim(pi, P, "A"), F, rtol=1e-13)
    np.testing.assert_allclose(fisher.logdet(pi, P, "exact"), np.log(np.linalg.det(F)), rtol=1e-13)
    # with one action the structured FIM is the P block alone (mu has no free entries)
    np.testing.assert_allclose(fisher.fim(pi, P, "structured"), F, rtol=1e-13)
