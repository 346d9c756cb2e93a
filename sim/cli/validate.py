"""`mfrsim validate [SCENARIO] [--set KEY=VALUE ...] [--seed N] [--for COMMAND] [--print]`.

Checks a scenario file and its overrides against the scenario schema (``docs/scenarios.md``)
and prints either ``ok: <name>`` or every problem found, one per line, as
``SOURCE: KEY.PATH = VALUE: RULE``. ``--print`` writes the resolved scenario (defaults,
overrides and seed applied) as TOML to standard output; loading that output gives the same
scenario. ``--for run|plan|mask`` also applies the command's own rule (the control.model
it works on), so that validate accepts exactly what that command accepts.

Exit codes: 0 the scenario is valid; 2 it is not (or the file cannot be read), with the
report on standard error. (1 is not used by this command.)
"""

from __future__ import annotations

import argparse
import sys

from sim.errors import EXIT_OK, InputError
from sim.scenario.io import add_scenario_arguments, scenario_from_args, scenario_to_toml
from sim.scenario.model import COMMAND_MODEL, command_model_issue

HELP = "check a scenario file (all problems at once); --print shows the resolved scenario"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument(
        "--print",
        dest="print_resolved",
        action="store_true",
        help="print the resolved scenario as TOML",
    )
    parser.add_argument(
        "--for",
        dest="for_command",
        choices=sorted(COMMAND_MODEL),
        help="also check the rules of this command (the control.model it works on)",
    )
    parser.epilog = "exit codes: 0 valid, 2 invalid or unreadable (report on stderr)"


def run(args: argparse.Namespace) -> int:
    scenario = scenario_from_args(args)  # raises InputError (exit 2) with the full report
    if args.for_command is not None:
        issue = command_model_issue(scenario.control, args.for_command)
        if issue is not None:
            raise InputError(f"{args.scenario or '<default>'}: {issue}")
    if args.print_resolved:
        sys.stdout.write(scenario_to_toml(scenario))
    else:
        label = args.scenario if args.scenario is not None else "<default>"
        print(f"ok: {label} (scenario {scenario.name!r}, seed {scenario.seed})")
    return EXIT_OK
