"""The ``gra-sil`` console entry point: a Ctrl-C while the command line loads is one line.

:mod:`gra_sil.cli` imports numpy and the contract, and each command imports much more (the
bringup, rclpy): a few tenths of a second in which a Ctrl-C used to end in a
``KeyboardInterrupt`` traceback from whatever was being imported.  This module imports nothing
but the standard library, so its handler is in place as soon as the interpreter and the
``gra_sil`` package are loaded, and it covers the imports, the parsing and the command.  A
Ctrl-C before that (the interpreter's own start-up) is beyond any code of ours.

For ``gra-sil run`` it first starts the run's fork server (:mod:`gra_sil.early`, standard
library and :mod:`gra_ros.env`), so that the server's imports and the bringup's run together;
one that no run took is stopped before the process exits, however the command ended.
"""

from __future__ import annotations

import sys

from gra_sil.exits import exit_now

#: The shell's exit status for a process ended by SIGINT (128 + 2).
INTERRUPTED = 130


def main() -> int:
    """Run ``gra-sil`` with the process's arguments; a Ctrl-C at any point returns 130.

    A Ctrl-C while an extension module initialises may come out of the import as that
    module's ``ImportError`` (numpy: "PyCapsule_Import could not import module ..."), not as
    a ``KeyboardInterrupt``: once a SIGINT has come, such an error is the interruption too.
    """
    import signal

    interrupts: list[int] = []

    def interrupt(signum: int, frame: object) -> None:
        interrupts.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt)  # until the command installs its own
    try:
        import os

        from gra_ros.env import default_blas_threads

        # before gra_sil.cli imports numpy: an OpenBLAS reads its thread count when loaded
        default_blas_threads(os.environ)
        from gra_sil.early import prestart

        prestart(sys.argv[1:])
        from gra_sil.cli import main as cli_main

        status = cli_main()
    except KeyboardInterrupt:
        _say_interrupted()
        return INTERRUPTED
    except ImportError:
        if not interrupts:
            raise
        _say_interrupted()
        return INTERRUPTED
    finally:
        _discard_early()
    exit_now(status)


def _discard_early() -> None:
    """Stop a fork server started for a run that did not take it (:mod:`gra_sil.early`)."""
    early = sys.modules.get("gra_sil.early")
    if early is not None:
        early.discard()


def _say_interrupted() -> None:
    """``gra-sil run: interrupted`` on stderr, once: a second Ctrl-C now is ignored, so it
    cannot turn the exit into a traceback."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    command = next((arg for arg in sys.argv[1:] if not arg.startswith("-")), "")
    print(f"gra-sil {command}: interrupted" if command else "gra-sil: interrupted",
          file=sys.stderr, flush=True)
