"""Tests of the gra_interfaces package: its definitions and a real two-process service call."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gra_ros.client import ros_client
from gra_ros.env import isolated_env, pick_domain_id

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "gra_interfaces"
INJECT = "/gra/faults/inject"


@pytest.fixture
def ros_env():
    """The environment of a freshly leased, localhost-only domain (clients: ``ros_client``)."""
    with pick_domain_id() as lease:
        yield isolated_env(lease)


def _domain(env) -> int:
    return int(env["ROS_DOMAIN_ID"])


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
    from gra_interfaces.srv import InjectFault

    server = subprocess.Popen(
        [sys.executable, "-c", _SERVER, "20", "2"], env=ros_env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert server.stdout.readline().strip() == "ready"
        with ros_client(_domain(ros_env), "fault_client") as ros:
            started = time.monotonic()
            ok = ros.call(InjectFault, INJECT, InjectFault.Request(
                surface="ria", kind="lip", value=0.05, start_time=3.0), timeout_s=8.0)
            refused = ros.call(InjectFault, INJECT, InjectFault.Request(
                surface="rudder", kind="loe", value=0.5), timeout_s=4.0)
            elapsed = time.monotonic() - started

        assert ok.success
        assert ok.effective_time == 3.0
        assert "lip on ria" in ok.message
        assert not refused.success
        assert "rudder" in refused.message
        assert math.isnan(refused.effective_time)
        assert elapsed < 10.0
    finally:
        try:
            server.wait(timeout=10)
        finally:
            if server.poll() is None:
                server.kill()
                server.wait()
            server.stdout.close()
    assert server.returncode == 0


def test_a_server_on_another_domain_is_not_seen(ros_env):
    from gra_interfaces.srv import InjectFault

    with pick_domain_id() as other:
        assert int(other) != _domain(ros_env)
        server = subprocess.Popen(
            [sys.executable, "-c", _SERVER, "20", "1"], env=isolated_env(other),
            stdout=subprocess.PIPE, text=True,
        )
        try:
            assert server.stdout.readline().strip() == "ready"
            with ros_client(_domain(ros_env), "far_client") as ros, \
                    pytest.raises(TimeoutError, match="not available"):
                ros.call(InjectFault, INJECT, InjectFault.Request(), timeout_s=1.5)
        finally:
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
    from gra_interfaces.srv import InjectFault

    with ros_client(_domain(ros_env), "lonely_client") as ros, \
            pytest.raises(TimeoutError, match="not available"):
        ros.call(InjectFault, INJECT, InjectFault.Request(), timeout_s=0.3)


def test_a_client_leaves_the_environment_as_it_found_it(ros_env, monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    before = dict(os.environ)
    with ros_client(_domain(ros_env), "passing_client") as ros:
        assert os.environ["ROS_DOMAIN_ID"] == str(ros.domain_id) == ros_env["ROS_DOMAIN_ID"]
        assert "ROS_LOCALHOST_ONLY" not in os.environ
    assert dict(os.environ) == before
