"""The offered QoS profiles of a channel, in the YAML that rosbag2 records (metadata version 9).

The profiles come from the contract (:data:`gra_contract.qos.TOPIC_QOS`), the same data the
nodes build their rclpy profiles from; a topic outside the contract is recorded with rosbag2's
own default offer, :data:`ROSBAG2_DEFAULT`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

from gra_bag.errors import BagError
from gra_contract.qos import TOPIC_QOS, QosSpec

#: What rosbag2 offers when it knows nothing of a topic: reliable, keep-last 10, volatile.
ROSBAG2_DEFAULT = QosSpec(history="keep_last", depth=10, liveliness="automatic")


def _duration(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile_dict(spec: QosSpec) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's form, keys in rosbag2's order."""
    return {
        "history": spec.history,
        "depth": spec.depth,
        "reliability": spec.reliability,
        "durability": spec.durability,
        "deadline": _duration(spec.deadline_ns),
        "lifespan": _duration(spec.lifespan_ns),
        "liveliness": spec.liveliness,
        "liveliness_lease_duration": _duration(spec.liveliness_lease_ns),
        "avoid_ros_namespace_conventions": spec.avoid_ros_namespace_conventions,
    }


def offered_qos_yaml(topic: str, qos: QosSpec | Sequence[QosSpec] | None = None) -> str:
    """The ``offered_qos_profiles`` text of a channel on ``topic``.

    Parameters
    ----------
    topic : str
    qos : QosSpec, sequence of QosSpec, or None
        The profiles offered; by default the contract's profile of ``topic``.

    Raises
    ------
    BagError
        If ``qos`` holds anything but :class:`gra_contract.qos.QosSpec`.
    """
    if qos is None:
        qos = TOPIC_QOS.get(topic, ROSBAG2_DEFAULT)
    profiles = list(qos) if isinstance(qos, Sequence) and not isinstance(qos, str) else [qos]
    bad = [type(p).__name__ for p in profiles if not isinstance(p, QosSpec)]
    if bad or not profiles:
        raise BagError(f"qos of {topic} must be QosSpec profiles (gra_contract.qos), "
                       f"got {', '.join(bad) or 'none'}")
    return yaml.safe_dump([qos_profile_dict(p) for p in profiles], sort_keys=False)
