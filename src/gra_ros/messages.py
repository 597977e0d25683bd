"""Float64MultiArray packing, the QoS profiles of every gra-sil topic, and rclpy fast paths.

Every vector of the topic contract (:mod:`gra_contract.topics`) travels as a
``std_msgs/msg/Float64MultiArray`` with exactly one layout dimension: ``label`` holds the
comma-separated column names (``k,t,...``), ``size`` and ``stride`` their count, and
``data_offset`` is 0. A bag or a ``ros2 topic echo`` therefore explains itself. :func:`pack` and
:func:`unpack` build and read such messages as rclpy objects; the nodes' hot path encodes the
same wire bytes directly (:mod:`gra_contract.cdr`).

QoS: :data:`DATA_QOS` (data topics and ``/clock``), :data:`DIAGNOSTICS_QOS`,
:data:`EVENTS_QOS` and :data:`LATCHED_QOS` are the rclpy forms of the specs of
:mod:`gra_contract.qos`, where each profile and the reasons for it are defined once;
:func:`qos_for_topic` gives the profile of a topic of the run.

Fast paths measured on this bench (DESIGN.md, appendix):

* create nodes with :data:`FAST_NODE_KWARGS` (``start_parameter_services=False,
  enable_rosout=False``): fewer DDS entities, faster start and less discovery traffic;
* drive nodes with ``spin_once`` loops (:func:`spin_until`) on a single-threaded executor, or
  ``rclpy.experimental.EventsExecutor.spin_once``; never ``EventsExecutor.spin()`` (busy-loops and
  misses timers) nor the multi-threaded executor (much slower);
* wait for a service response with :func:`call_service` (a ``spin_once`` loop, ~0.3 ms) rather
  than ``spin_until_future_complete`` (7-11 ms).

rclpy and std_msgs are imported at module level: this module is for nodes and ROS tools only.
"""

from __future__ import annotations

import array
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from gra_contract import qos as contract_qos
from gra_contract.qos import QosSpec
from gra_contract.topics import HEADER

#: Keyword arguments for ``rclpy.node.Node`` that make nodes lighter and faster.
FAST_NODE_KWARGS: dict[str, bool] = {"start_parameter_services": False, "enable_rosout": False}


@functools.cache
def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a :class:`gra_contract.qos.QosSpec`.

    Equal specs give the same (shared, hence not to be modified) profile object.
    """
    return QoSProfile(
        history=HistoryPolicy[spec.history.upper()],
        depth=spec.depth,
        reliability=ReliabilityPolicy[spec.reliability.upper()],
        durability=DurabilityPolicy[spec.durability.upper()],
        liveliness=LivelinessPolicy[spec.liveliness.upper()],
        deadline=Duration(nanoseconds=spec.deadline_ns),
        lifespan=Duration(nanoseconds=spec.lifespan_ns),
        liveliness_lease_duration=Duration(nanoseconds=spec.liveliness_lease_ns),
        avoid_ros_namespace_conventions=spec.avoid_ros_namespace_conventions,
    )


DATA_QOS = qos_profile(contract_qos.DATA)
DIAGNOSTICS_QOS = qos_profile(contract_qos.DIAGNOSTICS)
EVENTS_QOS = qos_profile(contract_qos.EVENTS)
LATCHED_QOS = qos_profile(contract_qos.LATCHED)
LATCHED_READER_QOS = qos_profile(contract_qos.LATCHED_READER)

_TOPIC_QOS: dict[str, QoSProfile] = {
    topic: qos_profile(spec) for topic, spec in contract_qos.TOPIC_QOS.items()
}


class PackError(ValueError):
    """Field names and values do not form a valid contract vector."""


def qos_for_topic(topic: str) -> QoSProfile:
    """The QoS profile publishers and the recorder use on ``topic``.

    Raises
    ------
    PackError
        If the topic is not part of the contract (other static-information topics take
        :data:`LATCHED_QOS` explicitly).
    """
    try:
        return _TOPIC_QOS[topic]
    except KeyError:
        raise PackError(f"no QoS profile is defined for topic {topic!r}") from None


def check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    """The field names as a tuple, checked: ``k, t`` first, no commas, no duplicates.

    Raises
    ------
    PackError
        Naming the first bad name.
    """
    names = tuple(fields)
    if names[: len(HEADER)] != HEADER:
        raise PackError(f"fields must start with {HEADER}, got {names[:2]}")
    for name in names:
        if not isinstance(name, str) or not name or "," in name or name != name.strip():
            raise PackError(f"field name {name!r} must be a non-empty string without commas")
    if len(set(names)) != len(names):
        raise PackError(f"duplicate field names in {names}")
    return names


class Packer:
    """Packs vectors of one fixed column layout into rclpy messages, reusing the layout object.

    For scripts and tools that want message objects (the gra-sil nodes send the same bytes
    without them, see :class:`gra_contract.cdr.RowCodec`). It validates the layout once, at
    construction, and every message shares its layout object, which must therefore not be
    modified.
    """

    def __init__(self, fields: Sequence[str]) -> None:
        self.fields = check_fields(fields)
        n = len(self.fields)
        dim = MultiArrayDimension(label=",".join(self.fields), size=n, stride=n)
        self._layout = MultiArrayLayout(dim=[dim], data_offset=0)

    def pack(self, values: np.ndarray | Sequence[float]) -> Float64MultiArray:
        """A message whose data are ``values`` (length ``len(fields)``, cast to float64)."""
        vec = np.ascontiguousarray(values, dtype="<f8")
        if vec.shape != (len(self.fields),):
            raise PackError(
                f"values of shape {vec.shape} do not match {len(self.fields)} fields "
                f"({','.join(self.fields[:4])},...)"
            )
        msg = Float64MultiArray()
        msg.layout = self._layout
        data = array.array("d")
        data.frombytes(vec.tobytes())
        msg.data = data
        return msg


def pack(fields: tuple[str, ...], values: np.ndarray) -> Float64MultiArray:
    """Pack one contract vector into a ``Float64MultiArray``.

    Parameters
    ----------
    fields : tuple of str
        All column names, starting with ``'k', 't'``.
    values : ndarray, shape (len(fields),)

    Returns
    -------
    Float64MultiArray
        ``layout.dim == [label=','.join(fields), size=stride=len(fields)]``, ``data = values``.
        Messages packed with the same fields share one (read-only) layout object.

    Raises
    ------
    PackError
        If the names are malformed or the shapes disagree.
    """
    return _packer(tuple(fields)).pack(values)


@functools.lru_cache(maxsize=128)
def _packer(fields: tuple[str, ...]) -> Packer:
    return Packer(fields)


def unpack(msg: Any) -> tuple[tuple[str, ...], np.ndarray]:
    """Field names and values of a contract ``Float64MultiArray``.

    Raises
    ------
    PackError
        If the layout has no dimension, a non-zero ``data_offset``, or a label whose field
        count differs from ``size`` or from the data length.
    """
    dims = msg.layout.dim
    if len(dims) < 1:
        raise PackError("Float64MultiArray has no layout dimension to carry the field names")
    if msg.layout.data_offset != 0:
        raise PackError(f"unsupported layout data_offset {msg.layout.data_offset}")
    fields = tuple(dims[0].label.split(",")) if dims[0].label else ()
    values = np.array(msg.data, dtype=np.float64)
    if len(fields) != dims[0].size or len(fields) != values.size:
        raise PackError(
            f"label lists {len(fields)} fields but size is {dims[0].size} "
            f"and there are {values.size} values"
        )
    return fields, values


def spin_until(
    node: Any,
    done: Callable[[], bool],
    timeout_s: float,
    *,
    executor: Any = None,
    poll_s: float = 0.01,
) -> bool:
    """Run ``spin_once`` on ``node`` (or ``executor``) until ``done()`` or the timeout.

    Returns
    -------
    bool
        ``done()`` at exit: False means the timeout expired first.
    """
    deadline = time.monotonic() + timeout_s
    while not done():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return done()
        if executor is not None:
            executor.spin_once(timeout_sec=min(poll_s, remaining))
        else:
            rclpy.spin_once(node, timeout_sec=min(poll_s, remaining))
    return True


def call_service(
    node: Any, client: Any, request: Any, timeout_s: float = 5.0, *, executor: Any = None,
    settle_s: float = 0.3, attempts: int = 1,
) -> Any:
    """Call a service and wait for its response with a ``spin_once`` loop.

    Waits for the server first (within the same timeout).  When the server only just
    appeared, spins ``settle_s`` more before sending: ``service_is_ready()`` turns true when the
    client side has matched, but the server's reply writer may not have matched the client's
    reply reader yet, and a reply sent then is dropped (seen here with Fast DDS).  With
    ``attempts`` > 1 an unanswered request is sent again; use that only for requests whose
    repetition is harmless.

    Raises
    ------
    TimeoutError
        If the server does not appear or answer within ``timeout_s`` (per attempt).
    """
    was_ready = client.service_is_ready()
    if not spin_until(node, client.service_is_ready, timeout_s, executor=executor):
        raise TimeoutError(f"service {client.srv_name} not available after {timeout_s} s")
    if not was_ready and settle_s > 0:
        spin_until(node, lambda: False, settle_s, executor=executor)
    for _ in range(max(1, attempts)):
        future = client.call_async(request)
        if spin_until(node, future.done, timeout_s, executor=executor):
            return future.result()
        client.remove_pending_request(future)
    raise TimeoutError(f"service {client.srv_name} did not answer within {timeout_s} s"
                       + (f" ({attempts} attempts)" if attempts > 1 else ""))
