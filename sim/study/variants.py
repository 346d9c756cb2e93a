"""Which variant of a study produced each stored point (docs/studies.md, "Questions, figures
and re-plotting"): ``DIR/variants.json`` maps a variant's fingerprint to its description and
the task keys it finished.

A variant is what a study file makes of its tasks apart from the swept values and the seed:
the point function, the full or ``--quick`` variant, the overrides and analysis settings the
file states, the study seed and the common-random-numbers switch. ``--replot`` matches a
stored record to a task by its swept values and seed only within the task's variant: with
common random numbers a quick and a full run share their seeds, and their records must not
mix. Settings the code adds later (a default, a scenario key) are not in the fingerprint,
so a record computed before such a change stays matched to its variant.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sim.jsonio import write_json
from sim.study.spec import StudySpec

VARIANTS_FILE = "variants.json"


def variant_description(spec: StudySpec) -> dict[str, Any]:
    """What the fingerprint covers, JSON-ready."""
    return {
        "point_function": spec.point,
        "variant": spec.variant,
        "overrides": spec.overrides,
        "analysis": spec.analysis,
        "study_seed": spec.seed,
        "common_random_numbers": spec.common_random_numbers,
    }


def variant_fingerprint(spec: StudySpec) -> str:
    """sha256 (16 hex digits) of :func:`variant_description`'s canonical JSON."""
    blob = json.dumps(variant_description(spec), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load_variants(out_dir: Path) -> dict[str, dict]:
    """fingerprint -> {"description", "keys"} of ``out_dir/variants.json`` ({} if absent)."""
    p = Path(out_dir) / VARIANTS_FILE
    if not p.is_file():
        return {}
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, OSError) as exc:
        raise ValueError(f"{p}: not a variants file ({exc})") from None
    return data if isinstance(data, dict) else {}


def record_variant(out_dir: Path, spec: StudySpec, keys: Iterable[str]) -> None:
    """Add the finished task ``keys`` to ``spec``'s variant in ``out_dir/variants.json``."""
    variants = load_variants(out_dir)
    fp = variant_fingerprint(spec)
    entry = variants.setdefault(fp, {"description": variant_description(spec), "keys": []})
    entry["keys"] = sorted(set(entry["keys"]) | set(keys))
    write_json(Path(out_dir) / VARIANTS_FILE, dict(sorted(variants.items())))


def variants_by_key(variants: dict[str, dict]) -> dict[str, set[str]]:
    """task key -> the fingerprints of the variants that finished it (a quick task identical
    to a full one has one key and two variants)."""
    out: dict[str, set[str]] = {}
    for fp, entry in variants.items():
        for k in entry.get("keys", []):
            out.setdefault(k, set()).add(fp)
    return out
