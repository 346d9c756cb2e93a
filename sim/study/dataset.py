r"""The study's labelled N-dimensional dataset (docs/studies.md, "Dataset"): sweep axes x
seeds x quantities, written beside the CSV as ``DIR/dataset.npz`` (the numbers) and
``DIR/dataset.json`` (the labels), read back with :func:`load_dataset`.

Layout: for every quantity q, ``npz[q]`` is a float array of shape (n_1, ..., n_k, S): one
dimension per swept axis (a key, or a linked group; list mode: one axis ``point``), in the
order of ``dataset.json["dims"]``, the last one the replicate; NaN where the quantity is
undefined or the task has not run. ``dataset.json`` holds ``dims``, ``coords`` (per axis
the values of each of its keys, per replicate its seed), the quantities' labels and units
(:mod:`sim.study.quantities`), and the study's name, seed and common-random-numbers flag.
Plain numpy + JSON: no extra dependency; :meth:`StudyDataset.to_xarray` converts when
xarray is installed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.jsonio import write_json
from sim.study.quantities import quantity
from sim.study.report import study_axes
from sim.study.spec import StudySpec, point_parameters

SEED_DIM = "replicate"


@dataclass(frozen=True)
class StudyDataset:
    """dims : dimension names (axes' first keys, then "replicate"); coords : dim -> {key:
    values} (the replicate dim: {"replicate": [...], "seed": [...]}); data : quantity ->
    array of shape len(coords) per dim; attrs : study name, seed, units."""

    dims: tuple[str, ...]
    coords: dict[str, dict[str, list]]
    data: dict[str, np.ndarray]
    attrs: dict[str, Any]

    def mean(self, q: str) -> np.ndarray:
        """Mean of ``q`` over the replicates present (NaN where none)."""
        x = self.data[q]
        n = np.sum(np.isfinite(x), axis=-1)
        s = np.nansum(x, axis=-1)
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)

    def to_xarray(self):
        """An ``xarray.Dataset`` (needs xarray, not a dependency of mfrsim)."""
        import xarray as xr

        coords = {}
        for d in self.dims:
            for k, v in self.coords[d].items():
                coords[k] = (d, np.asarray(v))
        return xr.Dataset({q: (self.dims, a) for q, a in self.data.items()}, coords=coords)


def _layout(spec: StudySpec) -> tuple[list[str], dict[str, dict[str, list]], list[int]]:
    points = point_parameters(spec)
    if spec.sweep_mode == "list" and spec.parameters:
        axes = [list(spec.parameters)]
        dims = ["point"]
    else:
        axes = study_axes(spec)
        dims = [a[0] for a in axes]
    coords = {
        d: {k: list(dict.fromkeys(pt[k] for pt in points)) for k in a}
        for d, a in zip(dims, axes, strict=True)
    }
    if spec.sweep_mode == "list":
        coords = {
            d: {k: [pt[k] for pt in points] for k in a} for d, a in zip(dims, axes, strict=True)
        }
    shape = [len(next(iter(coords[d].values()))) for d in dims]
    return dims, coords, shape


def write_dataset(out_dir: Path, spec: StudySpec, tasks, records: dict) -> Path:
    """Write DIR/dataset.npz and DIR/dataset.json (module doc); returns the npz path."""
    dims, coords, shape = _layout(spec)
    S = spec.seeds_per_point
    n_points = int(np.prod(shape)) if shape else 1
    data = {q: np.full((n_points, S), np.nan) for q in spec.quantities}
    seeds: list[int | None] = [None] * S
    for t in tasks:
        if t.replicate >= S:
            continue
        if spec.common_random_numbers or t.point_index == 0:
            seeds[t.replicate] = t.seed
        rec = records.get(t.key)
        if rec is None:
            continue
        qs = rec["result"]["quantities"]
        for q in spec.quantities:
            v = qs.get(q)
            data[q][t.point_index, t.replicate] = np.nan if v is None else float(v)
    arrays = {q: a.reshape(*shape, S) for q, a in data.items()}
    coords[SEED_DIM] = {SEED_DIM: list(range(S))}
    if spec.common_random_numbers:
        coords[SEED_DIM]["seed"] = seeds
    meta = {
        "format": "mfrsim-study-dataset/1",
        "dims": [*dims, SEED_DIM],
        "coords": coords,
        "quantities": {
            q: {"label": quantity(q).label, "unit": quantity(q).unit} for q in spec.quantities
        },
        "study": spec.name,
        "study_seed": spec.seed,
        "common_random_numbers": spec.common_random_numbers,
    }
    path = out_dir / "dataset.npz"
    np.savez_compressed(path, **arrays)
    write_json(out_dir / "dataset.json", meta)
    return path


def load_dataset(path: str | Path) -> StudyDataset:
    """Read a study's dataset: ``path`` is the study folder or its dataset.npz / .json."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    meta = json.loads((folder / "dataset.json").read_text())
    with np.load(folder / "dataset.npz") as z:
        data = {q: z[q] for q in meta["quantities"]}
    return StudyDataset(
        dims=tuple(meta["dims"]),
        coords=meta["coords"],
        data=data,
        attrs={k: v for k, v in meta.items() if k not in ("dims", "coords")},
    )
