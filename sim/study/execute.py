"""Running a study's tasks: process pool or Dask, batched, resumable (DESIGN §8).

* **Store.** Each finished task is written atomically (temporary file + ``os.replace``) to
  ``DIR/points/<key>.json``, ``key`` the hash of (point function, analysis settings,
  resolved scenario, seed) (:func:`sim.study.spec.task_key`). A rerun loads those files and
  runs only the missing tasks, so an interrupted study resumes without recomputing finished
  points; a task whose scenario or seed changed gets a new key. The client process writes
  the files as batches come back (also for Dask, whose workers need not share a filesystem),
  so an interruption loses at most the batches in flight.
* **Process pool** (default): ``concurrent.futures.ProcessPoolExecutor`` with the 'spawn'
  start method and one BLAS thread per worker (``OPENBLAS_NUM_THREADS`` and friends are set
  in the parent's environment before the pool starts, so the workers' numpy starts
  single-threaded, and again in the worker initializer for any process they start).
* **No orphans.** Every worker (pool or LocalCluster) ends within about a second of the
  parent's end, however it ends — SIGINT, SIGTERM or SIGKILL (:func:`die_with_parent`:
  ``PR_SET_PDEATHSIG`` on Linux, a parent-pid watch everywhere). Workers of a remote Dask
  scheduler are not ours and are left alone.
* **Dask distributed** (optional extra ``dask``): ``"local"`` starts a LocalCluster with
  ``workers`` single-threaded worker processes; any other string is a scheduler address; a
  ``distributed.Client`` may also be passed. dask is imported only here, lazily.
* **Batches.** Tasks are grouped in batches (default: guided self-scheduling, about a
  quarter of the remaining work per worker, at most 16 tasks, of whole points when there are
  enough points to balance: :func:`_batches`) so per-task overhead stays small on both
  backends, a point's covariances are built by one worker, and the workers finish together.

Results do not depend on the backend or the number of workers: a task's result is a pure
function of its scenario and seed, and aggregation orders tasks by (point, replicate).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from sim.errors import StudyRunError
from sim.progress import progress_bar
from sim.study.points import run_task
from sim.study.spec import Task

BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_blas_thread_env() -> None:
    """Set one BLAS/OpenMP thread in this process's environment (inherited by children)."""
    for name in BLAS_ENV:
        os.environ[name] = "1"


@contextlib.contextmanager
def _children_single_blas_thread():
    """One BLAS thread in the environment while child processes start, then restore the
    caller's environment (the children keep the copy they inherited)."""
    saved = {name: os.environ.get(name) for name in BLAS_ENV}
    single_blas_thread_env()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


#: seconds between a worker's checks that its parent is alive
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent_pid: int) -> None:
    """End this (worker) process when ``parent_pid``, its parent, ends — however it ends:
    SIGKILL and SIGTERM leave no chance to stop the workers, so the workers watch.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``
    through ctypes); everywhere a daemon thread polls ``os.getppid()`` every
    :data:`PARENT_POLL_S` s (an orphan is re-parented, so its parent pid changes) and calls
    ``os._exit``. Both check once at once, for a parent that died before the call."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl: the thread below still watches
            pass
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="mfrsim-parent-watch", daemon=True).start()


def _init_worker(parent_pid: int) -> None:
    single_blas_thread_env()
    die_with_parent(parent_pid)


@dataclass(frozen=True)
class PointStore:
    """``DIR/points/<key>.json`` files, one per finished task."""

    root: Path

    @property
    def dir(self) -> Path:
        return self.root / "points"

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def load(self, key: str) -> dict | None:
        p = self.path(key)
        if not p.is_file():
            return None
        try:
            return json.loads(p.read_text())
        except (json.JSONDecodeError, OSError):
            return None  # a damaged file is recomputed (writes are atomic, so rare)

    def save(self, key: str, record: dict) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".{key}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(record, fh, sort_keys=True, indent=1, allow_nan=False)
                fh.write("\n")
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def _record(task: Task, result: dict) -> dict:
    return {
        "key": task.key,
        "point_index": task.point_index,
        "replicate": task.replicate,
        "seed": task.seed,
        "params": {k: v for k, v in task.params},
        "result": result,
    }


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 (16 hex digits) of the Python sources of the project's packages, taken once
    per process (i.e. of the code the worker imported). Stored with every point, so a
    study resumed after the code changed says so (summary ``code_fingerprints``)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for pkg in ("physical", "tracking", "control", "adversary", "sim"):
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def run_batch(point: str, batch: list[tuple[str, dict, int, dict]]) -> list[tuple]:
    """Run a batch in a worker: [(key, scenario, seed, analysis)] ->
    [(key, result | None, error traceback | None)]."""

    out = []
    code = code_fingerprint()
    for key, scenario, seed, analysis in batch:
        try:
            result = run_task(point, scenario, seed, analysis)
            result["code"] = code
            out.append((key, result, None))
        except Exception:  # a failing point is reported, the others go on
            out.append((key, None, traceback.format_exc(limit=8)))
    return out


@dataclass(frozen=True)
class RunOutcome:
    """records : key -> stored record (finished tasks, old and new); computed / reused:
    counts; failed : key -> traceback text of tasks that raised."""

    records: dict[str, dict]
    computed: int
    reused: int
    failed: dict[str, str]


def _batches(tasks: Sequence[Task], workers: int, batch_size: int | None) -> list[list[Task]]:
    """Consecutive batches: ``batch_size`` tasks each, or by default guided self-scheduling
    over units — ceil(remaining units / (4 workers)) units per batch, at most 16 tasks (one
    unit may hold more only if it is a whole point of more than 16: then it is cut into
    near-equal pieces of at most 16) — so batches are large while much work is left and small
    at the end, and the workers finish together. A unit is a whole point (its replicates
    in one batch: one worker builds the point's covariances once) when there are at least
    4 points per worker to balance with, otherwise one task."""
    if batch_size is not None:
        return [list(tasks[i : i + batch_size]) for i in range(0, len(tasks), batch_size)]
    w = 4 * max(workers, 1)
    points: list[list[Task]] = []
    for t in tasks:  # the consecutive tasks of each point
        if points and points[-1][0].point_index == t.point_index:
            points[-1].append(t)
        else:
            points.append([t])
    if len(points) >= w:
        units = []
        for run in points:
            k = math.ceil(len(run) / 16)
            edges = [round(i * len(run) / k) for i in range(k + 1)]
            units += [run[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]
    else:
        units = [[t] for t in tasks]
    out: list[list[Task]] = []
    i = 0
    while i < len(units):
        k = max(1, math.ceil((len(units) - i) / w))
        batch: list[Task] = []
        while k and i < len(units) and (not batch or len(batch) + len(units[i]) <= 16):
            batch += units[i]
            i += 1
            k -= 1
        out.append(batch)
    return out


def run_tasks(
    tasks: Sequence[Task],
    *,
    point: str,
    out_dir: str | Path,
    workers: int = 1,
    dask: Any = None,
    batch_size: int | None = None,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
) -> RunOutcome:
    """Run the tasks not yet in ``out_dir``'s store; return every finished record.

    workers : process-pool size (or LocalCluster size for ``dask="local"``), >= 1; 0 runs
        the tasks in this process, one after the other (no pool to start: for tasks of
        milliseconds, e.g. the synthetic point, and for tests).
    dask : None (process pool), "local", a scheduler address, or a distributed.Client.
    batch_size : tasks per submitted batch (default: module doc).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
    if workers == 0 and dask is not None:
        raise ValueError("workers = 0 (run in this process) cannot be combined with dask")
    if batch_size is not None and (not isinstance(batch_size, int) or batch_size < 1):
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    store = PointStore(Path(out_dir))
    records: dict[str, dict] = {}
    pending: list[Task] = []
    queued: set[str] = set()
    for t in tasks:
        rec = store.load(t.key)
        if rec is not None and rec.get("key") == t.key:
            records[t.key] = rec
        elif t.key not in queued:
            pending.append(t)
            queued.add(t.key)
    reused = len(records)
    by_key = {t.key: t for t in pending}
    failed: dict[str, str] = {}
    batches = _batches(pending, workers, batch_size)
    payloads = [[(t.key, t.scenario, t.seed, t.analysis) for t in b] for b in batches]

    bar = progress_bar(len(tasks), "study", "task", enabled=progress, initial=reused, leave=False)

    def collect(results: list[tuple]) -> None:
        for key, result, error in results:
            if error is not None:
                failed[key] = error
            else:
                rec = _record(by_key[key], result)
                store.save(key, rec)
                records[key] = rec
                if on_record is not None:
                    on_record(rec)
            bar.update(1)

    try:
        if not payloads:
            pass
        elif workers == 0:
            for payload in payloads:
                collect(run_batch(point, payload))
        elif dask is None:
            _run_pool(payloads, point, workers, collect)
        else:
            _run_dask(payloads, point, workers, dask, collect)
    finally:
        bar.close()
    return RunOutcome(records=records, computed=len(records) - reused, reused=reused, failed=failed)


def _run_pool(payloads, point, workers, collect) -> None:
    ctx = get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(os.getpid(),)
    ) as pool:
        # the workers start during the submissions: they import numpy single-threaded
        with _children_single_blas_thread():
            futures = {pool.submit(run_batch, point, p) for p in payloads}
        try:
            while futures:
                done, futures = wait(futures, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        results = f.result()
                    except BrokenProcessPool as exc:
                        raise StudyRunError(
                            f"a study worker process died ({exc}); finished points are kept "
                            "in DIR/points, rerun to resume"
                        ) from exc
                    collect(results)
        except BaseException:
            for f in futures:
                f.cancel()
            # end the running batches now (their tasks rerun on resume; finished ones are
            # stored): shutdown alone would wait for them, and so would interpreter exit
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _parent_watch_plugin(parent_pid: int):
    """A Dask WorkerPlugin running :func:`die_with_parent` in every worker of a LocalCluster
    (also in one its nanny restarts)."""
    from distributed import WorkerPlugin

    class ParentWatch(WorkerPlugin):
        name = "mfrsim-parent-watch"

        def setup(self, worker) -> None:
            die_with_parent(parent_pid)

    return ParentWatch()


def dask_client(address: str, workers: int):
    """A distributed.Client for ``address`` ("local" starts a LocalCluster); the caller
    closes it (and its cluster)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise StudyRunError(
            f"--dask needs the optional 'dask' extra (pip install 'mfrsim[dask]'): {exc}"
        ) from None
    if address == "local":
        import dask

        # dashboard_address=":0": any free port (None still binds 8787, and fails if taken).
        # distributed's MALLOC_TRIM_THRESHOLD_=65536 is dropped from the workers'
        # environment: it turns off glibc's adaptive mmap threshold, so every large array
        # is a fresh mmap and page-faults (an engine task ran 35-50 % slower: 39.4 vs 25.4 s
        # thread time on the same batches); the statistical profiler (a stack sample every
        # 10 ms, ~8 % of a core measured) and the GIL monitor (active where gilknocker is
        # installed) are off, as a study never reads them. The nannies pass this
        # configuration to the worker processes they start.
        quiet = {
            "distributed.worker.profile.enabled": False,
            "distributed.admin.system-monitor.gil.enabled": False,
            "distributed.nanny.pre-spawn-environ": {
                k: v
                for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()
                if k != "MALLOC_TRIM_THRESHOLD_"
            },
        }
        with _children_single_blas_thread(), dask.config.set(quiet):  # workers start here
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
            )
        client = Client(cluster)
        # the LocalCluster's workers are this process's children: they end with it
        client.register_plugin(_parent_watch_plugin(os.getpid()))
        return client
    try:
        return Client(address, timeout="10s")
    except OSError as exc:
        raise StudyRunError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None


def _run_dask(payloads, point, workers, dask, collect) -> None:
    own = isinstance(dask, str)
    client = dask_client(dask, workers) if own else dask
    try:
        from dask.distributed import as_completed

        futures = [client.submit(run_batch, point, p, pure=False) for p in payloads]
        try:
            for fut in as_completed(futures):
                collect(fut.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
