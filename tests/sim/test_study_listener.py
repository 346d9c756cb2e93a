"""The shipped listener study (issue 19, item 6): ``mfrsim study listener_range.toml
--quick`` runs (process pool), its figure is written and passes the plot checks, and its
numbers show the listener's information falling out of the radar's reach: a near receiver
intercepts and learns (info share > 0, error below the prior's), a far one intercepts
nothing, has no information (share 0) and keeps exactly the prior's error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.cli.main import EXIT_OK, main

STUDY = Path(__file__).resolve().parents[2] / "scenarios" / "studies" / "listener_range.toml"


@pytest.mark.slow
def test_listener_study_quick(tmp_path):
    out = tmp_path / "s"
    argv = ["study", str(STUDY), "--quick", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == EXIT_OK
    summary = json.loads((out / "summary.json").read_text())
    pts = summary["points"]
    key = "adversary.receiver.position_m.1"
    near, far = sorted(pts, key=lambda p: p["params"][key])
    qn, qf = near["quantities"], far["quantities"]
    assert qn["listener_intercept_fraction"]["mean"] > 0.5
    assert qf["listener_intercept_fraction"]["mean"] == 0.0
    assert 0.0 < qn["listener_info_share"]["mean"] <= 1.0 + 1e-9
    assert qf["listener_info_share"]["mean"] == 0.0
    assert qn["listener_tv_policy"]["mean"] < qn["prior_tv_policy"]["mean"]
    assert abs(qf["listener_tv_policy"]["mean"] - qf["prior_tv_policy"]["mean"]) < 1e-6
    assert list((out / "plots").glob("vs_*position_m*.png"))
