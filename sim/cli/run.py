"""`mfrsim run [SCENARIO] --out DIR`: a scenario end to end through all three timescales.

Exploration -> empirical MDP (P with Dirichlet intervals, c = C_rho C_u, counts) -> the
unmasked and the masked plan -> closed loop under the masked plan while the adversary
watches. Writes DIR/run.mcap, DIR/summary.json and PNG plots; timings go to the console.
See docs/engine.md.

Bad results are printed last as WARNING lines and kept in summary.json's ``warnings``
(sim.analysis.checks). Exit code: 1 if a plan's solver did not converge (the run's masked
plan is not the optimum it claims); with ``--strict`` also 1 if the Markov test rejects or
the closed loop falls outside a predicted interval; otherwise 0.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # effective if numpy is not loaded yet

from sim.analysis.checks import ResultWarning, exit_code, print_warnings
from sim.analysis.run import run_scenario
from sim.cli.args import add_force_argument, count
from sim.cli.outdir import StagedOutput
from sim.errors import EXIT_FAILED, InputError  # noqa: E402
from sim.progress import PhaseBars
from sim.scenario.io import add_scenario_arguments, scenario_from_args, scenario_to_toml
from sim.scenario.model import command_model_issue
from sim.scenario.sections import SCAN_MODES

HELP = "run a scenario end to end (exploration, empirical MDP, masked plan, closed loop)"


def add_arguments(parser: argparse.ArgumentParser) -> None:

    add_scenario_arguments(parser)
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: run.output_dir/<scenario name>); a non-empty "
        "one is refused unless --force",
    )
    add_force_argument(parser)
    parser.add_argument("--no-log", action="store_true", help="do not write run.mcap")
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--background-search",
        default="auto",
        metavar="ACTION",
        help="scan action run as a background raster in every epoch so that "
        "tracks are created whatever the plan: 'auto' (the scenario's "
        "run.background_search; default), a scan action, or 'none'",
    )
    parser.add_argument(
        "--min-pair-visits",
        type=count(2),
        default=None,
        metavar="N",
        help="a SINR bin is reachable when explored >= N times per action; rarer bins "
        "merge into the nearest (default: the scenario's run.min_pair_visits, 50 unless set)",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 on any warning (a rejected Markov test, the closed loop outside a "
        "predicted interval), not only on a solver that did not converge",
    )


def run(args: argparse.Namespace) -> int:

    bg = args.background_search
    if bg not in ("auto", "none") and bg not in SCAN_MODES:
        raise InputError(
            f"--background-search {bg!r}: expected 'auto', 'none' or a scan "
            f"action {list(SCAN_MODES)}"
        )
    if bg != "auto":  # the flag is --set run.background_search=...
        args.overrides = [*args.overrides, f"run.background_search={bg}"]
    if args.min_pair_visits is not None:  # validated with the scenario, before any work
        args.overrides = [*args.overrides, f"run.min_pair_visits={args.min_pair_visits}"]
    scn = scenario_from_args(args)
    issue = command_model_issue(scn.control, "run")
    if issue is not None:
        raise InputError(f"{args.scenario or '<default>'}: {issue}")
    bg = scn.run.background_search
    out = args.out if args.out is not None else Path(scn.run.output_dir) / scn.name
    stage = StagedOutput(out, force=args.force, inputs=[args.scenario], what="run")
    stage.announce("run")
    bars = None if args.no_progress else PhaseBars(units={"MDP, plans, prediction": "step"})
    try:
        summary, tm = run_scenario(
            scn,
            stage.path,
            log=scn.run.log and not args.no_log,
            plots=scn.run.plots and not args.no_plots,
            progress=bars,
            scenario_toml=scenario_to_toml(scn),
            min_pair_visits=scn.run.min_pair_visits,
            background=None if bg == "none" else bg,
        )
    except (ValueError, RuntimeError) as exc:
        stage.keep("run")
        print(f"mfrsim run: failed: {exc}", file=sys.stderr)
        if "min_pair_visits" in str(exc):
            print(
                f"hint: run.min_pair_visits = {scn.run.min_pair_visits}; lower it with "
                "`--min-pair-visits N` (or the scenario's [run] min_pair_visits), or raise "
                "run.exploration_epochs",
                file=sys.stderr,
            )
        return EXIT_FAILED
    except BaseException:
        stage.keep("run")
        raise
    finally:
        if bars is not None:
            bars.close()
    stage.commit()
    emp = summary["empirical_mdp"]
    ins = summary["inside_predicted"]
    print(f"scenario {summary['scenario']!r} seed {summary['seed']} -> {out}")
    print("outputs: " + ", ".join(sorted(p.name for p in Path(out).iterdir())))
    print(
        f"reachable SINR bins {sorted(set(emp['bins']))} of "
        f"{summary['state_grid']['n_bins']}; "
        f"fewest transitions behind a (state, action) pair: {summary['min_pair_count']}"
    )
    st = summary.get("state")
    if st is not None:
        m = st["markov"]
        print(
            f"state ({st['select']}): SINR bin x {st['features'] or 'no feature'}, "
            f"{st['n_states']} states (SINR bin of each {st['state_bin']}); joint Markov test "
            f"bootstrap p = {m['bootstrap_p']:.3g} "
            f"({'passes' if st['markov_ok'] else 'REJECTED'} at {m['alpha']:g})"
        )
    if len(set(emp["bins"])) < 2:
        print(
            "warning: a single SINR bin is reachable (visits per bin "
            f"{emp['bin_visits']}): the scenario's physics gives the controller nothing to "
            "choose between; see docs/engine.md (the default scenario reaches several)",
            file=sys.stderr,
        )
    mt = summary["markov_test"]
    print(
        f"Markov order test (1 vs 2): G = {mt['statistic']:.1f}, dof {mt['dof']}, "
        f"p = {mt['p_value']:.3g}"
    )
    mu = summary["markov_test_previous_action"]
    print(
        f"  given u_(k-1) instead of x_(k-1): G = {mu['statistic']:.1f}, dof {mu['dof']}, "
        f"p = {mu['p_value']:.3g}"
    )
    for kind in ("unmasked", "masked"):
        p = summary["plans"][kind]
        print(f"{kind:9s} plan: cost {p['cost']:.5f}, log det F exact {p['logdet']['exact']}")
    r, pr = summary["realised"], summary["predicted"]
    print(
        f"closed loop: cost {r['cost']:.5f} (predicted {pr['cost_interval'][0]:.5f}.."
        f"{pr['cost_interval'][1]:.5f}), adversary TV(mu) summed over states "
        f"{r['adversary_tv_policy']:.3f} (predicted {pr['tv_policy_interval'][0]:.3f}.."
        f"{pr['tv_policy_interval'][1]:.3f})"
    )
    print(f"inside predicted intervals: {ins}")
    la = summary.get("listening_adversary")
    if la is not None:  # docs/intercept.md
        print(
            f"listening adversary: {la['intercept_fraction']:.0%} of {la['n_epochs']} epochs "
            f"intercepted, mode classified right in {la['classified_accuracy']:.0%}; EM "
            f"TV(mu) {la['error']['tv_policy']:.3f}, TV(P) {la['error']['tv_P']:.3f} "
            f"(label adversary {r['adversary_tv_policy']:.3f}, {r['adversary_tv_P']:.3f})"
        )
    rate = tm.n_epochs / tm.epochs_s if tm.epochs_s else float("nan")
    print(
        f"timing: {tm.total_s:.1f} s total, {tm.n_epochs} epochs at {rate:.1f} epochs/s "
        f"(logging {tm.logging_s:.1f} s, control {tm.control_s:.1f} s, prediction "
        f"{tm.prediction_s:.1f} s)"
    )
    warnings = [ResultWarning(**w) for w in summary["warnings"]]
    print_warnings("mfrsim run", warnings)
    return exit_code(warnings, strict=args.strict)
