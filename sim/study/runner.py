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

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sim.progress import progress_bar
from sim.study.dataset import write_dataset
from sim.study.effects import paired_effects, record_values, unresolved_targets
from sim.study.execute import RunOutcome, run_tasks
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
from sim.study.variants import record_variant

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
    #: within their variant (their key differs: the code changed what the task resolves to)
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
        record_variant(out, spec, outcome.records)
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
