"""One way to be a ROS participant outside the nodes: the bringup, the fault CLI, play, tests.

Every such participant needs the same things: the run's isolated environment in this process
(domain, localhost discovery, the RMW, the Fast DDS profile with its short heartbeat), its own
rclpy context, one node without parameter services or rosout, and an executor.  Setting only
part of that is how the fault CLI once ran on Fast DDS's 3 s default heartbeat.

:func:`ros_client` sets those variables in this process only for its ``with`` block, so a
process that is a client now and then (a test run) does not keep a finished run's domain.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from gra_ros.env import FASTDDS_PROFILES_VAR, isolated_env

#: Variables of :func:`gra_ros.env.isolated_env` that the RMW reads from this process.
CLIENT_ENV_KEYS: tuple[str, ...] = (
    "ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION",
    FASTDDS_PROFILES_VAR,
)


@dataclass
class RosClient:
    """An initialised participant: its context, node and executor, all on ``domain_id``."""

    domain_id: int
    context: Any
    node: Any
    executor: Any

    def call(self, srv_type: Any, service: str, request: Any, timeout_s: float = 5.0, *,
             settle_s: float = 0.3, **kwargs: Any) -> Any:
        """Call ``service`` once it is ready (see :func:`gra_ros.messages.call_service`).

        The first call of a service creates its client.  If this participant already knew the
        server, the new client is ready at once, yet the server has still to match the
        client's reply reader, and ``call_service`` settles only when it had to wait for the
        server: so the ``settle_s`` spin happens here (a reply sent too early is dropped).

        Raises
        ------
        TimeoutError
            If the server does not appear or answer within ``timeout_s``.
        """
        from gra_ros.messages import call_service

        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
            if client.service_is_ready():
                self.spin_until(lambda: False, settle_s)
        return call_service(self.node, client, request, timeout_s, executor=self.executor,
                            settle_s=settle_s, **kwargs)

    def spin_until(self, done: Any, timeout_s: float) -> bool:
        """Spin this client's executor until ``done()`` or the timeout; returns ``done()``."""
        from gra_ros.messages import spin_until

        return spin_until(self.node, done, timeout_s, executor=self.executor)

    def __post_init__(self) -> None:
        self._clients: dict[str, Any] = {}


def apply_env(domain_id: int | None = None) -> dict[str, str]:
    """Put the isolated environment of ``domain_id`` into this process and return it.

    The RMW reads these variables when a participant is created, so they must be in
    ``os.environ`` (not only passed to child processes) before :func:`ros_client` inits rclpy.
    """
    env = isolated_env(domain_id)
    for key in CLIENT_ENV_KEYS:
        os.environ[key] = env[key]
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _restore_env(saved: dict[str, str | None]) -> None:
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


@contextmanager
def ros_client(domain_id: int | None, name: str, *, events: bool = False
               ) -> Iterator[RosClient]:
    """A ROS participant on ``domain_id`` for the length of a ``with`` block.

    The environment of :func:`apply_env` is in ``os.environ`` for the block and put back as it
    was when the block ends.

    Parameters
    ----------
    domain_id : int or None
        The graph's domain; ``None`` leases a free one (:func:`gra_ros.env.isolated_env`).
    name : str
        The node name.
    events : bool
        Use rclpy's events executor (what the nodes use) instead of the single-threaded one.

    Raises
    ------
    gra_ros.env.DomainError
        If the domain id is invalid.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    from gra_ros.messages import FAST_NODE_KWARGS

    saved = {key: os.environ.get(key) for key in (*CLIENT_ENV_KEYS, "ROS_LOCALHOST_ONLY")}
    node = executor = context = None
    try:
        env = apply_env(domain_id)
        domain = int(env["ROS_DOMAIN_ID"])
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node(name, context=context, **FAST_NODE_KWARGS)
        executor = (EventsExecutor if events else SingleThreadedExecutor)(context=context)
        executor.add_node(node)
        yield RosClient(domain, context, node, executor)
    finally:
        if context is not None:
            release(node, executor, context, timeout_s=0.1)
        _restore_env(saved)


def release(node: Any, executor: Any, context: Any = None, *,
            timeout_s: float | None = None) -> None:
    """Destroy ``node`` (one node, or a list of the nodes of a container) and shut its rclpy
    ``context`` (default: the global one) down, so the DDS participant is gone on return.

    The events executor keeps the participant alive (its files in ``/dev/shm`` locked) until it
    is shut down itself, so it goes first.
    """
    import rclpy

    if executor is not None:
        executor.shutdown(timeout_sec=timeout_s)
    for each in node if isinstance(node, list) else [node]:
        if each is not None:
            each.destroy_node()
    rclpy.try_shutdown(context=context)
