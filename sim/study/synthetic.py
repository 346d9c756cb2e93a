r"""The synthetic point: a world whose effects are known, to check a study's statistics
(common random numbers, paired intervals, sequential replication) against the truth.

Base file: a TOML with one table ``[synthetic]`` (``scenarios/studies/base/synthetic.toml``)::

    x = 0.0          # the parameter with an effect
    effect = 1.0     # y shifts by effect * x
    w_offset = 0.0   # shifts w only: for y it is a null parameter
    scene_sd = 1.0   # s.d. of the replicate's common "scene" draw
    noise_sd = 0.2   # s.d. of the point's own noise

Replicate seed s gives ``z = N(0, 1)`` from its "scene" stream (the same at every point
under common random numbers) and ``e_y, e_w`` from a stream keyed by s and the point's
parameters (different at every point, as the engine's physics stream is once a parameter
changes what it draws):

    y = effect * x + scene_sd * z + noise_sd * e_y,    w = w_offset + scene_sd * z + noise_sd * e_w

so the paired effect of x from a to b on y is exactly effect (b - a), with paired s.d.
noise_sd sqrt(2) under common random numbers (sqrt(2 (scene_sd^2 + noise_sd^2)) without),
and w_offset has no effect on y.
"""

from __future__ import annotations

import json
import math
import zlib

import numpy as np

from sim.analysis.seeds import streams

SYNTHETIC_KEYS = {"x": 0.0, "effect": 1.0, "w_offset": 0.0, "scene_sd": 1.0, "noise_sd": 0.2}
SYNTHETIC_QUANTITIES = ("y", "w")


def resolve_synthetic(scenario: dict) -> dict:
    """The [synthetic] table with its defaults; unknown keys and bad values raise ValueError."""
    extra = set(scenario) - {"synthetic"}
    if extra:
        raise ValueError(f"unknown table {sorted(extra)[0]!r}; the point reads [synthetic]")
    table = scenario.get("synthetic", {})
    if not isinstance(table, dict):
        raise ValueError("[synthetic] must be a table")
    bad = sorted(set(table) - set(SYNTHETIC_KEYS))
    if bad:
        raise ValueError(f"unknown key synthetic.{bad[0]}; known: {sorted(SYNTHETIC_KEYS)}")
    out = {**SYNTHETIC_KEYS, **table}
    for k, v in out.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"synthetic.{k} must be a finite number, got {v!r}")
        if k.endswith("_sd") and v < 0:
            raise ValueError(f"synthetic.{k} must be >= 0, got {v!r}")
    return {"synthetic": {k: float(v) for k, v in out.items()}}


def synthetic_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """y and w of the module doc for replicate seed ``seed``."""
    s = scenario["synthetic"]
    z = float(streams(seed, ("scene",))["scene"].standard_normal())
    tag = zlib.crc32(json.dumps(s, sort_keys=True).encode())
    e_y, e_w = np.random.default_rng([int(seed) % 2**63, tag]).standard_normal(2)
    y = s["effect"] * s["x"] + s["scene_sd"] * z + s["noise_sd"] * float(e_y)
    w = s["w_offset"] + s["scene_sd"] * z + s["noise_sd"] * float(e_w)
    return {"quantities": {"y": y, "w": w}, "details": {"scene_draw": z}}
