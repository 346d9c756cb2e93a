"""Studies: sweeps of scenario parameters and seeds -> empirical MDP -> masked plan ->
adversary, in parallel (DESIGN §8; issue "studies").

The pieces:

* :mod:`sim.study.spec` — study files, sweep expansion, per-point seeds, task keys;
* :mod:`sim.study.points` — point functions ("paper-model", "engine") and the analysis
  every point runs on its empirical MDP (plan, masking, log det F, adversary, parametric
  fit, robustness over posterior draws of P);
* :mod:`sim.study.execute` — process pool / Dask execution, batching, the resumable store;
* :mod:`sim.study.report` — CSV, JSON summary with 95 % bands across seeds, plots.

:func:`run_study` ties them together; ``mfrsim study FILE --out DIR`` is its CLI.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sim.errors import StudyRunError
from sim.progress import progress_bar
from sim.study.dataset import write_dataset
from sim.study.effects import paired_effects, record_values, unresolved_targets
from sim.study.execute import PointStore, RunOutcome, run_tasks
from sim.study.report import study_axes, write_outputs
from sim.study.spec import (
    StudySpec,
    Task,
    build_tasks,
    load_study,
    n_points,
    point_parameters,
    quick_spec,
)

#: grids of at least this many points show a progress display while they expand
EXPANSION_BAR_POINTS = 1000


@dataclass(frozen=True)
class StudyResult:
    """summary : the JSON summary written to DIR/summary.json; outcome : what ran."""

    spec: StudySpec
    summary: dict
    outcome: RunOutcome
    out_dir: Path
    #: rounds of sequential replication run (1: no seeds were added)
    rounds: int = 1
    #: --replot: stored records matched to the study's tasks by their swept values and seed
    #: only (their key differs: the code or the file changed what the task resolves to)
    matched_by_values: int = 0


def run_study(
    study: StudySpec | str | Path,
    out_dir: str | Path,
    *,
    workers: int = 1,
    dask: Any = None,
    quick: bool = False,
    batch_size: int | None = None,
    progress: bool = False,
    plots: bool = True,
) -> StudyResult:
    """Run (or resume) a study and write DIR/points/*.json, results.csv, summary.json,
    dataset.npz + dataset.json (:mod:`sim.study.dataset`) and plots/*.png. With a
    [replication] table, rounds of seeds are added until :func:`next_seeds` says stop.

    study : a study file path or a parsed :class:`StudySpec`.
    workers : process-pool size (or LocalCluster size with dask="local").
    dask : None (process pool), "local", a scheduler address or a distributed.Client.
    quick : apply the study's [quick] table (few points, one seed, short phases).
    """
    spec = study if isinstance(study, StudySpec) else load_study(study)
    if quick:
        spec = quick_spec(spec)
    out = Path(out_dir)
    rounds = 0
    while True:
        n = n_points(spec)
        # a large grid takes a while to expand and validate (~0.1 ms per point): show it
        with progress_bar(
            n, "study: grid", "point", enabled=progress and n >= EXPANSION_BAR_POINTS, leave=False
        ) as bar:
            tasks = build_tasks(spec, tick=bar.update)
        outcome = run_tasks(
            tasks,
            point=spec.point,
            out_dir=out,
            workers=workers,
            dask=dask,
            batch_size=batch_size,
            progress=progress,
        )
        rounds += 1
        more = next_seeds(spec, tasks, outcome.records)
        if more is None or outcome.failed:
            break
        spec = replace(spec, seeds_per_point=more)
    summary = write_outputs(out, spec, tasks, outcome.records, outcome.failed, plots=plots)
    write_dataset(out, spec, tasks, outcome.records)
    return StudyResult(spec=spec, summary=summary, outcome=outcome, out_dir=out, rounds=rounds)


def next_seeds(spec: StudySpec, tasks: list[Task], records: dict) -> int | None:
    """Sequential replication ([replication]): the seeds per point of the next round, or
    None when every targeted first-last effect has reached its half-width or the seeds
    reached ``max_seeds``. Seeds are added ``seed_step`` at a time (default: the initial
    seeds_per_point); replicate r's seed does not depend on the round, so earlier results
    are reused from the store."""
    rep = spec.replication
    if not rep.target_half_width or rep.max_seeds is None:
        return None
    if spec.seeds_per_point >= rep.max_seeds:
        return None
    values = record_values(tasks, records, list(rep.target_half_width))
    effects = paired_effects(
        point_parameters(spec),
        study_axes(spec),
        values,
        level=rep.level,
        targets=rep.target_half_width,
    )
    if not unresolved_targets(effects):
        return None
    step = rep.seed_step or spec.seeds_per_point
    return min(rep.max_seeds, spec.seeds_per_point + step)


def _values_key(params: Any, seed: int) -> str:
    return json.dumps([sorted(dict(params).items()), seed], default=str)


def replot_study(
    study: StudySpec | str | Path,
    out_dir: str | Path,
    *,
    quick: bool = False,
    partial: bool = False,
) -> StudyResult:
    """Rewrite a finished study's report (results.csv, summary.json, dataset, plots) from
    the records in DIR/points, computing nothing.

    Every stored replicate of the study's points is used, up to ``max_seeds`` (the seeds
    that sequential replication added included). A record is matched to its task by key;
    a task whose key is not stored (the code or the study file changed what it resolves to,
    e.g. a scenario key added since) takes the stored record with the same swept values and
    seed, counted in ``matched_by_values``. Tasks with no record are left out of the report
    (``n_done`` < ``n_tasks``), as for a study still running.

    Refused (:class:`StudyRunError`, before anything is written) when no stored record
    matches the study (another study's folder, another sweep) and, unless ``partial``, when
    fewer than half of the tasks match; the replot's warnings go into ``summary["warnings"]``.
    """
    spec = study if isinstance(study, StudySpec) else load_study(study)
    if quick:
        spec = quick_spec(spec)
    out = Path(out_dir)
    store = PointStore(out)
    if not store.dir.is_dir():
        raise StudyRunError(f"--replot: {out} holds no study results (no {store.dir.name}/)")
    stored = [r for p in sorted(store.dir.glob("*.json")) if (r := store.load(p.stem))]
    by_key = {r["key"]: r for r in stored if "key" in r}
    by_values = {_values_key(r["params"], r["seed"]): r for r in stored if "params" in r}
    cap = max(spec.seeds_per_point, spec.replication.max_seeds or 0)
    tasks = build_tasks(replace(spec, seeds_per_point=cap))
    records: dict[str, dict] = {}
    matched = 0
    for t in tasks:
        rec = by_key.get(t.key)
        if rec is None:
            rec = by_values.get(_values_key(t.params, t.seed))
            matched += rec is not None
        if rec is not None:
            records[t.key] = rec
    seeds = max([spec.seeds_per_point] + [t.replicate + 1 for t in tasks if t.key in records])
    spec = replace(spec, seeds_per_point=seeds)
    tasks = [t for t in tasks if t.replicate < seeds]
    records = {t.key: records[t.key] for t in tasks if t.key in records}
    _check_coverage(spec, out, len(records), len(tasks), quick=quick, partial=partial)
    outcome = RunOutcome(records=records, computed=0, reused=len(records), failed={})
    summary = write_outputs(out, spec, tasks, records, {}, plots=True)
    write_dataset(out, spec, tasks, records)
    return StudyResult(
        spec=spec, summary=summary, outcome=outcome, out_dir=out, matched_by_values=matched
    )


def _check_coverage(
    spec: StudySpec, out: Path, matched: int, n_tasks: int, *, quick: bool, partial: bool
) -> None:
    """Refuse a replot that would rewrite the report of another study (nothing matched) or
    of a small part of this one (fewer than half of the tasks, unless ``partial``)."""
    if matched == 0 or (2 * matched < n_tasks and not partial):
        variant = " --quick" if quick else ""
        what = (
            f"{matched} of {n_tasks} tasks of study {spec.name!r} ({spec.path.name}{variant}) "
            f"match a stored record in {out / 'points'}"
        )
        if matched == 0:
            raise StudyRunError(
                f"--replot: {what}: the folder holds another study, sweep, seeds or variant; "
                "nothing written"
            )
        raise StudyRunError(
            f"--replot: only {what} (fewer than half); nothing written; pass --partial to "
            "write the report of the matched tasks"
        )
