"""The paper's parametric model (eq:Cost, eq:TransProb) and scenarios/paper.toml."""

import tomllib
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from control import PaperModelConfig, paper_cost, paper_model, paper_transitions

ROOT = Path(__file__).resolve().parents[2]

# Sec. V of the paper ("Masking Plan by Perturbing the Total Operation Cost"), typed from the
# text, not from control/paper.py.
PAPER_C_U = [0.606, 0.407, 0.977, 0.465]
PAPER_T_U = [0.083, 0.413, 0.590, 0.928]
PAPER_K_I = [0.0040, 0.0210, 0.0960, 0.1310, 0.2130, 0.5020, 0.5280, 0.7910, 0.8450, 0.8500]


def test_defaults_are_the_papers_constants():
    cfg = PaperModelConfig()
    assert (cfg.n_states, cfg.sinr_min_db, cfg.sinr_max_db, cfg.chi) == (10, 0.0, 35.0, 10.0)
    assert cfg.sinr_point == "centre"
    assert list(cfg.C_u) == PAPER_C_U
    assert list(cfg.t_u) == PAPER_T_U
    assert list(cfg.K_i) == PAPER_K_I


def test_scenario_file_matches_the_config():
    with open(ROOT / "scenarios" / "paper.toml", "rb") as f:
        doc = tomllib.load(f)
    assert doc["control"]["model"] == "paper"
    table = doc["control"]["paper"]
    expected = asdict(PaperModelConfig())
    assert set(table) == set(expected)
    for key, value in expected.items():
        got = table[key]
        if isinstance(value, tuple):
            assert tuple(got) == value, key
        else:
            assert got == value, key
    assert PaperModelConfig(**table) == PaperModelConfig()


def test_bin_sinrs_centre_and_left():
    np.testing.assert_allclose(PaperModelConfig().bin_sinr_db(), 1.75 + 3.5 * np.arange(10))
    left = PaperModelConfig(sinr_point="left").bin_sinr_db()
    np.testing.assert_allclose(left, 3.5 * np.arange(10))
    assert PaperModelConfig().state_labels()[0] == "0-3.5 dB"


def test_cost_is_eq_cost_evaluated_directly():
    cfg = PaperModelConfig(chi=7.0)
    rho = 1.75 + 3.5 * np.arange(10)
    for i in range(10):
        for u in range(4):
            expected = (1 - np.tanh(rho[i] / 7.0)) * PAPER_C_U[u]
            assert paper_cost(cfg)[i, u] == pytest.approx(expected, rel=1e-14)
    # C_rho decreases with SINR (the paper's requirement)
    assert np.all(np.diff(paper_cost(cfg), axis=0) < 0)


def test_transition_rows_do_not_depend_on_rho_i():
    # eq:TransProb row i is proportional to exp(-K_i t_u rho_j): computed here without rho_i
    rho = 1.75 + 3.5 * np.arange(10)
    P = paper_transitions(PaperModelConfig())
    for u, t in enumerate(PAPER_T_U):
        for i, K in enumerate(PAPER_K_I):
            w = np.exp(-K * t * rho)
            np.testing.assert_allclose(P[u, i], w / w.sum(), rtol=1e-12)


def test_sinr_point_changes_costs_only():
    centre, left = paper_model(), paper_model(sinr_point="left")
    np.testing.assert_allclose(centre.P, left.P, rtol=1e-12, atol=0)
    assert not np.allclose(centre.c, left.c)


def test_smallest_entry_is_positive_and_about_1p5e_11():
    P = paper_model().P
    # K_10 t_4 (33.25 - 1.75) dB = 0.85 * 0.928 * 31.5 = 24.85 nepers
    assert P.min() > 0
    np.testing.assert_allclose(P.min(), P[3, 9, 9], rtol=0)
    np.testing.assert_allclose(np.log(P[3, 9, 9] / P[3, 9, 0]), -0.85 * 0.928 * 31.5, rtol=1e-12)
    assert 1e-11 < P.min() < 2e-11


def test_log_softmax_survives_extreme_constants():
    cfg = PaperModelConfig(K_i=[1e3] * 10)  # exponents of ~1e5: naive exp overflows
    P = paper_transitions(cfg)
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(P.sum(axis=2), 1.0, atol=1e-12)


def test_overrides_and_config_argument():
    mdp = paper_model(PaperModelConfig(chi=5.0))
    assert mdp.c[0, 0] == pytest.approx((1 - np.tanh(1.75 / 5.0)) * 0.606)
    assert paper_model(chi=5.0).c[0, 0] == mdp.c[0, 0]
    assert paper_model().action_labels == (
        "fine_scan", "coarse_scan", "fine_track", "coarse_track",
    )  # fmt: skip


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"chi": 0.0}, r"chi must be > 0 dB, got 0.0"),
        ({"sinr_point": "right"}, r"sinr_point must be one of .* got 'right'"),
        ({"K_i": [0.1] * 9}, r"K_i has 9 entries, expected 10"),
        ({"C_u": [0.1, -0.2, 0.3, 0.4]}, r"C_u\[1\] = -0.2 must be finite and >= 0"),
        ({"sinr_max_db": -1.0}, r"sinr_max_db \(-1.0\) must exceed sinr_min_db \(0.0\)"),
        ({"n_states": 2.5}, r"n_states must be an integer, got 2.5"),
        ({"t_u": 0.5}, r"t_u must be a list, got 0.5"),
    ],
)
def test_bad_config_values_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PaperModelConfig(**kwargs)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 2.5, "3"])
def test_a_non_integer_state_count_gets_the_named_error(bad):
    with pytest.raises(ValueError, match="PaperModelConfig: n_states must be an integer"):
        PaperModelConfig(n_states=bad)
