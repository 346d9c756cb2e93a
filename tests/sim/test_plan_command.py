"""`mfrsim plan`: the README's main-job command (the plan by three methods, log det F)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

import control
from sim.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "paper.toml")


def test_plan_prints_table_cost_status_and_every_logdet(capsys, tmp_path):
    out_json = tmp_path / "plan.json"
    assert main(["plan", PAPER, "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    plan = control.solve_plan(control.paper_model())
    assert f"average cost       {plan.cost:.12f}" in out
    assert "solver status      optimal (policy iteration, 3 steps;" in out
    # the three methods, each with its own value of g, agree (independent references)
    lp = control.solve_plan(control.paper_model(), method="lp")
    rvi = control.relative_value_iteration(control.paper_model())
    rows = {m.group(1): m for m in re.finditer(
        r"^ *(policy iteration|LP \(cvxpy \+ Clarabel\)|relative value iteration) +"
        r"([0-9.]+) +([0-9.e+-]+) +([0-9.]+) ms +(\w+)$", out, re.M)}  # fmt: skip
    assert set(rows) == {"policy iteration", "LP (cvxpy + Clarabel)", "relative value iteration"}
    for name, g in [("policy iteration", plan.gain), ("LP (cvxpy + Clarabel)", lp.lp_cost),
                    ("relative value iteration", rvi.cost)]:  # fmt: skip
        assert float(rows[name].group(2)) == pytest.approx(g, abs=1e-12)
        assert float(rows[name].group(3)) == pytest.approx(abs(g - plan.gain), abs=1e-15)
        assert float(rows[name].group(4)) > 0 and rows[name].group(5) == "same"
    assert "all three agree: max |difference|" in out
    for label in ("exact", "paper (eq:detFIM1)", "structured mu+P", "structured mu (policy)"):
        assert label in out
    assert "+inf" in out and "-inf" in out  # the deterministic plan, shown honestly
    summary = json.loads(out_json.read_text())
    assert summary["logdet"]["LP plan"]["exact (free entries of A)"] == "+inf"
    uniform = control.stationary_occupation(control.paper_model().P, np.full((10, 4), 0.25))
    expected = control.fisher.logdet(uniform, control.paper_model().P, "exact")
    assert float(summary["logdet"]["uniform plan"]["exact (free entries of A)"]) == (
        pytest.approx(expected, rel=1e-5)
    )
    assert summary["cost"] == pytest.approx(plan.cost, abs=1e-12)
    assert summary["methods"]["LP (cvxpy + Clarabel)"]["cost"] == pytest.approx(lp.lp_cost)
    assert summary["methods"]["relative value iteration"]["actions"] == summary["actions"]
    assert summary["max_cost_difference"] <= 1e-10


def test_plan_options_override_the_scenario(capsys):
    assert main(["plan", PAPER, "--chi", "5", "--sinr-point", "left"]) == 0
    out = capsys.readouterr().out
    cost = control.solve_plan(control.paper_model(chi=5.0, sinr_point="left")).cost
    assert f"average cost       {cost:.12f}" in out
    assert "chi = 5 dB, bin SINR = left" in out


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('[control]\nmodel = "paper"\n[control.paper]\nchi = -2.0\n',
         r"bad\.toml: control\.paper\.chi = -2\.0: .*chi must be > 0"),
        ('[control]\nmodel = "paper"\n[control.paper]\nchii = 3.0\n',
         r"bad\.toml: control\.paper\.chii = 3\.0: unknown key"),
        ('[control]\nmodel = "empirical"\n', r"control\.model = 'empirical'"),
        ("[radar]\n", r"control\.model = 'empirical'"),  # the default model needs `run`
        ("[control\n", r"not valid TOML"),
    ],
)  # fmt: skip
def test_bad_scenarios_exit_2_naming_file_key_and_value(tmp_path, capsys, body, match):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    assert main(["plan", str(path)]) == 2
    assert re.search(match, capsys.readouterr().err)


def test_bad_option_value_exits_2(capsys):
    assert main(["plan", PAPER, "--chi", "0"]) == 2
    assert "chi must be > 0" in capsys.readouterr().err


def test_set_overrides_the_scenario_like_every_scenario_command(capsys):
    assert main(["plan", PAPER, "--set", "control.paper.chi=5", "--seed", "7"]) == 0
    cost = control.solve_plan(control.paper_model(chi=5.0)).cost
    assert f"average cost       {cost:.12f}" in capsys.readouterr().out
    assert main(["plan", PAPER, "--set", "control.paper.chi=abc"]) == 2
    assert "control.paper.chi" in capsys.readouterr().err
