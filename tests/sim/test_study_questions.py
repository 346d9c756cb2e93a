"""A study's questions (sim.study.questions), their figures (sim.study.figures) and the
re-plot of a finished study without recomputing (``mfrsim study --replot``).

The figure builder is checked on a hand-made summary whose effects, checks and bands are
known: which panels it draws, their scales, that bands stay inside the measure's range,
and what it writes about each effect. The re-plot is checked on the synthetic point's
--quick study (milliseconds per task) with the point function disabled."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from scipy import stats

from sim.cli.main import main
from sim.errors import StudyFileError
from sim.study import replot_study, run_study
from sim.study.effects import Effect
from sim.study.figures import (
    _legend_entries,
    _short_names,
    effect_text,
    plot_question,
    plot_summary,
    sweep_axes,
)
from sim.study.quantities import quantity
from sim.study.report import _geometric_stats
from sim.study.spec import load_study, quick_spec, sweep_groups
from tests.sim.test_plots import problems, saved_figures

ROOT = Path(__file__).resolve().parents[2]
SYNTH_BASE = ROOT / "scenarios" / "studies" / "base" / "synthetic.toml"
PAPER = ROOT / "scenarios" / "paper.toml"

SYNTH = f"""
[study]
scenario = "{SYNTH_BASE.as_posix()}"
point = "synthetic"
seed = 3
seeds_per_point = 2
quantities = ["y", "w"]
common_random_numbers = true
[sweep.parameters]
"synthetic.x" = [0.0, 1.0]
"synthetic.w_offset" = [1.0, 2.0, 4.0]
[overrides]
"synthetic.effect" = 0.5
"""

Q = """
[[questions]]
title = "Does x move y?"
axis = "synthetic.x"
measures = ["y"]
"""


def _write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_questions_parse_with_defaults_and_linked_axes(tmp_path):
    spec = load_study(_write(tmp_path, SYNTH + Q + Q.replace('"y"', '["y", "w"]')))
    a, b = spec.questions
    assert (a.name, a.axis, a.panels, a.x_scale) == ("q1", ("synthetic.x",), (("y",),), "auto")
    assert b.name == "q2" and b.panels == (("y", "w"),)
    # a study with one axis needs no axis key; any key of a linked group names the group
    linked = f"""
[study]
scenario = "{PAPER.as_posix()}"
point = "paper-model"
quantities = ["logdet_exact", "adversary_tv_policy", "adversary_tv_P"]
[[sweep.linked]]
"control.paper.chi" = [5.0, 10.0]
"control.paper.sinr_point" = ["centre", "left"]
[[questions]]
title = "t"
name = "errors"
measures = [["adversary_tv_policy", "adversary_tv_P"], "logdet_exact"]
"""
    (q,) = load_study(_write(tmp_path, linked, "l.toml")).questions
    assert q.axis == ("control.paper.chi", "control.paper.sinr_point")
    assert q.panels == (("adversary_tv_policy", "adversary_tv_P"), ("logdet_exact",))
    # no [[questions]]: the summary lists the default, one per axis with every quantity
    s = run_study(load_study(_write(tmp_path, SYNTH, "d.toml")), tmp_path / "o", workers=0)
    assert [q["name"] for q in s.summary["questions"]] == [
        "vs_synthetic_x",
        "vs_synthetic_w_offset",
    ]
    assert all(not q["stated"] and q["panels"] == [["y"], ["w"]] for q in s.summary["questions"])


BAD = [
    ("questions = 3\n", "questions: must be an array of tables"),
    (Q.replace("title", "titel"), r"questions\[0\].titel: unknown key"),
    (Q.replace('title = "Does x move y?"', 'title = ""'), r"questions\[0\].title: must be a non"),
    (Q.replace('axis = "synthetic.x"\n', ""), r"questions\[0\].axis: missing: the study sweeps 2"),
    (Q.replace("synthetic.x", "synthetic.z"), r"questions\[0\].axis: 'synthetic.z' is not a swept"),
    (Q.replace('["y"]', '["bogus"]'), r"questions\[0\].measures: 'bogus' is not in study.quan"),
    (Q.replace('["y"]', "[]"), r"questions\[0\].measures: must be a non-empty list"),
    (Q.replace('["y"]', '["y", ["y", "w"]]'), r"questions\[0\].measures: 'y' appears twice"),
    (Q.replace('["y"]', "[3]"), r"questions\[0\].measures: an entry must be a name or a list"),
    (Q + 'x_scale = "cube"\n', r"questions\[0\].x_scale: 'cube' is not one of"),
    (Q + 'x_scale = "log"\n', r"questions\[0\].x_scale: 'log' needs positive numbers; synth"),
    (Q + 'name = "a b"\n', r"questions\[0\].name: must be a file stem .* got 'a b'"),
    (Q + 'name = "fit_parameters"\n', r"questions\[0\].name: must be a file stem"),
    ((Q + 'name = "a"\n') * 2, r"questions\[1\].name: 'a' names an earlier question"),
]


def test_a_stated_axis_must_take_two_values_except_in_the_quick_variant(tmp_path):
    one = SYNTH.replace('"synthetic.x" = [0.0, 1.0]', '"synthetic.x" = [1.0]')
    with pytest.raises(StudyFileError, match=r"study study.toml: questions\[0\].axis: "
                       r"'synthetic.x' takes one value \[1.0\] in the sweep"):  # fmt: skip
        load_study(_write(tmp_path, one + Q))
    # a [quick] table may leave the axis one value: that variant gets no figure for it
    quick = '[quick.parameters]\n"synthetic.x" = [1.0]\n'
    spec = quick_spec(load_study(_write(tmp_path, SYNTH + Q + 'name = "x_on_y"\n' + quick)))
    res = run_study(spec, tmp_path / "o", workers=0)
    assert res.summary["questions"][0]["axis"] == ["synthetic.x"]
    assert not (tmp_path / "o" / "plots" / "x_on_y.png").exists()


def test_an_empty_sweep_in_either_mode_is_one_point_without_an_axis(tmp_path):
    empty = SYNTH[: SYNTH.index("[sweep.parameters]")] + "[sweep]\nmode = 'list'\n"
    empty += "[sweep.parameters]\n"
    for mode in ("list", "grid"):
        spec = load_study(_write(tmp_path, empty.replace("'list'", f"'{mode}'")))
        assert sweep_groups(spec.sweep_mode, spec.linked, spec.parameters) == []
        res = run_study(spec, tmp_path / mode, workers=0)  # crashed (IndexError) in list mode
        assert res.summary["n_done"] == 2 and res.summary["questions"] == []
        assert sweep_axes(res.summary) == []
    with pytest.raises(StudyFileError, match=r"questions\[0\].axis: 'synthetic.x' is not a"):
        load_study(_write(tmp_path, empty + Q))


def test_sweep_axes_of_a_summary_are_the_specs_groups(tmp_path):
    linked = (
        '[[sweep.linked]]\n"synthetic.effect" = [0.1, 0.2]\n"synthetic.noise_sd" = [0.1, 0.3]\n'
    )
    spec = load_study(
        _write(tmp_path, SYNTH.replace('[overrides]\n"synthetic.effect" = 0.5\n', "") + linked)
    )
    summary = run_study(spec, tmp_path / "o", workers=0, plots=False).summary
    assert sweep_axes(summary) == [
        ["synthetic.x"],
        ["synthetic.w_offset"],
        ["synthetic.effect", "synthetic.noise_sd"],
    ]


@pytest.mark.parametrize(("extra", "match"), BAD)
def test_bad_questions_name_the_table_key_and_value(tmp_path, extra, match):
    text = extra + SYNTH if extra.startswith("questions =") else SYNTH + extra  # top level
    with pytest.raises(StudyFileError, match=match) as info:
        load_study(_write(tmp_path, text))
    assert str(info.value).startswith("study study.toml: questions")


def test_a_panel_may_not_mix_units(tmp_path):
    text = f"""
[study]
scenario = "{PAPER.as_posix()}"
point = "paper-model"
quantities = ["logdet_exact", "adversary_tv_policy"]
[sweep.parameters]
"control.paper.chi" = [5.0, 10.0]
[[questions]]
title = "t"
measures = [["logdet_exact", "adversary_tv_policy"]]
"""
    with pytest.raises(StudyFileError, match=r"questions\[0\].measures: the panel .* mixes units"):
        load_study(_write(tmp_path, text))


def test_every_shipped_issue_21_study_asks_its_questions():
    for name in ("training_support", "jammer_power", "jammer_dof", "jammer_duty", "clutter_cnr",
                 "array_pulses"):  # fmt: skip
        spec = load_study(ROOT / "scenarios" / "studies" / f"{name}.toml")
        names = [q.name for q in spec.questions]
        assert names[:5] == ["sinr", "states", "information", "error", "cost"], name
        measures = {m for q in spec.questions for p in q.panels for m in p}
        asked = {"sinr_mean_db", "reachable_states", "info_per_param_structured_mu",
                 "crb_tv_policy", "adversary_tv_policy", "masked_cost_ratio"}  # fmt: skip
        assert asked <= measures, name


# --- the figure builder ---------------------------------------------------------------------

CELLS = [64, 128, 256, 512]  # doubling: log x by default
GAMMA = [-30.0, -20.0]  # the other axis: one line per value


def _st(mean, half, **extra):
    return {"mean": mean, "ci95": None if half is None else [mean - half, mean + half], **extra}


def _effect(q, start, end, gamma, delta, half, n=3):
    return {
        "axis": ["radar.processing.training_cells"], "kind": "first-last", "start": [start],
        "end": [end], "others": {"environment.clutter_regions.0.gamma_db": gamma},
        "quantity": q, "n": n, "delta": delta, "half_width": half, "level": 0.95,
        "resolved": half is not None and abs(delta) > half,
    }  # fmt: skip


def _summary(questions):
    points = []
    for i, k in enumerate(CELLS):
        for j, g in enumerate(GAMMA):
            p = 10.0 ** (-3 - 4 * i)
            qs = {
                "adversary_tv_policy": _st(0.05 + 0.1 * j, 0.9),  # band beyond [0, 1]
                "crb_tv_policy": _st(0.04 + 0.1 * j, 0.01),
                "fit_p_value": _st(p, 0.5, geometric={"mean": p, "ci95": [p / 10, p * 10]}),
                "entropy_rate": _st(0.01 * 10.0**i, 0.001),  # positive, spans 3 decades
                "sinr_mean_db": _st(5.0 + i - j, 0.5),
                "smi_loss_mean": _st(0.5, 0.01),
            }
            points.append({"index": len(points), "fit": None, "quantities": qs, "params": {
                "radar.processing.training_cells": k,
                "environment.clutter_regions.0.gamma_db": g}})  # fmt: skip
    return {
        "study": "figures", "sweep_mode": "grid", "seeds_per_point": 3, "linked": [],
        "parameters": {"radar.processing.training_cells": CELLS,
                       "environment.clutter_regions.0.gamma_db": GAMMA},
        "quantities": list(points[0]["quantities"]), "points": points,
        "common_random_numbers": True, "replication": {"level": 0.95},
        "questions": questions,
        "effects": [
            _effect("sinr_mean_db", 64, 512, -30.0, 3.0, 0.43),
            _effect("sinr_mean_db", 64, 512, -20.0, 0.2, 0.5),
            _effect("smi_loss_mean", 64, 512, -30.0, 0.0, 0.01),
        ],
        "checks": {"rmb": {"level": 0.95, "points": [{"agrees": True}, {"agrees": False}],
                           "short_text": "RMB check: agrees at 1 of 2 points",
                           "text": "RMB check: agrees at 1 of 2 points (largest gap 0.1)"}},
    }  # fmt: skip


def _question(name, panels, x_scale="auto", axis="radar.processing.training_cells"):
    return {"name": name, "title": f"question {name}", "axis": [axis], "panels": panels,
            "x_scale": x_scale, "stated": True}  # fmt: skip


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_one_figure_per_question_with_its_panels_scales_and_clipped_bands(tmp_path):
    questions = [
        _question("error", [["crb_tv_policy", "adversary_tv_policy"], ["fit_p_value"]]),
        _question("sinr", [["sinr_mean_db"], ["entropy_rate"], ["smi_loss_mean"]], "linear"),
        _question("by_gamma", [["sinr_mean_db"]], axis="environment.clutter_regions.0.gamma_db"),
    ]  # fmt: skip
    s = _summary(questions)
    with saved_figures() as saved:
        files = plot_summary(s, tmp_path)
    assert [p.name for p in files] == ["error.png", "sinr.png", "by_gamma.png"]
    figs = {Path(path).stem: fig for fig, path, _ in saved}
    for fig, path, dpi in saved:
        assert problems(fig, dpi) == [], path
    error = figs["error"].axes
    assert [ax.get_title() for ax in error] == [
        "crb_tv_policy + adversary_tv_policy",
        "fit_p_value",
    ]
    # two measures x two clutter values share the first panel; log x for the doubling cells
    assert len(error[0].get_lines()) == 4 and all(ax.get_xscale() == "log" for ax in error)
    assert [ax.get_yscale() for ax in error] == ["linear", "log"]  # a p-value: log y
    for ax in error:
        q = ax.get_title().split(" + ")[0]
        for band in (c for c in ax.collections if isinstance(c, PolyCollection)):
            y = np.concatenate([p.vertices[:, 1] for p in band.get_paths()])
            y = y[np.isfinite(y)]
            assert quantity(q).lo <= y.min() and y.max() <= quantity(q).hi, q
    # the p-value's band is the geometric interval from the summary, not the clipped mean +- h
    p_band = np.concatenate([p.vertices[:, 1] for p in error[1].collections[0].get_paths()])
    assert math.isclose(np.nanmax(p_band), 1e-2, rel_tol=1e-9)
    assert "geometric mean" in _legend(error[1])[0]
    sinr = figs["sinr"].axes
    assert [ax.get_xscale() for ax in sinr] == ["linear"] * 3  # the question's x_scale
    assert [ax.get_yscale() for ax in sinr] == ["linear", "log", "linear"]  # 3 decades: log
    legend = _legend(sinr[0])
    assert legend[0] == "gamma_db = -30\n\u0394 64 \u2192 512: +3.00 \u00b1 0.43 dB (3 seeds, 95 %)"
    assert (
        legend[1] == "gamma_db = -20\n\u0394 64 \u2192 512: not resolved at 3 seeds "
        "(+0.20 \u00b1 0.50 dB, 95 %)"
    )
    # the RMB check is written on the SMI-loss panel, and only there
    rmb = " ".join(_legend(sinr[2])).replace("\n", " ")
    assert "RMB check: agrees at 1 of 2 points" in rmb and "largest gap" not in rmb
    assert not any("RMB" in t for t in legend)
    assert "no seed ran at both ends" in _legend(sinr[1])[0]  # no effect in the summary
    # the gamma axis is linear (two values) and has one line per training-cell value
    assert figs["by_gamma"].axes[0].get_xscale() == "linear"
    assert len(figs["by_gamma"].axes[0].get_lines()) == len(CELLS)


def test_the_jammer_check_goes_on_the_figures_of_its_axis_only():
    s = _summary([])
    gamma = "environment.clutter_regions.0.gamma_db"
    s["checks"]["jammer"] = {"axes": [[gamma]], "short_text": "jammer check: 0 of 1", "text": "x"}
    for pt in s["points"]:
        pt["quantities"]["jammer_beam_sinr_db"] = _st(1.0, 0.1)
    short = _short_names(list(s["parameters"]))

    def texts(axis):
        entries = _legend_entries(s, [axis], ["jammer_beam_sinr_db"], {(): s["points"]}, [],
                                  short, ("a", "b"))  # fmt: skip
        return [t for t, _ in entries]

    assert "jammer check: 0 of 1" in texts(gamma)
    assert not any("jammer" in t for t in texts("radar.processing.training_cells"))


def test_an_axis_with_one_value_gets_no_figure(tmp_path):
    s = _summary([_question("sinr", [["sinr_mean_db"]])])
    s["parameters"]["radar.processing.training_cells"] = [64]
    assert plot_question(s, s["questions"][0], tmp_path) is None


def test_effect_text_and_the_geometric_interval():
    e = {"start": [144], "end": [512], "n": 6, "delta": 5.1, "half_width": 0.43,
         "resolved": True, "level": 0.95}  # fmt: skip
    assert effect_text(e, "dB") == "\u0394 144 \u2192 512: +5.10 \u00b1 0.43 dB (6 seeds, 95 %)"
    e |= {"delta": 0.002, "half_width": 0.0052, "resolved": False}
    assert effect_text(e, "mean TV over rows") == (
        "\u0394 144 \u2192 512: not resolved at 6 seeds (+0.0020 \u00b1 0.0052, 95 %)"
    )
    e |= {"half_width": None, "n": 1}
    once = "\u0394 144 \u2192 512: not resolved at 1 seed (+0.002 dB, no interval)"
    assert effect_text(e, "dB") == once
    # the findings say the same of the same effect (one wording)
    eff = Effect(("k",), "first-last", (144,), (512,), (), "y", 1, 0.002, None, 0.95)
    assert eff.text() == "effect of k (144 -> 512) on y: " + once.split(": ", 1)[1].replace(
        " dB", ""
    )
    # log10 values -3 and -5: geometric mean 1e-4, interval 10^(-4 +- t_{0.975,1} * 1)
    g = _geometric_stats([1e-3, 1e-5, None, 0.0])
    t = stats.t.ppf(0.975, 1)
    assert g["n"] == 2 and g["n_nonpositive"] == 1
    np.testing.assert_allclose([g["mean"], *g["ci95"]], [1e-4, 10 ** (-4 - t), 10 ** (-4 + t)])


# --- re-plotting a finished study -------------------------------------------------------------


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


def _salt_keys(monkeypatch, salt: str):
    """Every task key changes, as after a code change that alters the resolved scenarios."""
    from sim.study import spec as spec_module

    real = spec_module.task_key

    def salted(point, analysis, scenario, seed):
        return real(point, {**analysis, "_salt": salt}, scenario, seed)

    monkeypatch.setattr(spec_module, "task_key", salted)


def _replot(argv: list[str]) -> int:
    """``main(argv)`` without ``--workers N`` (refused with --replot)."""
    i = argv.index("--workers") if "--workers" in argv else None
    return main(argv if i is None else argv[:i] + argv[i + 2 :])


def _no_compute(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a task was computed")

    monkeypatch.setattr("sim.study.execute.run_batch", boom)
    monkeypatch.setattr("sim.study.points.run_task", boom)


def test_replot_rewrites_the_report_of_a_quick_study_without_computing(
    tmp_path, monkeypatch, capsys
):
    study = _write(tmp_path, SYNTH + Q + 'name = "x_on_y"\n[quick]\nseeds_per_point = 2\n')
    out = tmp_path / "out"
    argv = ["study", str(study), "--quick", "--out", str(out), "--workers", "0", "--no-progress"]
    assert main(argv) == 0
    points = _files(out / "points")
    report = {n: (out / n).read_bytes() for n in ("summary.json", "results.csv", "dataset.json")}
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["x_on_y.png"]
    for name in report:
        (out / name).unlink()
    shutil.rmtree(out / "plots")
    (out / "plots").mkdir()
    (out / "plots" / "stale.png").write_bytes(b"old figure")
    capsys.readouterr()
    _no_compute(monkeypatch)
    assert _replot([*argv, "--replot"]) == 0
    printed = capsys.readouterr().out
    assert "replotted 8 of 8 tasks (2 seeds per point)" in printed and "nothing computed" in printed
    assert _files(out / "points") == points  # the results stay
    assert {n: (out / n).read_bytes() for n in report} == report  # the same report, byte for byte
    assert sorted(p.name for p in (out / "plots").iterdir()) == ["x_on_y.png"]  # stale one gone
    # the code changed what every task resolves to (its key): the stored results are matched
    # by swept values and seed within their variant, and the report says so
    _salt_keys(monkeypatch, "code changed")
    assert main(["study", str(study), "--quick", "--out", str(out), "--replot"]) == 0
    err = capsys.readouterr().err
    assert "WARNING [replot.matched_by_values]: 8 stored results were matched" in err
    codes = [w["code"] for w in json.loads((out / "summary.json").read_text())["warnings"]]
    assert codes == ["replot.matched_by_values"]  # in the written report too
    assert main(["study", str(study), "--quick", "--out", str(out), "--replot", "--strict"]) == 1
    # an edited override is another variant: nothing matches, nothing is written
    text = study.read_text().replace('effect" = 0.5', 'effect" = 0.7')
    changed = _write(tmp_path, text, "changed.toml")
    assert main(["study", str(changed), "--quick", "--out", str(out), "--replot"]) == 2
    monkeypatch.undo()
    _no_compute(monkeypatch)
    # a missing point file: left out of the report, with a warning
    next((out / "points").glob("*.json")).unlink()
    capsys.readouterr()
    assert main(["study", str(study), "--quick", "--out", str(out), "--replot"]) == 0
    assert "WARNING [replot.missing]: 1 of 8 tasks have no stored result" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["n_done"] == 7


def test_replot_uses_the_seeds_sequential_replication_added(tmp_path, monkeypatch):
    rep = "[replication]\ntarget_half_width = { y = 1e-6 }\nmax_seeds = 6\nseed_step = 2\n"
    spec = load_study(_write(tmp_path, SYNTH + rep))
    res = run_study(spec, tmp_path / "o", workers=0)
    assert res.rounds == 3 and res.summary["seeds_per_point"] == 6
    before = (tmp_path / "o" / "summary.json").read_bytes()
    _no_compute(monkeypatch)
    again = replot_study(spec, tmp_path / "o")
    assert again.spec.seeds_per_point == 6 and again.outcome.computed == 0
    assert again.matched_by_values == 0
    assert (tmp_path / "o" / "summary.json").read_bytes() == before


def test_replot_refuses_a_folder_without_points_and_clashing_flags(tmp_path, capsys):
    study = str(_write(tmp_path, SYNTH))
    assert main(["study", study, "--out", str(tmp_path / "empty"), "--replot"]) == 2
    assert "holds no study results (no points/)" in capsys.readouterr().err
    for flag in (["--force"], ["--no-plots"], ["--workers", "2"], ["--batch-size", "3"]):
        assert main(["study", study, "--out", str(tmp_path), "--replot", *flag]) == 2
        assert f"drop {flag[0]}" in capsys.readouterr().err


def test_replot_refuses_a_study_that_matches_no_or_few_stored_records(tmp_path, capsys):
    study = _write(tmp_path, SYNTH + "[quick]\nseeds_per_point = 2\n")
    out = tmp_path / "out"
    base = ["study", "--quick", "--out", str(out), "--workers", "0", "--no-progress"]
    assert main([base[0], str(study), *base[1:]]) == 0
    before = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    # another swept key: no record matches; nothing is written, the plots stay
    other = _write(tmp_path, SYNTH.replace("synthetic.x", "synthetic.effect").replace(
        '"synthetic.effect" = 0.5', '"synthetic.x" = 0.0'), "other.toml")  # fmt: skip
    capsys.readouterr()
    assert _replot([base[0], str(other), *base[1:], "--replot"]) == 2
    err = capsys.readouterr().err
    assert (
        f"0 of 4 tasks of study 'other' (other.toml --quick) match a stored record in {out}" in err
    )
    after = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert after == before
    # 3 of 8 records left: refused unless --partial
    for p in sorted((out / "points").glob("*.json"))[3:]:
        p.unlink()
    assert _replot([base[0], str(study), *base[1:], "--replot"]) == 2
    assert (
        "only 3 of 8 tasks" in capsys.readouterr().err
        and (out / "summary.json").read_bytes() == before[Path("summary.json")]
    )
    assert _replot([base[0], str(study), *base[1:], "--replot", "--partial"]) == 0
    assert json.loads((out / "summary.json").read_text())["n_done"] == 3
    assert main([base[0], str(study), *base[1:], "--partial"]) == 2


def test_replot_matches_by_values_only_within_the_variant_and_warns_on_collisions(
    tmp_path, monkeypatch, capsys
):
    # the quick variant changes an override: its records share swept values and (common
    # random numbers) seeds with the full study's tasks, but are not the full study's results
    quick = '[quick]\nseeds_per_point = 2\noverrides = { "synthetic.effect" = 0.9 }\n'
    study = _write(tmp_path, SYNTH + quick)
    out = tmp_path / "out"
    argv = ["study", str(study), "--out", str(out), "--workers", "0", "--no-progress"]
    assert main([*argv, "--quick"]) == 0
    capsys.readouterr()
    assert _replot([*argv, "--replot"]) == 2  # the full study: no record of its variant
    assert "0 of 12 tasks of study 'study' (study.toml) match" in capsys.readouterr().err
    # the same variant recomputed after a code change: two records per (values, seed)
    _salt_keys(monkeypatch, "v2")
    assert main([*argv, "--quick"]) == 0
    monkeypatch.undo()
    _salt_keys(monkeypatch, "v3")
    capsys.readouterr()
    assert _replot([*argv, "--quick", "--replot"]) == 0
    warnings = json.loads((out / "summary.json").read_text())["warnings"]
    assert [w["code"] for w in warnings] == ["replot.matched_by_values", "replot.collision"]
    assert warnings[1]["message"].startswith("8 stored results share their swept values")
    # a folder from before variants.json: the previous summary's variant is taken
    (out / "variants.json").unlink()
    assert _replot([*argv, "--quick", "--replot"]) == 0
    assert "8 of them carry no variant" in capsys.readouterr().err
    monkeypatch.undo()
    assert _replot([*argv, "--replot"]) == 2  # the previous summary is the quick variant's


def test_replot_keeps_the_failed_tasks_of_the_run(tmp_path, monkeypatch):
    from sim.study import execute

    real = execute.run_task

    def flaky(point, scenario, seed, analysis):
        if scenario["synthetic"]["x"] == 1.0 and scenario["synthetic"]["w_offset"] == 4.0:
            raise RuntimeError("this point fails")
        return real(point, scenario, seed, analysis)

    monkeypatch.setattr(execute, "run_task", flaky)
    spec = load_study(_write(tmp_path, SYNTH))
    res = run_study(spec, tmp_path / "o", workers=0)
    assert res.summary["n_failed"] == 2 and len(res.summary["failed_tasks"]) == 2
    monkeypatch.undo()
    _no_compute(monkeypatch)
    again = replot_study(spec, tmp_path / "o")
    assert again.summary["n_failed"] == 2 and again.summary["n_done"] == 10
    assert again.summary["failed_tasks"] == res.summary["failed_tasks"]
    assert again.summary["warnings"] == []  # failed, not missing
