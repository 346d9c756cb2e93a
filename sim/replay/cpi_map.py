r"""The per-range-bin detection map of a full-CPI run, from its ``/physical/cpi`` (version 2)
messages alone (issue 18.4): ``detection_map.png``, written by ``mfrsim replay``.

Each message is one epoch; each of its cells is one illuminated target of one dwell, with
the range bins :func:`physical.process_cpi` tested (the target's bin and the margin bins
either side), the detector's statistic in each and its threshold (docs/runlog.md). Two
panels:

* range x epoch: every tested bin coloured by its statistic over its threshold (dB; > 0
  is a threshold crossing, outlined), the largest over the epoch's dwells where several
  test the same bin;
* one dwell — the one that tested the most bins (ties: the highest statistic over
  threshold) — its statistic per range bin (dB) against the threshold, one colour per
  illuminated target.

The cheap fidelity logs no ``/physical/cpi``; then no figure is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.colors import Normalize

from sim.log.reader import RunLog
from sim.plotting import DPI, MIN_FONT_PT, subplots

#: the /physical/cpi layout this module reads
CPI_VERSION = 2


@dataclass(frozen=True)
class CPICells:
    """Flat columns over every tested bin of every logged cell (n bins in all).

    epoch, dwell, target, bin (n,) int; statistic, threshold (n,) float; cell (n,) int
    (running index of the cell: one target of one dwell); detector : the detector name
    (the first cell's); sinr_db (cells,) and detected (cells,) per cell.
    """

    epoch: np.ndarray
    dwell: np.ndarray
    target: np.ndarray
    bin: np.ndarray
    statistic: np.ndarray
    threshold: np.ndarray
    cell: np.ndarray
    detector: str
    sinr_db: np.ndarray
    detected: np.ndarray

    @property
    def ratio_db(self) -> np.ndarray:
        """10 log10(statistic / threshold) per bin (statistics floored at 1e-12 x the
        threshold)."""
        t = np.maximum(self.threshold, 1e-300)
        return 10.0 * np.log10(np.maximum(self.statistic / t, 1e-12))


def cpi_cells(log: RunLog) -> CPICells | None:
    """The log's ``/physical/cpi`` v2 cells as columns, or None (no such messages)."""
    info = log.topics.get("/physical/cpi")
    if info is None or info.schema_version != CPI_VERSION:
        return None
    cols: dict[str, list] = {k: [] for k in ("epoch", "dwell", "target", "bin", "s", "t", "c")}
    sinr, det, names = [], [], []
    for msg in log.records("/physical/cpi"):
        for c in msg["cells"]:
            b = c["range_bins"]
            n = len(b)
            if not (n == len(c["statistics"]) == len(c["thresholds"])):
                continue  # a malformed cell: its bins cannot be paired with statistics
            k = len(sinr)
            cols["epoch"] += [msg["epoch"]] * n
            cols["dwell"] += [c["dwell"]] * n
            cols["target"] += [c["target"]] * n
            cols["bin"] += b
            cols["s"] += c["statistics"]
            cols["t"] += c["thresholds"]
            cols["c"] += [k] * n
            sinr.append(c["sinr_db"])
            det.append(bool(c["detected"]))
            names.append(c["detector"])
    if not sinr:
        return None
    i = lambda k: np.asarray(cols[k], dtype=np.int64)  # noqa: E731
    return CPICells(
        epoch=i("epoch"),
        dwell=i("dwell"),
        target=i("target"),
        bin=i("bin"),
        statistic=np.asarray(cols["s"], dtype=float),
        threshold=np.asarray(cols["t"], dtype=float),
        cell=i("c"),
        detector=names[0],
        sinr_db=np.asarray(sinr, dtype=float),
        detected=np.asarray(det, dtype=bool),
    )


def _bin_size_m(log: RunLog) -> float | None:
    """c / (2B) of the logged scenario's waveform (None without the scenario)."""
    try:
        scn = log.scenario()
    except Exception:  # noqa: BLE001 - a damaged scenario record: plot in bins instead
        return None
    if scn is None:
        return None
    from sim.engine.engine import radar_from_scenario

    return radar_from_scenario(scn)[0].scene.waveform.range_resolution_m


def _epoch_map(cells: CPICells) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(epoch, bin, max ratio dB) over the dwells of each epoch that tested the bin."""
    key = cells.epoch * (int(cells.bin.max()) + 1) + cells.bin
    order = np.lexsort((-cells.ratio_db, key))
    first = np.r_[True, np.diff(key[order]) != 0]
    pick = order[first]
    return cells.epoch[pick], cells.bin[pick], cells.ratio_db[pick]


def _busiest_dwell(cells: CPICells) -> np.ndarray:
    """Indices (into the bins) of the dwell that tested the most bins (ties: the highest
    statistic over threshold, then the earliest)."""
    key = cells.epoch * (int(cells.dwell.max()) + 1) + cells.dwell
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    peak = np.full(uniq.size, -np.inf)
    np.maximum.at(peak, inv, cells.ratio_db)
    best = np.lexsort((-peak, -counts))[0]  # most bins first, then the highest peak
    return np.flatnonzero(inv == best)


def _offsets(cells: CPICells, idx: np.ndarray) -> np.ndarray:
    """Each bin of ``idx`` relative to the middle bin of its cell (the target's bin: the
    margin bins flank it)."""
    out = np.empty(idx.size, dtype=np.int64)
    for c in np.unique(cells.cell[idx]):
        m = cells.cell[idx] == c
        b = cells.bin[idx][m]
        out[m] = b - b[b.size // 2]
    return out


def plot_detection_map(log: RunLog, out_dir: str | Path, *, footer: str | None = None):
    """Write ``detection_map.png`` into ``out_dir`` (module doc); None when the log has no
    ``/physical/cpi`` v2 cells. ``footer``: the replay's span line."""
    cells = cpi_cells(log)
    if cells is None:
        return None
    bin_m = _bin_size_m(log)
    to_y = (lambda b: b * bin_m / 1e3) if bin_m else (lambda b: b.astype(float))  # noqa: E731
    y_label = "range (km)" if bin_m else "range bin (index, c/(2B) each)"
    fig, (ax, ax_d) = subplots(
        1, 2, figsize=(12, 5.6), layout="constrained", gridspec_kw={"width_ratios": [1.5, 1]}
    )
    ep, b, r = _epoch_map(cells)
    lim = min(max(float(np.max(np.abs(r))), 1.0), 30.0)  # symmetric: red above, blue below
    norm = Normalize(vmin=-lim, vmax=lim)
    hit = r > 0
    sc = ax.scatter(ep, to_y(b), c=r, s=9, marker="s", cmap="RdBu_r", norm=norm, lw=0)
    ax.scatter(
        ep[hit],
        to_y(b[hit]),
        s=30,
        marker="s",
        facecolors="none",
        edgecolors="k",
        lw=0.6,
        label=f"crossing ({int(hit.sum())} bins)",
    )
    cb = fig.colorbar(sc, ax=ax, fraction=0.05, pad=0.02)
    cb.set_label("statistic / threshold (dB)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    ax.set_xlabel("decision epoch k (epochs)")
    ax.set_ylabel(y_label)
    ax.set_title(
        f"{cells.detector}: every tested range bin of every dwell "
        f"({cells.sinr_db.size} target cells, {ep.size} epoch-bins; |max| {lim:.1f} dB)",
        fontsize=8,
    )
    if hit.any():
        ax.legend(loc="upper right", fontsize=7)
    idx = _busiest_dwell(cells)
    e0, d0 = int(cells.epoch[idx[0]]), int(cells.dwell[idx[0]])
    stat_db = 10.0 * np.log10(np.maximum(cells.statistic[idx], 1e-30))
    thr_db = 10.0 * np.log10(np.maximum(cells.threshold[idx], 1e-30))
    rel = _offsets(cells, idx)
    for k, c in enumerate(np.unique(cells.cell[idx])):
        m = cells.cell[idx] == c
        off = rel[m]
        centre = int(cells.bin[idx][m][off == 0][0])
        tid = int(cells.target[idx][m][0])
        state = "detected" if cells.detected[c] else "missed"
        where = f"{to_y(np.array([centre]))[0]:.2f} km" if bin_m else f"bin {centre}"
        ax_d.plot(
            off,
            stat_db[m],
            "o-",
            color=f"C{k % 10}",
            ms=4,
            lw=0.9,
            label=f"target {tid} at {where}: {state}, SINR {cells.sinr_db[c]:.1f} dB",
        )
        ax_d.plot(
            off,
            thr_db[m],
            "_",
            color="k",
            ms=14,
            mew=1.5,
            label="threshold (per bin)" if k == 0 else None,
        )
    size = f"{bin_m:.0f} m" if bin_m else "c/(2B)"
    ax_d.set_xlabel(f"range bin from the target's bin (bins of {size})")
    offs = [int(b) for b in np.unique(np.r_[0, rel])]
    ax_d.set_xticks(offs)
    ax_d.set_xlim(min(offs) - 0.5, max(offs) + 0.5)
    ax_d.set_ylabel(f"{cells.detector} statistic (dB)")
    ax_d.set_title(f"epoch {e0}, dwell {d0}: the dwell with the most tested bins", fontsize=8)
    ax_d.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=7, ncol=2, frameon=False)
    if footer:
        fig.text(0.005, 0.005, footer, fontsize=MIN_FONT_PT, ha="left", va="bottom")
    path = Path(out_dir) / "detection_map.png"
    fig.savefig(path, dpi=DPI)
    return path
