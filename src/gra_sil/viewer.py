"""Start and stop the Foxglove bridge of a run (``gra-sil run --foxglove [HOST:]PORT``).

The bridge (:mod:`gra_foxglove.node`) is a process of the run's domain that is not part of the
graph: the supervisor does not watch it, no node waits for it, and the run goes on if it fails
(it is then named in a warning, with its log).  It is started before the nodes, in a session
of its own and at normal priority, and the nodes only once it listens (at most
:data:`LISTEN_WAIT_S`): a viewer that is already open (Foxglove reconnects by itself) sees the
run from its first steps.  Once listening the bridge lowers its own priority
(:data:`gra_foxglove.node.NICE`).  It dies with the bringup (the same parent-death signal as
the nodes).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from gra_analysis.progress import Progress
from gra_foxglove.server import ReferenceLoads, ViewerError, check_listen, parse_address
from gra_sil.processes import NodeProcess

#: Seconds the bridge has to stop on SIGTERM before SIGKILL.
STOP_S = 2.0
#: How long the bringup waits for the bridge to listen before it starts the nodes anyway.
LISTEN_WAIT_S = 10.0


def check_viewer(address: str | None, reference: str | None = None
                 ) -> tuple[str, int, str] | None:
    """The parsed ``--foxglove`` address and the ``--foxglove-reference`` bag (``''``: none),
    refused before anything starts if the server could not listen there or the bag has no
    loads; ``None`` without ``--foxglove``.

    Raises
    ------
    gra_foxglove.server.ViewerError
        A ``ValueError`` naming the option and the value.
    """
    if address is None:
        if reference is not None:
            raise ViewerError("--foxglove-reference: only with --foxglove [HOST:]PORT")
        return None
    host, port = parse_address(address)
    if port:
        check_listen(host, port)
    if reference is not None:
        ReferenceLoads(reference)
    return host, port, str(Path(reference).resolve()) if reference is not None else ""


@contextmanager
def viewer_bridge(address: tuple[str, int, str] | None, env: Mapping[str, str],
                  log_dir: Path, progress: Progress) -> Iterator[None]:
    """Run the bridge for the duration of the ``with`` block (nothing when ``address`` is
    ``None``, else what :func:`check_viewer` returned); say where it listens, and warn,
    naming its log, if it failed meanwhile."""
    if address is None:
        yield
        return
    host, port, reference = address
    info = log_dir / "foxglove.json"
    info.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "gra_foxglove.node", "--ros-args",
           "-p", f"host:='{host}'", "-p", f"port:={port}", "-p", f"info:='{info}'",
           "-p", f"reference:='{reference}'"]
    bridge = NodeProcess("foxglove", cmd, env, log_dir / "foxglove.log")
    try:
        progress.print(f"  live view: {_url(host, port, info, bridge.popen)} (Foxglove or "
                      f"Lichtblick: open a Foxglove WebSocket connection; layout "
                      f"docs/foxglove/gra-sil.json)")
        yield
    finally:
        code = bridge.poll()
        bridge.stop(signal.SIGTERM, wait=STOP_S)  # if still running; closes its log
        if code not in (None, 0):
            print(f"warning: the Foxglove bridge exited with status {code} during the run, "
                  f"which went on without it; log: {bridge.log_path}", file=sys.stderr,
                  flush=True)


def _url(host: str, port: int, info: Path, proc: subprocess.Popen) -> str:
    """The ``ws://`` URL the bridge reports once it listens (port 0: the one it got)."""
    deadline = time.monotonic() + LISTEN_WAIT_S
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            return json.loads(info.read_text())["url"]
        except (OSError, ValueError, KeyError):
            time.sleep(0.02)
    shown = f"[{host}]" if ":" in host else host
    return (f"ws://{shown}:{port or '?'} (the bridge was not listening yet after "
            f"{LISTEN_WAIT_S:g} s: see {info.with_name('foxglove.log')})")
