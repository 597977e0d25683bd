"""The supervisor without ROS: a node that finished but does not exit, progress, diagnostics."""

from __future__ import annotations

import io
import os
import sys
import time

import pytest

from gra_sil.progress import ProgressLine
from gra_sil.supervisor import EXIT_GRACE_S, ExitWatchdog, NodeProcess

# Stands in for a node stuck on its way out: it dumps tracebacks on SIGUSR1 as run_node
# arranges, and ignores SIGTERM.
_STUCK = """
import faulthandler, signal, time
faulthandler.register(signal.SIGUSR1, all_threads=True)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("up", flush=True)
def stuck_in_shutdown():
    time.sleep(120)
stuck_in_shutdown()
"""


def _wait_for(path, text, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.05)
    return False


def test_a_node_still_running_after_its_final_report_is_stopped_and_named(tmp_path):
    procs = {
        "plant": NodeProcess("plant", [sys.executable, "-c", "pass"], os.environ,
                             tmp_path / "plant.log"),
        "faults": NodeProcess("faults", [sys.executable, "-c", _STUCK], os.environ,
                              tmp_path / "faults.log"),
        "observer": NodeProcess("observer", [sys.executable, "-c", "import time; time.sleep(120)"],
                                os.environ, tmp_path / "observer.log"),
    }
    try:
        assert _wait_for(tmp_path / "faults.log", "up")
        procs["plant"].popen.wait(timeout=20)
        watchdog = ExitWatchdog(procs, list(procs))
        diagnostics = {"plant": {"final": "true"}, "faults": {"final": "true"},
                       "observer": {"final": "false"}}
        watchdog.check(diagnostics, now=100.0)
        assert watchdog.final_at == {"plant": 100.0, "faults": 100.0}
        assert not watchdog.stopped and not watchdog.warnings
        # Within the grace period nothing happens; after it only the finished, running node
        # stops, and the tracebacks of where it was stuck are in its log.
        watchdog.check(diagnostics, now=100.0 + EXIT_GRACE_S - 0.1)
        assert not watchdog.stopped
        watchdog.check(diagnostics, now=100.0 + EXIT_GRACE_S + 0.1)
        assert watchdog.stopped == {"faults"}
        warnings = watchdog.warnings
        assert procs["faults"].poll() is not None and procs["observer"].poll() is None
        assert len(warnings) == 1, warnings
        assert "'faults'" in warnings[0] and "SIGKILL" in warnings[0]  # SIGTERM was ignored
        assert str(tmp_path / "faults.log") in warnings[0]
        assert "stuck_in_shutdown" in (tmp_path / "faults.log").read_text()
        # Asked again, nothing more happens.
        watchdog.check(diagnostics, now=300.0)
        assert len(warnings) == 1
    finally:
        for proc in procs.values():
            proc.popen.kill()
            proc.stop()


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty


def test_the_progress_line_is_redrawn_on_a_terminal_and_printed_as_lines_elsewhere():
    term = _Stream(tty=True)
    line = ProgressLine(every_s=0.0, stream=term)
    line.status("  running: a/ftc, b/sof")
    line.status("  running: a/ftc")  # shorter: padded over the longer one
    line.line("  done")
    line.close()  # nothing open any more
    assert term.getvalue() == ("\r  running: a/ftc, b/sof\r  running: a/ftc       "
                               "\n  done\n")
    log = _Stream(tty=False)
    line = ProgressLine(every_s=0.0, plain_every_s=3600.0, stream=log)
    line.status("first")
    line.status("too soon")
    line.line("done")
    assert log.getvalue() == "first\ndone\n"
    quiet = _Stream(tty=True)
    line = ProgressLine(False, stream=quiet)
    line.status("x")
    line.line("y")
    assert quiet.getvalue() == "" and not line.due()
    with pytest.raises(ValueError, match="every_s"):
        ProgressLine(every_s=-1.0)


def test_diagnostic_values_decode_the_level_of_either_message_form():
    from types import SimpleNamespace as Ns

    from gra_contract.diagnostics import diagnostic_values

    kv = [Ns(key="step", value="12"), Ns(key="final", value="true")]
    assert diagnostic_values(Ns(values=kv, level=b"\x02")) == {
        "step": "12", "final": "true", "level": "2"}
    assert diagnostic_values(Ns(values=[], level=1)) == {"level": "1"}
