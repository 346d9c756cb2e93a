"""Progress display (sim.progress): plain periodic lines off a terminal, one bar per phase."""

from __future__ import annotations

import io
import time

from sim.progress import PhaseBars, PlainBar, progress_bar


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_lines_are_plain_and_periodic_even_without_updates():
    f = io.StringIO()
    bar = PlainBar(4, "replay", "step", file=f, interval_s=0.05)
    bar.update(1)
    time.sleep(0.3)  # one long step, no update: the timer still reports
    bar.update(3)
    bar.close()
    bar.close()  # idempotent
    lines = f.getvalue().splitlines()
    assert "\r" not in f.getvalue()
    assert len(lines) >= 3, lines  # >= 2 periodic lines in 0.3 s at 0.05 s, plus the last
    assert all(line.startswith("replay: ") for line in lines)
    assert "1/4 steps (25 %)" in lines[0] and "s left" in lines[0]
    assert lines[-1].startswith("replay: 4/4 steps (100 %), done in ")
    time.sleep(0.15)
    assert f.getvalue().splitlines() == lines  # closed: the timer has stopped


def test_progress_bar_picks_the_display_by_the_stream():
    assert isinstance(progress_bar(3, "x", file=io.StringIO()), PlainBar)
    tty = _Tty()
    with progress_bar(3, "x", "step", file=tty) as bar:
        assert not isinstance(bar, PlainBar)
        bar.update(3)
    assert "3/3" in tty.getvalue()
    off = progress_bar(3, "x", enabled=False, file=tty)
    off.update(1)
    off.close()


def test_phase_bars_draw_one_phase_at_a_time_and_close_each(monkeypatch):
    made = []

    class Rec:
        def __init__(self, total, desc, unit, **kw):
            self.total, self.desc, self.unit, self.n, self.closed = total, desc, unit, 0, 0
            made.append(self)

        def update(self, n=1):
            assert not self.closed
            self.n += n

        def close(self):
            self.closed += 1

    monkeypatch.setattr("sim.progress.progress_bar", Rec)
    bars = PhaseBars(units={"plans": "step"})
    warm, explore = bars("warm-up", 2), bars("exploration", 3)  # announced together
    assert made == []  # nothing drawn before the first tick
    warm()
    warm()
    assert [(b.desc, b.n, b.closed) for b in made] == [("warm-up", 2, 1)]
    explore()
    plans = bars("plans", 4)
    plans()  # a phase that starts before the last one completed closes it
    bars.close()
    assert [(b.desc, b.unit, b.n, b.closed) for b in made] == [
        ("warm-up", "epoch", 2, 1),
        ("exploration", "epoch", 1, 1),
        ("plans", "step", 1, 1),
    ]
