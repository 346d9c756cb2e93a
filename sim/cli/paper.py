"""``mfrsim paper --out DIR [--quick]``: reproduce the paper's numerical section (Sec. V).

Writes into DIR the PNGs, CSVs and summary.json of :func:`sim.paper.experiments.run_paper` (Fig.
FIMvPert, Table "Masked Sensing Plan", Figs. StateAction and TransMat, Fig. Comparison);
docs/paper-comparison.md sets them beside the paper's. The default objective is the
library's gamma * log det F (exact form); ``--fisher literal`` runs Algorithms 1 and 2 on
the equations as printed. Timing goes to stderr only, never into the summary.

Failed checks are printed last as WARNING lines and kept in summary.json's ``warnings``.
Exit code 1 if one of our solvers (CCP, Algorithm 1, Algorithm 2) did not converge or a
block coordinate descent was not monotone; the paper-style SLSQP baseline not converging
is a warning (exit 1 only with ``--strict``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tqdm import tqdm

from sim import paper
from sim.analysis.checks import ResultWarning, exit_code, print_warnings
from sim.cli.args import add_force_argument, seed
from sim.cli.outdir import StagedOutput
from sim.errors import InputError

HELP = "reproduce the paper's Sec. V: figures, the masked-plan table, CSV and a JSON summary"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="DIR",
        help="output directory (created if missing; a non-empty one is refused unless --force)",
    )
    add_force_argument(parser)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="small grids and few repetitions (every output; under a minute)",
    )
    parser.add_argument(
        "--fisher",
        choices=("exact", "paper", "literal"),
        default="exact",
        help="Fisher term of Algorithms 1 and 2: the library's log det F "
        "(exact, default; or the paper's eq:detFIM1 form) or the equations' "
        "terms as printed (literal)",
    )
    parser.add_argument("--seed", type=seed, default=2024, help="root seed (default 2024)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 on any warning, also the SLSQP baseline's non-convergence",
    )


def run(args: argparse.Namespace) -> int:

    out: Path = args.out
    try:
        make = paper.quick_config if args.quick else paper.PaperRunConfig
        cfg = make(fisher=args.fisher, seed=args.seed)
    except ValueError as exc:
        raise InputError(str(exc)) from exc
    stage = StagedOutput(out, force=args.force, what="paper output")
    stage.announce("paper")
    show = not args.no_progress and sys.stderr.isatty()
    bar = tqdm(
        total=cfg.n_tasks(),
        file=sys.stderr,
        disable=not show,
        unit="task",
        desc="paper",
        leave=False,
    )

    def tick(section: str) -> None:
        bar.set_description(section, refresh=False)
        bar.update(1)

    t0 = time.perf_counter()
    try:
        summary = paper.run_paper(stage.path, cfg, tick=tick)
    except BaseException:
        stage.keep("paper")
        raise
    finally:
        bar.close()
    stage.commit()
    elapsed = time.perf_counter() - t0
    for name in paper.OUTPUTS:
        print(f"wrote {out / name}")
    print(
        f"Algorithm 1 runs converged: {summary['state_action']['all_converged']}, "
        f"monotone: {summary['state_action']['all_monotone']}"
    )
    print(
        f"Algorithm 2 runs converged: {summary['transition']['all_converged']}, "
        f"monotone: {summary['transition']['all_monotone']}"
    )
    print(f"elapsed {elapsed:.1f} s", file=sys.stderr)
    warnings = [ResultWarning(**w) for w in summary["warnings"]]
    print_warnings("mfrsim paper", warnings)
    return exit_code(warnings, strict=args.strict)
