r"""The full CPI's range windows of one frame, processed on several cores (scenario
``run.workers``).

The windows of a frame (:meth:`sim.engine.dwell.DwellPhysics.frame`, fidelity "full") are
independent given their random numbers: each :class:`WindowJob` carries its own seed (a
``np.random.SeedSequence`` entropy drawn once per frame from the physics stream, spawn key
(dwell, window)), so a run gives the same results whatever the number of workers. With
``workers`` = W > 1 a persistent pool of W - 1 spawned processes (started on first use,
one per process and size, closed at exit) shares the jobs with this process dynamically:
a feeder thread per worker sends it a chunk of jobs from the front of the frame's list
(costliest first, :func:`_order`) and the next as soon as the reply is in, chunks
shrinking with the work left (guided self-scheduling on :func:`job_cost`), while this
process runs jobs one at a time from the back, until every job is taken; so neither side
idles for long whatever the load of the cores, and results are stored by job index. A
worker says "ready" once it has imported the project, before the first frame.

The covariance entries (R_u and its Cholesky factor, 0.5 MB at NM = 128) are sent to a
worker once: each worker keeps its own store of up to :data:`WORKER_STORE` entries, LRU,
and the parent mirrors each worker's store (the same operations in the same order: only the
worker's feeder wires its jobs, in the order it sends them), so it knows which entries a
worker holds. A worker ends when its parent's end of the pipe closes
(the parent exited or was killed) or at the parent's exit (atexit).
"""

from __future__ import annotations

import atexit
import itertools
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field
from multiprocessing.reduction import ForkingPickler

import numpy as np

import physical

#: covariance entries a worker keeps (about 0.5-1 MB each at NM = 128)
WORKER_STORE = 256
_serials = itertools.count()


@dataclass(frozen=True, eq=False)
class WindowJob:
    """One :func:`physical.process_window` call: the covariance ``entry``, ``n_bins``,
    ``targets``, the keyword arguments ``kw`` (without ``rng`` and ``scene``), the ``scene``
    of the ring (only with a clutter texture, else None), ``seed`` (entropy, spawn key) of
    its generator and ``keep_data`` (return the window's data)."""

    entry: physical.CachedCovariance
    n_bins: int
    targets: list
    kw: dict
    seed: tuple[int, tuple[int, ...]]
    scene: object = None
    keep_data: bool = False


def job_rng(seed: tuple[int, tuple[int, ...]]) -> np.random.Generator:
    """The generator of a job's seed (entropy, spawn key)."""
    entropy, key = seed
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=key))


def run_job(job: WindowJob, entry: physical.CachedCovariance | None = None):
    """(outcomes, data or None) of one job, on ``entry`` (default the job's)."""
    out, data = physical.process_window(
        job.entry if entry is None else entry,
        job.n_bins,
        job.targets,
        rng=job_rng(job.seed),
        scene=job.scene,
        **job.kw,
    )
    return out, (data if job.keep_data else None)


def job_cost(job: WindowJob) -> float:
    """Estimated CPU cost (ms at NM = 128): ~3.5 per bin under test (the eigendecomposition
    or the SMI solve, the statistics) and ~1.5 per 256 bins drawn (measured, the default
    scene)."""
    margin = job.kw["margin"]
    return 3.5 * (2 * margin + 1) * len(job.targets) + 1.5 * job.n_bins / 256


def resolve_workers(workers: int) -> int:
    """The number of processes of ``run.workers`` (0: one per CPU this process may use,
    1 in a worker process of a study or of this pool, whose parent already shares the
    CPUs; always 1 in a daemonic process, e.g. a Dask worker, which may not start any)."""
    if workers < 0:
        raise ValueError(f"run.workers must be >= 0, got {workers!r}")
    if mp.current_process().daemon:  # e.g. a Dask worker: a daemon may not start processes
        return 1
    if workers:
        return int(workers)
    if mp.parent_process() is not None:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def run_jobs(jobs: list[WindowJob], workers: int) -> list[tuple[list, np.ndarray | None]]:
    """The results of ``jobs`` in order: in this process (``workers`` <= 1 or a single
    job), else shared with the persistent pool of ``workers`` - 1 processes."""
    if workers <= 1 or len(jobs) < 2:
        return [run_job(j) for j in jobs]
    return _pool(workers).run(jobs)


# --------------------------------------------------------------------------- the pool
_pools: dict[int, WindowPool] = {}
_pools_lock = threading.Lock()


def _pool(workers: int) -> WindowPool:
    with _pools_lock:
        pool = _pools.get(workers)
        if pool is None or not pool.alive():
            if pool is not None:  # one worker died: end the others before replacing it
                pool.close()
            pool = _pools[workers] = WindowPool(workers - 1)
        return pool


def pool_stats(workers: int) -> dict | None:
    """The pool of ``workers`` processes' counters (:attr:`WindowPool.stats`), or None."""
    pool = _pools.get(workers)
    return None if pool is None else dict(pool.stats)


def close_pools() -> None:
    """Stop every pool's workers (registered at exit)."""
    with _pools_lock:
        for pool in _pools.values():
            pool.close()
        _pools.clear()


atexit.register(close_pools)


@dataclass(eq=False)
class _Worker:
    process: mp.process.BaseProcess
    conn: object
    #: the parent's mirror of the worker's store: serials, LRU order
    held: OrderedDict = field(default_factory=OrderedDict)


class WindowPool:
    """``n_children`` spawned worker processes, each with its own covariance store; this
    process runs windows too (module doc). ``worker_delay_s`` is slept before each job in
    the workers (tests: a slow worker, so that the assignment changes)."""

    def __init__(self, n_children: int, worker_delay_s: float = 0.0) -> None:
        ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._workers = []
        self._closed = False
        daemon = True
        t0 = time.perf_counter()
        for _ in range(n_children):
            mine, theirs = ctx.Pipe()
            p = ctx.Process(
                target=_worker_main, args=(theirs, float(worker_delay_s)), daemon=daemon
            )
            p.start()
            theirs.close()
            self._workers.append(_Worker(p, mine))
        for w in self._workers:  # each says "ready" once imported (or its pipe closes)
            try:
                w.conn.recv()
            except (EOFError, OSError) as exc:
                self.close()
                raise RuntimeError(_DIED.format(exc=exc)) from exc
        start_s = time.perf_counter() - t0
        #: wall s to start the workers; batches (frames), chunks sent, jobs run here / in
        #: the workers, CPU s of the jobs here / in the workers (their own clocks), wall s
        #: pickling the chunks (in the feeder threads), waiting for the workers' last
        #: chunks once no job was left for this process, and in the batches in all
        self.stats = dict.fromkeys(
            (
                "batches",
                "run_s",
                "chunks",
                "jobs_here",
                "jobs_there",
                "cpu_here_s",
                "cpu_there_s",
                "send_s",
                "wait_s",
            ),
            0,
        )
        self.stats["start_s"] = start_s
        #: who ran each job of the last batch: 0 this process, k worker k - 1
        self.last_assignment: list[int] = []

    def alive(self) -> bool:
        return not self._closed and all(w.process.is_alive() for w in self._workers)

    def run(self, jobs: list[WindowJob]) -> list[tuple[list, np.ndarray | None]]:
        """Results of ``jobs`` in order. Dynamic: one feeder thread per worker sends it a
        chunk of jobs from the front of the frame's list, and the next as soon as its reply
        is in (chunks shrink with the work left, :func:`_chunk`), while this process runs
        jobs one at a time from the back, until every job is taken."""
        with self._lock:
            t0 = time.perf_counter()
            state = _Batch(jobs, len(self._workers) + 1)
            feeders = [
                threading.Thread(target=self._feed, args=(k, w, state), daemon=True)
                for k, w in enumerate(self._workers, start=1)
            ]
            for t in feeders:
                t.start()
            c0 = time.process_time()
            failed = None
            n_here = 0
            try:
                while True:
                    i = state.take_back()
                    if i is None:
                        break
                    try:
                        state.results[i] = run_job(jobs[i])
                        state.who[i] = 0
                        n_here += 1
                    except Exception as exc:  # noqa: BLE001 - raised once the workers replied
                        failed = exc
                        state.stop()
                        break
            except BaseException:  # e.g. KeyboardInterrupt: no feeder may outlive this call
                state.stop()
                for t in feeders:
                    t.join()
                self.close()
                raise
            t1, c1 = time.perf_counter(), time.process_time()
            for t in feeders:
                t.join()
            st = self.stats
            st["batches"] += 1
            st["chunks"] += state.chunks
            st["jobs_here"] += n_here
            st["jobs_there"] += state.jobs_there
            st["cpu_here_s"] += c1 - c0
            t2 = time.perf_counter()
            st["wait_s"] += t2 - t1
            st["run_s"] += t2 - t0
            st["send_s"] += state.send_s
            st["cpu_there_s"] += state.cpu_there_s
            self.last_assignment = list(state.who)
            if state.error is not None:  # a worker's store may now differ from its mirror
                self.close()
                raise RuntimeError(f"a full-CPI window worker failed:\n{state.error}")
            if failed is not None:
                raise failed
            return state.results

    @staticmethod
    def _feed(k: int, w: _Worker, state: _Batch) -> None:
        """Worker k's feeder: chunk, reply, next chunk, until no job is left. Only this
        thread wires jobs for worker k, in the order it sends them: the mirror of the
        worker's store sees the worker's operations in the worker's order."""
        while True:
            chunk = state.take_front()
            if not chunk:
                return
            ts = time.perf_counter()
            try:
                buf = _pickle([(_wire(state.jobs[i], w.held), i) for i in chunk])
            except BaseException:  # noqa: BLE001 - reported by run(), which closes the pool
                with state.lock:
                    state.error = traceback.format_exc()
                    state.lo = state.hi
                return
            send_s = time.perf_counter() - ts
            try:
                w.conn.send_bytes(buf)
                status, payload, cpu = w.conn.recv()
            except (EOFError, OSError) as exc:
                status, payload, cpu = "error", _DIED.format(exc=exc), 0.0
            with state.lock:
                state.chunks += 1
                state.send_s += send_s
                state.cpu_there_s += cpu
                if status != "ok":
                    state.error = payload
                    state.lo = state.hi  # nothing more is handed out
                    return
                for i, res in zip(chunk, payload, strict=True):
                    state.results[i] = res
                    state.who[i] = k
                state.jobs_there += len(chunk)

    def close(self) -> None:
        for w in self._workers:
            try:
                w.conn.send(None)
                w.conn.close()
            except (OSError, BrokenPipeError):
                pass
        for w in self._workers:
            w.process.join(timeout=5)
            if w.process.is_alive():
                w.process.terminate()
        self._workers = []
        self._closed = True


_DIED = (
    "a full-CPI window worker process ended ({exc!r}): its traceback is on stderr. A "
    "script that runs the engine with run.workers != 1 needs the `if __name__ == "
    "'__main__':` guard (the workers are spawned and import the main module); or set "
    "run.workers = 1"
)


def _order(jobs: list[WindowJob]) -> list[int]:
    """Job indices with the costliest (:func:`job_cost`) at both ends and the cheapest in
    the middle: the workers take from the front, this process from the back, so the last
    jobs taken (where the two meet, and either side may wait for the other) are the
    cheapest."""
    desc = sorted(range(len(jobs)), key=lambda i: -job_cost(jobs[i]))
    return desc[0::2] + desc[1::2][::-1]


#: a chunk's cost is the unassigned cost / (CHUNK_SPLIT x processes), at least one job
CHUNK_SPLIT = 2


class _Batch:
    """One frame's jobs being taken from both ends of :func:`_order` (under ``lock``)."""

    def __init__(self, jobs: list[WindowJob], n_procs: int) -> None:
        self.jobs = jobs
        self.order = _order(jobs)
        self.cost = [job_cost(j) for j in jobs]
        self.left = sum(self.cost)  # unassigned cost
        self.n_procs = n_procs
        self.lo, self.hi = 0, len(jobs)
        self.lock = threading.Lock()
        self.results: list = [None] * len(jobs)
        self.who = [-1] * len(jobs)
        self.chunks = self.jobs_there = 0
        self.send_s = self.cpu_there_s = 0.0
        self.error = None

    def take_back(self) -> int | None:
        with self.lock:
            if self.lo >= self.hi:
                return None
            self.hi -= 1
            i = self.order[self.hi]
            self.left -= self.cost[i]
            return i

    def take_front(self) -> list[int]:
        with self.lock:
            target = self.left / (CHUNK_SPLIT * self.n_procs)
            out, c = [], 0.0
            while self.lo < self.hi and (not out or c + self.cost[self.order[self.lo]] <= target):
                i = self.order[self.lo]
                out.append(i)
                c += self.cost[i]
                self.lo += 1
            self.left -= c
            return out

    def stop(self) -> None:
        with self.lock:
            self.lo = self.hi


def _pickle(obj) -> bytes:
    return ForkingPickler.dumps(obj)


def _send(conn, buf: bytes) -> None:
    """Write one pickled message; a broken pipe shows as the worker's missing reply."""
    try:
        conn.send_bytes(buf)
    except OSError:
        pass


def _serial(entry: physical.CachedCovariance) -> int:
    s = entry.__dict__.get("_pool_serial")
    if s is None:
        s = next(_serials)
        object.__setattr__(entry, "_pool_serial", s)
    return s


def _touch(store: OrderedDict, key, value) -> bool:
    """LRU update of a store (the worker's, or the parent's mirror of it, with the same
    calls in the same order): True when ``key`` was held."""
    held = key in store
    if held:
        store.move_to_end(key)
    else:
        store[key] = value
        if len(store) > WORKER_STORE:
            store.popitem(last=False)
    return held


def _wire(job: WindowJob, held: OrderedDict):
    """(job without its entry, serial, the entry's arrays or None when the worker has it)."""
    s = _serial(job.entry)
    e = job.entry
    arrays = None if _touch(held, s, True) else (e.range_m, e.covariance, e.cholesky)
    return _bare(job), s, arrays


def _bare(job: WindowJob) -> WindowJob:
    return WindowJob(None, job.n_bins, job.targets, job.kw, job.seed, job.scene, job.keep_data)


def _worker_main(conn, delay_s: float = 0.0) -> None:
    """A worker's loop: chunks of (job, serial, arrays) until None or the pipe closes;
    ``delay_s`` slept before each job (tests)."""
    # Ctrl-C reaches the whole process group: the parent handles it and closes the pipe
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    store: OrderedDict = OrderedDict()
    conn.send("ready")
    while True:
        try:
            batch = conn.recv()
        except (EOFError, OSError):
            return
        if batch is None:
            return
        try:
            c0 = time.process_time()
            out = []
            for (job, serial, arrays), _ in batch:
                if arrays is not None:
                    entry = physical.CachedCovariance(*arrays)
                    _touch(store, serial, entry)
                else:
                    entry = store[serial]
                    _touch(store, serial, entry)
                if delay_s:
                    time.sleep(delay_s)
                out.append(run_job(job, entry))
            conn.send(("ok", out, time.process_time() - c0))
        except Exception:  # noqa: BLE001 - reported to the parent, which raises
            conn.send(("error", traceback.format_exc(), 0.0))
