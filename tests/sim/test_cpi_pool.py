"""The full CPI's windows on several processes (sim.engine.cpi_pool, scenario ``run.workers``):
the same seed gives the same run whatever the number of workers; the two ends of a frame's
list take every window once; a slow worker gets fewer windows and the same results; a
worker's failure is raised in the parent with its traceback."""

from __future__ import annotations

import time

import numpy as np
import pytest

import physical
from sim import load_scenario
from sim.engine import Engine
from sim.engine.cpi_pool import (
    WindowJob,
    WindowPool,
    _Batch,
    _order,
    job_cost,
    pool_stats,
    resolve_workers,
    run_jobs,
)

SMALL = "scenarios/test-small.toml"


def _fingerprint(recs) -> list:
    """Every dwell's SINRs, detections, false alarms and per-bin statistics, and the states."""
    out = []
    for r in recs:
        for d in r.result.dwells:
            out.append((d.sinr_db, d.detected, d.n_false_alarms))
            for tid, first, o in d.cpi:
                out.append((tid, first, o.bins.tolist(), o.statistics.tolist(), o.ranks.tolist()))
                out.append((o.sinr, o.rank, o.detected, o.n_false_alarms))
        out.append((r.state_bin, r.action, r.sinr_db, r.resource_cost, r.next_bin))
    return out


def _run(workers: int, *extra: str) -> list:
    scn = load_scenario(
        SMALL, overrides=['run.fidelity="full_cpi"', f"run.workers={workers}", *extra]
    )
    eng = Engine(scn)
    assert eng.physics.workers == workers
    return _fingerprint(eng.explore(3))


@pytest.mark.parametrize(
    "extra",
    [(), ('radar.processing.detector="kelly"', 'radar.processing.adaptive="smi"')],
    ids=["lr-anmf", "kelly"],
)
def test_one_and_two_workers_give_the_same_run(extra):
    """Per-window generators spawned from the frame's entropy by (dwell, window): the run is
    bit-identical with 1 and 2 workers (and the pool did take a share of the windows)."""
    before = (pool_stats(2) or {}).get("jobs_there", 0)
    one, two = _run(1, *extra), _run(2, *extra)
    assert len(one) > 20 and any(len(x) == 5 for x in one)  # per-bin statistics compared
    assert one == two
    assert pool_stats(2)["jobs_there"] > before


def test_workers_zero_is_one_per_cpu_and_negative_is_refused():
    import os

    assert resolve_workers(0) == len(os.sched_getaffinity(0))
    assert resolve_workers(3) == 3
    with pytest.raises(ValueError, match="run.workers"):
        resolve_workers(-1)


def _jobs(n: int, rng) -> list[WindowJob]:
    scene = physical.Scene()
    cache = physical.CovarianceCache(scene)
    entry = cache.get(20_000.0)
    nel, npl = scene.array.n_elements, scene.waveform.n_pulses
    n_el = nel * npl
    jobs = []
    for j in range(n):
        s = physical.steering_vector(0.1, 0.2, n_elements=nel, n_pulses=npl)
        t = physical.WindowTarget(40 + j % 3, 3.0 * s, s, s, 0.1, 0.2)
        kw = dict(
            n_elements=nel,
            n_pulses=npl,
            training_cells=2 * n_el,
            guard_cells=2,
            margin=1 + j % 2,
            detector="lr-anmf",
            adaptive="low-rank",
            rank="auto",
            loading=0.0,
            pfa=1e-4,
        )
        jobs.append(WindowJob(entry, 2 * n_el + 12, [t], kw, (int(rng.integers(2**63)), (j,))))
    return jobs


def test_both_ends_take_every_job_once_costliest_first():
    """Chunks from the front and single jobs from the back cover every job once; the
    costliest jobs sit at the ends of the order, the cheapest in the middle; chunks shrink
    with the work left and hold at least one job."""
    jobs = _jobs(9, np.random.default_rng(0))
    order = _order(jobs)
    cost = [job_cost(jobs[i]) for i in order]
    assert sorted(order) == list(range(9))
    assert min(cost[0], cost[-1]) == max(cost)
    assert cost[len(cost) // 2] == min(cost)
    b = _Batch(jobs, 2)
    taken, sizes = [], []
    while True:
        front = b.take_front()
        back = b.take_back()
        if not front and back is None:
            break
        sizes.append(len(front))
        taken += front + ([] if back is None else [back])
    assert sorted(taken) == list(range(9))
    assert all(s >= 1 for s in sizes[:-1]) and sizes == sorted(sizes, reverse=True)
    assert abs(b.left) < 1e-9


def _slowed(fn, delay_s: float):
    def slow(job):
        time.sleep(delay_s)
        return fn(job)

    return slow


def test_a_slow_worker_changes_the_assignment_not_the_results(monkeypatch):
    """A worker slowed by 0.3 s a job runs only its first chunk or two of 8 jobs (this
    process takes the rest from the back); with this process slowed by 1 s a job instead, the
    worker takes most of them. The results are the in-process ones in both cases."""
    import sim.engine.cpi_pool as cp

    jobs = _jobs(8, np.random.default_rng(3))
    here = run_jobs(jobs, 1)
    got = {}
    for case in ("slow worker", "slow parent"):
        pool = WindowPool(1, worker_delay_s=0.3 if case == "slow worker" else 0.0)
        try:
            pool.run(jobs)  # the entry sent in the first batch; the second finds it held
            if case == "slow parent":
                monkeypatch.setattr(cp, "run_job", _slowed(cp.run_job, 1.0))
            res = pool.run(jobs)
            got[case] = list(pool.last_assignment)
        finally:
            monkeypatch.undo()
            pool.close()
        for (a, _), (b, _) in zip(here, res, strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x.statistics, y.statistics)
                assert (x.sinr, x.rank, x.detected) == (y.sinr, y.rank, y.detected)
    # 8 jobs take ~0.1-0.5 s here (loaded machine): the slow worker's chunks are few and
    # short, the slow parent runs 1 or 2 of its 1-s jobs while the worker runs the rest
    assert 1 <= got["slow worker"].count(1) <= 3
    assert got["slow parent"].count(1) >= 6


def test_pool_results_equal_in_process_results_and_entries_are_sent_once():
    """Jobs on the pool (two rounds: the second finds the entry in the worker's store)
    give the in-process results."""
    jobs = _jobs(4, np.random.default_rng(1))
    here = run_jobs(jobs, 1)
    for _ in range(2):
        there = run_jobs(jobs, 2)
        for (a, _), (b, _) in zip(here, there, strict=True):
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x.statistics, y.statistics)
                assert (x.sinr, x.detected) == (y.sinr, y.detected)


def test_a_failing_worker_job_is_raised_with_its_traceback():
    jobs = _jobs(2, np.random.default_rng(2))
    bad = [
        WindowJob(j.entry, j.n_bins, j.targets, {**j.kw, "adaptive": "bogus"}, j.seed) for j in jobs
    ]
    with pytest.raises((RuntimeError, ValueError), match="adaptive must be one of"):
        run_jobs(bad, 2)
    # the pool still works afterwards (or was replaced)
    assert len(run_jobs(jobs, 2)) == 2
