"""The `mfrsim` command line (DESIGN §8).

Each subcommand lives in its own module under `sim.cli` and exposes
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.

Exit codes (all subcommands):
  0  success
  1  the work ran but failed (solver did not converge, a run died, a check failed)
  2  bad usage or bad input (unknown option, invalid scenario, unreadable file)
"""

from __future__ import annotations

import argparse
import importlib
import sys

from sim import __version__
from sim.errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, InputError

#: subcommand name -> module under sim.cli
COMMANDS: dict[str, str] = {
    "plan": "plan",
    "mask": "mask",
    "validate": "validate",
    "study": "study",
    "run": "run",
    "paper": "paper",
    "replay": "replay",
    "stap": "stap",
}

__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_OK", "InputError", "main"]


def build_parser() -> argparse.ArgumentParser:

    parser = argparse.ArgumentParser(
        prog="mfrsim",
        description="Multifunction-radar simulator: STAP, tracking, Fisher-masked MDP control.",
    )
    parser.add_argument("--version", action="version", version=f"mfrsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"sim.cli.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except InputError as exc:
        print(f"mfrsim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # an output that could not be written mid-run: no traceback
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"mfrsim {args.command}: failed:{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"mfrsim {args.command}: interrupted", file=sys.stderr)
        return 130
