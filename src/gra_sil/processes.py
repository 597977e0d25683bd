"""The bringup's child processes: one node (or container) each, logging to its file, stopped
with the bringup.

Used by :class:`gra_sil.supervisor.Supervisor` for the run's processes, and by ``gra-sil node``
and the live view for the processes they start.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import signal
import subprocess
import sys
from collections import deque
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from gra_ros.realtime import normal_scheduling
from gra_sil import early
from gra_sil.endings import KILL_WAIT_S

#: The last line of a Python traceback: ``RuntimeError: ...``.
_EXCEPTION_LINE = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit)\b")


class NodeProcess:
    """One node's process, its output going to ``log_path``; it dies with the bringup.

    With ``fork``, inside :func:`fork_server` and with its environment, a command
    ``[sys.executable, "-m", module, ...]`` is run by a process forked from the fork server
    (which has the nodes' modules imported already) instead of a new interpreter: the same
    module, arguments, environment, log, session and parent-death signal, without each
    node's 0.4-0.5 s of imports.  Otherwise the command is started as it is.
    """

    def __init__(self, name: str, cmd: list[str], env: Mapping[str, str],
                 log_path: Path, fork: bool = False) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("wb")
        module = _forkable_module(cmd, env) if fork else None
        if module is not None:
            self.popen: subprocess.Popen | ForkedProcess = ForkedProcess(cmd, log_path)
        else:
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
    _prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)


def _prctl(option: int, arg: int | bytes) -> None:
    """``prctl(option, arg)`` (Linux); nothing where libc has no such call."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").prctl(option, arg)
    except OSError:
        pass


def _forkable_module(cmd: list[str], env: Mapping[str, str]) -> str | None:
    """The module of ``python -m module ...`` run by this interpreter, if the fork server
    runs with exactly ``env`` (:func:`fork_server`)."""
    if len(cmd) < 3 or cmd[0] != sys.executable or cmd[1] != "-m" or _server_env != env:
        return None
    return cmd[2]


def _forked_main(module: str, args: list[str], log_path: str) -> None:
    """In the forked child: what ``NodeProcess`` gives an executed command, then the module's
    ``main()`` and exit, as its ``if __name__ == "__main__"`` block does (every node module
    of the bringup has that form)."""
    import importlib
    import shlex

    import setproctitle

    from gra_ros.node import exit_now

    server = os.getppid()  # before _drop_server_fds: the server may end once they are gone
    log = os.open(log_path, os.O_WRONLY | os.O_APPEND)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(log)
    os.close(null)
    os.setsid()
    _drop_server_fds()
    child_setup(server)
    # What ps and top show: the node's command, not the fork server's; within the room of
    # the server's command line, so that /proc/<pid>/environ stays the run's environment.
    os.environ["SPT_NOENV"] = "1"
    setproctitle.setproctitle(shlex.join([sys.executable, "-m", module, *args]))
    del os.environ["SPT_NOENV"]
    _prctl(15, module.encode()[:15])  # PR_SET_NAME: what top and ps -o comm show
    sys.argv = [module, *args]
    exit_now(importlib.import_module(module).main())


def _drop_server_fds() -> None:
    """Close what multiprocessing hands a forked child to keep its fork server and resource
    tracker alive for as long as the child lives: the bringup's death must end the server,
    and through it (the parent-death signal) the node, as it ends a node it started itself."""
    from multiprocessing import forkserver, resource_tracker

    for owner, attr in ((forkserver._forkserver, "_forkserver_alive_fd"),
                        (resource_tracker._resource_tracker, "_fd")):
        fd = getattr(owner, attr, None)
        if fd is not None:
            os.close(fd)
            setattr(owner, attr, None)


@contextlib.contextmanager
def _main_not_rerun() -> Iterator[None]:
    """While a child is started from the fork server, hide the main script from
    multiprocessing, which otherwise runs it again in the child (as ``__mp_main__``) so that
    a target defined there can be unpickled.  The target here is :func:`_forked_main`, and a
    node needs nothing of the caller's script; a script that calls the bringup without an
    ``if __name__ == "__main__"`` guard would otherwise start a second run inside every
    node, which failed at start-up with no line in the node's log."""
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    hidden = {name: main.__dict__.pop(name) for name in ("__file__",) if name in main.__dict__}
    spec = main.__dict__.get("__spec__")
    main.__spec__ = None
    try:
        yield
    finally:
        main.__spec__ = spec
        main.__dict__.update(hidden)


class ForkedProcess:
    """The part of :class:`subprocess.Popen` the bringup uses, for a process forked from the
    fork server (:func:`fork_server`)."""

    def __init__(self, cmd: list[str], log_path: Path) -> None:
        import multiprocessing

        module, args = cmd[2], list(cmd[3:])  # cmd: [sys.executable, "-m", module, *args]
        self._process = multiprocessing.get_context("forkserver").Process(
            target=_forked_main, args=(module, args, str(log_path)), name=module, daemon=True)
        with _main_not_rerun():
            self._process.start()
        self.pid: int = self._process.pid
        self.args = list(cmd)

    @property
    def returncode(self) -> int | None:
        return self._process.exitcode

    def poll(self) -> int | None:
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        code = self._process.exitcode
        if code is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return code

    def send_signal(self, sig: int) -> None:
        if self._process.exitcode is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


#: The environment the fork server was started with, while it serves a run.
_server_env: dict[str, str] | None = None


@contextlib.contextmanager
def fork_server(env: Mapping[str, str], modules: Iterable[str]) -> Iterator[None]:
    """A fork server for the run's nodes, ``modules`` imported, while the block runs.

    It runs with the run's environment ``env``, so that a node forked from it has the
    environment a node started with ``env`` has, ``/proc/<pid>/environ`` included.  The one
    :mod:`gra_sil.early` started at the command's start is taken if it has that environment
    and those modules; otherwise one starts now and imports the modules while the bringup
    goes on (the first node forked waits for that).  A process that may not have children of
    its own (a daemonic multiprocessing worker) starts its nodes as commands instead.
    """
    global _server_env
    import multiprocessing

    if multiprocessing.current_process().daemon or _server_env is not None:
        yield
        return
    modules = tuple(modules)
    if not early.adopt(env, modules):
        early.start_server(env, modules)
    _server_env = dict(env)
    try:
        yield
    finally:
        _server_env = None
        early.stop_server()
