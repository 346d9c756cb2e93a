"""`mfrsim replay RUN.mcap --out DIR [--adversary-samples N ...]`: a run rebuilt from its log.

Reads the MCAP alone (complete or cut short; no scenario file, no network), rebuilds the
state-action trajectory, detections and tracks, recomputes log det F of the logged plans,
runs the adversary's estimators and their error against N with the CRB, and writes
DIR/replay.json and PNG plots. When the file was cut, the console, the JSON
(``span.holds_up_to_s``) and every plot say up to which simulation time it holds.
See docs/replay.md.

Exit codes: 0 done; 1 with ``--strict``, anything was lost (damaged or truncated file, lost
chunks or messages, a missing or damaged summary section, skipped messages, no message at
all, no ``run_end``) or a number differs from the run's recovered summary (or there is no
/run/summary to check against); 2 the file is missing, not MCAP, not an mfrsim run log, of
an unknown ``log_format_version``, or its messages do not fit replay's tables.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # effective if numpy is not loaded yet

from sim.cli.args import add_force_argument, count, seed
from sim.cli.outdir import StagedOutput
from sim.errors import EXIT_FAILED, EXIT_OK, InputError  # noqa: E402
from sim.progress import progress_bar
from sim.replay.animate import MAX_FRAMES, animate_replay, frame_rows
from sim.replay.cpi_map import plot_detection_map
from sim.replay.plots import plot_replay
from sim.replay.replay import ReplayError, replay_log, write_summary
from sim.replay.tables import open_run_log

HELP = "rebuild a run from its MCAP (even a truncated one): adversary, Fisher info, plots"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, metavar="RUN.mcap", help="the run's MCAP log")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory: not the run folder it reads (e.g. RUN/replay); a non-empty "
        "one is refused unless --force",
    )
    add_force_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress display")
    parser.add_argument(
        "--adversary-samples",
        type=count(1),
        nargs="+",
        default=None,
        metavar="N",
        help="sample sizes N of the error curves (default: the "
        "scenario metadata's adversary.sample_sizes)",
    )
    parser.add_argument(
        "--adversary-trials",
        type=count(0),
        default=None,
        metavar="R",
        help="Monte Carlo runs per N (default adversary.n_trials; 0 = none)",
    )
    parser.add_argument(
        "--seed", type=seed, default=None, help="Monte Carlo seed (default: the run's seed)"
    )
    parser.add_argument(
        "--min-pair-visits",
        type=count(2),
        default=50,
        help="only if /control/mdp was not recovered: re-estimate the "
        "empirical MDP with this threshold (default 50, as mfrsim run)",
    )
    parser.add_argument(
        "--sinr-noise-db",
        type=float,
        default=None,
        metavar="DB",
        help="the adversary misreads: std of its SINR measurement (default "
        "the scenario metadata's adversary.sinr_noise_db)",
    )
    parser.add_argument(
        "--action-confusion",
        type=float,
        default=None,
        metavar="P",
        help="the adversary misreads an action with this probability "
        "(default adversary.action_confusion)",
    )
    parser.add_argument(
        "--ospa-cutoff-m",
        type=float,
        default=None,
        metavar="M",
        help="cut-off c of the OSPA/GOSPA scoring of the tracks against truth (m, default 2000)",
    )
    parser.add_argument(
        "--ospa-order",
        type=float,
        default=None,
        metavar="P",
        help="order p of the OSPA/GOSPA scoring (default 2)",
    )
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    parser.add_argument(
        "--animate",
        action="store_true",
        help="also write DIR/run.gif (run.mp4 if ffmpeg is found): platform, targets, "
        "beams and tracks per epoch",
    )
    parser.add_argument(
        "--animate-stride",
        type=count(1),
        default=None,
        metavar="K",
        help="animate every K-th epoch (default 1, thinned to --animate-max-frames)",
    )
    parser.add_argument(
        "--animate-max-frames",
        type=count(1),
        default=MAX_FRAMES,
        metavar="N",
        help=f"at most N frames (default {MAX_FRAMES})",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 on any loss (damage, truncation, lost chunks, messages or summary "
        "section, no message, no run summary to check) or if a number differs from the "
        "run's summary",
    )


def run(args: argparse.Namespace) -> int:

    if args.adversary_trials is not None and args.adversary_trials < 0:
        raise InputError(f"--adversary-trials {args.adversary_trials}: must be >= 0")
    ns = args.adversary_samples
    if ns is not None and any(b <= a for a, b in zip(ns, ns[1:], strict=False)):
        raise InputError(
            f"--adversary-samples {args.adversary_samples}: must be strictly increasing"
        )
    if args.sinr_noise_db is not None and not 0 <= args.sinr_noise_db < float("inf"):
        raise InputError(f"--sinr-noise-db {args.sinr_noise_db}: must be a number >= 0")
    if args.action_confusion is not None and not 0 <= args.action_confusion <= 1:
        raise InputError(f"--action-confusion {args.action_confusion}: must be in [0, 1]")
    if args.ospa_cutoff_m is not None and not 0 < args.ospa_cutoff_m < float("inf"):
        raise InputError(f"--ospa-cutoff-m {args.ospa_cutoff_m}: must be a finite number > 0")
    if args.ospa_order is not None and not 1 <= args.ospa_order < float("inf"):
        raise InputError(f"--ospa-order {args.ospa_order}: must be a finite number >= 1")
    stage = StagedOutput(args.out, force=args.force, inputs=[args.log], what="replay")
    try:
        res = _replay(args, stage.path)
    except BaseException:
        stage.keep("replay")
        raise
    stage.commit()
    return _report(args, res)


def _replay(args: argparse.Namespace, out: Path):
    with progress_bar(
        3, "replay: reading the log", "step", enabled=not args.no_progress, leave=False
    ) as bar:
        try:
            log = open_run_log(args.log)
        except (FileNotFoundError, ReplayError) as exc:
            raise InputError(str(exc)) from None
        bar.update(1)
        bar.set_description("replay: trajectory, Fisher information, adversary")
        res = _rebuild(args, log)
        bar.update(1)
        bar.set_description("replay: summary and plots")
        write_summary(res, out)
        if not args.no_plots:
            plot_replay(res, out)
            plot_detection_map(log, out, footer=res.span.describe())  # full-CPI runs only
        bar.update(1)
    if args.animate:
        _animate(args, log, res, out)
    return res


def _animate(args: argparse.Namespace, log, res, out: Path) -> None:
    n = res.ground.n_epochs if res.ground is not None else None
    with progress_bar(
        None
        if n is None
        else frame_rows(n, stride=args.animate_stride, max_frames=args.animate_max_frames).size,
        "replay: animation",
        "frame",
        enabled=not args.no_progress,
        leave=False,
    ) as bar:
        try:
            animate_replay(
                log,
                res,
                out,
                stride=args.animate_stride,
                max_frames=args.animate_max_frames,
                tick=lambda: bar.update(1),
            )
        except ValueError as exc:
            raise InputError(f"{args.log}: {exc}") from None


def _rebuild(args: argparse.Namespace, log):
    try:
        return replay_log(
            log,
            sample_sizes=args.adversary_samples,
            n_trials=args.adversary_trials,
            seed=args.seed,
            min_pair_visits=args.min_pair_visits,
            sinr_noise_db=args.sinr_noise_db,
            action_confusion=args.action_confusion,
            **{
                k: v
                for k, v in (
                    ("ospa_cutoff_m", args.ospa_cutoff_m),
                    ("ospa_order", args.ospa_order),
                )
                if v is not None
            },
        )
    except ReplayError as exc:
        raise InputError(f"{args.log}: {exc}") from None


def _report(args: argparse.Namespace, res) -> int:
    s = res.summary
    print(res.span.describe())
    sp = s["span"]
    print(
        "messages per topic: " + ", ".join(f"{t} {n}" for t, n in sp["messages_per_topic"].items())
    )
    ep = s["epochs"]
    print("epochs: " + ", ".join(f"{ph} {ep[ph]['n']}" for ph in ep))
    for kind, p in s["plans"].items():
        ld = p.get("logdet", {}).get("exact")
        print(
            f"{kind} plan: log det F exact {ld} (equal to logged: {p.get('logdet_equal_logged')})"
        )
    adv = s["adversary"]
    if adv.get("available"):
        e = adv["mle"].get("error_uniform")
        err = (
            ""
            if e is None
            else f": TV(mu) {e['tv_policy']:.3f}, TV(P) {e['tv_P']:.3f} (summed over rows)"
        )
        print(f"adversary MLE from {adv['n_samples']} closed-loop epochs{err}")
        la = s.get("listening_adversary")
        if la is not None:  # docs/intercept.md
            same = la["classified_matches_log"] and la["estimate_max_abs_diff_vs_log"] == 0
            how = "exactly as logged" if same else "DIFFERS from the log"
            print(
                f"listening adversary (EM from {la['n_epochs']} listened epochs): TV(mu) "
                f"{la['error']['tv_policy']:.3f}, TV(P) {la['error']['tv_P']:.3f}; "
                f"recomputed from the file {how}"
            )
        mr = adv.get("misreading", {})
        if "em" in mr:
            e1, e2 = mr["mle_on_misread"].get("error_uniform"), mr["em"].get("error_uniform")
            if e1 is not None and e2 is not None:
                print(
                    f"misreading adversary (SINR noise {mr['sinr_noise_db']} dB, action "
                    f"confusion {mr['action_confusion']}): MLE on misread labels TV(mu) "
                    f"{e1['tv_policy']:.3f}, EM TV(mu) {e2['tv_policy']:.3f} (summed over states) "
                    f"(converged {mr['em']['info']['converged']})"
                )
    chk = s["run_summary_check"]
    if chk.get("available"):
        bad = [k for k, c in chk["checks"].items() if not c["equal"]]
        print(
            "run summary reproduced exactly"
            if not bad
            else f"differs from the run's summary: {', '.join(bad)}"
        )
    else:
        print(f"run summary check: {chk.get('reason')}")
    ts = s.get("truth_scoring", {})
    if ts.get("available"):
        st = ts["stats"]
        print(
            f"tracks against truth (c = {ts['cutoff_m']:g} m, p = {ts['order']:g}, "
            f"{st['n_epochs']} epochs): OSPA mean {st['ospa_m']['mean']:.0f} m, GOSPA mean "
            f"{st['gospa_m']['mean']:.0f} m, completeness {st['completeness']:.2f}, "
            f"{st['false_tracks_per_epoch']:.2f} false tracks per epoch"
        )
    for m in s["missing"]:
        print(f"missing: {m}")
    for m in sp["losses"]:
        print(f"lost: {m}")
    print(f"-> {args.out}")
    if args.strict:
        failed = strict_failures(s)
        for f in failed:
            print(f"mfrsim replay --strict: {f}", file=sys.stderr)
        if failed:
            return EXIT_FAILED
    return EXIT_OK


def strict_failures(summary: dict) -> list[str]:
    """Why ``--strict`` fails on a replay summary ([] = the log is whole and reproduces the
    run): any loss (damage, truncation, lost chunks or messages, a missing or damaged summary
    section, skipped messages, no run_end), no message at all, no /run/summary to check
    against, or a number that differs from it."""
    sp = summary["span"]
    out = list(sp["losses"])
    if sp["messages"] == 0 and not any("no message" in m for m in out):
        out.append("no message recovered")
    chk = summary["run_summary_check"]
    if not chk.get("available"):
        out.append(f"run summary check not possible: {chk.get('reason')}")
    elif not chk["all_equal"]:
        bad = [k for k, c in chk["checks"].items() if not c["equal"]]
        out.append(f"differs from the run's summary: {', '.join(bad)}")
    return out
