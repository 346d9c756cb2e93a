"""``mfrsim study FILE --out DIR --replot``: a finished study's report rewritten from its
stored points, computing nothing (docs/studies.md, "Questions, figures and re-plotting")."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from sim.analysis.checks import ResultWarning
from sim.errors import StudyRunError
from sim.study.dataset import write_dataset
from sim.study.execute import PointStore, RunOutcome
from sim.study.report import write_outputs
from sim.study.runner import StudyResult
from sim.study.spec import StudySpec, Task, build_tasks, load_study, quick_spec
from sim.study.variants import load_variants, variant_fingerprint, variants_by_key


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
    a task whose key is not stored (the code changed what it resolves to, e.g. a scenario
    key added since) takes the stored record of the same variant (:mod:`sim.study.variants`)
    with the same swept values and seed, counted in ``matched_by_values``. Records written
    before variants were stored are taken as the variant of the folder's summary.json when
    its point function, seed, overrides and stated analysis agree. Tasks with no record are
    left out of the report (``n_done`` < ``n_tasks``), as for a study still running; tasks
    the previous report counted as failed stay failed.

    Refused (:class:`StudyRunError`, before anything is written) when no stored record
    matches the study (another study's folder, another sweep or variant) and, unless
    ``partial``, when fewer than half of the tasks match. The replot's warnings (matched by
    values, collisions, missing tasks) go into ``summary["warnings"]``.
    """
    spec = study if isinstance(study, StudySpec) else load_study(study)
    if quick:
        spec = quick_spec(spec)
    out = Path(out_dir)
    store = PointStore(out)
    if not store.dir.is_dir():
        raise StudyRunError(f"--replot: {out} holds no study results (no {store.dir.name}/)")
    stored = [r for p in sorted(store.dir.glob("*.json")) if (r := store.load(p.stem))]
    previous = _previous_summary(out)
    try:
        owners = variants_by_key(load_variants(out))
    except ValueError as exc:
        raise StudyRunError(f"--replot: {exc}") from None
    fp = variant_fingerprint(spec)
    legacy_ok = _legacy_variant_agrees(spec, previous)
    by_key = {r["key"]: r for r in stored if "key" in r}
    by_values: dict[str, dict] = {}
    collisions, legacy = 0, set()
    for r in stored:
        if "params" not in r or "key" not in r:
            continue
        mine = owners.get(r["key"])
        if (mine is None and not legacy_ok) or (mine is not None and fp not in mine):
            continue  # another variant's record
        vk = _values_key(r["params"], r["seed"])
        if vk in by_values:
            collisions += 1  # the first in file order is used
            continue
        by_values[vk] = r
        if mine is None:
            legacy.add(r["key"])
    cap = max(spec.seeds_per_point, spec.replication.max_seeds or 0)
    tasks = build_tasks(replace(spec, seeds_per_point=cap))
    records: dict[str, dict] = {}
    for t in tasks:
        rec = by_key.get(t.key) or by_values.get(_values_key(t.params, t.seed))
        if rec is not None:
            records[t.key] = rec
    seeds = max([spec.seeds_per_point] + [t.replicate + 1 for t in tasks if t.key in records])
    spec = replace(spec, seeds_per_point=seeds)
    tasks = [t for t in tasks if t.replicate < seeds]
    records = {t.key: records[t.key] for t in tasks if t.key in records}
    _check_coverage(spec, out, len(records), len(tasks), quick=quick, partial=partial)
    by_values_keys = [k for k, r in records.items() if r["key"] != k]
    failed = {
        k: "failed in the run that wrote the previous report"
        for k in (previous or {}).get("failed_tasks", [])
        if k not in records
    }
    failed = {t.key: failed[t.key] for t in tasks if t.key in failed}
    warnings = _replot_warnings(
        tasks, records, failed, by_values_keys, legacy, collisions, previous
    )
    outcome = RunOutcome(records=records, computed=0, reused=len(records), failed=failed)
    summary = write_outputs(out, spec, tasks, records, failed, plots=True, extra_warnings=warnings)
    write_dataset(out, spec, tasks, records)
    return StudyResult(
        spec=spec,
        summary=summary,
        outcome=outcome,
        out_dir=out,
        matched_by_values=len(by_values_keys),
    )


def _previous_summary(out: Path) -> dict | None:
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return s if isinstance(s, dict) else None


def _legacy_variant_agrees(spec: StudySpec, previous: dict | None) -> bool:
    """Records stored before variants.json existed: the folder's last report says which
    variant ran (its point function, seed, overrides and the analysis settings the study
    states); no report, no match by values."""
    if previous is None:
        return False
    analysis = previous.get("analysis", {})
    return (
        previous.get("point_function") == spec.point
        and previous.get("study_seed") == spec.seed
        and previous.get("common_random_numbers", False) == spec.common_random_numbers
        and previous.get("overrides") == json.loads(json.dumps(spec.overrides, default=str))
        and all(analysis.get(k) == v for k, v in spec.analysis.items())
    )


def _replot_warnings(
    tasks: list[Task],
    records: dict,
    failed: dict,
    by_values_keys: list[str],
    legacy: set[str],
    collisions: int,
    previous: dict | None,
) -> list[ResultWarning]:
    out = []
    missing = len(tasks) - len(records) - len(failed)
    if missing:
        out.append(
            ResultWarning(
                "replot.missing",
                f"{missing} of {len(tasks)} tasks have no stored result (not run, or stored "
                "under other swept values, seeds or variant); the report leaves them out",
            )
        )
    if by_values_keys:
        codes = sorted({records[k]["result"].get("code", "?") for k in by_values_keys})
        n_legacy = sum(records[k]["key"] in legacy for k in by_values_keys)
        out.append(
            ResultWarning(
                "replot.matched_by_values",
                f"{len(by_values_keys)} stored results were matched by their swept values "
                "and seed, not by their key: the code changed what these tasks resolve to "
                "since they ran; the report shows the stored results (code versions: "
                f"{', '.join(codes)})"
                + (
                    f"; {n_legacy} of them carry no variant (stored before variants.json) "
                    "and were taken as the variant of the previous summary.json"
                    if n_legacy
                    else ""
                ),
            )
        )
    if collisions:
        out.append(
            ResultWarning(
                "replot.collision",
                f"{collisions} stored results share their swept values and seed with another "
                "of the same variant; the first in file order was used",
            )
        )
    n_prev = (previous or {}).get("n_failed", 0)
    if n_prev and "failed_tasks" not in (previous or {}):
        out.append(
            ResultWarning(
                "replot.failed_unknown",
                f"the previous report counted {n_prev} failed tasks but not which (written "
                "before failed_tasks was stored); this report counts them as missing",
            )
        )
    return out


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
