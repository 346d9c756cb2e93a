"""Running studies: identical results for any backend and worker count, resumption after an
interruption, outputs, CLI (sim.study.runner, sim.study.execute, sim.study.report, mfrsim study)."""

import contextlib
import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sim.cli.main import main
from sim.study.execute import StudyRunError, dask_client, run_tasks
from sim.study.report import _stats
from sim.study.runner import run_study
from sim.study.spec import build_tasks, load_study

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"

STUDY = f"""
[study]
name = "tiny"
scenario = "{PAPER}"
point = "paper-model"
seed = 11
seeds_per_point = 2
quantities = ["logdet_exact", "logdet_paper", "adversary_tv_policy", "masked_cost_ratio",
              "fit_chi_db", "robust_cost_std"]

[sweep]
[sweep.parameters]
"control.paper.chi" = [5.0, 10.0, 20.0]

[analysis]
exploration_visits = 40
adversary_epochs = 200
posterior_draws = 4
"""


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("study") / "tiny.toml"
    p.write_text(STUDY)
    return p


@pytest.fixture(scope="module")
def reference(study_file, tmp_path_factory) -> Path:
    """The study on a one-worker process pool."""
    out = tmp_path_factory.mktemp("ref")
    res = run_study(study_file, out, workers=1, plots=False)
    assert res.outcome.computed == 6 and not res.outcome.failed
    return out


def _points(d: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted((d / "points").glob("*.json"))}


def _without_code(text: str) -> str:
    """The file with the code fingerprint blanked: it names the source version, not a
    result, and other work in a shared tree may change it between two runs of a test."""
    return re.sub(r'("code(?:_fingerprints)?": )(\[[^\]]*\]|"[0-9a-f?]+")', r"\1-", text)


def _same(a: Path, b: Path) -> None:
    """Byte-identical results (CSV, summary, every point file), code fingerprint aside."""
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    sa, sb = ((d / "summary.json").read_text() for d in (a, b))
    assert _without_code(sa) == _without_code(sb)
    pa, pb = _points(a), _points(b)
    assert pa.keys() == pb.keys()
    for k in pa:
        assert _without_code(pa[k]) == _without_code(pb[k]), k


@contextlib.contextmanager
def in_process_dask():
    """A Dask client on an in-process LocalCluster (no process start-up in the tests), or
    None when the optional 'dask' extra is not installed. One thread per worker: a point
    records its warnings with catch_warnings, which is process-global state."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        yield None
        return
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


@pytest.mark.slow
def test_two_workers_give_identical_results(study_file, reference, tmp_path):
    res = run_study(study_file, tmp_path / "w2", workers=2, batch_size=1, plots=False)
    assert res.outcome.computed == 6
    _same(reference, tmp_path / "w2")


def test_dask_local_cluster_gives_identical_results(study_file, reference, tmp_path):
    pytest.importorskip("dask.distributed", reason="the optional 'dask' extra is not installed")
    with in_process_dask() as client:
        res = run_study(study_file, tmp_path / "dask", dask=client, plots=False)
        assert res.outcome.computed == 6
        _same(reference, tmp_path / "dask")
        # the same cluster reached by its scheduler address (what --dask ADDRESS does)
        address = client.scheduler.address
        res = run_study(study_file, tmp_path / "addr", dask=address, batch_size=4, plots=False)
        assert res.outcome.computed == 6
        _same(reference, tmp_path / "addr")


def test_missing_dask_extra_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import now raises ImportError
    with pytest.raises(StudyRunError, match="needs the optional 'dask' extra"):
        dask_client("local", 1)


@pytest.mark.slow
def test_interrupted_study_resumes_without_recomputing(study_file, reference, tmp_path):
    spec = load_study(study_file)
    tasks = build_tasks(spec)
    out = tmp_path / "run"
    seen = []

    def interrupt_after_two(rec):
        seen.append(rec["key"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    # interrupt the process pool (as Ctrl-C would) after two finished points
    with pytest.raises(KeyboardInterrupt):
        run_tasks(
            tasks,
            point=spec.point,
            out_dir=out,
            workers=1,
            batch_size=1,
            progress=False,
            on_record=interrupt_after_two,
        )
    done = _points(out)
    assert set(done) == {f"{k}.json" for k in seen}  # exactly the finished points are stored
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "points").glob("*.json")}

    # resume on the other backend when Dask is installed (else on the pool again)
    with in_process_dask() as client:
        res = run_study(study_file, out, dask=client, plots=False)
        assert res.outcome.reused == 2 and res.outcome.computed == 4
        for p in (out / "points").glob("*.json"):  # finished points were not rewritten
            if p.name in stamps:
                assert p.stat().st_mtime_ns == stamps[p.name]
        _same(reference, out)
        # a third run computes nothing
        assert run_study(study_file, out, dask=client, plots=False).outcome.computed == 0


def test_summary_content_and_statistics(reference):
    summary = json.loads((reference / "summary.json").read_text())
    assert summary["n_done"] == 6 and summary["base_scenario"] == "paper.toml"
    assert len(summary["code_fingerprints"]) == 1  # one code version computed every point
    text = (reference / "summary.json").read_text()
    assert str(PAPER.parent) not in text  # no absolute paths
    rows = (reference / "results.csv").read_text().splitlines()
    assert len(rows) == 7 and rows[0].startswith("point,replicate,seed,control.paper.chi,")
    for pt in summary["points"]:
        vals = [float(r.split(",")[4]) for r in rows[1:] if r.split(",")[0] == str(pt["index"])]
        st = pt["quantities"]["logdet_exact"]
        lo, hi = stats.t.interval(0.95, len(vals) - 1, loc=np.mean(vals), scale=stats.sem(vals))
        np.testing.assert_allclose([st["mean"], *st["ci95"]], [np.mean(vals), lo, hi], rtol=1e-12)
        # the cost fit sees the exact c0 of the point's chi, the masked plan uses the budget
        assert pt["quantities"]["fit_chi_db"]["mean"] == pytest.approx(
            pt["params"]["control.paper.chi"], rel=1e-6
        )
        assert pt["quantities"]["masked_cost_ratio"]["mean"] <= 1.2 + 1e-6
        # aggregated fitted parameters: chi exact, K per bin, t normalised to max 1
        fit = pt["fit"]
        assert fit["chi_db"]["mean"] == pytest.approx(pt["params"]["control.paper.chi"], rel=1e-6)
        assert len(fit["K"]["mean"]) == 10 and max(fit["t"]["mean"]) == pytest.approx(1.0)


def test_stats_with_missing_and_single_values():
    assert _stats([None, 2.0]) == {
        "n": 1,
        "n_missing": 1,
        "mean": 2.0,
        "std": None,
        "sem": None,
        "ci95": None,
    }
    assert _stats([None])["mean"] is None


@pytest.mark.slow
def test_cli_quick_run_plots_and_bad_file(study_file, tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(
        ["study", str(study_file), "--out", str(out), "--workers", "1", "--quick", "--no-progress"]
    )
    assert rc == 0
    assert (out / "summary.json").is_file() and (
        out / "plots" / "vs_control_paper_chi.png"
    ).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds_per_point"] == 1 and len(summary["points"]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text(STUDY.replace('point = "paper-model"', 'point = "x"'))
    assert main(["study", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert "study.point: 'x' is not one of" in capsys.readouterr().err
    shutil.rmtree(out)


SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "test-small.toml"


@pytest.mark.slow
def test_engine_point_runs_the_physics_pipeline(tmp_path):
    from sim.study.points import run_task

    text = f"""
[study]
scenario = "{SMALL}"
point = "engine"
seed = 3
quantities = ["logdet_exact", "reachable_states", "sinr_mean_db"]
[overrides]
"run.exploration_epochs" = 24
"control.n_states" = 4
# a small array and few pulses (NM = 32) keep the physics cheap in a unit test; with 4
# pulses the engine's LR-ANMF detects nothing, every track mode then costs nothing and the
# masking has no budget to be relative to (sim.analysis.plans.solve_masked skips it)
"radar.array.n_elements" = 4
"radar.modes.fine_scan.n_pulses" = 8
"radar.modes.coarse_scan.n_pulses" = 8
"radar.modes.fine_track.n_pulses" = 8
"radar.modes.coarse_track.n_pulses" = 8
"radar.processing.training_cells" = 64
"environment.clutter.n_patches" = 30
[analysis]
adversary_epochs = 100
posterior_draws = 3
min_pair_visits = 2
warmup_epochs = 1
"""
    f = tmp_path / "engine.toml"
    f.write_text(text)
    (task,) = build_tasks(load_study(f))
    assert "seed" not in task.scenario["run"]  # the study's seed replaces run.seed
    out = run_task("engine", task.scenario, task.seed, task.analysis)
    q = out["quantities"]
    visits = np.asarray(out["details"]["bin_visits"])
    assert visits.sum() == 24 and q["reachable_states"] == len(out["details"]["bins"])
    assert 1 <= q["reachable_states"] <= 4
    if q["reachable_states"] >= 2:  # test-small.toml: control.masking.budget 0.2
        assert q["masked_cost_ratio"] <= 1.2 + 1e-6
    else:  # with the training cells' contamination this micro scene may have one state:
        # if nothing is detected every plan costs nothing and no ratio is defined; if the
        # one state has costs (tracks), the budget still binds
        assert q["masked_cost_ratio"] is None or q["masked_cost_ratio"] <= 1.2 + 1e-6
    # the engine point masks what `mfrsim run` masks: a structured P block with a floor is
    # accepted, without one the scenario's own rule refuses it and names the key
    floor = text.replace(
        '"control.n_states" = 4',
        '"control.fisher_form" = "structured_p"\n"control.masking.pi_min" = 0.001',
    )
    f.write_text(floor)
    (task,) = build_tasks(load_study(f))
    assert task.scenario["control"]["fisher_form"] == "structured_p"
    f.write_text(text.replace('"control.n_states" = 4', '"control.fisher_form" = "structured_p"'))
    with pytest.raises(Exception, match="masking.pi_min"):
        build_tasks(load_study(f))


def test_shipped_paper_study_quick_variant_runs(tmp_path):
    # the shipped study's --quick variant end to end (in-process Dask when installed, else
    # the pool): 2 points, one seed
    study = Path(__file__).resolve().parents[2] / "scenarios" / "studies" / "paper_exploration.toml"
    with in_process_dask() as client:
        res = run_study(study, tmp_path, quick=True, dask=client, plots=False)
    assert res.outcome.computed == 2 and not res.outcome.failed
    pts = res.summary["points"]
    assert [p["params"]["analysis.exploration_visits"] for p in pts] == [25, 200]
    for p in pts:
        q = p["quantities"]
        # the bias that docs/studies.md reads: log det on P_hat below its value on the truth
        assert q["logdet_bias"]["mean"] < 0
        assert q["true_logdet"]["mean"] > q["logdet_exact"]["mean"]


def test_a_budget_beyond_b_max_gets_the_unconstrained_minimiser():
    import control
    from sim.analysis.plans import solve_plans

    mdp = control.paper_model()
    pi0 = control.solve_plan(mdp).pi
    masked = solve_plans(mdp, budget=5.0, fisher_form="exact")["masked"]  # b_max ~ 1.05
    info = masked.info
    assert info["budget_clipped_to_b_max"] and info["b_max"] < 5.0 and masked.converged
    prob = control.MaskingProblem(mdp, pi0)
    np.testing.assert_allclose(masked.pi, prob.unconstrained.pi, atol=1e-12)


def test_axis_labels_write_linked_keys_with_equal_values_once():
    from sim.study.figures import _axis_labels

    keys = [f"environment.jammers.{j}.jnr_db" for j in range(3)] + ["a.gamma_db"]
    params = {k: [-20.0, -5.0] for k in keys[:3]} | {"a.gamma_db": [-40.0, -30.0]}
    short = {k: k.split(".", 1)[1] for k in keys}
    ticks, xlabel = _axis_labels(keys, params, short, {"environment.jammers.jnr_db": "dB"})
    assert ticks == ["-20/-40", "-5/-30"]
    assert xlabel == (
        "jammers.0.jnr_db ... jammers.2.jnr_db (3 keys) (dB) /\ngamma_db (as in the scenario)"
    )
    _, short_label = _axis_labels(keys[:1], params, short, {})
    assert short_label == "jammers.0.jnr_db (as in the scenario)"
