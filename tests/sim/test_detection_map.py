"""The per-range-bin detection map of a full-CPI run (sim.replay.cpi_map), read from the
MCAP alone: the cells read back are the engine's own process_cpi outcomes (bins,
statistics, thresholds), the epoch map is the per-(epoch, bin) maximum over the dwells
(checked against a plain loop), the figure passes the plot checker, ``mfrsim replay``
writes it, and a cheap-fidelity log (no /physical/cpi) gets none."""

from __future__ import annotations

import numpy as np
import pytest

from sim import load_scenario, scenario_to_toml
from sim.cli.main import main
from sim.engine.engine import Engine
from sim.log.reader import load_log
from sim.log.recorder import Recorder
from sim.log.run_topics import EpochLogger, TopicSelection, run_registry
from sim.plotting import DPI
from sim.replay.cpi_map import _busiest_dwell, _epoch_map, cpi_cells, plot_detection_map
from tests.sim.test_plots import problems, saved_figures

SMALL = "scenarios/test-small.toml"
MICRO = [
    "radar.array.n_elements=4",
    "radar.modes.fine_scan.n_pulses=8",
    "radar.modes.fine_track.n_pulses=8",
    "radar.processing.training_cells=64",
]


def _log(path, fidelity: str, n_epochs: int = 4):
    """A run log of ``n_epochs`` warm-up epochs (every action in turn) and the epochs."""
    scn = load_scenario(SMALL, overrides=[*MICRO, f'run.fidelity="{fidelity}"'])
    rec = TopicSelection(
        Recorder(path, registry=run_registry(), scenario_toml=scenario_to_toml(scn), seed=0)
    )
    eng = Engine(scn)
    eng.observers = (EpochLogger(rec, eng.action_labels),)
    rec.open()
    records = [eng.step(k % eng.n_actions, "warmup") for k in range(n_epochs)]
    rec.close("complete")
    return records


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("full") / "run.mcap"
    return path, _log(path, "full_cpi")


def test_cells_are_the_engines_process_cpi_outcomes(full_log):
    path, records = full_log
    cells = cpi_cells(load_log(path))
    want_bins, want_stat, want_thr, want_det = [], [], [], []
    for r in records:
        for d in r.result.dwells:
            for _tid, first, o in d.cpi:
                want_bins += [first + int(b) for b in o.bins]
                want_stat += list(o.statistics)
                want_thr += list(o.thresholds)
                want_det.append(bool(o.detected))
    assert len(want_bins) > 0 and cells.bin.tolist() == want_bins
    np.testing.assert_allclose(cells.statistic, want_stat, rtol=1e-15)
    np.testing.assert_allclose(cells.threshold, want_thr, rtol=1e-15)
    assert cells.detected.tolist() == want_det
    assert cells.detector == "lr-anmf"
    assert set(cells.epoch.tolist()) <= {r.k for r in records}


def test_epoch_map_is_the_max_over_dwells_per_epoch_and_bin(full_log):
    cells = cpi_cells(load_log(full_log[0]))
    ref: dict[tuple[int, int], float] = {}
    for e, b, x in zip(cells.epoch, cells.bin, cells.ratio_db, strict=True):
        ref[(int(e), int(b))] = max(ref.get((int(e), int(b)), -np.inf), float(x))
    ep, b, r = _epoch_map(cells)
    assert dict(zip(zip(ep.tolist(), b.tolist(), strict=True), r.tolist(), strict=True)) == ref
    idx = _busiest_dwell(cells)
    key = list(zip(cells.epoch.tolist(), cells.dwell.tolist(), strict=True))
    counts = {k: key.count(k) for k in set(key)}
    assert len(idx) == max(counts.values())
    assert len({key[i] for i in idx}) == 1


def test_the_figure_passes_the_plot_checker(full_log, tmp_path):
    with saved_figures() as figs:
        path = plot_detection_map(load_log(full_log[0]), tmp_path, footer="complete run log")
    assert path.name == "detection_map.png" and path.stat().st_size > 20_000
    ((fig, _, dpi),) = figs
    assert problems(fig, dpi) == [] and dpi >= DPI
    assert fig.axes[0].get_ylabel() == "range (km)"


def test_replay_writes_the_map(full_log, tmp_path, capsys):
    out = tmp_path / "replay"
    args = ["replay", str(full_log[0]), "--out", str(out), "--adversary-trials", "0"]
    assert main([*args, "--no-progress"]) == 0
    capsys.readouterr()
    assert (out / "detection_map.png").stat().st_size > 20_000


def test_a_cheap_run_has_no_map(tmp_path):
    path = tmp_path / "run.mcap"
    _log(path, "fast", n_epochs=2)
    log = load_log(path)
    assert "/physical/cpi" not in log.topics
    assert cpi_cells(log) is None and plot_detection_map(log, tmp_path) is None


def test_foxglove_cpi_image_is_official_and_carries_the_engines_statistics(full_log):
    """The full-CPI companion image (/foxglove/cpi, foxglove.RawImage 32FC1): valid against
    Foxglove's official schema, one row per (dwell, target window) holding the engine's
    statistic / (2 threshold), clipped to [0, 1]."""
    import base64
    import json

    import jsonschema

    from sim.log.foxglove import official_schema_bytes
    from sim.log.foxglove_topics import CompanionLogger

    _, records = full_log
    res = next(r.result for r in records if any(d.cpi for d in r.result.dwells))
    scn = load_scenario(SMALL, overrides=[*MICRO, 'run.fidelity="full_cpi"'])
    msg = CompanionLogger(None, scn, ())._cpi_image(res)
    jsonschema.validate(msg, json.loads(official_schema_bytes("RawImage")))
    img = np.frombuffer(base64.b64decode(msg["data"]), "<f4").reshape(msg["height"], -1)
    outcomes = [o for d in res.dwells for _, _, o in d.cpi]
    assert img.shape == (len(outcomes), max(len(o.bins) for o in outcomes))
    for row, o in zip(img, outcomes, strict=True):
        want = np.clip(np.asarray(o.statistics) / (2 * np.asarray(o.thresholds)), 0, 1)
        np.testing.assert_allclose(row[: len(want)], want, rtol=1e-6)
        assert np.all(row[len(want) :] == 0)
