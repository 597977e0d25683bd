"""``gra-sil node NAME``: one node of a run on its own, in the foreground.

A flight-control computer or a second PC joins a bench this way: ``gra-sil run ... --external
NAME`` waits for the node instead of starting it (:mod:`gra_sil.external`), and ``gra-sil node
NAME`` with the run's scenario, controller, rate and duration starts it here.  The node is
started as the bringup would start it: the same command line and ``--ros-args -p`` parameters
(:func:`gra_sil.bringup.node_command`), the same environment (:func:`gra_sil.early.child_env`:
the domain, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless ``--discovery-range`` widens it,
the Fast DDS profile, one BLAS thread) and the same SCHED_FIFO priority rule.  Without
``--models`` it builds the run's models file itself, as the bringup does, into a temporary
folder removed when the node ends.

This process stays the node's parent in the foreground (the node dies with it): the first
Ctrl-C or SIGTERM is passed on to the node, which stops cleanly, a second one kills it.  The
exit status is the node's (0 finished, 1 failed, 2 could not start), 128 + the signal after a
signal (130 for Ctrl-C).  Bad arguments are refused with one line and status 2 before anything
starts.
"""

from __future__ import annotations

import argparse
import functools
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from gra_contract.lockstep import CLOCK_MODES
from gra_contract.scenario import CONTROLLERS, load_scenario, resolve_scenario_path
from gra_contract.topics import NODES
from gra_sil.external import EXTERNAL_NODES, STAY_WITH_BRINGUP

#: Discovery ranges a node started here may use (``ROS_AUTOMATIC_DISCOVERY_RANGE``).
DISCOVERY_RANGES: tuple[str, ...] = ("LOCALHOST", "SUBNET")


def add_node_parser(sub: Any) -> None:
    """``gra-sil node NAME --scenario S ...``."""
    p = sub.add_parser("node", help="run one node of a graph on its own (for run --external)")
    p.add_argument("name", choices=NODES,
                   help=f"the node to run: {', '.join(EXTERNAL_NODES)} (the plant stays with "
                        "the bringup)")
    p.add_argument("--scenario", required=True, help="the run's scenario YAML or bundled name")
    p.add_argument("--controller", choices=CONTROLLERS, default="ftc")
    p.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    p.add_argument("--rate", type=float, help="step rate in Hz (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--domain", type=int, help="the run's ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID)")
    p.add_argument("--models", metavar="FILE.npz",
                   help="the run's models file (default: built here, as the bringup does)")
    p.add_argument("--discovery-range", choices=DISCOVERY_RANGES, default="LOCALHOST",
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE (default LOCALHOST; another host is "
                        "reached through ROS_STATIC_PEERS, see the README)")
    p.add_argument("--no-inject-service", action="store_true",
                   help="faults only: offer no /gra/faults/inject, apply the scenario's faults "
                        "(for a run with --no-inject-service)")
    p.add_argument("--rt-priority", type=int, metavar="N",
                   help="SCHED_FIFO priority, 1-90 (default: the bringup's; 0: normal)")
    p.add_argument("--cpus", default="", metavar="LIST", help="CPUs the node may use")
    p.add_argument("--write-models", metavar="FILE.npz",
                   help="only write the run's models file and print the `ros2 run` command "
                        "that starts this node with it (for a colcon workspace)")
    p.set_defaults(func=run_node_command)


def run_node_command(args: argparse.Namespace) -> int:
    """Check the arguments, build the models unless given, run the node until it ends.

    Raises
    ------
    ValueError
        One line for every bad argument (scenario, domain, models file, options), before
        anything is started.
    """
    # Here, not at the top: building the parser of every command must not load ROS.
    from gra_design.bundle import load_models, write_models
    from gra_faults.runtime import FaultRuntime
    from gra_sil.bringup import (
        RunOptions,
        check_options,
        child_env,
        choose_priority,
        designs_untried,
        node_command,
    )
    from gra_sil.loop import build_runtimes, checked_models, schedule_faults

    opts = RunOptions(scenario=args.scenario, controller=args.controller, clock=args.clock,
                      rate=args.rate, duration=args.duration, rt_priority=args.rt_priority,
                      cpus=args.cpus, inject_service=not args.no_inject_service)
    check_options(opts)
    if args.name in STAY_WITH_BRINGUP and not args.write_models:  # two time masters: corrupt
        raise ValueError(f"the {args.name} cannot run on its own: "
                         f"{STAY_WITH_BRINGUP[args.name]} (`gra-sil run`)")
    if args.no_inject_service and args.name != "faults":
        raise ValueError("--no-inject-service: only the faults node offers the inject service")
    domain = _node_domain(args.domain)
    scenario_path = resolve_scenario_path(opts.scenario).resolve()
    scenario = load_scenario(scenario_path).with_overrides(rate=opts.rate, duration=opts.duration)
    if args.name == "faults":  # what the node would refuse only once it is built
        schedule_faults(FaultRuntime(scenario), scenario)
    folder = None
    try:
        if args.write_models:
            models = checked_models(scenario)
            models_file = write_models(Path(args.write_models), scenario, *models)
        elif args.models:
            models_file = Path(args.models)
            if not models_file.is_file():
                raise ValueError(f"--models: no file {args.models!r}")
            models = checked_models(scenario, load_models(models_file, scenario))
        else:
            models = checked_models(scenario)
            folder = Path(tempfile.mkdtemp(prefix=f"gra-sil-node-{args.name}-"))
            models_file = write_models(folder / "models.npz", scenario, *models)
        if args.name in ("observer", "controller") and designs_untried(scenario):
            build_runtimes(scenario, opts.controller, models)  # a failing design: refused now
        priority = choose_priority(opts.rt_priority, opts.clock, "gra-sil node")
        cmd = node_command(args.name, scenario_path, opts, scenario, None, models_file,
                            priority)
        if args.write_models:
            print(shlex.join(ros2_run_command(args.name, cmd)))
            return 0
        env = child_env(domain, args.discovery_range)
        print(f"gra-sil node: {args.name} of {scenario.name}/{opts.controller} on "
              f"ROS_DOMAIN_ID={domain} (discovery {args.discovery_range}), waiting for the "
              "run's other nodes", file=sys.stderr, flush=True)
        return run_foreground(args.name, cmd, env)
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def ros2_run_command(name: str, cmd: list[str]) -> list[str]:
    """``cmd`` (``python -m gra_<pkg>.node --ros-args ...``) as ``ros2 run`` would start it
    from a colcon workspace: the package's console entry point ``<name>_node``."""
    from gra_sil.bringup import MODULES

    package = MODULES[name].split(".")[0]
    return ["ros2", "run", package, f"{name}_node", *cmd[cmd.index("--ros-args"):]]


def _node_domain(given: int | None) -> int:
    """The run's domain: ``--domain``, else ``ROS_DOMAIN_ID``; never leased (the run holds it).

    Raises
    ------
    ValueError
        Naming the source when the id is invalid, or when neither gives one.
    """
    from gra_ros.env import DomainError, validate_domain_id

    if given is not None:
        source, value = "--domain", given
    elif os.environ.get("ROS_DOMAIN_ID", "").strip():
        source, value = "ROS_DOMAIN_ID", os.environ["ROS_DOMAIN_ID"]
    else:
        raise ValueError("no domain: pass --domain N (or set ROS_DOMAIN_ID) with the id "
                         "`gra-sil run` printed")
    try:
        return validate_domain_id(value)
    except DomainError as exc:
        raise DomainError(f"{source}: {exc}") from None


def run_foreground(name: str, cmd: list[str], env: dict[str, str]) -> int:
    """Run the node process ``cmd`` until it exits, passing SIGINT/SIGTERM on; its status.

    The node runs in a session of its own, so a terminal's Ctrl-C reaches it once, from here
    (two at once would cut its shutdown short); a second signal kills it.  It gets the
    bringup's child set-up: normal scheduling until it takes its own, and SIGTERM when this
    process dies.
    """
    from gra_sil.endings import describe_exit
    from gra_sil.processes import child_setup

    received: list[int] = []
    proc: subprocess.Popen[bytes] | None = None

    def forward(signum: int, _frame: object) -> None:
        received.append(signum)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signum if len(received) == 1 else signal.SIGKILL)

    saved = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=functools.partial(child_setup, os.getpid()))
        if received:  # came while it was being started
            proc.send_signal(received[0])
        code = proc.wait()
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
    if received:
        what = "Ctrl-C (SIGINT)" if received[0] == signal.SIGINT else signal.Signals(
            received[0]).name
        note = "" if code == 0 else f" (the node: {describe_exit(code)})"
        print(f"gra-sil node: {name}: stopped by {what}{note}", file=sys.stderr)
        return 128 + received[0]
    if code < 0:
        print(f"gra-sil node: {name}: the node was {describe_exit(code)}", file=sys.stderr)
        return 128 - code
    return code
