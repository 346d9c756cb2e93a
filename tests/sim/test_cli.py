"""The command-line front: exit codes and output directories (sim/cli.py)."""

from pathlib import Path

from sim.cli.main import EXIT_BAD_INPUT, main

PAPER = str(Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml")


def test_an_out_dir_that_cannot_be_created_fails_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    rc = main(["mask", PAPER, "--front-points", "0", "--out", str(blocker / "out")])
    assert rc == EXIT_BAD_INPUT
    err = capsys.readouterr()
    assert "cannot create the directory" in err.err and "Masked Sensing Plan" not in err.out


def test_out_dir_is_created_up_front(tmp_path):
    out = tmp_path / "a" / "b"
    assert main(["mask", PAPER, "--front-points", "0", "--out", str(out)]) == 0
    assert (out / "summary.json").is_file()
