"""Study files (``scenarios/studies/*.toml``) -> study points and seeded tasks (DESIGN §8).

A study file names a base scenario, the scenario keys to sweep, how many seeds each point
gets, the pipeline settings and the quantities to report::

    [study]
    name = "cnr-training"
    scenario = "../default.toml"      # base scenario, relative to this file
    point = "engine"                  # point function: "engine" or "paper-model"
    seed = 2026                       # study seed
    seeds_per_point = 4
    quantities = ["logdet_exact", "adversary_tv_policy"]

    [sweep]
    mode = "grid"                     # "grid" (Cartesian product) or "list" (zip lists)
    [sweep.parameters]
    "environment.cnr_db" = [20.0, 30.0, 40.0]
    "radar.training_cells" = [24, 48, 96]

    [overrides]                       # applied to every point before the sweep values
    "control.exploration_epochs" = 4000

    [analysis]                        # settings of the point function (see sim.study.points)
    masking_budget = 0.2

    [quick]                           # what --quick changes (all optional)
    seeds_per_point = 1
    parameters = { "environment.cnr_db" = [20.0, 40.0] }
    overrides = { "control.exploration_epochs" = 400 }
    analysis = { posterior_draws = 8 }

Key paths are dotted paths into the scenario's TOML tables (an integer segment indexes an
array of tables: ``targets.0.rcs_db``); a swept key ``analysis.NAME`` sets the point
function's setting NAME instead (e.g. the exploration budget of the paper-model point).
Which keys exist is the scenario schema's business: the point function validates each
resolved scenario, and the error names the study file and the key.

Seeds: with common random numbers (``common_random_numbers = true``; opt-in, default false)
replicate r runs with the seed ``SeedSequence(entropy=study.seed, spawn_key=(r,))
.generate_state(2, uint32)`` (a 64-bit integer) at every point, so the same replicate
draws the same scene, targets and jammer schedule at every point (the run's named streams,
:mod:`sim.analysis.seeds`); with ``false`` point p's replicate r uses spawn_key=(p, r).
Either way a seed never depends on the number of workers or the order points finish in.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import StudyFileError
from sim.errors import study_file_error as _err
from sim.scenario.io import toml_problem
from sim.study.measures import LEGACY_QUANTITIES
from sim.study.points import POINT_FUNCTIONS
from sim.study.questions import Question, parse_questions
from sim.study.replication import Replication, parse_replication

SWEEP_MODES = ("grid", "list")
#: swept keys with this prefix set the point function's [analysis] settings, not the scenario
ANALYSIS_PREFIX = "analysis."
_STUDY_KEYS = {
    "name",
    "description",
    "scenario",
    "point",
    "seed",
    "seeds_per_point",
    "quantities",
    "common_random_numbers",
}
_TOP_KEYS = {"study", "sweep", "overrides", "analysis", "quick", "replication", "questions"}
_QUICK_KEYS = {"seeds_per_point", "parameters", "overrides", "analysis"}


@dataclass(frozen=True)
class StudySpec:
    """A parsed study file.

    path : the study file; base_scenario : the resolved base scenario path.
    base : the base scenario's TOML tables (read with tomllib).
    point : point-function name; seed : study seed (>= 0); seeds_per_point : >= 1.
    sweep_mode : "grid" or "list"; parameters : key path -> tuple of values (file order).
    linked : groups of keys ([[sweep.linked]] tables) that vary together as one grid axis.
    overrides : key path -> value, applied to every point.
    analysis : point-function settings; quantities : names reported in CSV and plots.
    quick : the [quick] table (applied by :func:`quick_spec`).
    common_random_numbers : replicate r uses the same seed at every point (opt-in), so
        the points differ by their parameters only and effects are paired differences.
    replication : the [replication] table (:class:`Replication`).
    questions : the [[questions]] tables (:mod:`sim.study.questions`; empty: one figure
        per swept axis with every quantity).
    variant : "full", or "quick" (:func:`quick_spec`; :mod:`sim.study.variants`).
    """

    path: Path
    name: str
    description: str
    base_scenario: Path
    base: dict
    point: str
    seed: int
    seeds_per_point: int
    sweep_mode: str
    parameters: dict[str, tuple]
    overrides: dict[str, Any]
    analysis: dict[str, Any]
    quantities: tuple[str, ...]
    quick: dict[str, Any] = field(default_factory=dict)
    linked: tuple[tuple[str, ...], ...] = ()
    common_random_numbers: bool = False
    replication: Replication = field(default_factory=lambda: Replication())
    questions: tuple[Question, ...] = ()
    #: "full", or "quick" for :func:`quick_spec`'s variant
    variant: str = "full"

    @property
    def swept_keys(self) -> tuple[str, ...]:
        return tuple(self.parameters)


@dataclass(frozen=True)
class Task:
    """One (point, replicate): the resolved scenario and its seed.

    key : hex digest of (point function, analysis settings, resolved scenario, seed); the
    name of the point's result file, so an identical task is never recomputed.
    """

    point_index: int
    replicate: int
    params: tuple[tuple[str, Any], ...]
    scenario: dict
    seed: int
    key: str
    analysis: dict = field(default_factory=dict)


def _is_scalar(v: Any) -> bool:
    return isinstance(v, bool | int | float | str)


def _read_toml(file: Path, study: Path, key: str) -> dict:
    """``file`` parsed; a missing, unreadable, binary or non-TOML file is a StudyFileError
    naming it (and ``key`` of the study file ``study`` that points to it)."""
    try:
        text = file.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise StudyFileError(f"study file {str(file)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else exc.strerror
        where = f"study {study.name}: {key}: {file}" if key else f"study file {str(file)!r}"
        raise StudyFileError(f"{where}: cannot read ({why})") from None
    data, why = toml_problem(text)
    if why is not None:
        if key:
            raise _err(study, key, f"{file.name} is {why}")
        raise StudyFileError(f"study {study.name}: {why}")
    return data


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study file; raises :class:`StudyFileError` on any problem."""
    path = Path(path)
    raw = _read_toml(path, path, "")
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise _err(path, sorted(unknown)[0], f"unknown table; expected {sorted(_TOP_KEYS)}")
    st = raw.get("study")
    if not isinstance(st, dict):
        raise _err(path, "[study]", "missing table")
    unknown = set(st) - _STUDY_KEYS
    if unknown:
        raise _err(
            path, f"study.{sorted(unknown)[0]}", f"unknown key; expected {sorted(_STUDY_KEYS)}"
        )
    for key in ("scenario", "point", "quantities"):
        if key not in st:
            raise _err(path, f"study.{key}", "missing")

    point = st["point"]
    if point not in POINT_FUNCTIONS:
        raise _err(path, "study.point", f"{point!r} is not one of {sorted(POINT_FUNCTIONS)}")
    scen = path.parent / str(st["scenario"])
    if not scen.is_file():
        raise _err(
            path,
            "study.scenario",
            f"base scenario {st['scenario']!r} not found next to the study file",
        )
    base = _read_toml(scen, path, "study.scenario")
    seed = st.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(path, "study.seed", f"must be an integer >= 0, got {seed!r}")
    spp = _positive_int(path, "study.seeds_per_point", st.get("seeds_per_point", 1))
    q = st["quantities"]
    if not isinstance(q, list) or not q or not all(isinstance(s, str) for s in q):
        raise _err(path, "study.quantities", f"must be a non-empty list of names, got {q!r}")
    q = [LEGACY_QUANTITIES.get(s, s) for s in q]  # names of study files before the registry
    known = POINT_FUNCTIONS[point].quantities
    bad = [s for s in q if s not in known]
    if bad:
        raise _err(
            path,
            "study.quantities",
            f"{bad[0]!r} is not a quantity of point {point!r}; known: {', '.join(known)}",
        )
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        raise _err(path, "[sweep]", "must be a table")
    extra = set(sweep) - {"mode", "parameters", "linked"}
    if extra:
        raise _err(
            path,
            f"sweep.{sorted(extra)[0]}",
            "unknown key; expected 'mode', 'parameters', 'linked'",
        )
    mode = sweep.get("mode", "grid")
    if mode not in SWEEP_MODES:
        raise _err(path, "sweep.mode", f"{mode!r} is not one of {SWEEP_MODES}")
    params = _parameters(path, "sweep.parameters", sweep.get("parameters", {}), mode)
    linked_raw = sweep.get("linked", [])
    if not isinstance(linked_raw, list) or not all(isinstance(t, dict) for t in linked_raw):
        raise _err(path, "sweep.linked", "must be an array of tables [[sweep.linked]]")
    linked = []
    for n, table in enumerate(linked_raw):
        group = _parameters(path, f"sweep.linked[{n}]", table, "list")
        if not group:
            raise _err(path, f"sweep.linked[{n}]", "is empty")
        for k, v in group.items():
            if k in params:
                raise _err(path, f"sweep.linked[{n}].{k}", "is swept twice")
            params[k] = v
        linked.append(tuple(group))
    if mode == "list" and len({len(v) for v in params.values()}) > 1:
        lens = {k: len(v) for k, v in params.items()}
        raise _err(path, "sweep", f"mode 'list' needs equal-length lists, got lengths {lens}")
    overrides = _key_values(path, "overrides", raw.get("overrides", {}))
    analysis = raw.get("analysis", {})
    if not isinstance(analysis, dict):
        raise _err(path, "[analysis]", "must be a table")
    POINT_FUNCTIONS[point].check_analysis(analysis, where=f"study {path.name}: analysis")
    crn = st.get("common_random_numbers", False)
    if not isinstance(crn, bool):
        raise _err(path, "study.common_random_numbers", f"must be true or false, got {crn!r}")
    replication = parse_replication(path, raw.get("replication", {}), q, spp)
    quick = raw.get("quick", {})
    if not isinstance(quick, dict) or set(quick) - _QUICK_KEYS:
        raise _err(path, "[quick]", f"must be a table with keys among {sorted(_QUICK_KEYS)}")
    spec = StudySpec(
        path=path,
        name=str(st.get("name", path.stem)),
        description=str(st.get("description", "")),
        base_scenario=scen,
        base=base,
        point=point,
        seed=seed,
        seeds_per_point=spp,
        sweep_mode=mode,
        linked=tuple(linked),
        parameters=params,
        overrides=overrides,
        analysis=dict(analysis),
        quantities=tuple(q),
        quick=quick,
        common_random_numbers=crn,
        replication=replication,
    )
    for k in spec.parameters:
        if k in spec.overrides:
            raise _err(path, f"overrides.{k}", "is also swept in [sweep.parameters]")
    _check_analysis_sweep(spec, spec.parameters, "sweep.parameters")
    questions = parse_questions(
        path, raw.get("questions", []), q, _axes(spec, spec.parameters), spec.parameters
    )
    return replace(spec, questions=questions)


def _check_analysis_sweep(spec: StudySpec, params: Mapping[str, tuple], where: str) -> None:

    pf = POINT_FUNCTIONS[spec.point]
    for k, values in params.items():
        if k.startswith(ANALYSIS_PREFIX):
            name = k[len(ANALYSIS_PREFIX) :]
            for v in values:
                pf.check_analysis({name: v}, where=f"study {spec.path.name}: {where}.analysis")


def _positive_int(path: Path, key: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise _err(path, key, f"must be an integer >= 1, got {v!r}")
    return v


def _key_values(path: Path, where: str, table: Any) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _err(path, f"[{where}]", "must be a table of 'dotted.key' = value")
    out = {}
    for k, v in _flatten(table).items():
        if not all(part.strip() for part in k.split(".")):
            raise _err(path, f"{where}.{k}", "is not a dotted key path")
        out[k] = v
    return out


def _flatten(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}, "c.d": 2} -> {"a.b": 1, "c.d": 2} (quoted dotted keys and sub-tables)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _parameters(path: Path, where: str, table: Any, mode: str) -> dict[str, tuple]:
    values = _key_values(path, where, table)
    out: dict[str, tuple] = {}
    for k, v in values.items():
        if not isinstance(v, list) or not v:
            raise _err(path, f"{where}.{k}", f"must be a non-empty list of values, got {v!r}")
        if any(isinstance(x, float) and not math.isfinite(x) for x in v):
            raise _err(path, f"{where}.{k}", f"values must be finite, got {v!r}")
        if len({json.dumps(x, sort_keys=True) for x in v}) != len(v):
            raise _err(path, f"{where}.{k}", f"has repeated values {v!r}")
        out[k] = tuple(v)
    if mode == "list" and len({len(v) for v in out.values()}) > 1:
        lens = {k: len(v) for k, v in out.items()}
        raise _err(path, where, f"keys that vary together need equal-length lists, got {lens}")
    return out


def quick_spec(spec: StudySpec) -> StudySpec:
    """The --quick variant: the [quick] table's values, else first and last value of every
    swept parameter and one seed."""
    q = spec.quick
    params = dict(spec.parameters)
    if "parameters" in q:
        qp = _parameters(spec.path, "quick.parameters", q["parameters"], spec.sweep_mode)
        for k in qp:
            if k not in params:
                raise _err(spec.path, f"quick.parameters.{k}", "is not swept in [sweep.parameters]")
        params.update(qp)
    else:
        params = {k: (v[0], v[-1]) if len(v) > 1 else v for k, v in params.items()}
    overrides = {
        **spec.overrides,
        **_key_values(spec.path, "quick.overrides", q.get("overrides", {})),
    }
    analysis = {**spec.analysis, **q.get("analysis", {})}

    POINT_FUNCTIONS[spec.point].check_analysis(
        analysis, where=f"study {spec.path.name}: quick.analysis"
    )
    spp = _positive_int(spec.path, "quick.seeds_per_point", q.get("seeds_per_point", 1))
    _check_analysis_sweep(spec, params, "quick.parameters")
    for g in _axes(spec, params):
        if len({len(params[k]) for k in g}) > 1:
            raise _err(
                spec.path,
                "quick.parameters",
                f"keys {list(g)} vary together and need "
                f"equal-length lists, got {[len(params[k]) for k in g]}",
            )
    # --quick adds no seeds: its replication stops at its own seeds_per_point
    rep = replace(spec.replication, max_seeds=spp if spec.replication.max_seeds else None)
    return replace(
        spec,
        parameters=params,
        overrides=overrides,
        analysis=analysis,
        seeds_per_point=spp,
        replication=rep,
        variant="quick",
    )


def sweep_groups(
    mode: str, linked: Sequence[Sequence[str]], keys: Iterable[str]
) -> list[tuple[str, ...]]:
    """Groups of keys varied together, each drawn as one axis: list mode one group (none
    for an empty sweep); grid mode each linked group and each other key on its own, in the
    order of ``keys``."""
    keys = list(keys)
    if mode == "list":
        return [tuple(keys)] if keys else []
    in_group = {k: tuple(g) for g in linked for k in g}
    axes: list[tuple[str, ...]] = []
    for k in keys:
        g = in_group.get(k, (k,))
        if g not in axes:
            axes.append(g)
    return axes


def _axes(spec: StudySpec, params: Mapping[str, tuple]) -> list[tuple[str, ...]]:
    return sweep_groups(spec.sweep_mode, spec.linked, params)


def point_parameters(spec: StudySpec) -> list[dict[str, Any]]:
    """The sweep's points in a fixed order (grid: Cartesian product over the axes, the last
    axis fastest; list and linked groups: zipped)."""
    axes = _axes(spec, spec.parameters)
    if not axes:
        return [{}]
    columns = [list(zip(*(spec.parameters[k] for k in g), strict=True)) for g in axes]
    points = []
    for combo in itertools.product(*columns):
        pt: dict[str, Any] = {}
        for g, values in zip(axes, combo, strict=True):
            pt.update(zip(g, values, strict=True))
        points.append({k: pt[k] for k in spec.parameters})
    return points


def set_key(table: dict, key: str, value: Any) -> None:
    """Set dotted ``key`` in nested ``table`` (creating sub-tables; an integer segment indexes
    an existing array); raises KeyError naming the part of the path that cannot be set."""
    parts = key.split(".")
    node: Any = table
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(f"{where}: index {part!r} is not in an array of {len(node)}")
            part = int(part)
        elif not isinstance(node, dict):
            raise KeyError(f"{'.'.join(parts[:depth])} is a value, not a table")
        if last:
            node[part] = copy.deepcopy(value)
        else:
            if isinstance(node, dict):
                node = node.setdefault(part, {})
            else:
                node = node[part]


def point_seed(study_seed: int, point_index: int | None, replicate: int) -> int:
    """64-bit seed of replicate ``replicate`` of point ``point_index`` (module doc);
    ``point_index`` None: common random numbers, the replicate's seed at every point."""
    key = (replicate,) if point_index is None else (point_index, replicate)
    ss = np.random.SeedSequence(entropy=study_seed, spawn_key=key)
    lo, hi = (int(x) for x in ss.generate_state(2, np.uint32))
    return lo | (hi << 32)


def task_key(point: str, analysis: Mapping, scenario: Mapping, seed: int) -> str:
    """sha256 over the canonical JSON of what determines a point's result."""
    blob = json.dumps(
        {"point": point, "analysis": analysis, "scenario": scenario, "seed": seed},
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def n_points(spec: StudySpec) -> int:
    """The number of points of :func:`point_parameters`, without building them."""
    axes = _axes(spec, spec.parameters)
    return math.prod(len(spec.parameters[g[0]]) for g in axes) if axes else 1


def build_tasks(spec: StudySpec, *, tick: Callable[[], None] | None = None) -> list[Task]:
    """Every (point, replicate) with its resolved scenario and seed, validated by the point
    function (errors name the study file and the offending key). ``tick()`` after each
    point (a progress display)."""

    pf = POINT_FUNCTIONS[spec.point]
    tasks = []
    for p, params in enumerate(point_parameters(spec)):
        scen = copy.deepcopy(spec.base)
        analysis = dict(spec.analysis)
        scen_params = {k: v for k, v in params.items() if not k.startswith(ANALYSIS_PREFIX)}
        analysis.update(
            {
                k[len(ANALYSIS_PREFIX) :]: v
                for k, v in params.items()
                if k.startswith(ANALYSIS_PREFIX)
            }
        )
        if "min_pair_visits" in analysis:  # the analysis' threshold is the scenario's too,
            # so the scenario's rule exploration_epochs >= min_pair_visits * |U| checks it
            set_key(scen, "run.min_pair_visits", analysis["min_pair_visits"])
        for where, kv in (("overrides", spec.overrides), ("sweep.parameters", scen_params)):
            for k, v in kv.items():
                try:
                    set_key(scen, k, v)
                except KeyError as exc:
                    raise _err(spec.path, f"{where}.{k}", str(exc)) from None
        try:
            resolved = pf.resolve(scen)
        except (ValueError, TypeError, KeyError) as exc:
            raise _err(
                spec.path,
                f"point {p} ({_fmt(params)})",
                f"scenario {spec.base_scenario.name} with these values is invalid: {exc}",
            ) from None
        for r in range(spec.seeds_per_point):
            seed = point_seed(spec.seed, None if spec.common_random_numbers else p, r)
            key = task_key(spec.point, analysis, resolved, seed)
            tasks.append(Task(p, r, tuple(params.items()), resolved, seed, key, analysis))
        if tick is not None:
            tick()
    return tasks


def _fmt(params: Mapping) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in params.items()) or "no swept keys"
