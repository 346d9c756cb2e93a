"""Batching of a study's tasks (sim.study.execute._batches) and the LocalCluster's settings."""

import math
from dataclasses import dataclass

import pytest

from sim.study.execute import _batches


@dataclass
class _T:
    point_index: int
    replicate: int


def _tasks(points, seeds):
    return [_T(p, r) for p in range(points) for r in range(seeds)]


@pytest.mark.parametrize(
    "points, seeds, workers",
    [
        (1, 1, 1),
        (7, 1, 2),
        (100, 10, 2),
        (1000, 1, 2),
        (4, 4, 2),
        (4, 6, 2),
        (20, 40, 2),
        (33, 3, 8),
    ],
)
def test_every_task_once_in_order_at_most_16_per_batch(points, seeds, workers):
    tasks = _tasks(points, seeds)
    batches = _batches(tasks, workers, None)
    assert [t for b in batches for t in b] == tasks
    assert max(len(b) for b in batches) <= 16


def test_with_enough_points_a_batch_holds_whole_points():
    # 100 points x 10 seeds on 2 workers: every batch is one whole point (two would be 20)
    batches = _batches(_tasks(100, 10), 2, None)
    assert len(batches) == 100
    assert all({t.point_index for t in b} == {b[0].point_index} and len(b) == 10 for b in batches)
    # 20 points x 40 seeds: each point cut into near-equal pieces of at most 16 (14, 13, 13)
    batches = _batches(_tasks(20, 40), 2, None)
    assert all(len({t.point_index for t in b}) == 1 for b in batches)
    assert sorted({len(b) for b in batches}) == [13, 14]
    # 30 points x 2 seeds: guided over points, shrinking to one point at the end
    sizes = [len(b) // 2 for b in _batches(_tasks(30, 2), 2, None)]
    left = 30
    for s in sizes:
        assert s == min(max(1, math.ceil(left / 8)), 8)
        left -= s
    assert sizes[-1] == 1


def test_with_few_points_guided_batches_of_tasks_shrink_to_one():
    # 4 points x 4 seeds on 2 workers: too few points to balance, so tasks are the units
    sizes = [len(b) for b in _batches(_tasks(4, 4), 2, None)]
    left = 16
    for s in sizes:
        assert s == max(1, math.ceil(left / 8))
        left -= s
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] == 1


def test_a_given_batch_size_is_used_as_is():
    assert [len(b) for b in _batches(_tasks(10, 1), 2, 4)] == [4, 4, 2]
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
