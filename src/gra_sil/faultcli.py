"""``gra-sil fault``: inject, clear and query faults of a running graph over its ROS services."""

from __future__ import annotations

import math
import os
from typing import Any

from gra_contract.topics import FAULT_KINDS, INJECT_SERVICE, STATUS_SERVICE, SURFACES
from gra_contract.units import parse_quantity
from gra_ros.client import ros_client
from gra_ros.env import validate_domain_id


class FaultCliError(Exception):
    """Printed as one line by the CLI."""


def _domain(domain: int | None) -> int:
    if domain is not None:
        return validate_domain_id(domain)
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not env.lstrip("0"):
        raise FaultCliError(
            "which graph? pass --domain N or set ROS_DOMAIN_ID (gra-sil run prints the domain)"
        )
    return validate_domain_id(env)


def _call(domain: int, srv_type: Any, name: str, request: Any, timeout: float) -> Any:
    """The response of one call of service ``name`` on the graph of ``domain``."""
    with ros_client(domain, "gra_fault_cli") as ros:
        try:
            return ros.call(srv_type, name, request, timeout)
        except TimeoutError as exc:
            raise FaultCliError(f"{exc} on ROS_DOMAIN_ID={domain}: is a graph running there?"
                                ) from None


def inject(surface: str, kind: str, value: str = "0", amplitude: str = "0",
           frequency: str = "0", at: str | None = None, domain: int | None = None,
           timeout: float = 10.0) -> tuple[bool, str, float]:
    """Send one InjectFault request; values may carry units (``5deg``). Returns the answer.

    ``at=None`` (or ``"0"``) sends ``start_time = 0``, which the fault node reads as the next
    step (:data:`gra_faults.faults.NEXT_STEP`).
    """
    from gra_interfaces.srv import InjectFault

    from gra_faults.faults import NEXT_STEP

    if surface not in SURFACES:
        raise FaultCliError(f"--surface must be one of {list(SURFACES)}, got {surface!r}")
    if kind not in FAULT_KINDS:
        raise FaultCliError(f"--kind must be one of {list(FAULT_KINDS)}, got {kind!r}")
    req = InjectFault.Request(
        surface=surface, kind=kind,
        value=parse_quantity(value, "--value", "fraction" if kind == "loe" else "angle"),
        amplitude=parse_quantity(amplitude, "--amplitude", "angle"),
        frequency=parse_quantity(frequency, "--frequency", "frequency"),
        start_time=NEXT_STEP if at is None else parse_quantity(at, "--at", "time"),
    )
    resp = _call(_domain(domain), InjectFault, INJECT_SERVICE, req, timeout)
    return resp.success, resp.message, resp.effective_time


def status(domain: int | None = None, timeout: float = 10.0) -> str:
    """The fault node's current and pending faults, as text."""
    from gra_interfaces.srv import FaultStatus

    resp = _call(_domain(domain), FaultStatus, STATUS_SERVICE, FaultStatus.Request(), timeout)
    lines = [f"step {resp.step}, t = {resp.sim_time:.4f} s"]
    for title, states in (("active", resp.active), ("pending", resp.pending)):
        lines.append(f"{title}:")
        for st in states:
            detail = ""
            if st.kind == "lip":
                detail = f" at {math.degrees(st.value):.3f} deg"
            elif st.kind == "loe":
                detail = f" l = {st.value:.3f}"
            elif st.kind.startswith("ofc"):
                detail = f" {math.degrees(st.amplitude):.3f} deg, {st.frequency:g} Hz"
            since = f"(from t = {st.effective_time:.4f} s)"
            lines.append(f"  {st.surface:4s} {st.kind}{detail} {since}")
        if not states:
            lines.append("  none")
    return "\n".join(lines)
