"""One progress display for every long command: a ``rich`` bar on a terminal, lines in a log.

``gra-sil run``, ``reproduce``, ``sweep``, ``replay`` of many bags and ``campaign`` all show
how far they are in the same way.  On a terminal that is a live bar (done/total, rate, time
left, failures and a short status), redrawn by ``rich``; into a file or a pipe, where a line
cannot be redrawn, the same facts go out as one whole line every few seconds (CI logs), and a
last line when the work ends.

The bar is refreshed from the caller's thread only, when something changed and at most every
``every_s`` seconds: no refresh thread is started, so a run's supervisor loop keeps its timing.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    """``75.3`` -> ``"1:15"``; unknown -> ``"?"``."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """How far a long piece of work is: ``done / total``, the rate, the time left, failures.

    Use it as a context manager (or call :meth:`close`), and report with :meth:`advance` (one
    more item done) or :meth:`update` (an absolute count, e.g. a run's step); whole lines of
    output go through :meth:`print` so that they land above the bar, not through it.

    Parameters
    ----------
    total : int or None
        Items to do; ``None`` when unknown (no bar, no time left).
    description : str
        What is being done, shown first.
    unit : str
        What an item is (``"runs"``, ``"steps"``), for the rate.
    enabled : bool
        False makes every method a no-op (``--quiet``).
    every_s : float
        Least time between two redraws of the bar on a terminal.
    plain_every_s : float or None
        Least time between two status lines when the stream is not a terminal; ``None``
        prints none there (only the closing line).
    stream : text stream, optional
        Default ``sys.stderr``.
    transient : bool
        Remove the bar from the terminal when it closes (for a command that then prints its
        own closing line).

    Raises
    ------
    ValueError
        If ``total`` is negative or an interval is negative or not a number.
    """

    def __init__(self, total: int | None, description: str, *, unit: str = "",
                 enabled: bool = True, every_s: float = 0.1,
                 plain_every_s: float | None = 10.0, stream: TextIO | None = None,
                 transient: bool = False) -> None:
        if total is not None and not total >= 0:
            raise ValueError(f"total: must be >= 0 items, got {total}")
        for label, value in (("every_s", every_s), ("plain_every_s", plain_every_s)):
            if value is not None and not value >= 0:
                raise ValueError(f"{label}: must be >= 0 s, got {value:g}")
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.total = total
        self.description = description
        self.unit = unit
        self.completed = 0
        self.failed = 0
        self.status = ""
        #: Whether a live bar is drawn (the stream is a terminal).
        self.tty = enabled and self.stream.isatty()
        self._every = every_s if self.tty else plain_every_s
        self._started = time.monotonic()
        # The rate is counted from the first item done, so that a slow start (a graph's
        # discovery, a cluster's workers) does not make the time left look longer than it is.
        self._first: tuple[float, int] | None = None
        self._transient = transient
        self._last = -math.inf
        self._closed = False
        self._bar = self._make_bar() if self.tty else None

    def _make_bar(self):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn
        from rich.progress import Progress as RichProgress

        console = Console(file=self.stream, highlight=False, force_terminal=True)
        bar = RichProgress(TextColumn("{task.description}"), BarColumn(bar_width=24),
                           MofNCompleteColumn(), TextColumn("{task.fields[facts]}"),
                           console=console, auto_refresh=False, transient=self._transient)
        bar.start()
        self._task = bar.add_task(self.description, total=self.total, facts="")
        return bar

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- reporting ---------------------------------------------------------------------------
    def due(self) -> bool:
        """Whether an update now would be shown (to skip building a status that is not)."""
        return (self.enabled and not self._closed and self._every is not None
                and time.monotonic() - self._last >= self._every)

    def advance(self, n: int = 1, *, failed: int = 0, status: str | None = None) -> None:
        """``n`` more items done, ``failed`` of them failed."""
        self.update(self.completed + n, failed=self.failed + failed, status=status)

    def update(self, completed: int | None = None, *, failed: int | None = None,
               status: str | None = None) -> None:
        """Set the count done (and failed), and the status text; shown if :meth:`due`."""
        if completed is not None:
            if self._first is None and completed > self.completed:
                self._first = (time.monotonic(), self.completed)
            self.completed = int(completed)
        if failed is not None:
            self.failed = int(failed)
        if status is not None:
            self.status = status
        if self.due():
            self._show()

    def print(self, text: str) -> None:
        """A whole line of output, above the bar."""
        if not self.enabled:
            return
        if self._bar is not None and not self._closed:
            self._bar.console.print(text, markup=False, highlight=False)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """Draw the final state once, and end the bar (idempotent)."""
        if self._closed:
            return
        if self.enabled and self._bar is None and self.completed:
            print(self.summary(), file=self.stream, flush=True)
        if self._bar is not None:
            self._show()
            self._bar.stop()
        self._closed = True

    # -- what is shown -----------------------------------------------------------------------
    def rate(self) -> float:
        """Items per second since the first one was done (from the start until that span is
        long enough to measure: at least one more item and half a second)."""
        now = time.monotonic()
        if self._first is not None:
            t0, n0 = self._first
            if self.completed - n0 >= 2 and now - t0 >= 0.5:
                return (self.completed - n0) / (now - t0)
        elapsed = now - self._started
        return self.completed / elapsed if elapsed > 0 else 0.0

    def remaining_s(self) -> float:
        """Estimated seconds to go (inf when unknown)."""
        rate = self.rate()
        if self.total is None or rate <= 0:
            return math.inf
        return max(self.total - self.completed, 0) / rate

    def facts(self) -> str:
        """Rate, time left (and in a log the time so far), failures and status, as one text."""
        unit = f" {self.unit}" if self.unit else ""
        parts = [f"{self.rate():,.1f}{unit}/s"]
        if self.total is not None:
            parts.append(f"ETA {_clock(self.remaining_s())}")
        if not self.tty:
            parts.append(f"elapsed {_clock(time.monotonic() - self._started)}")
        if self.failed:
            parts.append(f"{self.failed} failed")
        if self.status:
            parts.append(self.status)
        return "  ".join(parts)

    def summary(self) -> str:
        """The whole state on one line (what a log gets)."""
        if self.total:
            count = (f"{self.completed:,}/{self.total:,} "
                     f"({100.0 * self.completed / self.total:.0f} %)")
        else:
            count = f"{self.completed:,}"
        return f"{self.description}: {count}  {self.facts()}"

    def _show(self) -> None:
        self._last = time.monotonic()
        if self._bar is not None:
            self._bar.update(self._task, completed=self.completed, facts=self.facts())
            self._bar.refresh()
        else:
            print(self.summary(), file=self.stream, flush=True)
