"""The bringup's handling of a node that finished but does not exit (no ROS needed)."""

from __future__ import annotations

import os
import sys
import time

from gra_sil.bringup import EXIT_GRACE_S, _Proc, _stop_hung_nodes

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
        "plant": _Proc("plant", [sys.executable, "-c", "pass"], dict(os.environ),
                       tmp_path / "plant.log"),
        "faults": _Proc("faults", [sys.executable, "-c", _STUCK], dict(os.environ),
                        tmp_path / "faults.log"),
        "observer": _Proc("observer", [sys.executable, "-c", "import time; time.sleep(120)"],
                          dict(os.environ), tmp_path / "observer.log"),
    }
    try:
        assert _wait_for(tmp_path / "faults.log", "up")
        procs["plant"].popen.wait(timeout=20)
        workers = list(procs)
        diagnostics = {"plant": {"final": "true"}, "faults": {"final": "true"},
                       "observer": {"final": "false"}}
        final_at: dict[str, float] = {}
        stopped: set[str] = set()
        warnings: list[str] = []
        _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings, now=100.0)
        assert final_at == {"plant": 100.0, "faults": 100.0} and not stopped and not warnings
        # Within the grace period nothing happens; after it only the finished, running node
        # stops, and the tracebacks of where it was stuck are in its log.
        _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings,
                         now=100.0 + EXIT_GRACE_S - 0.1)
        assert not stopped
        _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings,
                         now=100.0 + EXIT_GRACE_S + 0.1)
        assert stopped == {"faults"}
        assert procs["faults"].poll() is not None and procs["observer"].poll() is None
        assert len(warnings) == 1, warnings
        assert "'faults'" in warnings[0] and "SIGKILL" in warnings[0]  # SIGTERM was ignored
        assert str(tmp_path / "faults.log") in warnings[0]
        assert "stuck_in_shutdown" in (tmp_path / "faults.log").read_text()
        # Asked again, nothing more happens.
        _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings, now=300.0)
        assert len(warnings) == 1
    finally:
        for proc in procs.values():
            proc.popen.kill()
            proc.stop()
