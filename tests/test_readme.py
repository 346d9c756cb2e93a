"""The README's two set-up lines are the ones CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.+?)\n```", quick)


def test_readme_has_exactly_two_setup_lines():
    assert len(_readme_commands()) == 2


def test_ci_runs_the_readme_test_line():
    test_line = _readme_commands()[1]
    assert "pytest" in test_line
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_line in ci


def test_main_job_line_names_an_existing_scenario():
    main_line = _readme_commands()[0]
    for token in main_line.split():
        if token.startswith("scenarios/"):
            assert (ROOT / token).is_file(), token
