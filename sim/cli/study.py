"""``mfrsim study FILE --out DIR``: run a parameter study (DESIGN §8, docs/studies.md)."""

from __future__ import annotations

import argparse
import os
import sys
import time

from sim.analysis.checks import ResultWarning, exit_code, print_warnings
from sim.cli.args import count
from sim.cli.outdir import check_study_dir
from sim.errors import EXIT_FAILED, InputError
from sim.study.execute import StudyRunError
from sim.study.replot import replot_study
from sim.study.runner import run_study
from sim.study.spec import StudyFileError

HELP = (
    "run a study: sweep scenario parameters and seeds -> empirical MDP -> masked plan -> adversary"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="study file (scenarios/studies/*.toml)")
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory (points/, results.csv, summary.json, plots/); "
        "rerunning into the same DIR resumes; another non-empty folder is refused "
        "unless --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="empty a non-empty --out folder first (no resume)",
    )
    parser.add_argument(
        "--workers",
        type=count(0),
        default=None,  # the number of CPUs; None tells --replot it was not given
        metavar="N",
        help="worker processes (default: number of CPUs; 0: run in this process, no pool)",
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on Dask: a scheduler address, or 'local' for a LocalCluster "
        "of --workers processes (needs the 'dask' extra)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the study's [quick] variant: few points, one seed, short phases",
    )
    parser.add_argument(
        "--batch-size",
        type=count(1),
        default=None,
        metavar="B",
        help="tasks per submitted batch (default: guided sizes, whole points where they fit)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--replot",
        action="store_true",
        help="compute nothing: rewrite results.csv, summary.json, the dataset and plots/ "
        "of the finished study in --out from its points/ (with --quick: its quick variant)",
    )
    parser.add_argument(
        "--partial",
        action="store_true",
        help="with --replot: write the report even when fewer than half of the study's tasks "
        "have a stored result (by default refused)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 on any warning (e.g. a fitted chi or K_i at a bound), not only on "
        "failed tasks",
    )


def run(args: argparse.Namespace) -> int:
    # one BLAS thread per worker: set before any worker starts (and before numpy, if possible)
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"

    if args.replot:
        return _replot(args)
    if args.partial:
        raise InputError("--partial only applies to --replot")
    check_study_dir(args.out, force=args.force)
    if args.workers is None:
        args.workers = os.cpu_count() or 1
    if args.workers == 0 and args.dask:
        raise InputError("--workers 0 runs in this process and cannot be combined with --dask")
    t0 = time.perf_counter()
    try:
        res = run_study(
            args.file,
            args.out,
            workers=args.workers,
            dask=args.dask,
            quick=args.quick,
            batch_size=args.batch_size,
            progress=not args.no_progress,
            plots=not args.no_plots,
        )
    except StudyFileError as exc:
        raise InputError(str(exc)) from None
    except StudyRunError as exc:
        print(f"mfrsim study: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    dt = time.perf_counter() - t0
    o = res.outcome
    print(
        f"study {res.spec.name}: {len(res.summary['points'])} points, "
        f"{res.summary['n_tasks']} tasks: {o.computed} computed, {o.reused} reused, "
        f"{len(o.failed)} failed ({dt:.1f} s)"
    )
    print(
        f"wrote {args.out}/results.csv, summary.json, dataset.npz/.json"
        + ("" if args.no_plots else ", plots/")
    )
    rep = res.summary["replication"]
    if rep["target_half_width"]:
        print(
            f"replication: {res.rounds} round(s), {rep['seeds_per_point']} seeds per point; "
            f"every target half-width reached: {rep['targets_reached']}"
        )
    _print_findings(res.summary)
    for key, tb in list(o.failed.items())[:3]:
        print(f"task {key} failed:\n{tb}", file=sys.stderr)
    warnings = [ResultWarning(**w) for w in res.summary.get("warnings", [])]
    print_warnings("mfrsim study", warnings)
    return EXIT_FAILED if o.failed else exit_code(warnings, strict=args.strict)


def _print_findings(summary: dict) -> None:
    for line in summary["findings"]:
        print(line)
    for check in summary["checks"].values():
        print(check["text"])


def _replot(args: argparse.Namespace) -> int:
    """--replot: the report of the study in --out from its stored points; nothing runs."""
    given = ("force", "no_plots", "dask", "workers", "batch_size")
    clash = [f for f in given if getattr(args, f) not in (None, False)]
    if clash:
        flag = "--" + clash[0].replace("_", "-")
        raise InputError(f"--replot computes nothing and writes the plots: drop {flag}")
    try:
        res = replot_study(args.file, args.out, quick=args.quick, partial=args.partial)
    except StudyFileError as exc:
        raise InputError(str(exc)) from None
    except StudyRunError as exc:
        raise InputError(str(exc)) from None
    s = res.summary
    print(
        f"study {res.spec.name}: replotted {s['n_done']} of {s['n_tasks']} tasks "
        f"({res.spec.seeds_per_point} seeds per point) from {args.out}/points; nothing computed"
    )
    print(f"wrote {args.out}/results.csv, summary.json, dataset.npz/.json, plots/")
    warnings = [ResultWarning(**w) for w in s.get("warnings", [])]
    _print_findings(s)
    print_warnings("mfrsim study", warnings)
    return exit_code(warnings, strict=args.strict)
