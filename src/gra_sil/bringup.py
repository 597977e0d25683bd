"""Bring up the node graph for one scenario, run it, record it, shut it down.

Every node is its own process on one ``ROS_DOMAIN_ID`` (the user's if set, otherwise a leased
free one) with discovery limited to localhost.  Order of events:

1. build the scenario's models once into ``<bag>.logs/models.npz`` (every node that needs them
   loads that file), then start the recorder and the four nodes; the plant waits at its start
   barrier;
2. when the fault service is up, inject the scenario's faults through it (the same service a
   person would use), so the bag records them as events;
3. announce ``bringup`` on the ready topic; the plant starts step 0 once every node and the
   recorder have matched all their topics;
4. show progress from ``/diagnostics``; if a node dies, stop the rest, keep the bag, and fail
   with the node's name and its last log lines;
5. when all nodes have finished, stop the recorder (it drains and closes the MCAP file).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from gra_contract.scenario import CONTROLLERS, Scenario, load_scenario, resolve_scenario_path
from gra_contract.topics import DIAGNOSTICS_TOPIC, INJECT_SERVICE, NODES
from gra_design.bundle import write_models
from gra_plant.runtime import plant_models
from gra_ros.env import (
    FASTDDS_PROFILES_VAR,
    DomainLease,
    isolated_env,
    pick_domain_id,
    validate_domain_id,
)
from gra_ros.node import CLOCK_MODES, ReadyAnnouncer

#: Process start order: consumers first, the time master last.
START_ORDER: tuple[str, ...] = ("recorder", "faults", "observer", "controller", "plant")
MODULES: dict[str, str] = {
    "recorder": "gra_recorder.node", "faults": "gra_faults.node",
    "observer": "gra_observer.node", "controller": "gra_controller.node",
    "plant": "gra_plant.node",
}
BAG_DIR = Path(__file__).resolve().parents[2] / "bags"
#: A node that has sent its final report (its data are acknowledged by then) and is still
#: running this many seconds later is stopped, and the run says so (see _supervise).
EXIT_GRACE_S = 10.0


class GraphError(RuntimeError):
    """The run failed; the message names the node and quotes its last log lines."""


@dataclass
class RunOptions:
    """What ``gra-sil run`` was asked to do."""

    scenario: str
    controller: str = "ftc"
    clock: str = "lockstep"
    rate: float | None = None
    duration: float | None = None
    speed: float = 0.0
    bag: Path | None = None
    domain_id: int | None = None
    progress: bool = True
    timeout: float = 600.0
    extra_faults: list = field(default_factory=list)


@dataclass
class RunReport:
    """What happened: where the bag is, how fast it went, what each node reported."""

    bag: Path
    domain_id: int
    scenario: Scenario
    wall_time: float
    diagnostics: dict[str, dict[str, str]]
    fault_responses: list[tuple[str, bool, str]]
    log_dir: Path
    warnings: list[str] = field(default_factory=list)

    @property
    def steps_per_second(self) -> float:
        return self.scenario.n_steps / self.wall_time if self.wall_time > 0 else math.nan


class _Proc:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("wb")
        self.popen = subprocess.Popen(
            cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, preexec_fn=_die_with_parent,
        )

    def poll(self) -> int | None:
        return self.popen.poll()

    def tail(self, lines: int = 15) -> str:
        self._log.flush()
        try:
            text = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(deque(text, maxlen=lines))

    def stop(self, sig: int = signal.SIGINT, wait: float = 5.0) -> int | None:
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
                self.popen.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=5.0)
        self._log.close()
        return self.popen.returncode


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the bringup dies, so no node outlives its run (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _node_command(name: str, scenario_path: Path, opts: RunOptions, scenario: Scenario,
                  bag: Path, models: Path) -> list[str]:
    params = {
        "scenario": str(scenario_path), "rate": float(scenario.rate),
        "duration": float(scenario.duration), "clock": opts.clock, "speed": float(opts.speed),
        "models": str(models),
    }
    if name == "controller":
        params["mode"] = opts.controller
    if name == "plant":
        params["wait_for_bringup"] = True
    if name == "recorder":
        params["bag"] = str(bag)
        params["mode"] = opts.controller
    args = [sys.executable, "-m", MODULES[name], "--ros-args"]
    for key, val in params.items():
        text = ("true" if val else "false") if isinstance(val, bool) else str(val)
        args += ["-p", f"{key}:={text}"]
    return args


def default_bag_path(scenario: Scenario, controller: str) -> Path:
    """``bags/<scenario>-<controller>.mcap``."""
    return BAG_DIR / f"{scenario.name}-{controller}.mcap"


def run_graph(opts: RunOptions) -> RunReport:
    """Run one scenario through the node graph; see the module docstring.

    Raises
    ------
    GraphError
        If a node dies or reports a failure, a scenario fault is refused, or the run times out.
    ScenarioError, DomainError
        For bad input, before anything is started.
    """
    if opts.controller not in CONTROLLERS:
        raise ValueError(f"controller: must be one of {list(CONTROLLERS)}, got {opts.controller!r}")
    if opts.clock not in CLOCK_MODES:
        raise ValueError(f"clock: must be one of {list(CLOCK_MODES)}, got {opts.clock!r}")
    if opts.speed < 0 or not math.isfinite(opts.speed):
        raise ValueError(f"speed: must be >= 0 (0 = as fast as possible), got {opts.speed!r}")
    scenario_path = resolve_scenario_path(opts.scenario).resolve()
    scenario = load_scenario(scenario_path).with_overrides(rate=opts.rate, duration=opts.duration)
    bag = Path(opts.bag) if opts.bag else default_bag_path(scenario, opts.controller)
    bag.parent.mkdir(parents=True, exist_ok=True)
    if bag.exists():
        bag.unlink()
    log_dir = bag.with_suffix(".logs")
    log_dir.mkdir(parents=True, exist_ok=True)
    # Built once here rather than in each of the four processes that need them.
    models = write_models(log_dir / "models.npz", scenario, *plant_models(scenario))

    lease: DomainLease | None = None
    if opts.domain_id is not None:
        domain = validate_domain_id(opts.domain_id)
    elif os.environ.get("ROS_DOMAIN_ID", "").strip().lstrip("0"):
        domain = validate_domain_id(os.environ["ROS_DOMAIN_ID"])
    else:
        lease = pick_domain_id()
        domain = int(lease)
    env = isolated_env(domain)
    # Small dense solves: BLAS threads only contend on a few cores, and one thread keeps every
    # process's floating-point results identical to the monolithic loop's.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    if opts.progress:
        print(f"gra-sil run: {scenario.name} / {opts.controller}, ROS_DOMAIN_ID={domain}, "
              f"bag {bag}", file=sys.stderr, flush=True)

    import rclpy  # after the environment is decided: rclpy reads it at init

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION",
                FASTDDS_PROFILES_VAR):
        os.environ[key] = env[key]
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    procs: dict[str, _Proc] = {}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        for name in START_ORDER:
            procs[name] = _Proc(
                name, _node_command(name, scenario_path, opts, scenario, bag, models), env,
                log_dir / f"{name}.log",
            )
        # Where to find this run's processes (e.g. to inject faults or stop one by hand).
        (log_dir / "run.json").write_text(json.dumps({
            "domain_id": domain, "bag": str(bag),
            "pids": {n: p.popen.pid for n, p in procs.items()},
        }, indent=2))
        return _supervise(opts, scenario, bag, domain, procs, context, log_dir)
    finally:
        for proc in procs.values():
            proc.stop(signal.SIGINT)
        rclpy.try_shutdown(context=context)
        if lease is not None:
            lease.release()


def _supervise(opts: RunOptions, scenario: Scenario, bag: Path, domain: int,
               procs: dict[str, _Proc], context, log_dir: Path) -> RunReport:
    from diagnostic_msgs.msg import DiagnosticArray
    from gra_interfaces.srv import InjectFault
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from gra_ros.messages import DIAGNOSTICS_QOS, call_service

    node = Node("gra_bringup", context=context, start_parameter_services=False,
                enable_rosout=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    diagnostics: dict[str, dict[str, str]] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            # ``level`` is a one-byte ``bytes`` in rclpy's generated message.
            values["level"] = str(st.level[0] if isinstance(st.level, bytes) else st.level)
            diagnostics[st.name.removeprefix("gra/")] = values

    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diag, DIAGNOSTICS_QOS)
    announcer = ReadyAnnouncer(node, "bringup")
    client = node.create_client(InjectFault, INJECT_SERVICE)
    deadline = time.monotonic() + opts.timeout

    warnings: list[str] = []
    final_at: dict[str, float] = {}
    stopped: set[str] = set()

    def check_procs() -> None:
        # A node may end only by finishing (status 0); the recorder only when told to.
        for name, proc in procs.items():
            code = proc.poll()
            if code is None or (code == 0 and name != "recorder") or name in stopped:
                continue
            raise GraphError(
                f"node '{name}' exited with status {code} "
                f"({_describe_exit(code)}); last log lines of {proc.log_path}:\n{proc.tail()}"
            )

    def spin_until(cond, what: str) -> None:
        while not cond():
            executor.spin_once(timeout_sec=0.02)
            check_procs()
            if time.monotonic() > deadline:
                raise GraphError(f"timed out after {opts.timeout:g} s waiting for {what}")

    spin_until(lambda: client.service_is_ready(), "the fault service")
    # Let the server's reply writer match our reply reader too (see ros_msgs.call_service).
    settle = time.monotonic() + 0.3
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.02)
    responses: list[tuple[str, bool, str]] = []
    for event in [*scenario.faults, *opts.extra_faults]:
        req = InjectFault.Request(
            surface=event.surface, kind=event.kind, value=float(event.value),
            amplitude=float(event.amplitude), frequency=float(event.frequency),
            start_time=float(event.start_time),
        )
        # Before step 0 a repeated request schedules the same fault again (harmless), so an
        # unanswered one is resent rather than waited on forever.
        try:
            resp = call_service(node, client, req, 5.0, executor=executor, attempts=3)
        except TimeoutError as exc:
            raise GraphError(f"scenario fault {event.surface}/{event.kind}: {exc}") from None
        responses.append((f"{event.surface}/{event.kind}", resp.success, resp.message))
        if not resp.success:
            raise GraphError(f"scenario fault {event.surface}/{event.kind} refused: {resp.message}")
    start = time.monotonic()
    last_print = -math.inf
    workers = list(NODES)
    tty = opts.progress and sys.stderr.isatty()
    while True:
        # The scenario's faults are in: announce until the plant reports.
        announcer.tick("plant" in diagnostics, [])
        executor.spin_once(timeout_sec=0.05)
        check_procs()
        now = time.monotonic()
        _stop_hung_nodes(procs, workers, diagnostics, final_at, stopped, warnings, now)
        if all(procs[n].poll() == 0 or n in stopped for n in workers):
            break
        if now > deadline:
            raise GraphError(f"timed out after {opts.timeout:g} s (steps so far: "
                             f"{diagnostics.get('plant', {}).get('step', '0')})")
        if opts.progress and now - last_print > (0.5 if tty else 5.0):
            last_print = now
            step = int(diagnostics.get("plant", {}).get("step", "0"))
            sim_t = step * scenario.dt
            rtf = sim_t / (now - start) if now > start else 0.0
            line = (f"  t = {sim_t:6.2f} / {scenario.duration:g} s   "
                    f"real-time factor {rtf:5.2f}   step {step}/{scenario.n_steps}")
            print(("\r" + line) if tty else line, end="" if tty else "\n", file=sys.stderr,
                  flush=True)
    wall = time.monotonic() - start
    # Collect the final health reports still in flight, then close the bag.
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end and not all(
        diagnostics.get(n, {}).get("final") == "true" for n in workers
    ):
        executor.spin_once(timeout_sec=0.05)
    code = procs["recorder"].stop(signal.SIGINT, wait=30.0)
    if code != 0:
        raise GraphError(
            f"node 'recorder' exited with status {code} ({_describe_exit(code)}); last log "
            f"lines:\n{procs['recorder'].tail()}"
        )
    if opts.progress:
        end = "\n" if tty else ""
        print(f"{end}  done: {scenario.n_steps} steps in {wall:.2f} s "
              f"({scenario.n_steps / wall:,.0f} steps/s, real-time factor "
              f"{scenario.duration / wall:.2f})", file=sys.stderr, flush=True)
    not_acked = [n for n in workers if diagnostics.get(n, {}).get("data_acked") == "false"]
    if not_acked:
        warnings.append(f"{', '.join(not_acked)}: not every subscriber acknowledged the last "
                        "samples within 5 s; the bag may lack the final steps")
    for text in warnings:
        print(f"warning: {text}", file=sys.stderr, flush=True)
    node.destroy_node()
    return RunReport(bag, domain, scenario, wall, diagnostics, responses, log_dir, warnings)


def _stop_hung_nodes(procs: dict[str, _Proc], workers: list[str],
                     diagnostics: dict[str, dict[str, str]], final_at: dict[str, float],
                     stopped: set[str], warnings: list[str], now: float) -> None:
    """Stop nodes that sent their final report but did not exit within :data:`EXIT_GRACE_S`.

    Seen once (one run of a ``reproduce``; 50 further 10 s runs did not repeat it): every node
    had finished and the bag was complete, yet a process never exited and the run hit its
    timeout.  A final report comes only after the
    node's data are acknowledged by every subscriber, so nothing is lost by stopping it.
    """
    for name in workers:
        if diagnostics.get(name, {}).get("final") == "true":
            final_at.setdefault(name, now)
    for name, since in final_at.items():
        if name in stopped or procs[name].poll() is not None or now - since < EXIT_GRACE_S:
            continue
        stopped.add(name)
        # Every node dumps its threads' Python tracebacks to its log on SIGUSR1 (run_node).
        try:
            os.kill(procs[name].popen.pid, signal.SIGUSR1)
            time.sleep(0.5)
        except OSError:  # it exited meanwhile
            pass
        code = procs[name].stop(signal.SIGTERM, wait=3.0)
        warnings.append(f"node '{name}' sent its final report but had not exited "
                        f"{EXIT_GRACE_S:g} s later; stopped it ({_describe_exit(code)}); where "
                        f"it was stuck is at the end of {procs[name].log_path}")


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return {0: "finished", 1: "failed", 2: "setup error"}.get(code, "error")
