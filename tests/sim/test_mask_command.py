"""`mfrsim mask`: the masked plan table, its numbers, the front, and bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

import control
from sim.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "paper.toml")


def test_mask_prints_plan_and_writes_summary_plan_and_front(capsys, tmp_path):
    out_dir = tmp_path / "mask"
    assert (
        main(["mask", PAPER, "--budget", "0.2", "--front-points", "4", "--out", str(out_dir)]) == 0
    )
    out = capsys.readouterr().out
    assert "Masked Sensing Plan" in out and "0-3.5 dB" in out and "coarse_track" in out
    summary = json.loads((out_dir / "summary.json").read_text())
    masked = summary["masked"]
    assert masked["converged"] and masked["kkt_residual"] <= 1e-8
    assert masked["cost_perturbation"] == pytest.approx(0.2, rel=1e-3)
    # the summary's plan is the library's answer, and its log det the closed form
    mdp = control.paper_model()
    ref = control.mask_budget(mdp, control.solve_plan(mdp).pi, 0.2)
    np.testing.assert_allclose(masked["policy"], ref.policy, atol=1e-6)
    assert float(masked["logdet_forms"]["exact"]) == pytest.approx(ref.logdet, rel=1e-9)
    assert len(summary["front"]) == 4 and all(p["converged"] for p in summary["front"])
    assert (out_dir / "front.png").stat().st_size > 1000
    rows = (out_dir / "plan.csv").read_text().splitlines()
    assert len(rows) == 11 and rows[0].startswith("state,")


def test_mask_paper_form_randomises_one_state(capsys, tmp_path):
    assert (
        main(["mask", PAPER, "--form", "paper", "--front-points", "0", "--out", str(tmp_path)]) == 0
    )
    out = capsys.readouterr().out
    assert "log det F          exact +inf, paper +" in out
    # the paper's form is concave on the cost slice: its minimiser lies on an edge of the
    # occupation polytope, i.e. at most one state is randomised (docs/masking.md)
    policy = np.array(json.loads((tmp_path / "summary.json").read_text())["masked"]["policy"])
    randomised = np.sum(np.max(policy, axis=1) < 1 - 1e-6)
    assert randomised == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--budget", "0"], "budget b = 0.0 must be > 0"),
        (["--budget", "5"], "exceeds b_max"),
        (["--form", "structured", "--block", "transition"], "ill-posed"),
    ],
)
def test_mask_bad_input_exits_2_naming_the_value(capsys, argv, message):
    assert main(["mask", PAPER, "--front-points", "0", *argv]) == 2
    assert message in capsys.readouterr().err


def _balance_rows(P: np.ndarray) -> np.ndarray:
    """(X + 1, X U): the occupation polytope's equalities (eq:LPPrim), built here."""
    U, X, _ = P.shape
    A = np.zeros((X + 1, X * U))
    for j in range(X):
        for i in range(X):
            for u in range(U):
                A[j, i * U + u] = float(i == j) - P[u, i, j]
    A[X] = 1.0
    return A


@pytest.mark.parametrize("form", ["exact", "paper", "structured_mu"])
def test_mask_prints_gamma_as_printed_and_in_the_library_scaling(capsys, tmp_path, form):
    assert main(["mask", PAPER, "--form", form, "--front-points", "0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    masked = json.loads((tmp_path / "summary.json").read_text())["masked"]
    mdp = control.paper_model()
    X, U = mdp.n_states, mdp.n_actions
    # the coefficient of sum_j log pi_X(j) in log det F (docs/fisher.md), from the shapes
    a = {"exact": X * U * U, "paper": X * U * U, "structured_mu": 2 * U - 1}[form]
    assert masked["gamma_as_printed"] == pytest.approx(a * masked["gamma"], rel=1e-12)
    assert f"{masked['gamma_as_printed']:.6g} as printed" in out
    assert f"{masked['gamma']:.6g} on log det F({form}) = {a:g} sum_j log pi_X(j)" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    # the block means something for the structured forms only
    assert summary["block"] == ("policy" if form == "structured_mu" else None)
    if form != "paper":
        return
    # eq:ECCMLog1 as printed, (c0.(pi - pi0))^2 + gamma sum_j log pi_X(j), is stationary on
    # the occupation polytope at the budget plan exactly when gamma is the printed one
    pi0 = control.solve_plan(mdp).pi
    pi = control.stationary_occupation(mdp.P, np.array(masked["policy"]))
    c0 = mdp.c.ravel()
    delta = float(c0 @ pi.ravel() - c0 @ pi0.ravel())

    def residual(gamma: float) -> float:
        grad = 2 * delta * c0 + gamma * np.repeat(1.0 / pi.sum(axis=1), U)
        free = pi.ravel() > 1e-9  # entries at 0 carry a sign-constrained multiplier
        A = _balance_rows(mdp.P)[:, free]
        nu = np.linalg.lstsq(A.T, grad[free], rcond=None)[0]
        return float(np.max(np.abs(grad[free] - A.T @ nu)) / np.max(np.abs(grad)))

    assert residual(masked["gamma_as_printed"]) < 1e-6
    assert residual(masked["gamma"]) > 1e-2  # the library's gamma is 160x too small here


def test_mask_uses_the_scenarios_masking_settings_and_flags_override(capsys, tmp_path):
    scn = tmp_path / "paper-masking.toml"
    text = Path(PAPER).read_text()
    assert "[control.masking]" not in text
    masking = '[control.masking]\nbudget = 0.1\nsolver = "multistart"\nn_starts = 3\n'
    scn.write_text(text + "\n" + masking)
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    main(["mask", str(scn), "--front-points", "0", "--out", str(out_a)])
    s = json.loads((out_a / "summary.json").read_text())
    assert s["settings"] == {
        "problem": "total_cost",
        "fisher_form": "exact",
        "budget": 0.1,
        "solver": "multistart",
        "pi_min": 0.0,
        "n_starts": 3,
        "seed": 0,
    }
    assert s["budget"] == 0.1 and s["masked"]["solver"] == "slsqp"
    main(["mask", str(scn), "--front-points", "0", "--budget", "0.2", "--solver", "ccp",
          "--out", str(out_b)])  # fmt: skip
    s = json.loads((out_b / "summary.json").read_text())
    assert s["settings"]["budget"] == 0.2 and s["settings"]["solver"] == "ccp"
    capsys.readouterr()


def test_mask_runs_algorithm_1_from_the_flags(capsys, tmp_path):
    argv = ["mask", PAPER, "--problem", "state_action_cost", "--gamma2", "1e-4"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    mdp = control.paper_model()
    ref = control.mask_costs(mdp, control.solve_plan(mdp).pi, gamma1=1.0, gamma2=1e-4)
    np.testing.assert_allclose(s["masked"]["policy"], ref.policy, atol=1e-9)
    assert s["settings"] == {
        "problem": "state_action_cost",
        "fisher_form": "exact",
        "gamma1": 1.0,
        "gamma2": 1e-4,
    }
    capsys.readouterr()
