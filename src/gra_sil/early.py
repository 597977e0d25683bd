"""The run's fork server, started as the ``gra-sil run`` command starts.

The nodes are forked from a fork server that has their modules imported
(:func:`gra_sil.processes.fork_server`, :mod:`gra_sil.forkhost`).  Its imports take 0.5-0.7 s,
and the bringup's own (0.4-0.5 s) and its checks come before it otherwise: started here,
before the bringup imports anything but this module, the two run side by side on two cores
and the nodes are forked as soon as the bringup is ready for them.

The server gets the run's environment (:func:`child_env`), so the domain is chosen here: the
``--domain`` option, else the user's ``ROS_DOMAIN_ID``, else a free id leased now and handed
to the bringup (:func:`take_lease`).  Nothing of the run is decided here that the bringup
does not check again: it takes the server only if its environment and modules are the run's
(:func:`adopt`), and a run that never takes it (bad input, ``--help``, Ctrl-C) has it
stopped and the lease released before the command exits (:func:`discard`).  The server runs
nothing until a node is forked: it is a Python interpreter importing modules.

Standard library and :mod:`gra_ros.env` only (imported before ``gra_sil.cli``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import NoReturn

from gra_ros.env import (
    DomainError,
    DomainLease,
    default_blas_threads,
    isolated_env,
    pick_domain_id,
    validate_domain_id,
)

#: The process that holds the four nodes with ``--compose``.
CONTAINER = "container"
#: Each process of a run: the module it runs (``python -m``).
NODE_MODULES: dict[str, str] = {
    "recorder": "gra_recorder.node", "faults": "gra_faults.node",
    "observer": "gra_observer.node", "controller": "gra_controller.node",
    "plant": "gra_plant.node", CONTAINER: "gra_container.node",
}


def child_env(domain: int, discovery_range: str = "LOCALHOST") -> dict[str, str]:
    """The environment of every process of the run (``gra-sil node`` may widen discovery)."""
    env = isolated_env(domain, discovery_range=discovery_range)
    default_blas_threads(env)  # gra_ros.env.BLAS_THREADS says why
    return env


def named_domain(asked: object | None) -> tuple[str, object] | None:
    """The domain the user named, as ``(where, value)``, not yet validated: the ``--domain``
    option ``asked``, else ``ROS_DOMAIN_ID`` (unset, empty and 0 name none); ``None``: the
    run leases a free one."""
    if asked is not None:
        return "--domain", asked
    if os.environ.get("ROS_DOMAIN_ID", "").strip().lstrip("0"):
        return "ROS_DOMAIN_ID", os.environ["ROS_DOMAIN_ID"]
    return None


def start_server(env: Mapping[str, str], modules: Iterable[str]) -> None:
    """Start the fork server with environment ``env``, importing :mod:`gra_sil.forkhost` and
    ``modules``; it imports them while the caller goes on (the first fork waits for it)."""
    import multiprocessing
    import multiprocessing.forkserver as forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(
        ["gra_sil.forkhost", *modules])
    saved = {name: os.environ.get(name) for name in {*os.environ, *env}}
    # The server inherits this process's environment at its start, and its signal mask: a
    # Ctrl-C in the terminal, sent to the bringup's process group, must not reach it before it
    # has a session of its own (gra_sil.forkhost), nor any node forked from it.
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        set_environ(env)
        forkserver.ensure_running()
    finally:
        set_environ(saved)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def stop_server() -> None:
    """Stop the fork server, if one runs.  Its nodes are stopped by now, and it holds nothing
    to save: a SIGKILL spares the wait for its interpreter's teardown (rclpy and numpy
    loaded: some 0.2-0.3 s)."""
    import multiprocessing.forkserver as forkserver

    pid = forkserver._forkserver._forkserver_pid
    if pid is not None:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    forkserver._forkserver._stop()


def set_environ(values: Mapping[str, str | None]) -> None:
    """Make ``os.environ`` hold ``values`` (``None``: unset), touching only what differs."""
    for name in [n for n in os.environ if n not in values or values[n] is None]:
        del os.environ[name]
    for name, value in values.items():
        if value is not None and os.environ.get(name) != value:
            os.environ[name] = value


class _QuietParser(argparse.ArgumentParser):
    """Raises instead of printing a usage message and exiting: the CLI's parser reports."""

    def error(self, message: str) -> NoReturn:
        raise argparse.ArgumentError(None, message)


@dataclass
class _Early:
    env: dict[str, str]
    modules: tuple[str, ...]
    lease: DomainLease | None


_early: _Early | None = None


def prestart(argv: list[str]) -> None:
    """For ``gra-sil run`` (``argv``: the arguments after the program name), choose the run's
    domain and start its fork server now.  Anything it cannot read (a bad ``--domain``, a
    bad ``ROS_DOMAIN_ID``, no free id) is left for the bringup to report."""
    global _early
    if _early is not None or not argv or argv[0] != "run" or {"-h", "--help"} & set(argv):
        return
    parser = _QuietParser(add_help=False)
    parser.add_argument("--domain")
    try:
        asked = parser.parse_known_args(argv[1:])[0].domain
    except argparse.ArgumentError:  # e.g. --domain without a value: the CLI will say so
        return
    lease, named = None, named_domain(asked)
    try:
        if named is not None:
            domain = validate_domain_id(named[1])
        else:
            lease = pick_domain_id(note="gra-sil " + " ".join(argv))
            domain = int(lease)
        env, modules = child_env(domain), tuple(NODE_MODULES.values())
        start_server(env, modules)
    except (DomainError, OSError):  # the bringup meets the same problem and names it
        if lease is not None:
            lease.release()
        return
    _early = _Early(env, modules, lease)


def adopt(env: Mapping[str, str], modules: Iterable[str]) -> bool:
    """Take the early fork server for a run with ``env`` and ``modules``: True if it serves
    exactly those.  One that does not is stopped."""
    global _early
    early, _early = _early, None
    if early is None:
        return False
    if early.env == dict(env) and early.modules == tuple(modules):
        return True
    stop_server()
    return False


def take_lease() -> DomainLease | None:
    """The domain leased by :func:`prestart`, now the caller's to release (``None`` if none)."""
    if _early is None or _early.lease is None:
        return None
    lease, _early.lease = _early.lease, None
    return lease


def discard() -> None:
    """Stop a fork server that no run took, and release its lease."""
    global _early
    early, _early = _early, None
    if early is None:
        return
    stop_server()
    if early.lease is not None:
        early.lease.release()
