"""Every figure the commands write follows the house conventions (sim.plotting): axis labels
with units (or categorical tick labels), a labelled colour bar where colour encodes a value,
no text below MIN_FONT_PT at the saved resolution, no panel whose points all sit at one x,
and study bands clipped to the quantity's range. The figures are caught at ``savefig`` from
one micro run, its replay, and a synthetic study summary."""

from __future__ import annotations

import contextlib
import math
import re

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from sim import load_scenario, scenario_to_toml
from sim.analysis.run import run_scenario
from sim.cli.main import main
from sim.plotting import DPI, MIN_FONT_PT, bin_labels
from sim.replay.plots import plot_replay
from sim.replay.replay import replay_file
from sim.study.quantities import quantity
from sim.study.report import plot_summary, sweep_axes

UNIT = re.compile(r"\(.+\)|\[.+\]")
QUALITATIVE = {"tab10", "tab20", "Set1", "Set2", "Set3", "Pastel1", "Paired", "Dark2"}


@contextlib.contextmanager
def saved_figures():
    """Collects (figure, path, dpi) of every ``Figure.savefig`` inside the block."""
    out: list[tuple[Figure, str, float]] = []
    original = Figure.savefig

    def spy(self, fname, *args, **kwargs):
        out.append((self, str(fname), kwargs.get("dpi", self.dpi)))
        return original(self, fname, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", spy)
        yield out


@pytest.fixture()
def saved():
    """(figure, path, dpi) of every savefig while the test runs."""
    with saved_figures() as out:
        yield out


def _categorical(axis) -> bool:
    labels = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
    return bool(labels) and not all(
        re.fullmatch(r"[-\u2212+0-9.e$^{}\\mathrt ]+", s) for s in labels
    )


def problems(fig: Figure, dpi: float) -> list[str]:
    """The conventions this figure breaks (empty: none)."""
    bad = []
    colorbar_axes = {
        im.colorbar.ax
        for ax in fig.axes
        for im in [*ax.images, *ax.collections]
        if getattr(im, "colorbar", None) is not None
    }
    barred = {  # a shared colour bar serves every image of the same colour map and limits
        (m.get_cmap().name, *m.get_clim())
        for ax in fig.axes
        for m in [*ax.images, *ax.collections]
        if getattr(m, "colorbar", None) is not None
    }
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison or ax in colorbar_axes:
            continue
        name = ax.get_title() or "?"
        for which, axis, label in (
            ("x", ax.xaxis, ax.get_xlabel()),
            ("y", ax.yaxis, ax.get_ylabel()),
        ):
            shared_y = which == "y" and not label and ax.get_subplotspec() is not None
            if shared_y and ax.get_subplotspec().colspan.start > 0:
                continue  # a shared y axis is labelled on the first column
            shared_x = which == "x" and not label and ax.get_subplotspec() is not None
            if shared_x and not ax.get_subplotspec().is_last_row():
                continue  # a shared x axis is labelled on the last row
            if not label:
                bad.append(f"{name}: no {which} label")
            elif not UNIT.search(label) and not _categorical(axis):
                bad.append(f"{name}: {which} label {label!r} has no unit")
        for m in [*ax.images, *ax.collections]:
            if isinstance(m, AxesImage) or (
                m.get_array() is not None and m.get_cmap().name not in QUALITATIVE
            ):
                if isinstance(m, PolyCollection):  # fill_between bands carry no colour data
                    continue
                cb = getattr(m, "colorbar", None)
                if cb is None and (m.get_cmap().name, *m.get_clim()) in barred:
                    continue
                if cb is None:
                    bad.append(f"{name}: colour encodes a value without a colour bar")
                elif not (cb.ax.get_ylabel() or cb.ax.get_xlabel()):
                    bad.append(f"{name}: colour bar without a label")
        xs = set()
        for ln in ax.get_lines():
            if ln.get_transform() != ax.transData:
                continue  # axhline/axvline reference lines
            x = np.asarray(ln.get_xdata(), dtype=float)
            y = np.asarray(ln.get_ydata(), dtype=float)
            xs.update(x[np.isfinite(x) & np.isfinite(y)].tolist())
        if len(xs) == 1:
            bad.append(f"{name}: every point at one x")
    for t in fig.findobj(lambda a: hasattr(a, "get_fontsize") and hasattr(a, "get_text")):
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() * dpi / DPI < MIN_FONT_PT:
            bad.append(f"text {t.get_text()[:30]!r} at {t.get_fontsize():.1f} pt")
    return bad


@pytest.fixture(scope="module")
def run_and_replay(tmp_path_factory):
    """The run's and the replay's PNGs of one micro run, with their figures."""
    out = tmp_path_factory.mktemp("run")
    overrides = ["run.exploration_epochs=80", "run.closed_loop_epochs=60"]
    scn = load_scenario("scenarios/test-small.toml", overrides=overrides, seed=0)
    with saved_figures() as figs:
        run_scenario(scn, out, plots=True, min_pair_visits=2, n_draws=20,
                     scenario_toml=scenario_to_toml(scn))  # fmt: skip
        res = replay_file(out / "run.mcap", sample_sizes=(20, 60, 200), n_trials=5)
        plot_replay(res, out / "replay")
    return figs


def test_bin_labels_name_the_db_edges_of_the_clipped_grid():
    grid = {"lo_db": 0.0, "hi_db": 35.0, "n_bins": 5}
    assert bin_labels(grid, [0, 1, 4]) == ["<7", "7\u201314", "\u226528"]
    # with the MDP's bin -> state map a state names the bins merged into it: bins 0-2 ->
    # the state of bin 2, bins 3-4 -> that of bin 3 (adjacent rule); a feature state's
    # second state of bin 3 shares its interval
    assert bin_labels(grid, [2, 3, 3], [0, 0, 0, 1, 1]) == ["<21", "\u226521", "\u226521"]
    assert bin_labels(grid, [1, 3], [0, 0, 0, 1, 1]) == ["<21", "\u226521"]
    assert bin_labels(grid, [1, 2, 3], [0, 0, 1, 2, 2]) == ["<14", "14\u201321", "\u226521"]
    assert bin_labels(grid, [2], [0, 0, 0, 0, 0]) == ["all"]


def test_run_and_replay_figures_follow_the_conventions(run_and_replay):
    names = {p.rsplit("/", 1)[-1] for _, p, _ in run_and_replay}
    assert {"sinr.png", "transitions.png", "plans.png", "occupation.png"} <= names
    assert {"stap_sinr_loss.png", "stap_spectrum.png"} <= names  # sim.analysis.stap_plots
    assert {"scene.png", "plan.png", "adversary_error.png"} <= names
    for fig, path, dpi in run_and_replay:
        assert problems(fig, dpi) == [], path
        assert dpi >= DPI


def test_the_checker_catches_each_defect():
    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.imshow(np.eye(3))
    ax.plot([2.0, 2.0], [0.0, 1.0])
    ax.set_xlabel("bin")
    ax.text(0, 0, "tiny", fontsize=4)
    found = problems(fig, DPI)
    assert any("no y label" in p for p in found)
    assert any("has no unit" in p for p in found)
    assert any("without a colour bar" in p for p in found)
    assert any("every point at one x" in p for p in found)
    assert any("tiny" in p for p in found)


def _summary() -> dict:
    """A grid study: training cells doubling (geometric), a linked group of two clutter
    keys, one key with a single value; bands wider than the quantities' ranges."""
    cells, clutter_a, clutter_b = [64, 128, 256, 512], [-30.0, -20.0], [-15.0, -5.0]
    quantities = ["adversary_tv_P", "fit_p_value", "logdet_exact", "masked_cost"]
    points = []
    for i, k in enumerate(cells):
        for j, (a, b) in enumerate(zip(clutter_a, clutter_b, strict=True)):
            qs = {
                "adversary_tv_P": {"mean": 0.05 + 0.1 * j, "ci95": [-0.2, 1.4]},
                "fit_p_value": {"mean": 10.0 ** (-3 - 4 * i), "ci95": [-0.5, 1.3]},
                "logdet_exact": {"mean": 10.0 + i + j, "ci95": [9.0 + i, 11.0 + i + j]},
                "masked_cost": {"mean": None, "ci95": None} if i else {"mean": 0.1, "ci95": None},
            }
            points.append({"index": len(points), "fit": None, "quantities": qs, "params": {
                "radar.processing.training_cells": k, "environment.clutter_regions.0.gamma_db": a,
                "environment.clutter_regions.1.gamma_db": b, "control.n_states": 5}})  # fmt: skip
    return {
        "study": "synthetic",
        "sweep_mode": "grid",
        "seeds_per_point": 3,
        "parameters": {
            "radar.processing.training_cells": cells,
            "environment.clutter_regions.0.gamma_db": clutter_a,
            "environment.clutter_regions.1.gamma_db": clutter_b,
            "control.n_states": [5],
        },
        "linked": [
            ["environment.clutter_regions.0.gamma_db", "environment.clutter_regions.1.gamma_db"]
        ],  # fmt: skip
        "quantities": quantities,
        "points": points,
    }


def test_study_figures_one_per_axis_clipped_bands_log_scales(saved, tmp_path):
    s = _summary()
    assert sweep_axes(s) == [
        ["radar.processing.training_cells"],
        ["environment.clutter_regions.0.gamma_db", "environment.clutter_regions.1.gamma_db"],
        ["control.n_states"],
    ]
    files = plot_summary(s, tmp_path)
    # the single-valued n_states is no sweep; the linked pair is one figure, not two
    assert [p.name for p in files] == [
        "vs_radar_processing_training_cells.png",
        "vs_environment_clutter_regions_0_gamma_db.png",
    ]
    assert all(p.stat().st_size > 10_000 for p in files)
    for fig, path, dpi in saved:
        assert problems(fig, dpi) == [], path
        for ax in fig.axes:
            q = ax.get_title()
            if not ax.axison or q not in s["quantities"]:
                continue
            info = quantity(q)
            for band in (c for c in ax.collections if isinstance(c, PolyCollection)):
                y = np.array([v for p in band.get_paths() for v in p.vertices[:, 1]])
                y = y[np.isfinite(y)]
                if not y.size:
                    continue
                assert info.lo <= y.min() and y.max() <= info.hi, (path, q)
            assert ax.get_yscale() == ("log" if q == "fit_p_value" else "linear")
    cells_fig = saved[0][0]
    assert all(ax.get_xscale() == "log" for ax in cells_fig.axes if ax.axison and ax.get_visible())
    linked_fig = saved[1][0]
    ticks = [t.get_text() for t in linked_fig.axes[0].get_xticklabels()]
    assert ticks == ["-30/-15", "-20/-5"]
    assert all(
        ax.get_xscale() == "linear" for ax in linked_fig.axes if ax.axison and ax.get_visible()
    )
    # masked_cost is defined at one point only: a note, no curve at one x
    note = [ax for ax in cells_fig.axes if ax.get_title() == "masked_cost"][0]
    assert not note.axison and "defined at 2 of 8 points" in note.texts[0].get_text()
    assert math.isclose(quantity("fit_p_value").hi, 1.0)


def test_mask_front_figure_follows_the_conventions(saved, tmp_path, capsys):
    assert main(["mask", "scenarios/paper.toml", "--budget", "0.2", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    assert [p.rsplit("/", 1)[-1] for _, p, _ in saved] == ["front.png"]
    for fig, path, dpi in saved:
        assert problems(fig, dpi) == [], path
