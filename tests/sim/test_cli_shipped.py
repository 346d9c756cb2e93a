"""Every shipped scenario and study runs with its command's defaults (issue 20, part 7).

Which command and form, and why (CPU seconds measured on the loaded 2-core machine):

* ``test-small.toml``: ``mfrsim run`` with every default, in full (300 + 200 epochs; its
  ``[run] min_pair_visits = 10`` is what lets it run without flags; ~8 s CPU).
* ``paper.toml``: ``mfrsim plan`` and ``mfrsim mask`` with their defaults (the 20-budget
  front included; ~5 s CPU). ``mfrsim run`` refuses it by design (control.model = "paper").
* ``default.toml`` (the moving engagement; ``Scenario()``, checked in
  test_scenario_files.py): ``validate`` here; its full runs at seeds 0-9 are
  benchmarks/eval_state.py's (minutes each at this load, too long for the suite).
* ``station.toml``: ``validate`` here; its full run (2000 + 1200 epochs) is the fixture of
  tests/sim/test_engine_physics.py, so it is not run twice.
* ``engine.toml``: ``validate`` and a shortened run (200 + 50 epochs, min_pair_visits 5):
  its full run takes as long as default.toml's, and its exploration (2000 epochs) already
  runs in test_engine_physics.py.
* ``studies/*.toml``: ``mfrsim study --quick``: cnr_training.toml and issue 21's engine
  studies here (each ~10-16 s CPU), paper_exploration.toml in test_study.py (with its
  numbers checked), listener_range.toml in test_study_listener.py (with its numbers
  checked), synthetic_crn.toml in full in test_study_effects.py.

Measured: this module 33 s CPU, 143 s wall at load ~9 on 2 cores.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.cli.main import EXIT_OK, main

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
STUDIES = sorted((ROOT / "scenarios" / "studies").glob("*.toml"))


def test_the_list_of_shipped_files_is_the_one_this_module_covers():
    assert [p.name for p in SCENARIOS] == [
        "default.toml",
        "engine.toml",
        "paper.toml",
        "station.toml",
        "test-small.toml",
    ]
    assert [p.name for p in STUDIES] == [
        "array_pulses.toml",
        "clutter_cnr.toml",
        "cnr_training.toml",
        "jammer_dof.toml",
        "jammer_duty.toml",
        "jammer_power.toml",
        "listener_range.toml",  # --quick runs in tests/sim/test_study_listener.py
        "paper_exploration.toml",
        "synthetic_crn.toml",
        "training_support.toml",
    ]


@pytest.mark.parametrize("scenario", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_validates_with_the_defaults(scenario, capsys):
    assert main(["validate", str(scenario)]) == EXIT_OK
    assert capsys.readouterr().out.startswith("ok: ")


def test_test_small_runs_with_every_default(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(ROOT / "scenarios" / "test-small.toml"), "--out", str(out)]) == EXIT_OK
    s = json.loads((out / "summary.json").read_text())
    assert s["min_pair_visits"] == 10 and s["n_epochs"]["exploration"] == 300
    assert {"run.mcap", "sinr.png"} <= {p.name for p in out.iterdir()}


def test_paper_scenario_plans_and_masks_with_the_defaults(tmp_path, capsys):
    paper = str(ROOT / "scenarios" / "paper.toml")
    assert main(["plan", paper]) == EXIT_OK
    assert main(["mask", paper, "--out", str(tmp_path / "mask")]) == EXIT_OK
    front = json.loads((tmp_path / "mask" / "summary.json").read_text())["front"]
    assert len(front) == 20 and all(p["converged"] for p in front)


def test_engine_scenario_runs_shortened(tmp_path, capsys):
    short = ["run.exploration_epochs=200", "run.closed_loop_epochs=50", "run.min_pair_visits=5"]
    args = [str(ROOT / "scenarios" / "engine.toml"), "--out", str(tmp_path / "r"), "--no-plots"]
    code = main(["run", *args, *(a for s in short for a in ("--set", s))])
    assert code == EXIT_OK
    assert (tmp_path / "r" / "summary.json").is_file()


def test_the_engine_study_runs_quick(tmp_path, capsys):
    # paper_exploration.toml --quick runs in test_study.py (with its numbers checked)
    out = tmp_path / "s"
    study = str(ROOT / "scenarios" / "studies" / "cnr_training.toml")
    argv = ["study", study, "--quick", "--out", str(out), "--workers", "1", "--no-plots"]
    assert main(argv) == EXIT_OK
    assert (out / "results.csv").is_file()


#: issue 21's engine studies (scenarios/studies/base/engine_smi.toml); synthetic_crn.toml runs
#: in full in test_study_effects.py
ENGINE_STUDIES = [
    "training_support.toml",
    "jammer_power.toml",
    "jammer_dof.toml",
    "clutter_cnr.toml",
    "jammer_duty.toml",
    "array_pulses.toml",
]


@pytest.mark.parametrize("name", ENGINE_STUDIES, ids=[n[:-5] for n in ENGINE_STUDIES])
def test_the_issue_21_studies_run_quick_with_their_checks(name, tmp_path, capsys):
    out = tmp_path / "s"
    study = str(ROOT / "scenarios" / "studies" / name)
    argv = ["study", study, "--quick", "--out", str(out), "--workers", "0", "--no-plots"]
    assert main(argv) == EXIT_OK
    s = json.loads((out / "summary.json").read_text())
    assert s["n_failed"] == 0 and s["n_done"] == s["n_tasks"] == 4
    assert s["common_random_numbers"] and s["findings"]
    printed = capsys.readouterr().out
    assert all(f in printed for f in s["findings"])
    assert (out / "dataset.npz").is_file() and (out / "dataset.json").is_file()
    if name in ("training_support.toml", "array_pulses.toml"):
        rmb = s["checks"]["rmb"]
        assert len(rmb["points"]) == 2 and rmb["text"] in printed
        for p in rmb["points"]:
            assert 0 < p["measured_loss"] < 1 and 0 < p["rmb_loss"] < 1
    if name in ("jammer_power.toml", "jammer_dof.toml", "jammer_duty.toml") and (
        "jammer" in s["checks"]
    ):
        assert s["checks"]["jammer"]["text"] in printed
    if name in ("jammer_power.toml", "jammer_dof.toml"):
        assert s["checks"]["jammer"]["holds"]
    if name == "training_support.toml":
        # the RMB check agrees within its CI at both quick points (the cheap fidelity draws
        # the SMI loss from the RMB Beta law, so each 95 % interval covers 0 w.p. 0.95)
        assert all(p["agrees"] for p in s["checks"]["rmb"]["points"]), s["checks"]["rmb"]
    if name == "jammer_dof.toml":
        # nine jammers exceed the 8 spatial degrees of freedom: 15 dB more JNR must cost SINR
        # (the jammer covariance spans every look; the SINR falls for every seed)
        (eff,) = [
            e for e in s["effects"] if e["quantity"] == "sinr_mean_db" and e["kind"] == "first-last"
        ]
        assert eff["resolved"] and eff["delta"] < 0, eff
