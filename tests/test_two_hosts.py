"""The graph split over two hosts: two network namespaces joined by a veth pair.

Namespace A (``10.231.N.1/24``) is the bench: ``gra-sil run lip --external observer,controller``
runs the bringup, the plant, the fault node and the recorder there.  Namespace B (``.2/24``) is
the flight-control computer: the observer and the controller, each with ``gra-sil node``.  The
veth pair is the only link of either namespace, so no message of the run leaves them.  The bag
must hold the rows of the same run on one host, bit for bit.

Discovery and transport, and why (measured with the Fast DDS 2.14.5 of the PyPI wheels and
Jazzy's rmw_fastrtps); the one exception to localhost-only discovery in the tests is here:

* ``ROS_STATIC_PEERS=<the other namespace's address>`` on both sides.  rmw_fastrtps makes the
  static peers Fast DDS initial peers under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` as well
  as ``SUBNET``, and its LOCALHOST UDP transport is not bound to the loopback interface.  So A
  keeps the bringup's LOCALHOST (the bringup's own participant always has it, from
  ``gra_ros.client``) and still reaches B at its address.
* B runs its nodes with ``--discovery-range SUBNET`` and ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``.
  Under LOCALHOST rmw_fastrtps adds a shared-memory transport whatever the XML profile says,
  and the namespaces share ``/dev/shm``: that would not prove two hosts.  With SUBNET Fast DDS
  keeps its builtin transports, which that variable (honoured by this build) cuts to UDPv4; a
  locator is used only when both ends have its transport, so every message between A and B
  crosses the veth as UDP.  Checked below: no process of B maps a Fast DDS shared-memory file
  (A's do, on LOCALHOST, so the check can see one), and B's end of the veth sent at least the
  bytes of the rows B publishes.
* Both ends of the veth must be up (carrier) before any participant is created: Fast DDS lists
  the interfaces once, then, and a participant made while the link was still coming up
  announced no address the other side could reach (discovery failed in 3 of 4 tries).

Skipped, saying why, only where network namespaces cannot be made.
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

from gra_bag import read_bag
from gra_contract.scenario import load_scenario
from gra_contract.topics import PUBLISHER, TOPICS
from graphrun import run_graph, run_info
from test_external import LIP, Procs, assert_same_rows
from test_graph import assert_clean_lockstep

#: The nodes that run on the second host.
REMOTE = ("observer", "controller")


@dataclass(frozen=True)
class Hosts:
    """The two namespaces, their addresses and veth ends."""

    a: str
    b: str
    addr_a: str
    addr_b: str
    veth_b: str

    def exec_in(self, ns: str) -> tuple[str, ...]:
        return ("ip", "netns", "exec", ns)


def _ip(*args: str) -> str:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, f"ip {' '.join(args)}: {done.stderr.strip()}"
    return done.stdout


def netns_pids(name: str) -> list[int]:
    """The processes in namespace ``name`` (by the inode of their network namespace)."""
    try:
        inode = os.stat(f"/run/netns/{name}").st_ino
    except OSError:
        return []
    pids = []
    for entry in os.listdir("/proc"):
        try:
            if entry.isdigit() and os.stat(f"/proc/{entry}/ns/net").st_ino == inode:
                pids.append(int(entry))
        except OSError:
            continue
    return pids


@pytest.fixture
def two_hosts():
    """Two namespaces of this test's own, joined by a veth pair; always removed, with whatever
    still runs in them."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2) to make network namespaces with")
    tag = f"{os.getpid() % 100000:05d}{secrets.randbelow(1000):03d}"
    net = f"10.231.{secrets.randbelow(256)}"
    hosts = Hosts(f"gra-sil-a-{tag}", f"gra-sil-b-{tag}", f"{net}.1", f"{net}.2", f"gvb{tag}")
    made: list[str] = []
    try:
        probe = subprocess.run(["ip", "netns", "add", hosts.a], capture_output=True, text=True)
        if probe.returncode != 0:
            pytest.skip(f"cannot make a network namespace here: `ip netns add` said "
                        f"{probe.stderr.strip() or probe.returncode}")
        made.append(hosts.a)
        _ip("netns", "add", hosts.b)
        made.append(hosts.b)
        veth_a = f"gva{tag}"
        _ip("link", "add", veth_a, "netns", hosts.a, "type", "veth", "peer", "name",
            hosts.veth_b, "netns", hosts.b)
        for ns, dev, addr in ((hosts.a, veth_a, hosts.addr_a), (hosts.b, hosts.veth_b,
                                                                  hosts.addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
            # SUBNET discovery also multicasts: keep it on the veth too.
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        deadline = time.monotonic() + 10.0
        while not all("LOWER_UP" in _ip("-n", ns, "-o", "link", "show", "dev", dev)
                      for ns, dev in ((hosts.a, veth_a), (hosts.b, hosts.veth_b))):
            assert time.monotonic() < deadline, "the veth pair did not come up"
            time.sleep(0.05)
        yield hosts
    finally:
        for ns in made:
            for pid in netns_pids(ns):  # only this test's processes can be in its namespaces
                try:
                    os.kill(pid, 9)
                except OSError:
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


class ShmWatch(threading.Thread):
    """Samples, until stopped, which Fast DDS shared-memory files each process of the two
    namespaces maps, and how often a node process with Fast DDS loaded was seen."""

    def __init__(self, hosts: Hosts) -> None:
        super().__init__(daemon=True)
        self.hosts = hosts
        self.mapped: dict[str, set[str]] = defaultdict(set)
        self.seen: dict[str, int] = defaultdict(int)
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(0.1):
            for ns in (self.hosts.a, self.hosts.b):
                for pid in netns_pids(ns):
                    self._sample(ns, pid)

    def _sample(self, ns: str, pid: int) -> None:
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            maps = Path(f"/proc/{pid}/maps").read_text(errors="replace").splitlines()
        except OSError:
            return
        # A node forked from the bringup's fork server shows its command as one title.
        words = [w for a in cmdline for w in a.split(b" ")]
        node = next((w.decode() for w in words if w.endswith(b".node")), None)
        if node is None or not any("libfastrtps" in line for line in maps):
            return
        self.seen[node] += 1
        self.mapped[ns] |= {line.split()[-1] for line in maps if "/dev/shm/fastrtps" in line}


def test_a_bench_split_over_two_hosts_records_the_one_host_bag(two_hosts, domain, tmp_path):
    hosts = two_hosts
    one_host = tmp_path / "one-host.mcap"
    code, _out, err = run_graph(LIP[0], "ftc", one_host, *LIP[1:])
    assert code == 0, err[-3000:]
    bag = tmp_path / "two-hosts.mcap"
    procs = Procs(tmp_path)
    watch = ShmWatch(hosts)
    watch.start()
    try:
        run = procs.start("run", "run", *LIP, "--external", ",".join(REMOTE), "--domain",
                          str(domain), "--bag", str(bag), "--quiet",
                          env={"ROS_STATIC_PEERS": hosts.addr_b}, prefix=hosts.exec_in(hosts.a))
        remote_env = {"ROS_STATIC_PEERS": hosts.addr_a, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
        nodes = [procs.start(n, "node", n, "--scenario", LIP[0], *LIP[1:], "--domain",
                             str(domain), "--discovery-range", "SUBNET", env=remote_env,
                             prefix=hosts.exec_in(hosts.b)) for n in REMOTE]
        code, err = procs.wait(run, timeout=90)
        assert code == 0, err[-3000:]
        for node in nodes:
            node_code, node_err = procs.wait(node, timeout=30)
            assert node_code == 0, node_err[-3000:]
        sent = int(_ip("netns", "exec", hosts.b, "cat",
                       f"/sys/class/net/{hosts.veth_b}/statistics/tx_bytes"))
    finally:
        watch.done.set()
        watch.join(timeout=5)
        procs.close()
    info = run_info(bag)
    assert set(info["pids"]) == {"recorder", "faults", "plant"}
    # B's nodes used no shared memory; A's did (so the samples would have shown it).
    assert watch.seen["gra_observer.node"] >= 3 and watch.seen["gra_controller.node"] >= 3, \
        dict(watch.seen)
    assert watch.mapped[hosts.b] == set(), sorted(watch.mapped[hosts.b])
    assert watch.mapped[hosts.a], "no shared memory seen in A: the probe sees nothing"
    recorded = read_bag(bag)
    remote_rows = sum(recorded.arrays[t.name].data.size * 8 for t in TOPICS
                      if PUBLISHER[t] in REMOTE)
    assert sent >= remote_rows, f"B sent {sent} bytes, its rows alone are {remote_rows}"
    assert_clean_lockstep(recorded, load_scenario(LIP[0]).with_overrides(duration=2.0).n_steps)
    assert_same_rows(bag, one_host)
