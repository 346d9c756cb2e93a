"""The masking form "intercept" (control.masking.intercept): with an identity confusion it
is the label form structured_mu (solved by the independent CCP + Newton route); with a
noisy one its plan has the lowest listener information of the plans at the same budget,
and random feasible SLSQP starts find nothing lower."""

from __future__ import annotations

import numpy as np
import pytest

import control
from control.masking.common import occupation_from_policy

X, U = 4, 3
CA = np.array([[0.75, 0.2, 0.02, 0.03], [0.2, 0.75, 0.02, 0.03], [0.02, 0.02, 0.66, 0.3]])


@pytest.fixture(scope="module")
def problem():
    mdp = control.random_mdp(X, U, np.random.default_rng(3), concentration=2.0)
    return mdp, control.solve_plan(mdp).pi


def test_identity_confusion_is_the_label_structured_mu_form(problem):
    mdp, pi0 = problem
    ref = control.MaskingProblem(mdp, pi0, fisher_form="structured_mu").solve_budget(0.3)
    res = control.mask_intercept(mdp, pi0, 0.3, np.eye(U), starts=("uniform", "maxent"))
    assert res.converged
    assert res.logdet == pytest.approx(ref.logdet, rel=1e-6, abs=1e-6)
    assert np.abs(res.pi - ref.pi).max() < 1e-4


def test_noisy_confusion_lowers_the_listener_information(problem):
    mdp, pi0 = problem
    b = 0.3
    res = control.mask_intercept(mdp, pi0, b, CA)
    assert res.converged and res.cost_perturbation <= b * (1 + 1e-6)
    inflow = np.einsum("uij,iu->j", mdp.P, res.pi)
    assert np.abs(res.pi.sum(axis=1) - inflow).max() < 1e-8 and res.pi.sum() == pytest.approx(1)
    label = control.MaskingProblem(mdp, pi0, fisher_form="structured_mu").solve_budget(b).pi
    maxent = control.max_entropy_plan(mdp, pi0, b).pi
    for other in (label, maxent):
        assert res.logdet < control.intercept_logdet(other, mdp.P, CA, "policy") - 1e-3
    # the label adversary learns more from the intercept-masked plan than from its own
    assert res.logdet_label > control.fisher.logdet(label, mdp.P, "structured", "policy")
    # random feasible starts (Dirichlet policies pulled onto the budget) find nothing lower
    from scipy.optimize import minimize

    from control.masking.common import polytope

    poly = polytope(mdp)
    A, rhs = poly.equality(drop_redundant=True)
    cost0 = float(np.sum(mdp.c * pi0))
    rng = np.random.default_rng(0)
    for _ in range(4):
        x = occupation_from_policy(mdp.P, rng.dirichlet(np.ones(U), size=X))
        t = min(1.0, 0.999 * b * cost0 / max(float(np.sum(mdp.c * x)) - cost0, 1e-300))
        x0 = ((1 - t) * pi0 + t * x).ravel()
        out = minimize(
            lambda z: control.intercept_logdet(z.reshape(X, U), mdp.P, CA, "policy"),
            np.maximum(x0, 1e-9),
            jac=lambda z: control.intercept_logdet_grad(
                z.reshape(X, U), mdp.P, CA, "policy"
            ).ravel(),
            method="SLSQP",
            bounds=[(1e-9, 1)] * x0.size,
            constraints=[
                {"type": "eq", "fun": lambda z: A @ z - rhs, "jac": lambda z: A},
                {"type": "ineq", "fun": lambda z: np.array([(1 + b) * cost0 - poly.c @ z])},
            ],
            options={"maxiter": 500, "ftol": 1e-12},
        )
        if out.status in (0, 8) and poly.c @ out.x <= (1 + b) * cost0 * (1 + 1e-6):
            assert out.fun >= res.logdet - 1e-6 * abs(res.logdet)


def test_bad_input(problem):
    mdp, pi0 = problem
    with pytest.raises(ValueError, match="budget"):
        control.mask_intercept(mdp, pi0, 0.0, CA)
    with pytest.raises(ValueError, match="starts"):
        control.mask_intercept(mdp, pi0, 0.2, CA, starts=("paper",))
    with pytest.raises(ValueError, match="action_confusion"):
        control.mask_intercept(mdp, pi0, 0.2, CA[:2])
