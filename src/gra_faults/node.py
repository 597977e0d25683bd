"""Actuator/fault node: surface servos with saturation and rate limits, and fault injection.

Step k applies command_k over [t_k, t_k + dt] and publishes the deflections and the fault truth.
``/gra/faults/inject`` schedules or clears a fault at a simulated time while the graph runs; every
request, accepted or refused, is published on ``/gra/faults/events`` so the bag keeps it.
A ``start_time`` of 0 s (the field's default) means the next step, whenever the request comes
(:data:`gra_faults.faults.NEXT_STEP`); a start after the run's last step is refused.

With the parameter ``inject_service`` false (``gra-sil run --no-inject-service``: a bench that
takes no fault commands from outside) the service is not offered; the node then schedules the
scenario's own faults itself when it is built, exactly as the bringup's requests before step 0
would have, and publishes them on the events topic all the same.  The status service stays.
"""

from __future__ import annotations

import math

import numpy as np
from gra_interfaces.msg import FaultEvent as FaultEventMsg
from gra_interfaces.msg import FaultState
from gra_interfaces.srv import FaultStatus, InjectFault

from gra_contract.scenario import FaultEvent
from gra_contract.topics import (
    COMMAND,
    DEFLECTION,
    FAULT_EVENTS_TOPIC,
    FAULT_KINDS,
    FAULT_TRUTH,
    INJECT_SERVICE,
    STATUS_SERVICE,
)
from gra_faults.faults import resolve_request
from gra_faults.runtime import FaultRuntime
from gra_ros.messages import EVENTS_QOS
from gra_ros.node import (
    GraNode,
    NodeSetupError,
    exit_now,
    param_descriptor,
    run_node,
    sim_stamp,
)


class FaultNode(GraNode):
    def __init__(self) -> None:
        super().__init__("faults", {COMMAND.key: 0})
        self.runtime = FaultRuntime(self.scenario)
        self.declare_parameter("inject_service", True, param_descriptor(
            "offer /gra/faults/inject (false: schedule the scenario's faults only)"))
        service = bool(self.get_parameter("inject_service").value)
        self.events_pub = self.create_publisher(FaultEventMsg, FAULT_EVENTS_TOPIC, EVENTS_QOS)
        self.create_service(FaultStatus, STATUS_SERVICE, self._on_status)
        self._seq = 0
        # The bringup checks it: an external fault node must run in the run's mode.
        self.extra_status.update(accepted="0", refused="0", inject_service=str(service).lower())
        if service:
            self.create_service(InjectFault, INJECT_SERVICE, self._on_inject)
            return
        for i, event in enumerate(self.scenario.faults):
            ok, message, _ = self._request(event)
            if not ok:
                raise NodeSetupError(f"scenario fault faults[{i}] ({event.kind} on "
                                     f"{event.surface}): {message}")

    def on_step(self, step: int, rows: dict[str, np.ndarray]) -> None:
        deflection, truth = self.runtime.on_command(rows[COMMAND.key])
        self.publish(DEFLECTION, deflection, DEFLECTION.columns())
        self.publish(FAULT_TRUTH, truth, FAULT_TRUTH.columns())

    def _on_inject(self, req: InjectFault.Request, resp: InjectFault.Response):
        event = FaultEvent(
            surface=req.surface, kind=req.kind, value=req.value, amplitude=req.amplitude,
            frequency=req.frequency, start_time=req.start_time,
        )
        resp.success, resp.message, resp.effective_time = self._request(event)
        return resp

    def _request(self, event: FaultEvent) -> tuple[bool, str, float]:
        """Schedule one fault request (from the service or the scenario): whether it was
        accepted, why (or when it takes effect) and its effective time (NaN if refused).  Each
        is counted, logged and published on the events topic."""
        sc = self.scenario
        try:
            request = resolve_request(event, self.runtime.now, sc.rate, sc.n_steps)
            effective = self.runtime.inject(request)
        except ValueError as exc:  # FaultError and friends: refuse, change nothing
            success, message, effective = False, str(exc), math.nan
        else:
            success, effective = True, float(effective)
            message = f"{event.kind} on {event.surface} takes effect at t = {effective:.6g} s"
        key = "accepted" if success else "refused"
        self.extra_status[key] = str(int(self.extra_status[key]) + 1)
        text = f"inject {_short(event.surface)}/{_short(event.kind)}: {message}"
        # rclpy fixes a call site's severity at its first use: one call site per severity.
        if success:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)
        self._seq += 1
        msg = FaultEventMsg(
            seq=self._seq, step=self.runtime.k - 1, sim_time=self.runtime.now,
            surface=event.surface, kind=event.kind, value=float(event.value),
            amplitude=float(event.amplitude), frequency=float(event.frequency),
            start_time=float(event.start_time), success=success, message=message,
            effective_time=effective,
        )
        msg.stamp = sim_stamp(self.runtime.now)
        self.events_pub.publish(msg)
        return success, message, effective

    def _on_status(self, req: FaultStatus.Request, resp: FaultStatus.Response):
        resp.step = self.runtime.k - 1
        resp.sim_time = self.runtime.now
        active, pending = self.runtime.describe()
        resp.active = [_state(d) for d in active]
        resp.pending = [_state(d) for d in pending]
        return resp


def _short(text: str, limit: int = 40) -> str:
    """A request's string for the log: a long one cut, its length said."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _state(d: dict) -> FaultState:
    return FaultState(
        surface=d["surface"], kind=d["kind"], kind_code=FAULT_KINDS[d["kind"]],
        value=float(d.get("value", 0.0)), amplitude=float(d.get("amplitude", 0.0)),
        frequency=float(d.get("frequency", 0.0)),
        effective_time=float(d.get("effective_time", 0.0)),
    )


def main(argv: list[str] | None = None) -> int:
    return run_node(FaultNode, argv)


if __name__ == "__main__":
    exit_now(main())
