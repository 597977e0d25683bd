"""What a node's health report on ``/diagnostics`` looks like to whoever reads it back.

Each node publishes one ``diagnostic_msgs/DiagnosticStatus`` named ``gra/<node>`` whose values
are strings (``step``, ``lost_steps``, ``overruns``, ``final`` ...).  The bringup reads them live
and replay reads them from bags; both decode a status through :func:`diagnostic_values`.
"""

from __future__ import annotations

import math
from typing import Any

#: The key of a report's wall clock: the sender's ``time.time()`` (Unix s) as it published.
#: Set by every node; a consumer that takes the reports in its queue's order compares it with
#: its own clock to know how far behind the run it is (:func:`report_age`).
WALL_CLOCK_KEY = "wall_clock"


def diagnostic_values(status: Any) -> dict[str, str]:
    """The key/value pairs of one ``diagnostic_msgs/DiagnosticStatus``, plus its ``level``.

    ``level`` comes as a one-byte ``bytes`` from rclpy's generated message and as an int from
    other decoders; either way it is returned as a decimal string (``"0"`` = OK), like the values.
    """
    values = {kv.key: kv.value for kv in status.values}
    level = status.level
    values["level"] = str(int.from_bytes(level, "little") if isinstance(level, bytes) else level)
    return values


def report_age(values: dict[str, str], now: float) -> float:
    """Seconds from a report's :data:`WALL_CLOCK_KEY` to ``now`` (the reader's ``time.time()``);
    NaN when the report has none (an older node) or it is not a number."""
    try:
        return now - float(values[WALL_CLOCK_KEY])
    except (KeyError, ValueError):
        return math.nan
