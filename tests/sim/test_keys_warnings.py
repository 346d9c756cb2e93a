"""Loud on bad results (issue 20.5): each failed check is a WARNING line at the end of the
command, an entry of the summary's ``warnings`` (for ``mfrsim run`` also in the log's
/run/summary record) and, where the command's purpose failed or with ``--strict``, exit
code 1. The warnings are checked against the summary's own numbers, recomputed here."""

from __future__ import annotations

import json

import pytest

from sim import load_log
from sim.analysis.checks import (
    ResultWarning,
    exit_code,
    interval_warnings,
    markov_warnings,
    print_warnings,
)
from sim.cli.main import main

SCENARIO = "scenarios/test-small.toml"
MICRO = ["control.n_states=3", "run.exploration_epochs=36", "run.closed_loop_epochs=8"]
#: five bins, 10 closed-loop epochs: seed 0 falls outside a predicted interval
OUTSIDE = ["run.exploration_epochs=40", "run.closed_loop_epochs=10"]


def _markov(p: float) -> dict:
    return {"statistic": 50.0, "dof": 10, "p_value": p, "n_transitions": 300}


def test_markov_test_warns_below_one_minus_level():
    assert markov_warnings({"order": _markov(0.02)}, 0.99) == []
    (w,) = markov_warnings({"order": _markov(1e-43)}, 0.99)
    assert w.code == "markov_test_rejected.order" and "p = 1e-43 < 0.01" in w.message
    assert not w.fails


def test_interval_warning_names_each_value_outside_its_interval():
    pred = {
        "cost_interval": [1.0, 2.0],
        "tv_policy_interval": [0.0, 0.5],
        "tv_P_interval": [0.0, 1.0],
        "occupation_tv_interval": [0.0, 0.1],
    }
    real = {
        "cost": 3.0,
        "adversary_tv_policy": 0.2,
        "adversary_tv_P": 1.5,
        "occupation_tv_to_predicted_mean": 0.05,
    }
    inside = {"cost": False, "adversary_tv_policy": True, "adversary_tv_P": False}
    inside["occupation_tv"] = True
    (w,) = interval_warnings(inside, real, pred)
    assert "outside 2 of its 4" in w.message and "cost = 3 not in [1, 2]" in w.message
    assert interval_warnings(dict.fromkeys(inside, True), real, pred) == []


def test_exit_code_fails_on_a_failing_warning_and_on_any_with_strict(capsys):
    soft, hard = ResultWarning("a", "soft"), ResultWarning("b", "hard", fails=True)
    assert exit_code([]) == 0 and exit_code([], strict=True) == 0
    assert exit_code([soft]) == 0 and exit_code([soft], strict=True) == 1
    assert exit_code([hard]) == 1
    print_warnings("mfrsim x", [soft, hard])
    assert capsys.readouterr().err.splitlines() == [
        "mfrsim x: WARNING [a]: soft",
        "mfrsim x: WARNING [b]: hard",
    ]


def _recomputed(s: dict, level: float = 0.99) -> set[str]:
    """The warnings a summary's own numbers call for."""
    codes = set()
    for key, name in (("markov_test", "order"), ("markov_test_previous_action", "previous_action")):
        if s[key]["p_value"] < 1 - level:
            codes.add(f"markov_test_rejected.{name}")
    r, p = s["realised"], s["predicted"]
    outside = [
        not p["cost_interval"][0] <= r["cost"] <= p["cost_interval"][1],
        not p["tv_policy_interval"][0] <= r["adversary_tv_policy"] <= p["tv_policy_interval"][1],
        not p["tv_P_interval"][0] <= r["adversary_tv_P"] <= p["tv_P_interval"][1],
        r["occupation_tv_to_predicted_mean"] > p["occupation_tv_interval"][1],
    ]
    if any(outside):
        codes.add("closed_loop_outside_predicted")
    for kind, plan in s["plans"].items():
        if not plan["info"].get("converged", True):
            codes.add(f"solver_not_converged.{kind}")
    return codes


@pytest.mark.slow
def test_run_warns_at_the_end_records_and_exits_by_strictness(tmp_path, capsys):
    argv = ["run", SCENARIO, *sum((["--set", o] for o in OUTSIDE), [])]
    argv += ["--min-pair-visits", "2", "--no-plots", "--no-progress"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    codes = {w["code"] for w in s["warnings"]}
    assert codes == _recomputed(s)
    assert codes, "this run is expected to fail a check (10 closed-loop epochs, seed 0)"
    lines = [ln for ln in err.splitlines() if ln.startswith("mfrsim run: WARNING")]
    assert [ln.split("[")[1].split("]")[0] for ln in lines] == [w["code"] for w in s["warnings"]]
    assert err.rstrip().splitlines()[-1] == lines[-1]  # the command's last line
    (rec,) = [
        m for m in load_log(tmp_path / "a" / "run.mcap").messages if m.topic == "/run/summary"
    ]
    assert rec.data["summary"]["warnings"] == s["warnings"]
    assert main([*argv, "--strict", "--out", str(tmp_path / "b")]) == 1
    capsys.readouterr()


@pytest.mark.slow
def test_run_with_a_solver_that_does_not_converge_exits_1(tmp_path, capsys):
    # SLSQP from 3 starts on the micro MDP: it fails from every start (the run stops with a
    # message) or meets the budget only to its ftol (reported as not converged); either way
    # the run must say so and exit 1
    argv = ["run", SCENARIO, *sum((["--set", o] for o in MICRO), [])]
    argv += ["--set", "control.masking.solver=multistart", "--set", "control.masking.n_starts=3"]
    argv += ["--min-pair-visits", "2", "--no-plots", "--no-progress", "--out", str(tmp_path)]
    code = main(argv)
    err = capsys.readouterr().err
    if not (tmp_path / "summary.json").is_file():  # SLSQP failed from every start
        assert code == 1 and "mfrsim run: failed:" in err
        return
    s = json.loads((tmp_path / "summary.json").read_text())
    converged = s["plans"]["masked"]["info"]["converged"]
    assert code == (0 if converged else 1)  # the other warnings need --strict to fail
    if not converged:
        assert "solver_not_converged.masked" in {w["code"] for w in s["warnings"]}
        assert "WARNING [solver_not_converged.masked]" in err
