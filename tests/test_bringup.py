"""The bringup's handling of a node that finished but does not exit (no ROS needed)."""

from __future__ import annotations

import signal

from gra_sil.bringup import EXIT_GRACE_S, _stop_hung_nodes


class _FakeProc:
    def __init__(self, running: bool) -> None:
        self.code = None if running else 0
        self.signals: list[int] = []

    def poll(self):
        return self.code

    def stop(self, sig=signal.SIGINT, wait=5.0):
        self.signals.append(sig)
        self.code = -sig
        return self.code


def test_a_node_still_running_after_its_final_report_is_stopped_and_named():
    procs = {"plant": _FakeProc(False), "faults": _FakeProc(True), "observer": _FakeProc(True)}
    workers = list(procs)
    diagnostics = {"plant": {"final": "true"}, "faults": {"final": "true"},
                   "observer": {"final": "false"}}
    final_at: dict[str, float] = {}
    stopped: set[str] = set()
    warnings: list[str] = []
    _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings, now=100.0)
    assert final_at == {"plant": 100.0, "faults": 100.0} and not stopped and not warnings
    # Within the grace period nothing happens; after it only the finished, running node stops.
    _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings,
                     now=100.0 + EXIT_GRACE_S - 0.1)
    assert not stopped
    _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings,
                     now=100.0 + EXIT_GRACE_S + 0.1)
    assert stopped == {"faults"}
    assert procs["faults"].signals == [signal.SIGTERM]
    assert procs["observer"].signals == [] and procs["plant"].signals == []
    assert len(warnings) == 1 and "'faults'" in warnings[0] and "SIGTERM" in warnings[0]
    # Asked again, it is not stopped twice.
    _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings, now=200.0)
    assert procs["faults"].signals == [signal.SIGTERM] and len(warnings) == 1
