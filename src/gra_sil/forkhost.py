"""The first module the bringup's fork server imports: it readies the server for the node
modules it imports next (:func:`gra_sil.processes.fork_server`), so that every node forked from
it starts with rclpy, numpy and its node's code already loaded.

Importing them costs each node process 0.4-0.5 s of CPU (README, "Speed"); a run starts five
such processes on a machine of two cores.  The fork server (:mod:`multiprocessing.forkserver`)
is a fresh interpreter started by the bringup, not a copy of it: it holds no rclpy context,
no DDS participant and no thread, so a node forked from it initialises rclpy as a node started
from the command line does.  The one-BLAS-thread setting must hold before numpy is imported,
as :func:`gra_sil.early.child_env` sets it for the nodes.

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

import importlib  # noqa: E402
import sys  # noqa: E402

import setproctitle  # noqa: E402, F401  (every forked node sets its title with it)

#: What a node imports only while it is built, not with its module: the runtimes' mathematics,
#: the design cache, the recorder's MCAP writer and compressors, and rclpy's message-package
#: machinery (``rosidl_generator_py``, lark), which the first publisher or service created
#: loads.  Loaded once here, not in each of five processes at the same time on two cores:
#: a node's build took 0.06-0.22 s without them, 0.02-0.05 s with them (one at a time).
BUILT_WITH: tuple[str, ...] = (
    "rclpy.node", "rosidl_generator_py", "std_msgs.msg", "diagnostic_msgs.msg",
    "rosgraph_msgs.msg", "gra_interfaces.msg", "gra_interfaces.srv", "rcl_interfaces.srv",
    "type_description_interfaces.srv", "importlib.metadata", "gra_design.cache",
    "gra_controller.adaptive", "gra_controller.sof", "gra_controller.openloop",
    "gra_observer.diagnosis", "gra_observer.uio", "gra_plant.gust", "gra_plant.noise",
    "gra_faults.bank", "mcap.writer", "lz4.frame", "zstandard", "numpy.fft", "numpy.ma",
    "numpy.random", "encodings.cp437",
)


def warm_type_supports() -> int:
    """Load the C type support of every ROS message and service class imported so far, as
    rclpy does on the first publisher, subscription or service of that type; return how many
    were loaded.  A process forked afterwards finds them loaded (they hold no thread and no
    DDS state: pointers into the shared libraries)."""
    loaded = 0
    for name, module in list(sys.modules.items()):
        parts = name.split(".")
        if len(parts) < 3 or parts[-2] not in ("msg", "srv") or not parts[-1].startswith("_"):
            continue
        for value in vars(module).values():
            meta = type(value)
            if (isinstance(value, type) and hasattr(meta, "__import_type_support__")
                    and getattr(meta, "_TYPE_SUPPORT", 0) is None):
                meta.__import_type_support__()
                loaded += 1
    return loaded


for _name in BUILT_WITH:
    importlib.import_module(_name)
warm_type_supports()
