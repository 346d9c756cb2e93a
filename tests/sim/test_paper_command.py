"""`mfrsim paper --quick`: every listed output, summaries without times or paths, and the
printed table's evaluation against an independent recomputation."""

import csv
import json

import numpy as np
import pytest

import control
from sim.cli.main import EXIT_BAD_INPUT, main
from sim.paper import experiments as paper
from tests.sim.test_plots import problems, saved_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """`mfrsim paper --quick`, once; every figure it saves is kept for the plot checks."""
    out = tmp_path_factory.mktemp("paper")
    figures.clear()
    with saved_figures() as saved:
        code = main(["paper", "--quick", "--out", str(out), "--no-progress"])
    figures.extend(saved)
    return code, out


#: (figure, path, dpi) of every PNG the quick run saved
figures: list = []


@pytest.mark.slow
def test_every_paper_figure_follows_the_plot_conventions(quick_run):
    assert {p.rsplit("/", 1)[-1] for _, p, _ in figures} == {
        n for n in paper.OUTPUTS if n.endswith(".png")
    }
    for fig, path, dpi in figures:
        assert problems(fig, dpi) == [], path


@pytest.mark.slow
def test_quick_run_writes_every_output(quick_run):
    code, out = quick_run
    assert code == 0
    for name in paper.OUTPUTS:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_MAGIC
        if name.endswith(".csv"):
            with open(path) as f:
                assert len(list(csv.DictReader(f))) >= 2, name
    text = (out / "summary.json").read_text()
    assert str(out) not in text and "/tmp" not in text  # no absolute paths
    assert "elapsed" not in text and "seconds" not in text  # no wall-clock times
    s = json.loads(text)
    cfg = paper.quick_config()
    # Fig. FIMvPert: several chi, both library forms and the literal eq:ECCMLog1 sweep
    assert set(s["fimvpert"]["by_chi"]) == {f"chi={c:g}" for c in cfg.chis}
    for per_chi in s["fimvpert"]["by_chi"].values():
        assert len(per_chi) == 3
    # Table: each form by CCP, best-of-N and averaged multistart, plus the printed table
    methods = {(p["form"], p["method"].split("-of-")[0]) for p in s["table"]["plans"]}
    assert methods == {
        (f, m) for f in paper.TABLE_FORMS for m in ("ccp", "slsqp-best", "slsqp-average")
    }
    # Algorithms 1 and 2 over the grids, monotone
    assert len(s["state_action"]["rows"]) == len(cfg.cost_gamma1) * len(cfg.cost_gamma2)
    assert len(s["transition"]["rows"]) == len(cfg.trans_gamma1) * len(cfg.trans_gamma2)
    assert s["state_action"]["all_monotone"] and s["transition"]["all_monotone"]
    # Comparison: every plan at every N, both unvisited-row conventions stated
    rows = s["comparison"]["rows"]
    assert {(r["plan"], r["n"]) for r in rows} == {
        (p, n) for p in paper.COMPARISON_PLANS for n in cfg.sample_sizes
    }
    assert set(s["comparison"]["unvisited_conventions"]) == {"uniform", "exclude"}
    for name in ("fisher-exact", "fisher-paper", "maxent"):  # equal cost
        assert s["comparison"]["plans"][name]["cost_perturbation"] == pytest.approx(
            cfg.comparison_budget, rel=1e-6
        )
    # every CSV row names its objective
    with open(out / "state_action.csv") as f:
        assert all("exact" in r["objective"] for r in csv.DictReader(f))
    # the warnings are the sections' own failures, recomputed here; exit code 0 needs ours
    codes = {w["code"] for w in s["warnings"]}
    ours = [p for p in s["table"]["plans"] if p["method"] == "ccp"]
    fim = [r for per in s["fimvpert"]["by_chi"].values() for rs in per.values() for r in rs]
    expect = {
        "fimvpert.not_converged": not all(r["converged"] for r in fim),
        "table.ccp.not_converged": not all(p["converged"] for p in ours),
        "algorithm1.not_converged": not s["state_action"]["all_converged"],
        "algorithm2.not_converged": not s["transition"]["all_converged"],
        "algorithm1.not_monotone": not s["state_action"]["all_monotone"],
        "algorithm2.not_monotone": not s["transition"]["all_monotone"],
    }
    assert {k for k, v in expect.items() if v} == codes - {"table.slsqp.not_converged"}
    assert not any(w["fails"] for w in s["warnings"])  # code == 0 above


def test_paper_exit_code_follows_the_warnings():
    from sim.analysis.checks import exit_code

    row = {"converged": True, "monotone": True, "gamma1": 1.0, "gamma2": 1.0}
    ok = paper.paper_warnings([], [], [row], [row])
    assert ok == [] and exit_code(ok) == 0
    bad = paper.paper_warnings([], [], [row | {"converged": False}], [row])
    assert [w.code for w in bad] == ["algorithm1.not_converged"] and exit_code(bad) == 1
    slsqp = {"form": "exact", "method": "slsqp-best-of-3", "converged": False}
    soft = paper.paper_warnings([], [slsqp], [row], [row])
    assert exit_code(soft) == 0 and exit_code(soft, strict=True) == 1


def test_coarse_tracking_claim_holds_at_20_percent_only():
    """docs/paper-comparison.md: no optimum puts most weight on coarse tracking in every bin
    at the 20 % budget, but at the printed table's 67.5 % the exact and paper forms do."""
    mdp = control.paper_model(chi=10.0)
    pi0 = control.solve_plan(mdp).pi
    ct = mdp.action_labels.index("coarse_track")
    printed = paper.printed_table_evaluation(10.0)["centre"]["cost_perturbation"]
    assert printed == pytest.approx(0.675, abs=5e-4)
    for form, dominant_at_printed in (("exact", 9), ("paper", 10), ("structured_mu", 0)):
        prob = control.MaskingProblem(mdp, pi0, fisher_form=form)
        at20 = prob.solve_budget(0.2).policy[:, ct]
        assert np.sum(at20 >= 0.5) <= 1, form  # at most the paper form's one randomised bin
        assert not np.all((at20 >= 0.70) & (at20 <= 0.95)), form
        atp = prob.solve_budget(printed).policy[:, ct]
        assert np.sum(atp >= 0.5) == dominant_at_printed, (form, atp.round(3))


def test_absolute_cost_ordering_in_chi_is_not_monotone():
    """docs/paper-comparison.md: exact log det F = 3300 costs 0.0195, 0.0217, 0.0109 more
    than the LP plan at chi = 5, 10, 20 (found by bisection on the budget)."""
    for chi, increase in ((5.0, 0.01954), (10.0, 0.02169), (20.0, 0.01088)):
        mdp = control.paper_model(chi=chi)
        p0 = control.solve_plan(mdp)
        prob = control.MaskingProblem(mdp, p0.pi, fisher_form="exact")
        below = prob.solve_budget((increase - 5e-5) / p0.cost).logdet_forms["exact"]
        above = prob.solve_budget((increase + 5e-5) / p0.cost).logdet_forms["exact"]
        assert above < 3300.0 < below, chi  # log det F falls as the budget grows


def test_printed_table_cost_perturbation_is_recomputed_independently():
    ev = paper.printed_table_evaluation(10.0)["centre"]
    mdp = control.paper_model(chi=10.0)
    mu = paper.PRINTED_TABLE / paper.PRINTED_TABLE.sum(1, keepdims=True)
    # stationary law of P_mu by power iteration (a second route to the occupation measure)
    P_mu = np.einsum("iu,uij->ij", mu, mdp.P)
    p = np.full(mdp.n_states, 1.0 / mdp.n_states)
    for _ in range(20000):
        p = p @ P_mu
    cost = float(np.sum(p[:, None] * mu * mdp.c))
    lp = control.relative_value_iteration(mdp).cost  # optimal average cost by RVI, not LP
    assert ev["cost"] == pytest.approx(cost, rel=1e-9)
    assert ev["cost_perturbation"] == pytest.approx((cost - lp) / lp, rel=1e-5)


def test_comparison_is_reproducible_from_the_seed():
    cfg = paper.quick_config(sample_sizes=(50,), n_reps=2)
    a, _ = paper.comparison(cfg)
    b, _ = paper.comparison(cfg)
    assert a == b


def test_out_that_is_a_file_is_bad_input(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["paper", "--quick", "--out", str(f), "--no-progress"]) == EXIT_BAD_INPUT
    assert "not a directory" in capsys.readouterr().err


def test_algorithm_1_total_cost_falls_with_gamma1_and_rises_along_the_diagonal():
    """docs/paper-comparison.md: at fixed gamma2 = 1e-5 raising gamma1 lowers the total
    cost perturbation (69 % -> 23 %); it rises only when gamma1 and gamma2 rise together."""
    mdp = control.paper_model(chi=10.0)
    pi0 = control.solve_plan(mdp).pi

    def b(g1: float, g2: float) -> float:
        r = control.mask_costs(mdp, pi0, gamma1=g1, gamma2=g2)
        assert r.converged
        return r.cost_perturbation

    assert b(0.01, 1e-5) == pytest.approx(0.695, abs=1e-3)
    assert b(100.0, 1e-5) == pytest.approx(0.228, abs=1e-3)
    low, high = b(0.01, 1e-6), b(100.0, 1e-2)
    assert low == pytest.approx(0.464, abs=1e-3) and high == pytest.approx(0.923, abs=1e-3)


def test_algorithm_2_slowest_grid_run_takes_37_iterations():
    """docs/paper-comparison.md: the grid's slowest Algorithm 2 run (the paper's stopping
    rule, l1 step <= 1e-7) takes 37 iterations at gamma1 = 1e-4, gamma2 = 10 with the
    Newton-route CCP (41 at gamma2 = 1 with the Clarabel route before it)."""
    mdp = control.paper_model(chi=10.0)
    pi0 = control.solve_plan(mdp).pi
    r = control.mask_transitions(mdp, pi0, gamma1=1e-4, gamma2=10.0)
    assert r.converged and r.iterations == 37
    r = control.mask_transitions(mdp, pi0, gamma1=1e-4, gamma2=1.0)
    assert r.converged and r.iterations == 36
