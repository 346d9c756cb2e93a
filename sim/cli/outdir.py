"""Output folders of the commands: never overwritten silently, never half-written.

One rule for ``run``, ``paper``, ``replay``, ``mask`` and ``stap`` (``--out DIR``; docs/cli.md):

* DIR missing or empty: the command writes there. DIR non-empty: refused (exit 2, before any
  work) unless ``--force``, which replaces DIR's contents — but only once the new output is
  complete.
* The command writes into a temporary folder beside DIR, ``.DIR.partial-XXXXXXXX`` (same
  filesystem, so the final move is one ``rename``), and moves it in place when complete.
  A failed, interrupted or killed command therefore never mixes its files with an older
  output: DIR is either the old output, untouched, or the new one, whole. Its partial
  files (a run's readable ``run.mcap``) stay in the temporary folder, whose name is printed
  on stderr when the command fails and, for long commands, when the work starts (a
  SIGKILL cannot print).
* DIR must not contain an input of the command (``replay --out`` the run folder it reads,
  or ``run --force --out`` the folder of its scenario file): the new output would replace it.

``study`` resumes in place instead (:func:`check_study_dir`).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path

from sim.errors import InputError

PARTIAL = ".partial-"


def _non_empty(d: Path) -> bool:
    return d.is_dir() and any(d.iterdir())


def _contains(folder: Path, path: Path) -> bool:
    folder, path = folder.resolve(), path.resolve()
    return path == folder or folder in path.parents


def _check_target(target: Path, force: bool, inputs: Iterable[Path | None], what: str) -> None:
    if target.exists() and not target.is_dir():
        raise InputError(f"--out {target}: exists and is not a directory")
    for inp in inputs:
        if inp is not None and _contains(target, Path(inp)):
            raise InputError(
                f"--out {target}: holds this command's input {inp}; the new {what} would "
                f"replace it; choose another folder (e.g. --out {target / what})"
            )
    if _non_empty(target) and not force:
        raise InputError(
            f"--out {target}: the folder exists and is not empty (an earlier {what}?); "
            "choose another folder, or pass --force to replace it once the new "
            f"{what} is complete"
        )


class StagedOutput:
    """A command's output folder, written in a temporary folder beside it (module doc).

    ``StagedOutput(target, force=..., inputs=(...), what="run")`` checks the target (raises
    InputError, exit 2) and creates the temporary folder :attr:`path`; the command writes
    there; :meth:`commit` moves it to ``target``; :meth:`keep` leaves it and says where.
    """

    def __init__(
        self,
        target: str | os.PathLike[str],
        *,
        force: bool = False,
        inputs: Iterable[Path | None] = (),
        what: str = "output",
    ) -> None:
        self.target = Path(target)
        self.what = what
        _check_target(self.target, force, inputs, what)
        parent = self.target.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path = Path(tempfile.mkdtemp(dir=parent, prefix=f".{self.target.name}{PARTIAL}"))
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.path, 0o777 & ~umask)  # mkdtemp's 0700 would outlive the move
        except OSError as exc:
            raise InputError(
                f"--out {self.target}: cannot create the directory: {exc.strerror or exc}"
            ) from None
        self.done = False

    def commit(self) -> Path:
        """Move the finished output to the target (replacing an old one) and return it."""
        old = None
        if self.target.is_dir():
            if _non_empty(self.target):
                old = Path(
                    tempfile.mkdtemp(dir=self.path.parent, prefix=f".{self.target.name}.old-")
                )
                os.rmdir(old)
                os.rename(self.target, old)
            else:
                os.rmdir(self.target)
        os.rename(self.path, self.target)
        self.done = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.target

    def keep(self, command: str) -> None:
        """The command failed: leave the partial output (or remove an empty one) and say so."""
        if self.done or not self.path.exists():
            return
        if not any(self.path.iterdir()):
            self.path.rmdir()
            return
        print(
            f"mfrsim {command}: the partial {self.what} is kept in {self.path} "
            f"({self.target} is unchanged)",
            file=sys.stderr,
        )

    def announce(self, command: str) -> None:
        """Say where a long command writes, before the work (a SIGKILL cannot print later)."""
        print(
            f"mfrsim {command}: writing into {self.path}, moved to {self.target} when complete",
            file=sys.stderr,
        )


def check_study_dir(out: str | os.PathLike[str], *, force: bool) -> None:
    """``study --out DIR``: a study's own folder (it has ``points/``) is resumed in place; any
    other non-empty folder is refused unless ``--force``, which empties it first."""
    d = Path(out)
    if d.exists() and not d.is_dir():
        raise InputError(f"--out {d}: exists and is not a directory")
    if not _non_empty(d):
        return
    if force:
        for child in d.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
        return
    if not (d / "points").is_dir():
        raise InputError(
            f"--out {d}: the folder is not empty and holds no study (no points/); choose "
            "another folder, or pass --force to empty it first"
        )
