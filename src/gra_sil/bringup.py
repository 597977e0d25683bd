"""Bring up the node graph for one scenario, run it, record it, shut it down.

Every node is its own process on one ``ROS_DOMAIN_ID`` (the user's if set, otherwise a leased
free one) with discovery limited to localhost.  This module decides what runs: it checks the
options, builds the scenario's models once into ``<bag>.logs/models.npz`` (every node that needs
them loads that file) and writes the command line of the recorder and the four nodes.  A
:class:`~gra_sil.supervisor.Supervisor` then runs them: it starts the processes, injects the
scenario's faults through the fault service (the same service a person would use, so the bag
records them as events), opens the start barrier, shows progress from ``/diagnostics``, fails
naming a node that dies (keeping the bag), and stops the recorder when every node has finished
(it drains and closes the MCAP file).

Nodes named in ``external`` (``--external``) are not started here: they run elsewhere, started
with ``gra-sil node`` (:mod:`gra_sil.nodecli`, which builds its command line with
:func:`node_command` too), and the run waits for them at the start barrier.  With
``inject_service`` off (``--no-inject-service``) the fault node offers no inject service and
schedules the scenario's faults itself, so no fault beyond the scenario's can be asked for.
"""

from __future__ import annotations

import math
import os
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

from gra_analysis.progress import Progress
from gra_contract.lockstep import CLOCK_MODES
from gra_contract.scenario import (
    CONTROLLERS,
    FaultEvent,
    Scenario,
    load_scenario,
    resolve_scenario_path,
)
from gra_contract.topics import NODES
from gra_design.bundle import write_models
from gra_faults.runtime import FaultRuntime
from gra_ros.client import RosClient, ros_client
from gra_ros.env import (
    DomainError,
    DomainLease,
    claim_domain_id,
    domain_has_participants,
    pick_domain_id,
    validate_domain_id,
)
from gra_ros.realtime import (
    RealtimeError,
    RealtimeSettings,
    fifo_permitted,
    fifo_thread,
    parse_cpus,
)
from gra_sil.early import CONTAINER, child_env, named_domain, take_lease
from gra_sil.early import NODE_MODULES as MODULES
from gra_sil.external import check_external
from gra_sil.loop import build_runtimes, checked_models, schedule_faults
from gra_sil.processes import fork_server
from gra_sil.supervisor import (
    EXIT_GRACE_S,
    HANG_S,
    GraphError,
    GraphPlan,
    RunReport,
    Supervisor,
)
from gra_sil.viewer import check_viewer, viewer_bridge

__all__ = [
    "BAG_DIR", "EXIT_GRACE_S", "MODULES", "START_ORDER", "GraphError", "RunOptions", "RunReport",
    "check_options", "child_env", "choose_priority", "default_bag_path", "designs_untried",
    "join_command", "node_command", "run_graph",
]

#: Process start order: consumers first, the time master last.
START_ORDER: tuple[str, ...] = ("recorder", "faults", "observer", "controller", "plant")
#: With ``--compose``: the recorder, and one process holding the four nodes.
COMPOSED_ORDER: tuple[str, ...] = ("recorder", CONTAINER)
BAG_DIR = Path(__file__).resolve().parents[2] / "bags"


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
    extra_faults: list[FaultEvent] = field(default_factory=list)
    #: SCHED_FIFO priority of every process of the run (one priority for all); ``None``:
    #: :data:`DEFAULT_PRIORITY` of the clock mode where the OS permits it, normal scheduling
    #: otherwise; 0: off.
    rt_priority: int | None = None
    #: CPUs the nodes and the recorder may run on (``taskset -c`` form); empty: any.
    cpus: str = ""
    #: Nodes started elsewhere (``gra-sil node``) that the run waits for instead of starting.
    external: tuple[str, ...] = ()
    #: Whether the fault node offers ``/gra/faults/inject``; without it the node applies the
    #: scenario's own faults itself (and no other fault can be requested).
    inject_service: bool = True
    #: ``[HOST:]PORT`` of a live Foxglove WebSocket server for the run (``--foxglove``);
    #: ``None``: none (:mod:`gra_sil.viewer`).
    foxglove: str | None = None
    #: A bag whose loads the live view serves beside the run's (``--foxglove-reference``).
    foxglove_reference: str | None = None
    #: The four nodes in one process (``--compose``, :mod:`gra_container.node`), still separate
    #: rclpy nodes over DDS; the recorder stays a process of its own.
    compose: bool = False


#: SCHED_FIFO priority of a run's processes by default, per clock mode: realtime runs, which
#: have deadlines, get 20 (below the kernel's own real-time threads); lockstep runs, which have
#: none, run at normal scheduling.  Lockstep under FIFO was 40 % faster, but a node spinning on
#: a Fast DDS shared-memory lock held by a process of lower priority on the same CPU (which
#: FIFO then never lets run: a priority inversion) froze two graphs of a test run for minutes;
#: that risk buys a deadline, not speed.
DEFAULT_PRIORITY: dict[str, int] = {"realtime": 20, "lockstep": 0}


def default_bag_path(scenario: Scenario, controller: str) -> Path:
    """``bags/<scenario>-<controller>.mcap``, the name made safe (it stays in ``bags/``)."""
    return BAG_DIR / f"{scenario.file_stem}-{controller}.mcap"


@Supervisor.guard  # SIGINT/SIGTERM before the supervisor takes over: one line, no traceback
def run_graph(opts: RunOptions) -> RunReport:
    """Run one scenario through the node graph; see the module docstring.

    Every check comes before any file is touched or node started: the options, the
    scenario, the bag path, the models (built once, the step rate checked against their
    modes), the designs when the scenario departs from the tested defaults, and the domain
    (an explicit id takes the lease lock, :func:`gra_ros.env.claim_domain_id`, and is refused
    when another gra-sil bringup is live on it).  Only the fork server may run already
    (:mod:`gra_sil.early`, importing modules); a run that fails a check never takes it, and
    the entry point stops it.

    Raises
    ------
    GraphError
        If a node dies or reports a failure, a scenario fault is refused, or the run times out.
    ScenarioError, DomainError, ValueError
        For bad input, before anything is started or deleted.
    """
    check_options(opts)
    viewer = check_viewer(opts.foxglove, opts.foxglove_reference)
    priority = choose_priority(opts.rt_priority, opts.clock)
    scenario_path = resolve_scenario_path(opts.scenario).resolve()
    scenario = load_scenario(scenario_path).with_overrides(rate=opts.rate, duration=opts.duration)
    bag = Path(opts.bag) if opts.bag else default_bag_path(scenario, opts.controller)
    _check_bag_path(bag)
    log_dir = bag.with_suffix(".logs")
    models_file = log_dir / "models.npz"
    models = checked_models(scenario)
    if designs_untried(scenario):
        build_runtimes(scenario, opts.controller, models)
    # The fault node would refuse them only once the graph is up.
    schedule_faults(FaultRuntime(scenario), scenario, (*scenario.faults, *opts.extra_faults))
    commands = {name: node_command(name, scenario_path, opts, scenario, bag, models_file,
                                    priority)
                for name in (COMPOSED_ORDER if opts.compose else START_ORDER)
                if name not in opts.external}
    domain, lease = _choose_domain(opts.domain_id, f"gra-sil run {scenario.name}/"
                                                   f"{opts.controller}, bag {bag}")
    try:
        plan = GraphPlan(scenario, commands, child_env(domain), bag, log_dir,
                         faults=(*scenario.faults, *opts.extra_faults) if opts.inject_service
                         else (), timeout=opts.timeout, external=tuple(opts.external),
                         inject_service=opts.inject_service, stall_s=_stall_limit(opts, scenario),
                         composed=NODES if opts.compose else ())
        # A leased id had no bound port; on an explicit one, participants mean: listen.
        explicit = named_domain(opts.domain_id) is not None
        probe = explicit and domain_has_participants(domain)
        # The nodes' priority: its DDS threads, started in here, inherit it.
        # The fork server first: it imports the nodes' modules while the bringup starts.
        with fork_server(plan.env, MODULES.values()), fifo_thread(priority), \
                ros_client(domain, "gra_bringup") as ros:
            if probe:
                _refuse_live_graph(ros, domain)
            bag.parent.mkdir(parents=True, exist_ok=True)
            if bag.exists():
                bag.unlink()
            log_dir.mkdir(parents=True, exist_ok=True)
            # Built once here rather than in each of the four processes that need them.
            write_models(models_file, scenario, *models)
            progress = Progress(scenario.n_steps, f"  {scenario.name}/{opts.controller}",
                                unit="steps", enabled=opts.progress, every_s=0.5,
                                plain_every_s=5.0, transient=True)
            progress.print(f"gra-sil run: {scenario.name} / {opts.controller}, "
                           f"ROS_DOMAIN_ID={domain}, bag {bag}")
            for name in opts.external:
                progress.print(f"  waiting for the external {name} node: "
                              f"{join_command(name, scenario_path, opts, domain)}")
            with viewer_bridge(viewer, plan.env, log_dir, progress):
                return Supervisor(plan, ros, progress).run()
    finally:
        if lease is not None:
            lease.release()


def check_options(opts: RunOptions) -> None:
    if opts.controller not in CONTROLLERS:
        raise ValueError(f"controller: must be one of {list(CONTROLLERS)}, got {opts.controller!r}")
    if opts.clock not in CLOCK_MODES:
        raise ValueError(f"clock: must be one of {list(CLOCK_MODES)}, got {opts.clock!r}")
    if opts.speed < 0 or not math.isfinite(opts.speed):
        raise ValueError(f"speed: must be >= 0 (0 = as fast as possible), got {opts.speed:g}")
    if not opts.timeout > 0:
        raise ValueError(f"timeout: must be > 0 s, got {opts.timeout:g}")
    if opts.rt_priority is not None:
        RealtimeSettings(priority=opts.rt_priority)
    RealtimeSettings(cpus=parse_cpus(opts.cpus))
    check_external(opts.external)
    if opts.compose and opts.external:
        raise ValueError("--compose holds all four nodes in one process; it cannot be combined "
                         f"with --external {','.join(opts.external)}")
    if not opts.inject_service and opts.extra_faults:
        raise ValueError(f"--no-inject-service: the fault node then applies only the scenario's "
                         f"own faults; put the {len(opts.extra_faults)} extra fault(s) into the "
                         f"scenario file")


def _stall_limit(opts: RunOptions, scenario: Scenario) -> float:
    """How long a lockstep run may go without a step while every node reports before it is
    called stalled: :data:`HANG_S`, plus two steps' pacing when ``--speed`` slows it."""
    if opts.clock != "lockstep":
        return math.inf  # the plant's timer steps on whatever the chain does
    return HANG_S + (2 * scenario.dt / opts.speed if opts.speed > 0 else 0.0)


def join_command(name: str, scenario_path: Path, opts: RunOptions, domain: int) -> str:
    """The ``gra-sil node`` command that starts the external node ``name`` of this run (on
    another machine: with the discovery settings that reach this one, see the README)."""
    args = ["gra-sil", "node", name, "--scenario", str(scenario_path), "--controller",
            opts.controller, "--domain", str(domain)]
    for flag, value in (("--rate", opts.rate), ("--duration", opts.duration),
                        ("--rt-priority", opts.rt_priority), ("--cpus", opts.cpus or None)):
        if value is not None:
            args += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    if opts.clock != "lockstep":
        args += ["--clock", opts.clock]
    if name == "faults" and not opts.inject_service:
        args.append("--no-inject-service")
    return shlex.join(args)


def choose_priority(asked: int | None, clock: str, prog: str = "gra-sil run") -> int:
    """The nodes' SCHED_FIFO priority: the one asked for, else the :data:`DEFAULT_PRIORITY` of
    the ``clock`` mode where the OS permits it; when it does not, say so once and run at normal
    priority.

    Raises
    ------
    RealtimeError
        If a priority was asked for explicitly and the OS refuses it.
    """
    wanted = DEFAULT_PRIORITY[clock] if asked is None else asked
    refused = fifo_permitted(wanted) if wanted else None
    if refused is None:
        return wanted
    if asked is not None:
        raise RealtimeError(f"--rt-priority {asked}: {refused}; use --rt-priority 0 to run at "
                            "normal priority")
    print(f"{prog}: note: {refused}; the nodes run at normal priority", file=sys.stderr)
    return 0


def _check_bag_path(bag: Path) -> None:
    """Refuse a bag path that names a folder, or whose folder cannot be made or written."""
    if bag.is_dir():
        raise ValueError(f"--bag: {str(bag)!r} is a folder; name the .mcap file to write")
    folder = next((p for p in (bag.parent, *bag.parent.parents) if p.exists()), Path("."))
    if not folder.is_dir():
        raise ValueError(f"--bag: {str(folder)!r} is a file, so {str(bag)!r} cannot be made")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"--bag: folder {str(folder)!r} is not writable")


def designs_untried(scenario: Scenario) -> bool:
    """Whether the scenario changes an input of the observer and controller designs (model,
    rate, actuator, observer, controller or noise settings) from the defaults every test
    designs with.  Only then does the bringup design them itself before starting (0.5-1 s),
    so that a design that fails is refused before any file is touched."""
    default = Scenario(name=scenario.name)
    return bool(scenario.plant_matrices or scenario.plant_config or scenario.actuator
                or scenario.observer or scenario.controller or scenario.rate != default.rate
                or scenario.noise_std != default.noise_std)


def _choose_domain(domain_id: int | None, note: str) -> tuple[int, DomainLease | None]:
    """The run's domain: the option, else the user's ``ROS_DOMAIN_ID``, else a leased free one.

    An explicit id takes its lease lock too (:func:`gra_ros.env.claim_domain_id`); the lease
    (``None`` when the parent process holds it for this run) must be released when the run
    is over.

    Raises
    ------
    DomainError
        Naming ``--domain`` or ``ROS_DOMAIN_ID`` when the id is invalid or in use.
    """
    named = named_domain(domain_id)
    if named is None:
        # the one gra_sil.early leased at the command's start, if it did
        lease = take_lease() or pick_domain_id(note=note)
        return int(lease), lease
    source, value = named
    try:
        domain = validate_domain_id(value)
    except DomainError as exc:
        raise DomainError(f"{source}: {exc}") from None
    return domain, claim_domain_id(domain, note=note)


#: How long the bringup listens for another bringup on an explicit domain that has
#: participants (discovery on localhost answers within a few hundred ms).
PROBE_S = 1.0


def _refuse_live_graph(ros: RosClient, domain: int) -> None:
    """Refuse a domain on which another gra-sil bringup is live.

    The lease lock already refuses a run started on this machine with the same lock folder;
    this catches a graph started by other means (another lock folder, another user).  Nodes
    that merely wait for a run (started on their own) do not count: only a second
    ``gra_bringup`` node does.

    Raises
    ------
    DomainError
        Naming the domain.
    """
    def others() -> int:
        names = [name for name, _ in ros.node.get_node_names_and_namespaces()]
        return names.count(ros.node.get_name()) - 1

    if ros.spin_until(lambda: others() > 0, PROBE_S):
        raise DomainError(
            f"ROS_DOMAIN_ID={domain} already has a live gra-sil graph (another "
            f"{ros.node.get_name()} node is on it); wait for that run to end or choose "
            f"another id"
        )


def node_command(name: str, scenario_path: Path, opts: RunOptions, scenario: Scenario,
                  bag: Path | None, models: Path, priority: int) -> list[str]:
    """The command line of process ``name``, its parameters given as ``--ros-args -p``.

    Every process of the run gets the same priority (the bringup too): they share Fast DDS's
    shared-memory ports, whose locks wait by spinning and yielding, and a yield hands the CPU
    only to a thread of the same priority; one of lower priority holding the lock would never
    get it back.
    """
    params: dict[str, object] = {
        "scenario": str(scenario_path), "rate": float(scenario.rate),
        "duration": float(scenario.duration), "clock": opts.clock, "speed": float(opts.speed),
        "models": str(models),
        "rt_priority": priority,
        "lock_memory": priority > 0,
    }
    if opts.cpus:  # an empty value does not parse as a ROS argument; the default is any CPU
        params["cpus"] = opts.cpus
    own = {
        "controller": {"mode": opts.controller},
        "faults": {"inject_service": opts.inject_service},
        "plant": {"wait_for_bringup": True},
        "recorder": {"bag": str(bag), "mode": opts.controller},
    }
    if name == CONTAINER:  # each node's own parameters, addressed to it by its node name
        params.update({f"gra_{node}:{key}": val for node in NODES
                       for key, val in own.get(node, {}).items()})
    else:
        params.update(own.get(name, {}))
    args = [sys.executable, "-m", MODULES[name], "--ros-args"]
    for key, val in params.items():
        text = ("true" if val else "false") if isinstance(val, bool) else str(val)
        args += ["-p", f"{key}:={text}"]
    return args
