"""Paper-literal objectives (eq:ECCMLog1, eq:ECCMLogCost, eq:ECCMLogTransition) against
values evaluated by hand, and the library's Fisher terms against control.fisher.logdet."""

import math

import numpy as np
import pytest

import control
from control import fisher
from control.masking.paper_objectives import fisher_term

# A 2-state, 2-action case; the numbers below are worked out by hand in the comments.
PI = np.array([[0.1, 0.3], [0.2, 0.4]])  # pi_X = (0.4, 0.6): sum log pi_X = ln 0.24
PI0 = np.array([[0.5, 0.0], [0.0, 0.5]])
C0 = np.array([[1.0, 2.0], [3.0, 4.0]])  # c0.pi = .1+.6+.6+1.6 = 2.9; c0.pi0 = .5+2 = 2.5
C = np.array([[1.5, 2.0], [3.0, 3.5]])  # c.pi = .15+.6+.6+1.4 = 2.75; sum (c-c0)^2 = 0.5
P = np.array([[[0.5, 0.5], [0.25, 0.75]], [[0.9, 0.1], [0.4, 0.6]]])
P0 = np.array([[[0.6, 0.4], [0.25, 0.75]], [[0.8, 0.2], [0.5, 0.5]]])
# sum |P - P0| = .1+.1+0+0+.1+.1+.1+.1 = 0.6
# prod P = .5*.5*.25*.75*.9*.1*.4*.6 = 0.0010125


def test_eccm_log1_as_printed_equals_hand_value():
    term = control.literal_term("ECCMLog1", 2, 2)
    v = control.eccm_log1(PI, c0=C0, pi0=PI0, P=P, gamma=0.5, term=term)
    # (2.9 - 2.5)^2 + 0.5 ln(0.4 * 0.6)
    assert v.total == pytest.approx(0.16 + 0.5 * math.log(0.24), abs=1e-14)
    assert v.cost_term == pytest.approx(0.16, abs=1e-14)
    assert v.fisher == pytest.approx(math.log(0.24), abs=1e-14)
    assert v.penalty_term == 0.0


def test_eccm_log_cost_as_printed_equals_hand_value():
    term = control.literal_term("ECCMLogCost", 2, 2)
    v = control.eccm_log_cost(PI, C, c0=C0, pi0=PI0, P=P, gamma1=2.0, gamma2=0.1, term=term)
    # (2.75 - 2.5)^2 + 2 * 0.5 + 0.1 ln 0.24: the first term is (sum c pi - c0 pi0)^2
    assert v.total == pytest.approx(0.0625 + 1.0 + 0.1 * math.log(0.24), abs=1e-14)
    assert v.cost_term == pytest.approx(0.0625, abs=1e-14)
    assert v.penalty_term == pytest.approx(1.0, abs=1e-14)


def test_eccm_log_transition_as_printed_equals_hand_value():
    term = control.literal_term("ECCMLogTransition", 2, 2)
    assert (term.a, term.b, term.p) == (4.0, 0.0, -1.0)  # exponent |X||U| on pi_X, 1 on P
    v = control.eccm_log_transition(PI, P, c0=C0, pi0=PI0, P0=P0, gamma1=3.0, gamma2=0.2, term=term)
    # 0.16 + 3 * 0.6 + 0.2 (4 ln 0.24 - ln 0.0010125)
    expected = 0.16 + 1.8 + 0.2 * (4 * math.log(0.24) - math.log(0.0010125))
    assert v.total == pytest.approx(expected, abs=1e-13)
    assert control.transition_perturbation(P, P0) == pytest.approx(0.6, abs=1e-15)


def test_library_terms_equal_control_fisher_logdet_kappa_included():
    rng = np.random.default_rng(3)
    mdp = control.random_mdp(4, 3, rng)
    mu = rng.dirichlet(np.ones(3), size=4)
    pi = control.stationary_occupation(mdp.P, mu)
    for name, form, block in (
        ("exact", "exact", "both"),
        ("paper", "paper", "both"),
        ("structured_mu", "structured", "policy"),
        ("structured-policy", "structured", "policy"),
    ):  # older spelling
        term = control.library_term(name, 4, 3)
        np.testing.assert_allclose(
            term.value(pi, mdp.P), fisher.logdet(pi, mdp.P, form, block), rtol=1e-12
        )


def test_literal_log1_weights_sum_log_pi_x_160_times_less_than_detfim1():
    lit = control.literal_term("ECCMLog1", 10, 4)
    lib = control.library_term("paper", 10, 4)
    assert lib.a / lit.a == 160.0
    assert lit.b == lib.b == 0.0


def test_bad_input_is_refused_with_the_name():
    with pytest.raises(ValueError, match="unknown equation"):
        control.literal_term("ECCMLog2", 2, 2)
    with pytest.raises(ValueError, match="'structured-transition' is ill-posed"):
        control.library_term("structured-transition", 2, 2)
    with pytest.raises(ValueError, match="unknown Fisher form 'detFIM'"):
        control.library_term("detFIM", 2, 2)
    with pytest.raises(ValueError, match="gamma1"):
        control.eccm_log_cost(
            PI,
            C,
            c0=C0,
            pi0=PI0,
            P=P,
            gamma1=-1.0,
            gamma2=0.1,
            term=fisher_term("literal", "ECCMLogCost", 2, 2),
        )
    with pytest.raises(ValueError, match="needs P"):
        control.library_term("exact", 2, 2).value(PI, None)
