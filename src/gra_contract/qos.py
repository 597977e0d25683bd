"""The QoS of every gra-sil topic, as plain data: defined once for the nodes and the bags.

The ROS layer builds its ``rclpy`` profiles from these specs (:mod:`gra_ros.messages`) and the
bag layer writes rosbag2's ``offered_qos_profiles`` from them (:mod:`gra_bag.qos`), so what a
node offers and what a bag says it offered cannot drift apart.  Policy names are the lower-case
names of rclpy's policy enums, which are also the words rosbag2 writes in its YAML.

* :data:`DATA` for the data topics and ``/clock``: reliable, **keep-all**, volatile.  In lockstep
  no step may be lost; with keep-last a slow subscriber (the recorder) would silently lose the
  oldest unacknowledged samples once ``depth`` of them queue up, while keep-all makes the
  publisher wait for acknowledgements instead (back-pressure), and if the middleware's resource
  limits are ever exhausted ``publish`` fails loudly rather than dropping data.  On ``/clock`` it
  lets the recorder see every tick; rclpy's own time source subscribes best-effort with depth 1,
  which a reliable writer serves.
* :data:`DIAGNOSTICS` for ``/diagnostics``: reliable, keep-last 100, volatile (the
  ``diagnostic_updater`` convention is reliable keep-last; a lost report is not a lost step).
* :data:`EVENTS` for ``/gra/faults/events``: reliable, keep-last 1000, transient-local, so a
  recorder that joins late still receives every earlier fault request.
* :data:`LATCHED` for static information published once (``/gra/ready``): reliable, keep-last 1,
  transient-local.  Its readers take :data:`LATCHED_READER`, keep-last 16: a reader's history is
  shared by all its writers, and with depth 1 the announcements of nodes that share a process
  (``--compose``), sent one after the other, left only the last one to be taken.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType

from gra_contract.topics import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    FAULT_EVENTS_TOPIC,
    READY_TOPIC,
    TOPICS,
)

#: Accepted policy names per policy field (rclpy's enum names, lower case).
POLICIES: MappingProxyType[str, tuple[str, ...]] = MappingProxyType({
    "history": ("system_default", "keep_last", "keep_all"),
    "reliability": ("system_default", "reliable", "best_effort", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_topic", "best_available"),
})


class QosError(ValueError):
    """A QoS spec names an unknown policy or an impossible depth or duration."""


@dataclass(frozen=True)
class QosSpec:
    """One QoS profile as plain data.

    Attributes
    ----------
    history, reliability, durability, liveliness : str
        Policy names, one of :data:`POLICIES` each.
    depth : int
        Queue depth; at least 1 under ``keep_last`` (ignored by DDS under ``keep_all``).
    deadline_ns, lifespan_ns, liveliness_lease_ns : int
        Durations in nanoseconds; 0 is the middleware's default (none / infinite).
    avoid_ros_namespace_conventions : bool
    """

    history: str
    depth: int
    reliability: str = "reliable"
    durability: str = "volatile"
    liveliness: str = "system_default"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness_lease_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in POLICIES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise QosError(f"QoS {name} {value!r} is not one of {', '.join(allowed)}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "depth" or f.name.endswith("_ns"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise QosError(f"QoS {f.name} {value!r} must be an integer >= 0")
        if self.history == "keep_last" and self.depth < 1:
            raise QosError(f"QoS depth {self.depth!r} must be >= 1 under keep_last")
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise QosError(f"QoS avoid_ros_namespace_conventions "
                           f"{self.avoid_ros_namespace_conventions!r} must be a bool")


#: Data topics and ``/clock``.  ``depth`` is ignored under keep-all; it is kept so that tools
#: printing the depth show a sane value.
DATA = QosSpec(history="keep_all", depth=1000)
DIAGNOSTICS = QosSpec(history="keep_last", depth=100)
EVENTS = QosSpec(history="keep_last", depth=1000, durability="transient_local")
LATCHED = QosSpec(history="keep_last", depth=1, durability="transient_local")
LATCHED_READER = QosSpec(history="keep_last", depth=16, durability="transient_local")

#: The profile publishers and the recorder use on each topic of the run.  Other
#: static-information topics take :data:`LATCHED` explicitly.
TOPIC_QOS: MappingProxyType[str, QosSpec] = MappingProxyType({
    **{t.name: DATA for t in TOPICS},
    CLOCK_TOPIC: DATA,
    DIAGNOSTICS_TOPIC: DIAGNOSTICS,
    FAULT_EVENTS_TOPIC: EVENTS,
    READY_TOPIC: LATCHED,
})
