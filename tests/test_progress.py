"""The one progress display: a live bar on a terminal, whole lines every few seconds in a log."""

from __future__ import annotations

import io
import re

import pytest

from gra_analysis.progress import Progress


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty


def _plain(text: str) -> str:
    """``text`` without terminal control sequences."""
    return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", text)


def test_a_terminal_gets_a_bar_with_count_rate_eta_failures_and_lines_above_it():
    term = _Stream(tty=True)
    with Progress(20, "campaign", unit="runs", every_s=0.0, stream=term) as bar:
        assert bar.tty
        for i in range(5):
            bar.advance(failed=int(i == 2), status="running: a/ftc")
        bar.print("  [5/20] a/ftc done")
    out = _plain(term.getvalue())
    assert "5/20" in out and "runs/s" in out and "ETA" in out and "1 failed" in out
    assert "running: a/ftc" in out
    assert "  [5/20] a/ftc done" in out
    assert "\x1b[" in term.getvalue()  # redrawn in place, not printed line after line


def test_a_log_gets_whole_lines_at_its_own_pace_and_a_last_line():
    log = _Stream(tty=False)
    with Progress(10, "sweep", unit="runs", plain_every_s=3600.0, stream=log) as bar:
        assert not bar.tty
        for _ in range(10):
            bar.advance()
        bar.print("a result line")
    lines = log.getvalue().splitlines()
    # The first update is due at once, the next one only after an hour; close adds the last.
    assert lines[0].startswith("sweep: 1/10 (10 %)")
    assert lines[1] == "a result line"
    assert lines[2].startswith("sweep: 10/10 (100 %)") and "ETA 0:00" in lines[2]
    assert len(lines) == 3
    assert "\x1b[" not in log.getvalue() and "\r" not in log.getvalue()


def test_a_log_may_get_no_status_lines_but_the_last():
    log = _Stream(tty=False)
    bar = Progress(3, "replay", plain_every_s=None, stream=log)
    bar.update(2, status="x")
    assert log.getvalue() == ""
    bar.close()
    bar.close()  # idempotent
    assert log.getvalue().startswith("replay: 2/3 (67 %)")
    assert log.getvalue().count("\n") == 1


def test_disabled_prints_nothing_at_all():
    quiet = _Stream(tty=True)
    with Progress(4, "x", enabled=False, stream=quiet) as bar:
        bar.advance()
        bar.print("y")
        assert not bar.due() and not bar.tty
    assert quiet.getvalue() == ""


def test_an_unknown_total_shows_a_count_without_time_left():
    log = _Stream(tty=False)
    with Progress(None, "play", unit="messages", plain_every_s=0.0, stream=log) as bar:
        bar.update(1500)
    assert log.getvalue().splitlines()[0].startswith("play: 1,500  ")
    assert "ETA" not in log.getvalue()


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"total": -1}, "total"), ({"every_s": -1.0}, "every_s"),
    ({"plain_every_s": float("nan")}, "plain_every_s"),
])
def test_bad_arguments_are_refused_naming_them(kwargs, field):
    args = {"total": 1, **kwargs}
    with pytest.raises(ValueError, match=field):
        Progress(args.pop("total"), "x", stream=_Stream(False), **args)


def test_the_rate_right_after_the_first_item_is_counted_from_the_start():
    bar = Progress(10, "x", stream=_Stream(False), plain_every_s=None)
    bar._started -= 2.0  # two seconds of start-up before the first item
    bar.advance()
    # One item in two seconds, not one item in the instant since it was done.
    assert 0.3 < bar.rate() < 0.6
    bar.close()
