"""One progress line on stderr: rewritten in place on a terminal, printed now and then elsewhere.

``gra-sil run`` and ``gra-sil reproduce`` both show how far they are on one line that a
terminal redraws with ``\\r``; into a log file (or a pipe) the same status goes as whole lines
at a slower rate, or not at all, since a file cannot redraw a line.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class ProgressLine:
    """A status line that is redrawn in place, and whole lines printed below it.

    Parameters
    ----------
    enabled : bool
        False makes every method do nothing (``--quiet``).
    every_s : float
        Least time between two status lines on a terminal (0: every one is drawn).
    plain_every_s : float or None
        The same when the stream is not a terminal; ``None`` shows no status lines there.
    stream : text stream, optional
        Default ``sys.stderr``.

    Raises
    ------
    ValueError
        If an interval is negative or not a number.
    """

    def __init__(self, enabled: bool = True, *, every_s: float = 0.5,
                 plain_every_s: float | None = 5.0, stream: TextIO | None = None) -> None:
        for label, value in (("every_s", every_s), ("plain_every_s", plain_every_s)):
            if value is not None and not value >= 0:
                raise ValueError(f"{label}: must be >= 0 s, got {value:g}")
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        #: Whether the status line is redrawn in place (the stream is a terminal).
        self.tty = enabled and self.stream.isatty()
        self._every = every_s if self.tty else plain_every_s
        self._last = -math.inf
        # Width of the status line on screen, 0 when none is open: a shorter status is padded
        # to it so no tail of the longer one is left behind.
        self._width = 0

    def due(self) -> bool:
        """Whether :meth:`status` would show a line now (to skip building one that is not)."""
        return (self.enabled and self._every is not None
                and time.monotonic() - self._last >= self._every)

    def status(self, text: str) -> None:
        """Show ``text`` as the current status if :meth:`due`."""
        if not self.due():
            return
        self._last = time.monotonic()
        if self.tty:
            padded = text.ljust(self._width)
            self._width = len(padded)
            print("\r" + padded, end="", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)

    def line(self, text: str) -> None:
        """Print ``text`` as a line of its own, below the status line if one is open."""
        if not self.enabled:
            return
        self.close()
        print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """End an open status line, so that what is printed next starts on a line of its own."""
        if self._width:
            self._width = 0
            print(file=self.stream, flush=True)
