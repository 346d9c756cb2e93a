"""Output folders are never overwritten silently nor half-written (sim.cli.outdir)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import sim.cli.run as cli_run
from sim.cli.main import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from sim.cli.outdir import PARTIAL, StagedOutput, check_study_dir
from sim.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "scenarios" / "paper.toml")
SMALL = str(ROOT / "scenarios" / "test-small.toml")


def _partials(parent: Path) -> list[Path]:
    return [p for p in parent.iterdir() if PARTIAL in p.name]


def test_a_non_empty_folder_is_refused_before_any_work_unless_force(tmp_path, capsys):
    out = tmp_path / "m"
    args = ["mask", PAPER, "--front-points", "0", "--out", str(out)]
    assert main(args) == EXIT_OK
    first = (out / "summary.json").read_bytes()
    (out / "mine.txt").write_text("a file of the user's")
    capsys.readouterr()
    assert main(args) == EXIT_BAD_INPUT
    cap = capsys.readouterr()
    assert "is not empty" in cap.err and "--force" in cap.err
    assert "Masked Sensing Plan" not in cap.out  # refused before the work
    assert (out / "mine.txt").exists() and (out / "summary.json").read_bytes() == first
    assert main([*args, "--force"]) == EXIT_OK
    assert sorted(p.name for p in out.iterdir()) == ["plan.csv", "summary.json"]
    assert not _partials(tmp_path)


def test_an_empty_existing_folder_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["mask", PAPER, "--front-points", "0", "--out", str(out)]) == EXIT_OK
    assert (out / "plan.csv").is_file()


def test_a_failed_run_leaves_the_old_run_whole_and_keeps_its_partial_log(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"seed": 0}')
    (out / "run.mcap").write_bytes(b"old log")

    def dies(scn, folder, **kw):
        (Path(folder) / "run.mcap").write_bytes(b"partial log of seed 5")
        raise RuntimeError("masking did not converge")

    monkeypatch.setattr(cli_run, "run_scenario", dies)
    code = main(["run", SMALL, "--seed", "5", "--out", str(out), "--force", "--no-progress"])
    assert code == EXIT_FAILED
    err = capsys.readouterr().err
    # the old run is untouched: no summary of seed 0 beside a log of seed 5
    assert (out / "run.mcap").read_bytes() == b"old log"
    assert json.loads((out / "summary.json").read_text()) == {"seed": 0}
    (partial,) = _partials(tmp_path)
    assert (partial / "run.mcap").read_bytes() == b"partial log of seed 5"
    # named on the terminal twice: before the work (a SIGKILL cannot print) and on failure
    assert err.count(str(partial)) == 2 and "kept" in err


def test_an_interrupted_command_keeps_its_partial_output(tmp_path, monkeypatch, capsys):
    def interrupted(scn, folder, **kw):
        (Path(folder) / "run.mcap").write_bytes(b"x")
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_run, "run_scenario", interrupted)
    assert main(["run", SMALL, "--out", str(tmp_path / "r"), "--no-progress"]) == 130
    assert not (tmp_path / "r").exists()
    (partial,) = _partials(tmp_path)
    assert str(partial) in capsys.readouterr().err


def test_replay_never_writes_into_the_run_folder_it_reads(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    log = run / "run.mcap"
    log.write_bytes(b"not read")
    for out in (run, tmp_path):  # the run folder, or a folder holding it
        for force in ([], ["--force"]):
            assert main(["replay", str(log), "--out", str(out), *force]) == EXIT_BAD_INPUT
            assert "holds this command's input" in capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == ["run.mcap"]
    assert not _partials(tmp_path)


def test_commit_replaces_only_when_complete_and_keeps_permissions(tmp_path):
    target = tmp_path / "t"
    target.mkdir()
    (target / "old").write_text("old")
    with pytest.raises(InputError, match="not empty"):
        StagedOutput(target)
    st = StagedOutput(target, force=True)
    assert st.path.parent == tmp_path and (target / "old").exists()  # nothing replaced yet
    (st.path / "new").write_text("new")
    assert st.commit() == target
    assert [p.name for p in target.iterdir()] == ["new"]
    assert target.stat().st_mode & 0o077  # not mkdtemp's 0700 (umask 022 gives 0755)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]  # no .old-, no .partial-


def test_a_file_is_not_a_folder(tmp_path):
    f = tmp_path / "f"
    f.write_text("")
    with pytest.raises(InputError, match="not a directory"):
        StagedOutput(f, force=True)


def test_study_resumes_its_own_folder_and_refuses_others(tmp_path):
    d = tmp_path / "s"
    d.mkdir()
    (d / "notes.txt").write_text("x")
    with pytest.raises(InputError, match="holds no study"):
        check_study_dir(d, force=False)
    (d / "points").mkdir()
    check_study_dir(d, force=False)  # a study folder: resumed
    assert (d / "notes.txt").exists()
    check_study_dir(d, force=True)  # --force: start afresh
    assert list(d.iterdir()) == []
