"""The registry of Fisher forms (control.fisher.FORMS, canonical_form, logdet_table) against
the closed forms of DESIGN §5, written out here term by term."""

import numpy as np
import pytest

import control
from control import fisher
from control.masking import MaskingProblem

SCENARIO_NAMES = ("exact", "paper", "structured_mu", "structured_p", "structured_both")


def _plan(n_states=4, n_actions=3, seed=5):
    rng = np.random.default_rng(seed)
    mdp = control.random_mdp(n_states, n_actions, rng)
    mu = rng.dirichlet(np.ones(n_actions), size=n_states)
    return mdp, control.stationary_occupation(mdp.P, mu)


def _closed_forms(pi, P):
    """DESIGN §5, each form from its own formula (not from control.fisher)."""
    U, X, _ = P.shape
    pi_x = pi.sum(axis=1)
    mu = pi / pi_x[:, None]
    sum_log_P = np.sum(np.log(P))
    mu_block = np.sum((U - 1) * np.log(pi_x) - np.sum(np.log(mu), axis=1))
    p_block = np.sum((X - 1) * np.log(pi) - np.sum(np.log(P), axis=2).T)
    return {
        "exact": -np.sum(np.log(pi)) + X * U**2 * np.sum(np.log(pi_x)) - U * sum_log_P,
        "paper": X * U**2 * np.sum(np.log(pi_x)) - U * sum_log_P,
        "structured_mu": mu_block,
        "structured_p": p_block,
        "structured_both": mu_block + p_block,
    }


def test_registry_names_are_the_scenario_files_names():
    assert set(fisher.FORMS) == set(SCENARIO_NAMES)
    assert control.FISHER_FORMS is fisher.FORMS
    assert fisher.FORMS["structured_mu"] == ("structured", "policy")
    assert fisher.FORMS["structured_p"] == ("structured", "transition")
    assert fisher.FORMS["structured_both"] == ("structured", "both")


def test_logdet_table_equals_logdet_of_the_mapped_form_and_the_closed_forms():
    mdp, pi = _plan()
    table = control.logdet_table(pi, mdp.P)
    assert list(table) == list(fisher.FORMS)
    expected = _closed_forms(pi, mdp.P)
    for name, (form, block) in fisher.FORMS.items():
        assert type(table[name]) is float
        assert table[name] == fisher.logdet(pi, mdp.P, form, block, check=False)
        np.testing.assert_allclose(table[name], expected[name], rtol=1e-12)


def test_logdet_table_keeps_infinities_of_a_deterministic_plan_as_floats():
    mdp = control.paper_model()
    plan = control.solve_plan(mdp)  # deterministic: some pi(i,u) = 0
    table = control.logdet_table(plan.pi, mdp.P)
    assert table["exact"] == table["structured_mu"] == np.inf
    assert table["structured_p"] == table["structured_both"] == -np.inf
    assert np.isfinite(table["paper"])
    assert all(type(v) is float for v in table.values())


def test_logdet_table_with_a_zero_in_P_raises_or_omits_the_forms_that_need_P_positive():
    mdp, pi = _plan(3, 2)
    P = mdp.P.copy()
    P[0, 0] = [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"needs every P_ij\(u\) > 0"):
        control.logdet_table(pi, P)
    table = control.logdet_table(pi, P, omit_undefined=True)
    assert list(table) == ["structured_mu"]
    assert table["structured_mu"] == fisher.logdet(pi, P, "structured", "policy", check=False)


@pytest.mark.parametrize(
    ("name", "canonical"),
    [
        *((n, n) for n in SCENARIO_NAMES),
        ("policy", "structured_mu"),
        ("structured-policy", "structured_mu"),
        ("transition", "structured_p"),
        ("structured-transition", "structured_p"),
        ("both", "structured_both"),
        ("structured-both", "structured_both"),
    ],
)
def test_canonical_form_reads_registry_names_and_older_spellings(name, canonical):
    assert control.canonical_form(name) == canonical


@pytest.mark.parametrize("bad", ["structured", "Exact", "structured_P", ""])
def test_canonical_form_names_the_bad_value_and_the_allowed_names(bad):
    with pytest.raises(ValueError, match=rf"unknown Fisher form {bad!r}.*structured_mu"):
        control.canonical_form(bad)


def test_masking_problem_accepts_a_registry_name():
    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    by_name = MaskingProblem(mdp, pi0, fisher_form="structured_mu", n_random_starts=0)
    by_pair = MaskingProblem(mdp, pi0, form="structured", block="policy", n_random_starts=0)
    assert (by_name.form, by_name.block) == ("structured", "policy")
    assert by_name.dc == by_pair.dc
    legacy = MaskingProblem(mdp, pi0, fisher_form="structured-policy", n_random_starts=0)
    assert legacy.dc == by_pair.dc
    with pytest.raises(ValueError, match="not both"):
        MaskingProblem(mdp, pi0, fisher_form="exact", form="paper")
    with pytest.raises(ValueError, match="unknown Fisher form 'mu'"):
        MaskingProblem(mdp, pi0, fisher_form="mu")
