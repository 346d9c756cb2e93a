"""No orphans: the workers of `mfrsim study` end when the parent ends, however it ends
(sim.study.execute.die_with_parent). Linux only (the process tree is read from /proc)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="reads the process tree from /proc"
)

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"
#: many small tasks, one per batch: the study is mid-run whenever it is killed
STUDY = f"""
[study]
name = "long"
scenario = "{PAPER}"
point = "paper-model"
seed = 3
seeds_per_point = 200
quantities = ["logdet_exact"]

[sweep]
[sweep.parameters]
"control.paper.chi" = [5.0, 10.0]

[analysis]
exploration_visits = 40
adversary_epochs = 200
posterior_draws = 4
"""
#: a worker must be gone this long after its parent (it polls every 0.5 s)
GRACE_S = 5.0


def _children(pid: int) -> set[int]:
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(tmp_path: Path, extra: list[str]) -> tuple[subprocess.Popen, set[int]]:
    f = tmp_path / "long.toml"
    f.write_text(STUDY)
    out = tmp_path / "out"
    code = "import sys; from sim.cli.main import main; sys.exit(main(sys.argv[1:]))"
    args = ["study", str(f), "--out", str(out), "--batch-size", "1", "--no-progress", *extra]
    proc = subprocess.Popen([sys.executable, "-c", code, *args], start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # until the workers have stored a point
        if proc.poll() is not None:
            pytest.fail(f"the study ended early with exit code {proc.returncode}")
        if any((out / "points").glob("*.json")):
            workers = {c for c in _children(proc.pid) if _alive(c)}
            if len(workers) >= 2:
                return proc, workers
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the study stored no point within 120 s")


def _check_no_orphans(proc: subprocess.Popen, workers: set[int], sig: int) -> None:
    os.kill(proc.pid, sig)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"the parent did not end within 60 s of signal {sig}")
    deadline = time.monotonic() + GRACE_S
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:  # do not leave them behind if the test fails
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived the parent by {GRACE_S} s after signal {sig}"


@pytest.mark.slow  # ~5 s each on an idle machine (spawning and importing the workers)
@pytest.mark.parametrize(
    "sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT], ids=["SIGKILL", "SIGTERM", "SIGINT"]
)
def test_pool_workers_end_with_the_parent(tmp_path, sig):
    proc, workers = _start(tmp_path, ["--workers", "2"])
    _check_no_orphans(proc, workers, sig)


@pytest.mark.slow
def test_dask_local_cluster_workers_end_with_the_parent(tmp_path):
    pytest.importorskip("distributed")
    proc, workers = _start(tmp_path, ["--workers", "2", "--dask", "local"])
    _check_no_orphans(proc, workers, signal.SIGKILL)
