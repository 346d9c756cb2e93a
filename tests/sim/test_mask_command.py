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
