"""Progress display of the commands (stderr only; never in any output file).

:func:`progress_bar` gives a tqdm bar when stderr is a terminal and, when it is not (a log
file, a pipe, CI), a :class:`PlainBar` that prints a plain line every ``interval_s``
seconds and one when it closes — no ``\\r`` redraws that fill a log with one long line.
Both have ``update(n)``, ``set_description(text)`` and ``close()`` and work as context
managers. :class:`PhaseBars` runs one bar per phase of a command, opening a phase's bar
when its first step is done and closing it when the phase is complete or the next begins,
so that exactly one bar is live and every finished bar is closed cleanly.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import IO, Any

from tqdm import tqdm

#: seconds between two lines of a PlainBar
PLAIN_INTERVAL_S = 10.0


class PlainBar:
    """Plain lines ``DESC: n/total UNITs (p %), T s elapsed, ~S s left`` every ``interval_s``
    seconds (from a timer thread, also while a long step makes no update) and
    ``DESC: ..., done in T s`` at :meth:`close`; for a non-terminal stderr."""

    def __init__(
        self,
        total: int | None,
        desc: str,
        unit: str,
        *,
        file: IO[str] | None = None,
        interval_s: float = PLAIN_INTERVAL_S,
        initial: int = 0,
    ) -> None:
        self.total, self.desc, self.unit = total, desc, unit
        self.file = file if file is not None else sys.stderr
        self.interval_s = interval_s
        self.n = initial
        self.t0 = time.monotonic()
        self.closed = False
        self._stop = threading.Event()
        # the lines come from a timer, so a long step without updates still shows its life
        threading.Thread(target=self._periodic, name="mfrsim-progress", daemon=True).start()

    def _periodic(self) -> None:
        while not self._stop.wait(self.interval_s):
            print(self._line(), file=self.file, flush=True)

    def _line(self, done: bool = False) -> str:
        el = time.monotonic() - self.t0
        if self.total:
            head = f"{self.n}/{self.total} {self.units} ({100 * self.n / self.total:.0f} %)"
        else:
            head = f"{self.n} {self.units}"
        tail = f"done in {el:.1f} s" if done else f"{el:.0f} s elapsed"
        if not done and self.total and 0 < self.n < self.total:
            tail += f", ~{el * (self.total - self.n) / self.n:.0f} s left"
        return f"{self.desc}: {head}, {tail}"

    @property
    def units(self) -> str:
        return self.unit if self.unit.endswith("s") else f"{self.unit}s"

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_description(self, desc: str, refresh: bool = True) -> None:
        self.desc = desc

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._stop.set()
            print(self._line(done=True), file=self.file, flush=True)

    def __enter__(self) -> PlainBar:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress_bar(
    total: int | None,
    desc: str,
    unit: str = "it",
    *,
    enabled: bool = True,
    file: IO[str] | None = None,
    initial: int = 0,
    leave: bool = True,
) -> Any:
    """A bar on stderr: tqdm on a terminal, :class:`PlainBar` elsewhere, a disabled tqdm
    (does nothing) when not ``enabled``."""
    file = file if file is not None else sys.stderr
    if not enabled:
        return tqdm(total=total, disable=True)
    if getattr(file, "isatty", lambda: False)():
        return tqdm(total=total, desc=desc, unit=unit, file=file, initial=initial, leave=leave)
    return PlainBar(total, desc, unit, file=file, initial=initial)


class PhaseBars:
    """One bar per phase; ``bars(name, n)`` returns the phase's tick (the signature of
    :data:`sim.analysis.run.Progress`). A phase's bar opens at its first tick (so phases
    announced together do not draw together) and closes after its n-th tick, or when
    another phase ticks, or at :meth:`close`."""

    def __init__(
        self, *, enabled: bool = True, unit: str = "epoch", units: dict[str, str] | None = None
    ) -> None:
        self.enabled, self.unit, self.units = enabled, unit, dict(units or {})
        self.current: Any = None
        self.current_name: str | None = None

    def __call__(self, name: str, n: int) -> Callable[[], None]:
        unit = self.units.get(name, self.unit)

        def tick() -> None:
            if self.current_name != name:
                self.close()
                self.current_name = name
                self.current = progress_bar(n, name, unit, enabled=self.enabled)
            self.current.update(1)
            if self.current.n >= n:
                self.close()

        return tick

    def close(self) -> None:
        if self.current is not None:
            self.current.close()
        self.current, self.current_name = None, None
