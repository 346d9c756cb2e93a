"""Batching of a study's tasks (sim.study.execute._batches) and the LocalCluster's settings."""

import math
from dataclasses import dataclass

import pytest

from sim.study.execute import _batches


@pytest.mark.parametrize("n, workers", [(1, 1), (7, 2), (100, 2), (1000, 2), (1000, 8), (33, 1)])
def test_guided_batches_cover_the_tasks_in_order_and_shrink_to_one(n, workers):
    tasks = list(range(n))
    batches = _batches(tasks, workers, None)
    assert [t for b in batches for t in b] == tasks  # every task once, in order
    sizes = [len(b) for b in batches]
    assert max(sizes) <= 16
    assert sizes == sorted(sizes, reverse=True)  # non-increasing
    assert sizes[-1] == 1  # the run ends on one-task batches
    # each batch is ceil(remaining / (4 workers)), capped at 16
    left = n
    for s in sizes:
        assert s == max(1, min(16, math.ceil(left / (4 * workers))))
        left -= s


@dataclass
class _T:
    point_index: int
    replicate: int


@pytest.mark.parametrize(
    "points, seeds, workers", [(100, 10, 2), (7, 3, 2), (5, 40, 2), (30, 1, 4)]
)
def test_batches_keep_a_points_replicates_together_where_they_fit(points, seeds, workers):
    tasks = [_T(p, r) for p in range(points) for r in range(seeds)]
    batches = _batches(tasks, workers, None)
    assert [t for b in batches for t in b] == tasks
    left = len(tasks)
    split = set()
    for b in batches:
        g = max(1, min(16, math.ceil(left / (4 * workers))))
        assert len(b) <= max(g, 1)
        pts = {t.point_index for t in b}
        whole = all(
            sum(t.point_index == p for t in tasks) == sum(t.point_index == p for t in b)
            for p in pts
        )
        if not whole:  # a piece of one point, only where the point alone exceeds the size
            assert len(pts) == 1 and seeds > g
            split |= pts
        left -= len(b)
    assert [len(b) for b in batches][-1] == 1 or seeds == 1 or len(batches[-1]) == seeds
    if (points, seeds) == (100, 10):  # only the tail's points are split
        assert len(split) <= 8


def test_a_given_batch_size_is_used_as_is():
    assert [len(b) for b in _batches(list(range(10)), 2, 4)] == [4, 4, 2]
    assert _batches([], 2, None) == []


def test_the_local_cluster_workers_keep_glibcs_default_malloc_and_no_profiler(monkeypatch):
    distributed = pytest.importorskip("dask.distributed")
    import dask

    from sim.study import execute

    seen = {}

    class FakeCluster:  # records the configuration the nannies would pass to the workers
        def __init__(self, **kw):
            seen["env"] = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
            seen["profile"] = dask.config.get("distributed.worker.profile.enabled")
            raise RuntimeError("stop here")

    monkeypatch.setattr(distributed, "LocalCluster", FakeCluster)
    with pytest.raises(RuntimeError, match="stop here"):
        execute.dask_client("local", 2)
    # MALLOC_TRIM_THRESHOLD_ (distributed's default) made every engine task 35-50 % slower
    assert "MALLOC_TRIM_THRESHOLD_" not in seen["env"]
    assert seen["env"]["OPENBLAS_NUM_THREADS"] == 1
    assert seen["profile"] is False
    # outside the cluster's start-up the user's configuration is untouched
    assert "MALLOC_TRIM_THRESHOLD_" in dask.config.get("distributed.nanny.pre-spawn-environ")
