"""Progress of long work, as the library reports it and a terminal shows it.

The library reports two things through one `progress` argument:

- events, one line each (``progress.event("iteration 3: mean marker distance 5.75 mm")``);
- counted steps of a task (``progress.step("bootstrap", 7, 20)``), which a terminal draws as a
  bar with the count, the rate and the time left.

`as_progress` accepts None (silent), a plain callable (it is told the events only) or an object
with ``event`` and ``step`` (`TerminalProgress`, or any other display).
"""

from __future__ import annotations

import sys
import time

__all__ = ["Silent", "as_progress", "TerminalProgress", "format_bar"]


class Silent:
    """Progress that shows nothing."""

    def event(self, message: str) -> None:
        pass

    def step(self, label: str, done: int, total: int) -> None:
        pass


class _Events(Silent):
    """Events go to a callable(message); steps are dropped."""

    def __init__(self, say):
        self._say = say

    def event(self, message: str) -> None:
        self._say(message)


def as_progress(progress) -> Silent:
    """The progress object behind a `progress` argument (None, callable(str), or event/step object)."""
    if progress is None:
        return Silent()
    if hasattr(progress, "event") and hasattr(progress, "step"):
        return progress
    if callable(progress):
        return _Events(progress)
    raise TypeError(f"progress must be None, a callable or an object with event() and step(), got {type(progress).__name__}")


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds < 3600 else f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def format_bar(label: str, done: int, total: int, elapsed: float, width: int = 80) -> str:
    """One bar line: label, bar, done/total, rate (per s) and time left, within `width` characters."""
    rate = done / elapsed if elapsed > 0 and done > 0 else 0.0
    left = (total - done) / rate if rate > 0 else None
    tail = f" {done}/{total} {rate:.1f}/s left {_clock(left) if left is not None else '?'}"
    bar_width = max(5, min(30, width - len(label) - len(tail) - 4))
    filled = int(bar_width * done / total) if total else bar_width
    line = f"{label} [{'#' * filled}{'.' * (bar_width - filled)}]{tail}"
    return line[: width - 1]


class TerminalProgress:
    """Events as lines and steps as one redrawn bar line on a terminal stream (stderr).

    A bar is drawn once its task has run `delay` seconds (short tasks never flicker), redrawn at
    most every `interval` seconds, and erased when its task completes or an event is printed
    (the event's line is printed, then the bar drawn again below it). With `bars` False only
    the events are printed (a stream that is not a terminal)."""

    def __init__(self, stream=None, *, bars: bool = True, delay: float = 0.5, interval: float = 0.1):
        self.stream = stream or sys.stderr
        self.bars, self.delay, self.interval = bars, delay, interval
        self._task = None  # (label, total, start time)
        self._shown = ""  # the bar line on screen ("" when none)
        self._drawn_at = 0.0

    def _erase(self) -> None:
        if self._shown:
            self.stream.write("\r\033[K")
            self._shown = ""

    def event(self, message: str) -> None:
        self._erase()
        self.stream.write(message + "\n")
        self.stream.flush()

    def step(self, label: str, done: int, total: int) -> None:
        if not self.bars:
            return
        now = time.monotonic()
        if self._task is None or self._task[0] != label or self._task[1] != total or done <= 0:
            self._erase()
            self._task = (label, total, now)
        if done >= total:
            self._erase()
            self.stream.flush()
            self._task = None
            return
        started = self._task[2]
        if now - started < self.delay or now - self._drawn_at < self.interval:
            return
        import shutil  # noqa: PLC0415 (on use: with bz2 and lzma, 5 ms of every command's start-up)

        width = shutil.get_terminal_size((80, 24)).columns
        self._shown = format_bar(label, done, total, now - started, width)
        self.stream.write("\r" + self._shown + "\033[K")
        self.stream.flush()
        self._drawn_at = now

    def close(self) -> None:
        self._erase()
        self.stream.flush()
