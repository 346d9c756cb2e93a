"""User-facing errors and the exit codes of the ``mfrsim`` command (DESIGN §8).

Every layer of ``sim`` raises these; the CLI (:mod:`sim.cli`) turns them into a message and
an exit code, so no lower module imports the CLI.

Exit codes (all subcommands):
  0  success
  1  the work ran but failed (solver did not converge, a run died, a check failed)
  2  bad usage or bad input (unknown option, invalid scenario, unreadable file)
"""

from __future__ import annotations

from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class InputError(Exception):
    """Bad user input; the message names the file, field and bad value. Exit code 2."""


class ReplayError(ValueError):
    """The file cannot be replayed (not MCAP, not an mfrsim run log)."""


class StudyFileError(ValueError):
    """A study file is malformed; the message names the file, the key and the bad value."""


def study_file_error(path: Path, key: str, msg: str) -> StudyFileError:
    """``study <file>: <key>: <msg>``, the form of every study-file error."""
    return StudyFileError(f"study {path.name}: {key}: {msg}")


class StudyRunError(RuntimeError):
    """The study could not be run (backend unavailable, bad output directory)."""
