"""Tests of the per-run ROS environment: domain-id validation, leasing and environment copies."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from gra_ros.env import (
    DEFAULT_DOMAIN_RANGE,
    FASTDDS_PROFILES,
    FASTDDS_PROFILES_VAR,
    DomainError,
    DomainLease,
    claim_domain_id,
    domain_ports,
    isolated_env,
    lock_holder,
    pick_domain_id,
    validate_domain_id,
)


@pytest.fixture
def lock_dir(tmp_path):
    """A private lock directory, so these tests neither block nor are blocked by real runs."""
    return tmp_path / "domains"


def test_isolated_env_sets_the_isolation_variables_without_touching_the_base():
    base = {"PATH": "/usr/bin", "ROS_LOCALHOST_ONLY": "1", "RMW_IMPLEMENTATION": "rmw_x"}
    env = isolated_env(17, base)
    assert env["ROS_DOMAIN_ID"] == "17"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert "ROS_LOCALHOST_ONLY" not in env
    assert env["PATH"] == "/usr/bin"
    assert base == {"PATH": "/usr/bin", "ROS_LOCALHOST_ONLY": "1", "RMW_IMPLEMENTATION": "rmw_x"}


def test_isolated_env_names_the_packaged_fastdds_profile_unless_the_user_has_one():
    assert isolated_env(17, {})[FASTDDS_PROFILES_VAR] == str(FASTDDS_PROFILES)
    own = {FASTDDS_PROFILES_VAR: "/etc/my_profiles.xml"}
    assert isolated_env(17, own)[FASTDDS_PROFILES_VAR] == "/etc/my_profiles.xml"


def test_the_fastdds_profile_sets_a_short_default_writer_heartbeat():
    import xml.etree.ElementTree as ET

    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(FASTDDS_PROFILES).getroot()
    writers = root.findall("p:data_writer", ns)
    assert [w.get("is_default_profile") for w in writers] == ["true"]
    hb = writers[0].find("p:times/p:heartbeatPeriod", ns)
    period = int(hb.find("p:sec", ns).text) + int(hb.find("p:nanosec", ns).text) * 1e-9
    # Fast DDS's own default is 3 s, which every run used to wait out at its end.
    assert 0.0 < period <= 0.1
    lease = root.find("p:participant/p:rtps/p:builtin/p:discovery_config/p:leaseAnnouncement", ns)
    announce = int(lease.find("p:sec", ns).text) + int(lease.find("p:nanosec", ns).text) * 1e-9
    assert 0.0 < announce <= 0.5


@pytest.mark.graph
def test_fastdds_loads_the_profile_without_a_parser_error():
    code = ("import rclpy\nfrom std_msgs.msg import String\nrclpy.init()\n"
            "n = rclpy.create_node('profile_check')\nn.create_publisher(String, 'p', 10)\n"
            "n.destroy_node()\nrclpy.shutdown()\nprint('ok')\n")
    with pick_domain_id() as lease:
        done = subprocess.run([sys.executable, "-c", code], env=isolated_env(lease),
                              capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
    # A malformed file is reported by Fast DDS as "[XMLPARSER Error] ..." and then ignored.
    assert "XMLPARSER" not in done.stderr, done.stderr


def test_isolated_env_keeps_the_users_nonzero_domain():
    assert isolated_env(None, {"ROS_DOMAIN_ID": "42"})["ROS_DOMAIN_ID"] == "42"


@pytest.mark.parametrize("inherited", ["0", "00", ""])
def test_isolated_env_leases_a_free_domain_when_the_user_has_none(inherited):
    env = isolated_env(None, {"ROS_DOMAIN_ID": inherited})
    chosen = int(env["ROS_DOMAIN_ID"])
    low, high = DEFAULT_DOMAIN_RANGE
    assert low <= chosen <= high


def test_isolated_env_accepts_a_lease_and_other_discovery_ranges(lock_dir):
    with pick_domain_id(lock_dir=lock_dir, check_ports=False) as lease:
        env = isolated_env(lease, {}, discovery_range="SUBNET")
        assert env["ROS_DOMAIN_ID"] == str(int(lease)) == f"{lease}"
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    with pytest.raises(DomainError, match="WIDE"):
        isolated_env(5, {}, discovery_range="WIDE")


@pytest.mark.parametrize("bad", [0, 233, -1, 1000, "abc", "7.5", True, 2.5, None])
def test_invalid_domain_ids_are_refused_with_the_value_named(bad):
    with pytest.raises(DomainError, match=str(bad) if bad is not None else "None"):
        validate_domain_id(bad)


def test_invalid_inherited_domain_is_refused():
    with pytest.raises(DomainError, match="300"):
        isolated_env(None, {"ROS_DOMAIN_ID": "300"})


def test_valid_domain_ids_round_trip():
    assert validate_domain_id(1) == 1
    assert validate_domain_id("232") == 232
    assert validate_domain_id(" 7 ") == 7


def test_domain_port_blocks_follow_the_rtps_mapping():
    assert domain_ports(1) == range(7650, 7900)
    assert domain_ports(100).start == 7400 + 250 * 100
    # 232 is the last id whose block starts inside the port space; it is cut at 65535.
    assert domain_ports(232).stop == 65536
    assert len(set(domain_ports(10)) & set(domain_ports(11))) == 0


def test_two_leases_in_one_process_differ(lock_dir):
    a = pick_domain_id(150, 152, lock_dir=lock_dir, check_ports=False)
    b = pick_domain_id(150, 152, lock_dir=lock_dir, check_ports=False)
    try:
        assert isinstance(a, DomainLease) and isinstance(b, DomainLease)
        assert int(a) != int(b)
        assert {int(a), int(b)} <= {150, 151, 152}
    finally:
        a.release()
        b.release()


def test_a_released_id_can_be_leased_again(lock_dir):
    first = pick_domain_id(200, 200, lock_dir=lock_dir, check_ports=False)
    assert first.held
    with pytest.raises(DomainError, match="no free ROS domain id in 200..200"):
        pick_domain_id(200, 200, lock_dir=lock_dir, check_ports=False)
    first.release()
    assert not first.held
    first.release()  # idempotent
    with pick_domain_id(200, 200, lock_dir=lock_dir, check_ports=False) as again:
        assert int(again) == 200
    assert not again.held


def test_a_lease_excludes_other_processes(lock_dir):
    code = (
        "import sys\n"
        "from gra_ros.env import pick_domain_id, DomainError\n"
        "try:\n"
        f"    pick_domain_id(210, 210, lock_dir={str(lock_dir)!r}, check_ports=False)\n"
        "except DomainError:\n"
        "    sys.exit(3)\n"
    )
    with pick_domain_id(210, 210, lock_dir=lock_dir, check_ports=False):
        held = subprocess.run([sys.executable, "-c", code], timeout=60)
    free = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert held.returncode == 3
    assert free.returncode == 0


def test_ids_with_bound_rtps_ports_are_skipped(lock_dir):
    # Occupy one port of a domain's block, as a participant started by hand would.
    for domain in range(220, 233):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("127.0.0.1", domain_ports(domain).start + 10))
        except OSError:
            sock.close()
            continue
        try:
            with pytest.raises(DomainError):
                pick_domain_id(domain, domain, lock_dir=lock_dir, check_ports=True)
            with pick_domain_id(domain, domain, lock_dir=lock_dir, check_ports=False) as lease:
                assert int(lease) == domain
        finally:
            sock.close()
        return
    pytest.fail("no port of domains 220..232 could be bound to run the check")


@pytest.mark.parametrize("low, high", [(0, 10), (10, 233), (20, 10)])
def test_bad_ranges_are_refused(low, high, lock_dir):
    with pytest.raises(DomainError):
        pick_domain_id(low, high, lock_dir=lock_dir)


def test_an_explicit_id_takes_the_lease_lock_and_records_its_holder(lock_dir):
    lease = claim_domain_id(205, note="gra-sil run lip/ftc, bag  bags/x.mcap", lock_dir=lock_dir)
    try:
        assert isinstance(lease, DomainLease) and int(lease) == 205
        assert lock_holder(205, lock_dir) == (os.getpid(), "gra-sil run lip/ftc, bag bags/x.mcap")
        # A free-id search skips it, as it skips any other run's id.
        with pytest.raises(DomainError, match="no free ROS domain id"):
            pick_domain_id(205, 205, lock_dir=lock_dir, check_ports=False)
        # This process holds it already: a claim from here is handed the id (no second lock).
        assert claim_domain_id(205, lock_dir=lock_dir) is None
    finally:
        lease.release()


def test_an_explicit_id_held_by_another_process_is_refused_naming_it(lock_dir):
    code = (
        "import sys\n"
        "from gra_ros.env import claim_domain_id, DomainError\n"
        "try:\n"
        f"    lease = claim_domain_id(206, lock_dir={str(lock_dir)!r})\n"
        "except DomainError as exc:\n"
        "    print(exc)\n"
        "    sys.exit(3)\n"
        "print('parent' if lease is None else 'own')\n"
    )
    child = [sys.executable, "-c", code]
    with pick_domain_id(206, 206, lock_dir=lock_dir, check_ports=False, note="a test run"):
        # Our child: a parent that leased the id for its child hands it down (reproduce, tests).
        handed = subprocess.run(child, capture_output=True, text=True, timeout=60)
        # A grandchild is another run: refused, naming the holder.
        other = subprocess.run([sys.executable, "-c", "import subprocess, sys\n"
                                f"sys.exit(subprocess.run({child!r}).returncode)"],
                               capture_output=True, text=True, timeout=60)
    assert handed.returncode == 0 and handed.stdout.strip() == "parent", handed.stderr
    assert other.returncode == 3
    assert f"ROS_DOMAIN_ID=206 is in use by process {os.getpid()} (a test run)" in other.stdout
    free = subprocess.run(child, capture_output=True, text=True, timeout=60)
    assert free.returncode == 0 and free.stdout.strip() == "own"
