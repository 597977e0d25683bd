"""The first module the bringup's fork server imports: it readies the server for the node
modules it imports next (:func:`gra_sil.processes.fork_server`), so that every node forked from
it starts with rclpy, numpy and its node's code already loaded.

Importing them costs each node process 0.4-0.5 s of CPU (README, "Speed"); a run starts five
such processes on a machine of two cores.  The fork server (:mod:`multiprocessing.forkserver`)
is a fresh interpreter started by the bringup, not a copy of it: it holds no rclpy context,
no DDS participant and no thread, so a node forked from it initialises rclpy as a node started
from the command line does.  The one-BLAS-thread setting must hold before numpy is imported,
as :func:`gra_sil.bringup.child_env` sets it for the nodes.

Imported only by the fork server (its preload), never by the bringup.
"""

from __future__ import annotations

import os
import signal

# Started with SIGINT blocked (gra_sil.processes.fork_server): a session of its own first, so
# that a Ctrl-C in the terminal reaches neither this server nor the nodes forked from it (a
# node started as a command has its own session too), then drop one that came meanwhile.
os.setsid()
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
signal.signal(signal.SIGINT, signal.default_int_handler)

from gra_ros.env import default_blas_threads  # noqa: E402

default_blas_threads(os.environ)

import setproctitle  # noqa: E402, F401  (every forked node sets its title with it)
