"""Tests of the gra_interfaces package: its definitions and a real two-process service call."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gra_ros.env import isolated_env, pick_domain_id

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "gra_interfaces"
INJECT = "/gra/faults/inject"


@pytest.fixture
def ros_env(monkeypatch):
    """This process's environment switched to a freshly leased, localhost-only domain."""
    with pick_domain_id() as lease:
        env = isolated_env(lease)
        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
            monkeypatch.setenv(key, env[key])
        monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
        yield env


def test_package_manifest_is_a_standard_interface_package():
    root = ET.parse(PACKAGE / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "gra_interfaces"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    buildtools = {e.text for e in root.findall("buildtool_depend")}
    assert {"ament_cmake", "rosidl_default_generators"} <= buildtools
    assert root.findtext("exec_depend") == "rosidl_default_runtime"
    assert root.find("export").findtext("build_type") == "ament_cmake"
    cmake = (PACKAGE / "CMakeLists.txt").read_text()
    assert "rosidl_generate_interfaces" in cmake
    for item in sorted(PACKAGE.glob("*/*.*")):
        if item.suffix in (".msg", ".srv"):
            assert f'"{item.parent.name}/{item.name}"' in cmake
    assert not (PACKAGE / "__init__.py").exists()


def test_inject_fault_matches_the_design():
    from gra_interfaces.srv import InjectFault

    assert InjectFault.Request.get_fields_and_field_types() == {
        "surface": "string",
        "kind": "string",
        "value": "double",
        "amplitude": "double",
        "frequency": "double",
        "start_time": "double",
    }
    assert InjectFault.Response.get_fields_and_field_types() == {
        "success": "boolean",
        "message": "string",
        "effective_time": "double",
    }


def test_fault_event_and_status_types():
    from gra_interfaces.msg import FaultEvent, FaultState
    from gra_interfaces.srv import FaultStatus, InjectFault

    event = FaultEvent.get_fields_and_field_types()
    request = InjectFault.Request.get_fields_and_field_types()
    response = InjectFault.Response.get_fields_and_field_types()
    # An event carries the whole request and the whole answer, plus when it was handled.
    assert set(request.items()) <= set(event.items())
    assert set(response.items()) <= set(event.items())
    assert event["stamp"] == "builtin_interfaces/Time"
    assert {"seq", "step", "sim_time"} <= set(event)
    assert FaultStatus.Response.get_fields_and_field_types()["active"] == (
        "sequence<gra_interfaces/FaultState>"
    )
    assert "kind_code" in FaultState.get_fields_and_field_types()


def test_fault_event_round_trips_through_cdr():
    from builtin_interfaces.msg import Time
    from gra_interfaces.msg import FaultEvent
    from rclpy.serialization import deserialize_message, serialize_message

    event = FaultEvent(
        seq=3, stamp=Time(sec=2, nanosec=5), step=400, sim_time=2.0, surface="roa", kind="loe",
        value=0.4, start_time=2.5, success=True, message="scheduled", effective_time=2.5,
    )
    back = deserialize_message(serialize_message(event), FaultEvent)
    assert back == event


_SERVER = """
import sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from gra_interfaces.srv import InjectFault
from gra_contract.topics import FAULT_KINDS, SURFACES
from gra_ros.messages import FAST_NODE_KWARGS

rclpy.init()
node = rclpy.create_node("fault_stub", **FAST_NODE_KWARGS)
now = 1.25  # the stub's simulated time
handled = []

def handle(request, response):
    if request.surface not in SURFACES:
        response.success = False
        response.message = f"unknown surface {request.surface!r}"
        response.effective_time = float("nan")
    elif request.kind not in FAULT_KINDS:
        response.success = False
        response.message = f"unknown kind {request.kind!r}"
        response.effective_time = float("nan")
    else:
        response.success = True
        response.effective_time = max(request.start_time, now)
        response.message = f"{request.kind} on {request.surface} at {response.effective_time}"
    handled.append(request.surface)
    return response

node.create_service(InjectFault, "/gra/faults/inject", handle)
print("ready", flush=True)
deadline = time.monotonic() + float(sys.argv[1])
try:
    while len(handled) < int(sys.argv[2]) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    # let the last response go out before leaving
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
except (KeyboardInterrupt, ExternalShutdownException):
    pass  # SIGINT from the test: leave cleanly so Fast DDS removes its shared memory
node.destroy_node()
rclpy.try_shutdown()
"""


def test_inject_fault_service_across_two_processes(ros_env):
    import rclpy
    from gra_interfaces.srv import InjectFault
    from rclpy.executors import SingleThreadedExecutor

    from gra_ros.messages import FAST_NODE_KWARGS, call_service

    server = subprocess.Popen(
        [sys.executable, "-c", _SERVER, "20", "2"], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    context = rclpy.Context()
    try:
        assert server.stdout.readline().strip() == "ready"
        rclpy.init(context=context)
        node = rclpy.create_node("fault_client", context=context, **FAST_NODE_KWARGS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(InjectFault, INJECT)

        started = time.monotonic()
        ok = call_service(
            node, client,
            InjectFault.Request(surface="ria", kind="lip", value=0.05, start_time=3.0),
            timeout_s=8.0, executor=executor,
        )
        refused = call_service(
            node, client, InjectFault.Request(surface="rudder", kind="loe", value=0.5),
            timeout_s=4.0, executor=executor,
        )
        elapsed = time.monotonic() - started

        assert ok.success
        assert ok.effective_time == 3.0
        assert "lip on ria" in ok.message
        assert not refused.success
        assert "rudder" in refused.message
        assert math.isnan(refused.effective_time)
        assert elapsed < 10.0
        executor.shutdown()
        node.destroy_node()
    finally:
        if context.ok():
            rclpy.shutdown(context=context)
        try:
            server.wait(timeout=10)
        finally:
            if server.poll() is None:
                server.kill()
                server.wait()
            server.stdout.close()
    assert server.returncode == 0


def test_a_server_on_another_domain_is_not_seen(ros_env):
    import rclpy
    from gra_interfaces.srv import InjectFault
    from rclpy.executors import SingleThreadedExecutor

    from gra_ros.messages import FAST_NODE_KWARGS, call_service

    with pick_domain_id() as other:
        assert int(other) != int(ros_env["ROS_DOMAIN_ID"])
        server = subprocess.Popen(
            [sys.executable, "-c", _SERVER, "20", "1"], env=isolated_env(other),
            stdout=subprocess.PIPE, text=True,
        )
        context = rclpy.Context()
        try:
            assert server.stdout.readline().strip() == "ready"
            rclpy.init(context=context)
            node = rclpy.create_node("far_client", context=context, **FAST_NODE_KWARGS)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            client = node.create_client(InjectFault, INJECT)
            with pytest.raises(TimeoutError, match="not available"):
                call_service(node, client, InjectFault.Request(), timeout_s=1.5,
                             executor=executor)
            executor.shutdown()
            node.destroy_node()
        finally:
            if context.ok():
                rclpy.shutdown(context=context)
            server.send_signal(signal.SIGINT)
            try:
                server.wait(timeout=10)
            finally:
                if server.poll() is None:
                    server.kill()
                    server.wait()
                server.stdout.close()
        assert server.returncode == 0


def test_an_unanswered_call_times_out(ros_env):
    import rclpy
    from gra_interfaces.srv import InjectFault
    from rclpy.executors import SingleThreadedExecutor

    from gra_ros.messages import FAST_NODE_KWARGS, call_service

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("lonely_client", context=context, **FAST_NODE_KWARGS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(InjectFault, INJECT)
        with pytest.raises(TimeoutError, match="not available"):
            call_service(node, client, InjectFault.Request(), timeout_s=0.3, executor=executor)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
