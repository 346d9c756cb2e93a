"""Reading, overriding and writing scenarios (TOML is read here and nowhere else).

* :func:`load_scenario` reads a TOML file (or the default), applies ``--set`` overrides and
  ``--seed``, and returns a validated :class:`~sim.scenario.scenario.Scenario`, or raises
  :class:`~sim.scenario.fields.ConfigError` listing *every* problem, each with its source (the
  file name as given, or ``--set``/``--seed``), key path, value and the rule broken.
* :func:`parse_override` / :func:`apply_overrides`: ``key.path=value``; the value is read
  as a TOML value (``3``, ``2.5e3``, ``true``, ``"text"``, ``[1, 2]``); anything that is
  not a TOML value is taken as a bare string (``--set control.model=paper``). Integer path
  segments index arrays of tables (``targets.0.rcs_class=uav``).
* :func:`scenario_to_toml` writes the resolved scenario; reading it back gives an equal
  scenario (tested).
* :func:`add_scenario_arguments` / :func:`scenario_from_args`: the CLI side, raising
  ``sim.errors.InputError`` with the full report.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sim.cli import args as cli_args
from sim.errors import InputError
from sim.scenario.fields import ConfigError, Issue, build, plain, units
from sim.scenario.scenario import Scenario

SET_SOURCE, SEED_SOURCE = "--set", "--seed"


# -- overrides ------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[tuple[str | int, ...], Any]:
    """``"a.b.0.c=value"`` -> ``(("a", "b", 0, "c"), value)``; ValueError if malformed."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected KEY.PATH=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ValueError(f"--set {text!r}: empty key path segment")
    path: tuple[str | int, ...] = tuple(int(p) if p.isdigit() else p for p in parts)
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def path_text(path: Sequence[str | int]) -> str:
    """Key path in report style: ``("targets", 0, "name")`` -> ``targets[0].name``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def apply_overrides(
    data: dict[str, Any], overrides: Sequence[tuple[tuple[str | int, ...], Any]]
) -> tuple[dict[str, Any], list[Issue]]:
    """Apply parsed overrides to a copy of a TOML document; report paths that cannot exist."""
    data = copy.deepcopy(data)
    issues: list[Issue] = []
    for path, value in overrides:
        node: Any = data
        for k, seg in enumerate(path):
            last = k == len(path) - 1
            where = path_text(path[: k + 1])
            if isinstance(seg, int):
                if not isinstance(node, list):
                    issues.append(
                        Issue(SET_SOURCE, where, value, "an index needs an array of tables here")
                    )
                    break
                if not 0 <= seg < len(node):
                    issues.append(
                        Issue(
                            SET_SOURCE,
                            where,
                            value,
                            f"index out of range (the array has {len(node)} entries)",
                        )
                    )
                    break
                if last:
                    node[seg] = value
                else:
                    node = node[seg]
                continue
            if not isinstance(node, dict):
                issues.append(
                    Issue(
                        SET_SOURCE, where, value, f"cannot set a key inside a {type(node).__name__}"
                    )
                )
                break
            if last:
                node[seg] = value
            else:
                if seg not in node:
                    if isinstance(path[k + 1], int):
                        # An index into an array that the file does not spell out: start from
                        # the defaults so "targets.0.name=x" edits the default first target.
                        node[seg] = None
                    else:
                        node[seg] = {}
                if node[seg] is None:
                    node[seg] = _default_table(path[: k + 1])
                node = node[seg]
    return data, issues


def _default_table(path: Sequence[str | int]) -> Any:
    obj: Any = Scenario()
    for seg in path:
        obj = obj[seg] if isinstance(seg, int) else getattr(obj, seg, None)
        if obj is None:
            return {}
    return to_plain(obj)


# -- loading --------------------------------------------------------------------------------
def read_toml(path: str | os.PathLike[str], source: str | None = None) -> dict[str, Any]:
    """Parse a TOML file; a missing/unreadable/invalid file raises ConfigError (one issue)."""
    source = source if source is not None else str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError([Issue(source, "", dataclasses.MISSING, "file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            [Issue(source, "", dataclasses.MISSING, f"cannot read file ({type(exc).__name__})")]
        ) from None
    return parse_toml_text(text, source)


def with_legacy_defaults(
    data: Mapping[str, Any], *, logged_background: str | None = None
) -> dict[str, Any]:
    """A scenario document from a log written before the keys ``control.dirichlet_prior_mode``,
    ``run.background_search`` and ``run.track_maintenance`` existed, with the values that
    reproduce what such a run did: a fixed prior, the background raster the log's
    ``run_settings`` record names (``logged_background``, "None" for none), else the
    coarse-scan raster when it was an action (the former ``--background-search auto``), and
    tracks updated by the actions. Documents that have the keys are returned unchanged (as a
    copy)."""
    out = copy.deepcopy(dict(data))
    control = out.setdefault("control", {})
    run = out.setdefault("run", {})
    control.setdefault("dirichlet_prior_mode", "fixed")
    if "background_search" not in run:
        actions = control.get("actions", ["coarse_scan"])
        if logged_background is not None:
            run["background_search"] = "none" if logged_background == "None" else logged_background
        else:
            run["background_search"] = "coarse_scan" if "coarse_scan" in actions else "none"
    run.setdefault("track_maintenance", "action")
    return out


def toml_problem(text: str) -> tuple[dict[str, Any] | None, str | None]:
    """``(document, None)``, or ``(None, why)`` when ``text`` is not TOML that Python can hold:
    a syntax error, an integer of more than 4300 digits (``int``'s conversion limit) or
    arrays nested too deep to parse (a RecursionError) — reported, never a traceback."""
    try:
        return tomllib.loads(text), None
    except tomllib.TOMLDecodeError as exc:
        return None, f"not valid TOML: {exc}"
    except ValueError as exc:  # int("9" * 5000): the digit limit
        return None, f"not readable TOML: {str(exc).split(';')[0]}"
    except RecursionError:
        return None, "not readable TOML: values nested too deep"


def parse_toml_text(text: str, source: str) -> dict[str, Any]:
    data, why = toml_problem(text)
    if why is not None:
        raise ConfigError([Issue(source, "", dataclasses.MISSING, why)])
    return data


def scenario_from_dict(
    data: Mapping[str, Any],
    *,
    source: str = "<scenario>",
    overridden: Sequence[tuple[str, str]] = (),
) -> Scenario:
    """Validate a TOML document into a Scenario (raises ConfigError with every issue).

    overridden : ``(key path, source)`` pairs: issues at or below those paths are
        attributed to that source (``--set``/``--seed``) instead of the file.
    """
    issues: list[Issue] = []
    result = build(Scenario, data, source=source, issues=issues)
    if issues:
        raise ConfigError([_attribute(i, overridden) for i in issues])
    return result


def _inside(path: str, outer: str) -> bool:
    return path == outer or path.startswith(outer + ".") or path.startswith(outer + "[")


def _attribute(issue: Issue, overridden: Sequence[tuple[str, str]]) -> Issue:
    """Issues at or below an overridden key come from the command line; an issue about a
    table that an override edited (e.g. a whole ``[control.paper]`` rejected), from both."""
    for path, src in overridden:
        if _inside(issue.path, path):
            return dataclasses.replace(issue, source=src)
    for path, src in overridden:
        if issue.path and _inside(path, issue.path):
            return dataclasses.replace(issue, source=f"{issue.source} + {src}")
    return issue


def load_scenario(
    path: str | os.PathLike[str] | None = None,
    *,
    overrides: Sequence[str] = (),
    seed: int | None = None,
) -> Scenario:
    """Load, override and validate a scenario.

    path : TOML file, or None for the default scenario (``Scenario()``, the same as
        ``scenarios/default.toml``).
    overrides : ``"key.path=value"`` strings (``--set``), applied in order.
    seed : replaces ``run.seed`` (``--seed``), applied after the overrides.
    Raises ConfigError (a ValueError) listing every problem found.
    """
    source = "<default>" if path is None else str(path)
    data = {} if path is None else read_toml(path, source)
    if path is not None and "name" not in data:
        data["name"] = Path(path).stem
    parsed: list[tuple[tuple[str | int, ...], Any]] = []
    issues: list[Issue] = []
    overridden: list[tuple[str, str]] = []
    for text in overrides:
        try:
            p, v = parse_override(text)
        except ValueError as exc:
            issues.append(Issue(SET_SOURCE, text.split("=", 1)[0], text, str(exc)))
            continue
        parsed.append((p, v))
        overridden.append((path_text(p), SET_SOURCE))
    if seed is not None:
        parsed.append((("run", "seed"), seed))
        overridden.append(("run.seed", SEED_SOURCE))
    data, more = apply_overrides(data, parsed)
    issues.extend(more)
    try:
        scenario = scenario_from_dict(data, source=source, overridden=overridden[::-1])
    except ConfigError as exc:
        issues.extend(exc.issues)
        scenario = None
    if issues:
        raise ConfigError(issues)
    assert scenario is not None
    return scenario


# -- writing --------------------------------------------------------------------------------
def to_plain(obj: Any) -> Any:
    """Dataclass -> nested dicts/lists of TOML values (None fields dropped)."""
    return plain(obj)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table(v: Any) -> bool:
    return isinstance(v, dict)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _emit(table: dict[str, Any], prefix: str, lines: list[str], docs: dict[str, str]) -> None:
    scalars = [(k, v) for k, v in table.items() if not _is_table(v) and not _is_table_array(v)]
    for k, v in scalars:
        doc = docs.get(f"{prefix}.{k}".strip("."))
        lines.append(f"{k} = {_toml_value(v)}" + (f"  # [{doc}]" if doc else ""))
    for k, v in table.items():
        name = f"{prefix}.{k}" if prefix else k
        if _is_table(v):
            has_scalars = any(not _is_table(x) and not _is_table_array(x) for x in v.values())
            if has_scalars or not v:  # a table holding only sub-tables needs no header
                lines += ["", f"[{name}]"]
            _emit(v, name, lines, docs)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]"]
                _emit(item, name, lines, docs)


def scenario_to_toml(scenario: Scenario, *, header: str | None = None) -> str:
    """The scenario as TOML (every key, units as comments); loading it gives ``scenario``."""
    docs = units(Scenario)
    lines: list[str] = []
    if header:
        lines += [f"# {line}".rstrip() for line in header.splitlines()] + [""]
    _emit(to_plain(scenario), "", lines, docs)
    return "\n".join(lines).strip("\n") + "\n"


# -- CLI helpers ----------------------------------------------------------------------------
def add_scenario_arguments(parser: argparse.ArgumentParser, *, positional: bool = True) -> None:
    """Add ``SCENARIO`` (optional positional), ``--set KEY=VALUE`` (repeatable), ``--seed N``."""
    if positional:
        parser.add_argument(
            "scenario",
            nargs="?",
            default=None,
            metavar="SCENARIO",
            help="scenario TOML file (default: the built-in default scenario)",
        )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override one scenario key (repeatable), e.g. "
        "--set radar.waveform.prf_hz=4000 --set control.model=paper",
    )
    parser.add_argument(
        "--seed", type=cli_args.seed, default=None, metavar="N", help="override run.seed"
    )


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """Load ``args.scenario`` with ``args.overrides`` and ``args.seed``; InputError if bad."""
    try:
        return load_scenario(
            getattr(args, "scenario", None),
            overrides=getattr(args, "overrides", None) or (),
            seed=getattr(args, "seed", None),
        )
    except ConfigError as exc:
        raise InputError(format_report(exc.issues)) from None


def format_report(issues: Sequence[Issue]) -> str:
    """``N problem(s):`` followed by one issue per line."""
    n = len(issues)
    return f"{n} problem{'s' if n != 1 else ''} in the scenario:\n" + "\n".join(
        f"  {i}" for i in issues
    )
