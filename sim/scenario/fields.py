"""Field specs: one description per configuration key, from which validation and docs follow.

A configuration dataclass declares each field with :func:`spec` (unit, description, default,
allowed range or choices) and calls :func:`check` in ``__post_init__``; cross-field rules go
in a ``_consistency(self)`` method that returns ``(key, value, rule)`` triples.
:func:`build` turns a TOML table into such a dataclass while collecting *every* problem
(unknown keys, wrong types, out-of-range values, broken consistency rules) as
:class:`Issue` records instead of stopping at the first; ``docs/scenarios.md`` is written
from the same specs (:mod:`sim.scenario.docs`).

Supported field types: ``bool``, ``int``, ``float`` (an int is accepted), ``str``,
``X | None``, ``tuple[T, ...]``, ``tuple[T, T]`` (fixed length), nested spec'd dataclasses
and tuples of them (TOML arrays of tables).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import MISSING, dataclass
from typing import Any

SPEC_KEY = "mfrsim_spec"


@dataclass(frozen=True)
class FieldSpec:
    """What a key means and which values it allows (all bounds inclusive unless 'gt'/'lt')."""

    unit: str = ""
    doc: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[Any, ...] | None = None
    min_len: int | None = None
    max_len: int | None = None

    def range_text(self) -> str:
        parts = []
        g = _num
        if self.choices is not None:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        lo = (
            f">= {g(self.ge)}"
            if self.ge is not None
            else (f"> {g(self.gt)}" if self.gt is not None else "")
        )
        hi = (
            f"<= {g(self.le)}"
            if self.le is not None
            else (f"< {g(self.lt)}" if self.lt is not None else "")
        )
        if lo and hi:
            parts.append(f"{lo} and {hi}")
        elif lo or hi:
            parts.append(lo or hi)
        if self.min_len is not None or self.max_len is not None:
            if self.min_len == self.max_len:
                parts.append(f"exactly {self.min_len} items")
            elif self.max_len is None:
                parts.append(f"at least {self.min_len} items")
            else:
                parts.append(f"{self.min_len or 0} to {self.max_len} items")
        return "; ".join(parts)


def _num(x: float) -> str:
    """Bounds as written: integers in full, other numbers in %g."""
    if float(x).is_integer() and abs(x) < 1e19:
        return str(int(x))
    return f"{x:g}"


def spec(
    default: Any = MISSING,
    *,
    unit: str = "",
    doc: str,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Sequence[Any] | None = None,
    min_len: int | None = None,
    max_len: int | None = None,
    default_factory: Callable[[], Any] | None = None,
) -> Any:
    """A dataclass field carrying a :class:`FieldSpec` (use as ``x: float = spec(1.0, ...)``)."""
    fs = FieldSpec(
        unit, doc, ge, gt, le, lt, None if choices is None else tuple(choices), min_len, max_len
    )
    kw: dict[str, Any] = {"metadata": {SPEC_KEY: fs}}
    if default_factory is not None:
        kw["default_factory"] = default_factory
    else:
        kw["default"] = default
    return dataclasses.field(**kw)


@dataclass(frozen=True)
class Issue:
    """One problem in a scenario: where (file, key path), the value, and the rule broken."""

    source: str
    path: str
    value: Any
    rule: str

    def __str__(self) -> str:
        shown = "(missing)" if self.value is MISSING else _short(self.value)
        where = f"{self.source}: " if self.source else ""
        return f"{where}{self.path or '(top level)'} = {shown}: {self.rule}"


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 80 else s[:77] + "..."


class ConfigError(ValueError):
    """All issues of one configuration; ``str()`` lists them one per line."""

    def __init__(self, issues: Sequence[Issue]) -> None:
        self.issues = tuple(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


# -- type handling -------------------------------------------------------------------------
@functools.cache
def hints(cls: type) -> dict[str, Any]:
    """Resolved field annotations of ``cls`` (cached: classes do not change)."""
    return typing.get_type_hints(cls)


def is_spec_class(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def split_optional(tp: Any) -> tuple[Any, bool]:
    """``X | None`` -> ``(X, True)``; any other type -> ``(tp, False)``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
    return tp, False


def item_type(tp: Any) -> Any:
    """The type of one value of a field: ``T`` for ``tuple[T, ...]`` (or ``| None``), else
    the field's own type without ``| None``."""
    base, _ = split_optional(tp)
    return typing.get_args(base)[0] if typing.get_origin(base) is tuple else base


def units(cls: type, prefix: str = "") -> dict[str, str]:
    """Dotted key path -> unit of every spec'd key of ``cls`` and its nested tables that has
    one (``{"platform.altitude_m": "m", ...}``; the foreign ``paper`` table is not walked)."""
    out: dict[str, str] = {}
    th = hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}".strip(".")
        inner = item_type(th[f.name])
        if is_spec_class(inner) and f.name != "paper":
            out.update(units(inner, key))
        fs = f.metadata.get(SPEC_KEY)
        if fs is not None and fs.unit:
            out[key] = fs.unit
    return out


def sorted_disjoint(intervals: Sequence[tuple[float, float]]) -> str | None:
    """The rule an interval list breaks (each start < end, sorted, disjoint), or None."""
    for k, (a, b) in enumerate(intervals):
        if not a < b:
            return f"interval {k} must have start < end"
        if k and a < intervals[k - 1][1]:
            return f"interval {k} starts before interval {k - 1} ends (sorted, disjoint)"
    return None


def type_name(tp: Any) -> str:
    base, opt = split_optional(tp)
    if typing.get_origin(base) is tuple:
        args = typing.get_args(base)
        if len(args) == 2 and args[1] is Ellipsis:
            name = f"array of {type_name(args[0])}"
        else:
            name = f"array of {len(args)} {type_name(args[0])}"
    elif is_spec_class(base):
        name = "table"
    else:
        name = {bool: "bool", int: "int", float: "float", str: "string"}.get(base, str(base))
    return name + (" or omitted" if opt else "")


def coerce(tp: Any, value: Any, path: str, source: str, issues: list[Issue]) -> Any:
    """Check ``value`` (from TOML) against type ``tp``; return the converted value or MISSING."""
    base, opt = split_optional(tp)
    if value is None and opt:
        return None
    bad = Issue(source, path, value, f"must be {type_name(tp)}")
    if is_spec_class(base):
        if not isinstance(value, Mapping):
            issues.append(bad)
            return MISSING
        return build(base, value, path=path, source=source, issues=issues)
    if typing.get_origin(base) is tuple:
        if not isinstance(value, list | tuple):
            issues.append(bad)
            return MISSING
        args = typing.get_args(base)
        variadic = len(args) == 2 and args[1] is Ellipsis
        if not variadic and len(value) != len(args):
            issues.append(Issue(source, path, value, f"must be {type_name(tp)}"))
            return MISSING
        out = []
        n_before = len(issues)
        for k, item in enumerate(value):
            item_tp = args[0] if variadic else args[k]
            out.append(coerce(item_tp, item, f"{path}[{k}]", source, issues))
        return MISSING if len(issues) > n_before else tuple(out)
    if base is bool:
        ok = isinstance(value, bool)
    elif base is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif base is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if ok:
            value = float(value)
            if not math.isfinite(value):
                issues.append(Issue(source, path, value, "must be finite"))
                return MISSING
    elif base is str:
        ok = isinstance(value, str)
    else:  # pragma: no cover - a spec author's error
        raise TypeError(f"unsupported field type {tp!r} at {path}")
    if not ok:
        issues.append(bad)
        return MISSING
    return value


def build(
    cls: type,
    data: Mapping[str, Any],
    *,
    path: str = "",
    source: str = "<scenario>",
    issues: list[Issue] | None = None,
) -> Any:
    """Build ``cls`` from a TOML table, appending problems to ``issues``.

    Returns the instance, or MISSING when any problem was found in this table or below.
    If ``issues`` is None, raises :class:`ConfigError` with all problems instead.
    """
    own = issues is None
    issues = [] if issues is None else issues
    n_before = len(issues)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    th = hints(cls)
    for key in data:
        if key not in fields:
            known = ", ".join(sorted(fields))
            issues.append(
                Issue(source, _join(path, key), data[key], f"unknown key (known: {known})")
            )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                issues.append(Issue(source, _join(path, name), MISSING, "required key"))
            continue
        value = data[name]
        hook = getattr(cls, "_coerce_" + name, None)
        if hook is not None:
            v = hook(value, _join(path, name), source, issues)
        else:
            base, _ = split_optional(th[name])
            if is_spec_class(base) and isinstance(value, Mapping):
                # A partial sub-table edits its default: missing keys keep the values of
                # the default instance the parent supplies (e.g. one key of a radar mode).
                dflt = f.default_factory() if f.default_factory is not MISSING else f.default
                if dflt is not MISSING and dflt is not None:
                    value = {**plain(dflt), **value}
            v = coerce(th[name], value, _join(path, name), source, issues)
        if v is not MISSING:
            kwargs[name] = v
    if len(issues) > n_before:
        # The table cannot be built, but report the range problems of the keys that did
        # convert too (all problems at once); only the cross-key rules wait for a fix.
        for name, v in kwargs.items():
            fs = fields[name].metadata.get(SPEC_KEY)
            if fs is not None:
                issues.extend(
                    Issue(source, _join(path, i.path), i.value, i.rule)
                    for i in _check_value(name, _tupleize(v), th[name], fs)
                )
        if own:
            raise ConfigError(issues)
        return MISSING
    try:
        obj = cls(**kwargs)
    except ConfigError as exc:
        issues.extend(Issue(source, _join(path, i.path), i.value, i.rule) for i in exc.issues)
        obj = MISSING
    if own and issues:
        raise ConfigError(issues)
    return obj


def plain(obj: Any) -> Any:
    """Dataclass -> nested dicts/lists of TOML values (``None`` fields dropped)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.init and getattr(obj, f.name) is not None
        }
    if isinstance(obj, tuple | list):
        return [plain(v) for v in obj]
    return obj


def _join(path: str, key: str) -> str:
    if not path:
        return key
    return f"{path}{key}" if key.startswith("[") else f"{path}.{key}"


def check(obj: Any) -> None:
    """Validate ``obj``'s fields against their specs and its ``_consistency`` rules.

    Call from ``__post_init__``. Raises :class:`ConfigError` whose issues have key paths
    relative to ``obj`` (``build`` prefixes them with the table's path).
    """
    cls = type(obj)
    found: list[Issue] = []
    th = hints(cls)
    for f in dataclasses.fields(obj):
        fs = f.metadata.get(SPEC_KEY)
        if fs is None:
            continue
        value = getattr(obj, f.name)
        if isinstance(value, list):  # programmatic lists become the declared tuples
            value = _tupleize(value)
            object.__setattr__(obj, f.name, value)
        found.extend(_check_value(f.name, value, th[f.name], fs))
    if not found:
        rules = getattr(obj, "_consistency", None)
        if rules is not None:
            found.extend(Issue("", k, v, r) for k, v, r in rules())
    if found:
        raise ConfigError(found)


def _tupleize(value: Any) -> Any:
    return tuple(_tupleize(v) for v in value) if isinstance(value, list | tuple) else value


def _type_ok(tp: Any, value: Any) -> bool:
    """Does an already-built value have type ``tp`` (programmatic construction)?"""
    base, opt = split_optional(tp)
    if value is None:
        return opt
    if is_spec_class(base):
        return isinstance(value, base)
    if typing.get_origin(base) is tuple:
        if not isinstance(value, tuple):
            return False
        args = typing.get_args(base)
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_type_ok(args[0], v) for v in value)
        return len(value) == len(args) and all(
            _type_ok(a, v) for a, v in zip(args, value, strict=True)
        )
    if base is bool:
        return isinstance(value, bool)
    if base is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if base is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if base is str:
        return isinstance(value, str)
    return True  # e.g. ``object``: checked by the owner's own rules


def _check_value(name: str, value: Any, tp: Any, fs: FieldSpec) -> list[Issue]:
    out: list[Issue] = []
    base, opt = split_optional(tp)
    if value is None:
        return [] if opt else [Issue("", name, value, f"must be {type_name(tp)}")]
    if not _type_ok(tp, value):
        return [Issue("", name, value, f"must be {type_name(tp)}")]
    items: Iterable[tuple[str, Any]]
    if typing.get_origin(base) is tuple:
        if not isinstance(value, tuple):
            return [Issue("", name, value, f"must be {type_name(tp)} (a tuple)")]
        n = len(value)
        if fs.min_len is not None and n < fs.min_len or fs.max_len is not None and n > fs.max_len:
            lens = FieldSpec(min_len=fs.min_len, max_len=fs.max_len).range_text()
            out.append(Issue("", name, list(value), f"must have {lens}"))
        items = [(f"{name}[{k}]", v) for k, v in enumerate(value)]
    else:
        items = [(name, value)]
    for key, v in items:
        if fs.choices is not None and v not in fs.choices:
            out.append(Issue("", key, v, "must be one of " + ", ".join(map(repr, fs.choices))))
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue
        if isinstance(v, float) and not math.isfinite(v):
            out.append(Issue("", key, v, "must be finite"))
        elif (
            (fs.ge is not None and v < fs.ge)
            or (fs.gt is not None and v <= fs.gt)
            or (fs.le is not None and v > fs.le)
            or (fs.lt is not None and v >= fs.lt)
        ):
            bounds = FieldSpec(ge=fs.ge, gt=fs.gt, le=fs.le, lt=fs.lt).range_text()
            out.append(
                Issue("", key, v, f"must be {bounds}" + (f" ({fs.unit})" if fs.unit else ""))
            )
    return out
