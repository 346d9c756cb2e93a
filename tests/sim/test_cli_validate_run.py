"""`validate` = what the commands accept: every scenario rule's violating input gets the same
exit-2 report from `mfrsim validate` and from `run`, `plan` and `mask`, before any work; and
integer arguments are range-checked at parse time (sim.cli.args)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.cli.main import EXIT_BAD_INPUT, main
from tests.sim.test_scenario_validation import CASES

SMALL = str(Path(__file__).resolve().parents[2] / "scenarios" / "test-small.toml")

#: rules found after the work had started before they were validation rules (issue 20):
#: (id, --set overrides on test-small.toml, key path in the report, rule)
LATE_RULES = [
    (
        "ten-training-cells",
        ["radar.processing.training_cells=10"],
        "radar.processing.training_cells",
        "must be >= N * M + 1 = 129 for mode fine_scan",
    ),
    (
        "64-elements-256-cells",
        ["radar.array.n_elements=64", "radar.modes.fine_scan.n_beams=80"],
        "radar.processing.training_cells",
        "must be >= N * M + 1 = 1025 for mode fine_scan",
    ),
    ("name-escapes", ["name=../../x"], "name", "must be a safe file name"),
    ("name-empty", ['name=""'], "name", "must be a safe file name"),
    ("min-pair-visits-1", ["run.min_pair_visits=1"], "run.min_pair_visits", "must be >= 2"),
    (
        "too-few-epochs-for-the-threshold",
        ["run.exploration_epochs=100", "run.min_pair_visits=30"],
        "run.exploration_epochs",
        "must be >= run.min_pair_visits * len(actions) = 120",
    ),
]


def _error(capsys, argv: list[str]) -> str:
    assert main(argv) == EXIT_BAD_INPUT
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "writing into" not in cap.err  # no work started
    command = argv[0]
    prefix = f"mfrsim {command}: error: "
    assert cap.err.startswith(prefix), cap.err
    return cap.err[len(prefix) :]


def _same_everywhere(capsys, args: list[str], path: str, rule: str) -> None:
    report = _error(capsys, ["validate", *args])
    assert f"{path} = " in report and rule in report
    for command in ("run", "plan", "mask"):
        assert _error(capsys, [command, *args]) == report, command


@pytest.mark.parametrize(
    ("text", "path", "rule"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_every_file_rule_is_refused_alike(tmp_path, capsys, text, path, rule):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    _same_everywhere(capsys, [str(f)], path, rule)


@pytest.mark.parametrize(
    ("sets", "path", "rule"), [c[1:] for c in LATE_RULES], ids=[c[0] for c in LATE_RULES]
)
def test_rules_once_found_late_are_refused_alike(capsys, sets, path, rule):
    args = [SMALL, *(a for s in sets for a in ("--set", s))]
    _same_everywhere(capsys, args, path, rule)


def test_run_min_pair_visits_flag_is_the_scenario_key(capsys):
    # the flag is --set run.min_pair_visits: the same rule, checked before the exploration
    report = _error(capsys, ["run", SMALL, "--min-pair-visits", "100"])
    assert "run.exploration_epochs = 300: must be >= run.min_pair_visits * len(actions) = 400" in (
        report
    )


INT_ARGS = [
    (["run", "--seed", "-1"], "--seed"),
    (["validate", "--seed", "9" * 5000], "--seed"),
    (["run", "--min-pair-visits", "0"], "--min-pair-visits"),
    (["run", "--min-pair-visits", "1"], "--min-pair-visits"),
    (["run", "--min-pair-visits", "-5"], "--min-pair-visits"),
    (["paper", "--out", "x", "--seed", "-1"], "--seed"),
    (["mask", "--multistart-seed", "-1"], "--multistart-seed"),
    (["mask", "--n-starts", "0"], "--n-starts"),
    (["mask", "--front-points", "-1"], "--front-points"),
    (["replay", "x.mcap", "--out", "x", "--seed", "-1"], "--seed"),
    (["replay", "x.mcap", "--out", "x", "--adversary-trials", "-1"], "--adversary-trials"),
    (["replay", "x.mcap", "--out", "x", "--adversary-samples", "0"], "--adversary-samples"),
    (["replay", "x.mcap", "--out", "x", "--min-pair-visits", "1"], "--min-pair-visits"),
    (["study", "s.toml", "--out", "x", "--workers", "-1"], "--workers"),
    (["study", "s.toml", "--out", "x", "--batch-size", "0"], "--batch-size"),
    (["run", "--seed", "1.5"], "--seed"),
]


@pytest.mark.parametrize(("argv", "flag"), INT_ARGS, ids=[" ".join(a)[:40] for a, _ in INT_ARGS])
def test_integer_arguments_are_range_checked_at_parse_time(tmp_path, capsys, argv, flag):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"error: argument {flag}: " in err and "Traceback" not in err
    assert "must be an integer" in err or "is not an integer" in err
    assert len(err) < 2000  # a 5000-digit value is not echoed whole
    assert not any(tmp_path.iterdir())


PAPER = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml")


@pytest.mark.parametrize(
    ("scenario", "command"),
    [(PAPER, "run"), (SMALL, "plan"), (SMALL, "mask")],
)
def test_validate_for_a_command_refuses_what_that_command_refuses(
    tmp_path, capsys, scenario, command
):
    """The command's own rule (the control.model it works on): `validate --for COMMAND` and
    the command give the same exit-2 report, before any work."""
    assert main(["validate", scenario]) == 0
    capsys.readouterr()
    assert main(["validate", scenario, "--for", command]) == EXIT_BAD_INPUT
    report = capsys.readouterr().err.split("error: ", 1)[1]
    argv = [command, scenario] + (["--out", str(tmp_path / "o")] if command == "run" else [])
    assert main(argv) == EXIT_BAD_INPUT
    assert capsys.readouterr().err.split("error: ", 1)[1] == report
    assert "control.model" in report
    assert not (tmp_path / "o").exists()
