"""How a ``gra-sil`` process ends once its command has returned (standard library only: the
console entry point imports it before anything else)."""

from __future__ import annotations

import os
import sys
from typing import NoReturn

#: Commands whose process skips the interpreter's teardown once the command has returned.
FAST_EXIT = frozenset({"run", "node", "fault"})


def exit_now(status: int) -> NoReturn:
    """End the process with ``status``; for the commands of :data:`FAST_EXIT`, without the
    interpreter's teardown.

    Those commands have closed everything by the time they return (bag, participant, domain
    lease, child processes); what the teardown would still do is unload rclpy and Fast DDS's
    static objects, 0.3 s of every ``gra-sil run`` after the bag was closed.
    """
    command = next((arg for arg in sys.argv[1:] if not arg.startswith("-")), "")
    sys.stdout.flush()
    sys.stderr.flush()
    if command in FAST_EXIT:
        os._exit(status)
    sys.exit(status)
