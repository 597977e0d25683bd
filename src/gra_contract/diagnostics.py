"""What a node's health report on ``/diagnostics`` looks like to whoever reads it back.

Each node publishes one ``diagnostic_msgs/DiagnosticStatus`` named ``gra/<node>`` whose values
are strings (``step``, ``lost_steps``, ``overruns``, ``final`` ...).  The bringup reads them live
and replay reads them from bags; both decode a status through :func:`diagnostic_values`.
"""

from __future__ import annotations

from typing import Any


def diagnostic_values(status: Any) -> dict[str, str]:
    """The key/value pairs of one ``diagnostic_msgs/DiagnosticStatus``, plus its ``level``.

    ``level`` comes as a one-byte ``bytes`` from rclpy's generated message and as an int from
    other decoders; either way it is returned as a decimal string (``"0"`` = OK), like the values.
    """
    values = {kv.key: kv.value for kv in status.values}
    level = status.level
    values["level"] = str(int.from_bytes(level, "little") if isinstance(level, bytes) else level)
    return values
