"""The adversary's Dirichlet names are the control layer's (control.dirichlet; tested in
tests/control/test_dirichlet.py), and its Bayesian estimator uses the same posterior."""

import numpy as np

import adversary
import control


def test_adversary_dirichlet_names_are_controls_objects():
    assert adversary.ConcentrationFit is control.ConcentrationFit
    assert adversary.dirichlet_log_marginal is control.dirichlet_log_marginal
    assert adversary.fit_dirichlet_concentration is control.fit_dirichlet_concentration


def test_estimate_bayes_p_is_the_control_posterior_of_its_counts():
    rng = np.random.default_rng(3)
    traj = adversary.sample_trajectory(
        control.random_mdp(3, 2, rng), np.full((3, 2), 0.5), 500, rng
    )
    est = adversary.estimate_bayes(traj, 3, 2, prior=adversary.DirichletPrior(P=0.4), level=0.8)
    mean, iv = control.dirichlet_posterior(
        est.transition_counts.reshape(3, 2, 3, 2).sum(axis=3).transpose(1, 0, 2), 0.4, level=0.8
    )
    np.testing.assert_array_equal(est.P, mean)
    np.testing.assert_array_equal(est.intervals["P"], iv)
