"""Argument types shared by the subcommands: integers range-checked at parse time.

``argparse`` calls the type on the text; an ``ArgumentTypeError`` becomes its usual clean
``usage: ... error: argument --seed: ...`` message and exit code 2, before any work and
before numpy ever sees the value (``--seed -1`` used to end in a numpy traceback).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: seeds are 63-bit: the range of ``run.seed`` in the scenario schema
SEED_MAX = 2**63 - 1
#: counts (epochs, starts, trials, workers): the schema's bound on epoch counts
COUNT_MAX = 10_000_000


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: the text as an integer in ``lo..hi`` (``hi`` None: no upper
    bound), else ``ArgumentTypeError`` naming the value and the range."""

    rule = f">= {lo}" if hi is None else f"in {lo}..{hi}"

    def parse(text: str) -> int:
        try:
            v = int(text.strip())
        except ValueError:
            shown = text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"
            raise argparse.ArgumentTypeError(f"{shown!r} is not an integer") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{v} must be an integer {rule}")
        return v

    parse.__name__ = f"integer {rule}"  # argparse names the type in some messages
    return parse


def seed(text: str) -> int:
    """A seed: an integer in 0..2**63 - 1."""
    return int_range(0, SEED_MAX)(text)


def count(lo: int = 1) -> Callable[[str], int]:
    """A count: an integer in ``lo``..COUNT_MAX."""
    return int_range(lo, COUNT_MAX)


def add_force_argument(parser: argparse.ArgumentParser) -> None:
    """``--force``: replace a non-empty ``--out`` folder (sim.cli.outdir)."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace a non-empty --out folder (only once the new output is complete; "
        "without it a non-empty folder is refused)",
    )
