"""The bringup's child processes: one node (or container) each, logging to its file, stopped
with the bringup.

Used by :class:`gra_sil.supervisor.Supervisor` for the run's processes, and by ``gra-sil node``
and the live view for the processes they start.
"""

from __future__ import annotations

import functools
import os
import re
import signal
import subprocess
from collections import deque
from collections.abc import Mapping
from pathlib import Path

from gra_ros.realtime import normal_scheduling
from gra_sil.endings import KILL_WAIT_S

#: The last line of a Python traceback: ``RuntimeError: ...``.
_EXCEPTION_LINE = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit)\b")


class NodeProcess:
    """One node's process, its output going to ``log_path``; it dies with the bringup."""

    def __init__(self, name: str, cmd: list[str], env: Mapping[str, str],
                 log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("wb")
        self.popen = subprocess.Popen(
            cmd, env=dict(env), stdout=self._log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True,
            preexec_fn=functools.partial(child_setup, os.getpid()),
        )

    def poll(self) -> int | None:
        return self.popen.poll()

    def tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of the log."""
        self._log.flush()
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(deque(text, maxlen=lines))

    def error_line(self) -> str:
        """The log's last error line: ``error: ...`` or a traceback's ``SomeError: ...``."""
        for line in reversed(self.tail(60).splitlines()):
            line = line.strip()
            if line.startswith("error:") or _EXCEPTION_LINE.match(line):
                return line[:300]
        return ""

    def send(self, sig: int) -> None:
        """Send ``sig`` unless the process has exited."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
            except OSError:  # exited meanwhile
                pass

    def stop(self, sig: int = signal.SIGTERM, wait: float = 5.0) -> int | None:
        """Send ``sig`` unless it has exited, SIGKILL it after ``wait`` s; its exit status."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
                self.popen.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=KILL_WAIT_S)
        self._log.close()
        return self.popen.returncode


def child_setup(parent: int) -> None:
    """In the child, before ``exec``: normal scheduling whatever the bringup runs at (a node
    takes its own real-time settings once built), and SIGTERM when the bringup dies, so no
    node outlives its run (Linux).

    If the bringup died before this ran (the signal would never come), stop at once.
    """
    normal_scheduling()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)
