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

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.progress import progress_bar
from sim.study.execute import RunOutcome, run_tasks
from sim.study.report import write_outputs
from sim.study.spec import StudySpec, build_tasks, load_study, n_points, quick_spec

#: grids of at least this many points show a progress display while they expand
EXPANSION_BAR_POINTS = 1000


@dataclass(frozen=True)
class StudyResult:
    """summary : the JSON summary written to DIR/summary.json; outcome : what ran."""

    spec: StudySpec
    summary: dict
    outcome: RunOutcome
    out_dir: Path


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
    """Run (or resume) a study and write DIR/points/*.json, results.csv, summary.json and
    plots/*.png.

    study : a study file path or a parsed :class:`StudySpec`.
    workers : process-pool size (or LocalCluster size with dask="local").
    dask : None (process pool), "local", a scheduler address or a distributed.Client.
    quick : apply the study's [quick] table (few points, one seed, short phases).
    """
    spec = study if isinstance(study, StudySpec) else load_study(study)
    if quick:
        spec = quick_spec(spec)
    n = n_points(spec)
    # a large grid takes a while to expand and validate (~0.1 ms per point): show it
    with progress_bar(
        n, "study: grid", "point", enabled=progress and n >= EXPANSION_BAR_POINTS, leave=False
    ) as bar:
        tasks = build_tasks(spec, tick=bar.update)
    out = Path(out_dir)
    outcome = run_tasks(
        tasks,
        point=spec.point,
        out_dir=out,
        workers=workers,
        dask=dask,
        batch_size=batch_size,
        progress=progress,
    )
    summary = write_outputs(out, spec, tasks, outcome.records, outcome.failed, plots=plots)
    return StudyResult(spec=spec, summary=summary, outcome=outcome, out_dir=out)
