"""``gra-sil`` command line.

Each subcommand is a thin wrapper: parsing here, the work in the packages' cores.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gra_contract.lockstep import CLOCK_MODES
from gra_contract.scenario import CONTROLLERS
from gra_contract.topics import INJECTABLE_KINDS, SURFACES
from gra_contract.version import software_version
from gra_ros.env import default_blas_threads


class CliError(Exception):
    """A user error: printed as one line, exit status 2, no traceback."""


def _cmd_model(args: argparse.Namespace) -> int:
    from gra_plant.builder import build_model, load_aircraft_config
    from gra_plant.summary import summarise

    if args.export:
        _writable_folder(Path(args.export).parent, "--export", args.export)
    if args.model is not None:
        from gra_sil.gustcli import model_command

        return model_command(args.model, args.export)
    if args.matrices:
        from gra_design.statespace import StateSpaceModel

        model = StateSpaceModel.load(args.matrices)
    else:
        model = build_model(load_aircraft_config(args.config))
    print(summarise(model))
    if args.export:
        path = model.save(args.export)
        print(f"wrote continuous-time model to {path}")
    return 0


def _cmd_gust(args: argparse.Namespace) -> int:
    from gra_sil.gustcli import gust_command, gust_report

    print(gust_report(gust_command(args.model, args.H, args.out)))
    return 0


def _add_gust_parser(sub: Any) -> None:
    p = sub.add_parser("gust", help="CS-25 tuned gust of a model: station loads to a CSV file")
    p.add_argument("model", metavar="MODEL", help="regional_jet, a model description .yaml "
                   "(models/dc3.yaml), an aircraft .yaml or a .npz/.mat model")
    p.add_argument("--H", required=True, help="gust gradient (m), or LO:HI:N for the envelope")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="where to write the loads")
    p.set_defaults(func=_cmd_gust)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from gra_contract.scenario import load_scenario
    from gra_sil.loop import run

    scenario = load_scenario(args.scenario).with_overrides(rate=args.rate, duration=args.duration)
    out = _simulate_out(args.out, scenario.file_stem, args.controller) if args.out else None
    result = run(scenario, controller=args.controller)
    loads = result.arrays["plant/loads"]
    print(
        f"{scenario.name} / {args.controller}: {scenario.n_steps} steps at {scenario.rate:g} Hz "
        f"in {result.wall_time:.2f} s ({scenario.n_steps / result.wall_time:,.0f} steps/s); "
        f"peak |RBM| {abs(loads[:, 2]).max() / 1e3:.1f} kN*m, peak |RTM| "
        f"{abs(loads[:, 3]).max() / 1e3:.1f} kN*m"
    )
    if out is not None:
        print(f"wrote {result.save(out)}")
    return 0


def _simulate_out(out: str, stem: str, controller: str) -> Path:
    """The file ``simulate --out`` writes, checked before the run.

    A folder (an existing one, or a name ending in ``/``) gets ``<scenario>-<controller>.npz``;
    a file name gets ``.npz`` appended when it has another suffix (as ``numpy.savez`` does).

    Raises
    ------
    CliError
        If the folder does not exist or cannot be written.
    """
    from gra_sil.loop import npz_path

    path = Path(out)
    if out.endswith(("/", os.sep)) or path.is_dir():
        if not path.is_dir():
            raise CliError(f"--out: folder {out!r} does not exist")
        path = path / f"{stem}-{controller}.npz"
    _writable_folder(path.parent, "--out", out)
    return npz_path(path)


def _writable_folder(folder: Path, flag: str, given: str) -> None:
    """Refuse an output file whose folder is missing or read-only, before any work."""
    if not folder.is_dir():
        raise CliError(f"{flag}: folder {str(folder)!r} of {given!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise CliError(f"{flag}: folder {str(folder)!r} is not writable")


def _cmd_run(args: argparse.Namespace) -> int:
    from gra_sil.bringup import GraphError, RunOptions, run_graph

    opts = RunOptions(
        scenario=args.scenario, controller=args.controller, clock=args.clock, rate=args.rate,
        duration=args.duration, speed=args.speed, bag=args.bag, domain_id=args.domain,
        progress=not args.quiet, timeout=args.timeout, rt_priority=args.rt_priority,
        cpus=args.cpus, inject_service=not args.no_inject_service,
        external=tuple(args.external.split(",")) if args.external is not None else (),
        foxglove=args.foxglove, foxglove_reference=args.foxglove_reference,
        compose=args.compose,
    )
    try:
        report = run_graph(opts)
    except GraphError as exc:
        print(f"gra-sil run: error: {exc}", file=sys.stderr)
        return 1
    print(f"bag: {report.bag}")
    for name, diag in sorted(report.diagnostics.items()):
        print(
            f"  {name:10s} steps {diag.get('step', '?'):>6s}  compute p50 "
            f"{diag.get('compute_p50_ms', '?')} ms  p99 {diag.get('compute_p99_ms', '?')} ms  "
            f"overruns {diag.get('overruns', '?')}  lost {diag.get('lost_steps', '?')}  "
            f"repeated {diag.get('repeated_steps', '?')}"
        )
    return 0


def _cmd_fault(args: argparse.Namespace) -> int:
    from gra_sil import faultcli

    try:
        if args.action == "status":
            print(faultcli.status(domain=args.domain))
            return 0
        if args.action == "clear":
            ok, message, _ = faultcli.inject(args.surface, "none", at=args.at, domain=args.domain)
        else:
            ok, message, _ = faultcli.inject(
                args.surface, args.kind, value=args.value, amplitude=args.amplitude,
                frequency=args.frequency, at=args.at, domain=args.domain,
            )
    except faultcli.FaultCliError as exc:
        raise CliError(str(exc)) from None
    print(("accepted: " if ok else "refused: ") + message)
    return 0 if ok else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gra_sil.sweep import format_table, parse_range, plot_envelope, sweep

    result = sweep(parse_range(args.H), tuple(args.controllers.split(",")), base=args.scenario)
    print(format_table(result))
    print(f"envelope plot: {plot_envelope(result, Path(args.out) / 'gust_sweep.png')}")
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from gra_sil.campaign.engine import CampaignError, CampaignInterrupted, run_campaign
    from gra_sil.campaign.spec import load_spec

    campaign = load_spec(args.spec)  # a bad spec is refused here, before any cluster starts
    try:
        summary = run_campaign(campaign, args.out, scheduler=args.scheduler,
                               workers=args.workers, resume=args.resume,
                               progress=not args.quiet)
    except CampaignError as exc:
        raise CliError(str(exc)) from None
    except CampaignInterrupted as stop:
        s = stop.summary
        print(f"gra-sil campaign: interrupted after {s.done} of {s.total - s.skipped} runs; "
              f"{s.results} holds every row so far, --resume continues", file=sys.stderr)
        return 130
    print(f"{summary.name}: {summary.ok} ok, {summary.failed} failed, {summary.lost} lost "
          f"({summary.skipped} already complete) in {summary.wall_s:.1f} s")
    print(f"results: {summary.results}")
    print(f"report: {summary.report}")
    return 1 if summary.failed or summary.lost else 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from gra_contract.units import parse_quantity
    from gra_sil.identify_report import run_command

    try:
        probe = parse_quantity(args.probe, "--probe", "angle")
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if probe < 0.0:
        raise CliError(f"--probe: must be >= 0, got {args.probe!r}")
    return run_command(args.cases, args.healthy, args.seed, probe, args.out, args.quiet)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from gra_sil.reproduce import ReproduceError, check_request, reproduce

    cases = tuple(args.cases.split(","))
    controllers = tuple(args.controllers.split(","))
    check_request(cases, controllers, args.jobs)  # a bad flag is refused before the header
    print(f"gra-sil reproduce: {len(cases) * len(controllers)} graph runs "
          f"({', '.join(cases)} x {', '.join(controllers)}), {args.jobs} at a time", flush=True)
    try:
        summary = reproduce(cases, controllers, jobs=args.jobs, bag_dir=Path(args.bags),
                            out_dir=Path(args.out))
    except ReproduceError as exc:
        raise CliError(str(exc)) from None
    print(f"report: {summary.index or args.out}")
    return summary.exit_code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gra-sil",
        description="ROS 2 SIL bench for fault-tolerant control of a flexible aircraft",
    )
    parser.add_argument("--version", action="version",
                        version=f"gra-sil {software_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="build the aeroelastic model, print its summary")
    p.add_argument("model", nargs="?", metavar="MODEL", help="a model description (dc3.yaml)")
    p.add_argument("--config", help="aircraft config YAML (default: the packaged regional jet)")
    p.add_argument("--matrices", help="load a user's model (.npz or .mat) instead of building one")
    p.add_argument("--export", metavar="FILE.npz", help="write A, B, Bg, C, Dg and names")
    p.set_defaults(func=_cmd_model)

    _add_gust_parser(sub)
    p = sub.add_parser("simulate", help="run a scenario in-process (no ROS), the reference loop")
    p.add_argument("scenario", help="scenario YAML or bundled name (normal, loe, lip, ofc, ...)")
    p.add_argument("--controller", choices=CONTROLLERS, default="ftc")
    p.add_argument("--rate", type=float, help="step rate in Hz (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--out", metavar="RUN.npz", help="write every signal, one array per topic")
    p.set_defaults(func=_cmd_simulate)

    from gra_analysis.cli import add_play_parser, add_replay_parser

    add_replay_parser(sub)
    add_play_parser(sub)
    from gra_sil.bagcli import add_bag_parser

    add_bag_parser(sub)

    p = sub.add_parser("reproduce", help="the paper's Section 5 through the graph, then replay")
    p.add_argument("--cases", default="normal,loe,lip,ofc,midflight")
    p.add_argument("--controllers", default=",".join(CONTROLLERS))
    p.add_argument("--jobs", type=int, default=2, help="graph runs at once (separate domains)")
    p.add_argument("--bags", default="bags", help="folder for the bags")
    p.add_argument("--out", default="reports", help="folder for the report")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("sweep", help="CS-25 tuned-gust sweep: load envelope per controller")
    p.add_argument("--H", default="9:107:10", help="gust gradients START:STOP:STEP in m")
    p.add_argument("--controllers", default=",".join(CONTROLLERS),
                   help="comma-separated controllers")
    p.add_argument("--scenario", default="normal", help="base scenario (its faults apply)")
    p.add_argument("--out", default="reports", help="folder for gust_sweep.png")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("campaign", help="many runs on Dask from a campaign spec: results, report")
    p.add_argument("spec", help="campaign spec YAML (or a name in bringup/campaigns)")
    p.add_argument("--out", required=True, help="folder for results.parquet and report.md")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: a LocalCluster started here)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="LocalCluster worker processes (default: the CPUs); with --scheduler, "
                        "wait for N workers")
    p.add_argument("--resume", action="store_true", help="run only what --out lacks")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=_cmd_campaign)

    p = sub.add_parser("identify", help="randomised fault-identification study on the loop")
    p.add_argument("--cases", type=int, default=204, help="faulty cases (default 204)")
    p.add_argument("--healthy", type=int, default=100, help="healthy cases (default 100)")
    p.add_argument("--seed", type=int, default=1, help="seed of the draw and the noise")
    p.add_argument("--probe", default="0", help="probing amplitude, e.g. 0.5deg (default off)")
    p.add_argument("--out", default="reports", help="folder for identify.json / identify.md")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_identify)

    _add_run_parser(sub)
    from gra_sil.nodecli import add_node_parser

    add_node_parser(sub)
    _add_fault_parser(sub)
    return parser


def _add_run_parser(sub: Any) -> None:
    """``run SCENARIO ...``."""
    p = sub.add_parser("run", help="run a scenario through the ROS 2 node graph, record a bag")
    p.add_argument("scenario", help="scenario YAML or bundled name")
    p.add_argument("--controller", choices=CONTROLLERS, default="ftc")
    p.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    p.add_argument("--rate", type=float, help="step rate in Hz (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--speed", type=float, default=0.0,
                   help="pace lockstep to this multiple of real time (default 0: flat out)")
    p.add_argument("--bag", help="MCAP path (default bags/<scenario>-<controller>.mcap)")
    p.add_argument(
        "--domain", type=int, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or a free one)"
    )
    p.add_argument("--timeout", type=float, default=600.0, help="give up after this many s")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--rt-priority", type=int, metavar="N",
                   help="SCHED_FIFO priority of the run's processes, 1-90, or 0 for normal "
                        "scheduling (default: 20 in realtime where the OS permits it, 0 in "
                        "lockstep)")
    p.add_argument("--cpus", default="", metavar="LIST",
                   help="CPUs the nodes may use, e.g. 2-3 (default: any)")
    p.add_argument("--external", metavar="NODES",
                   help="nodes started elsewhere with `gra-sil node` (e.g. observer,controller): "
                        "the run waits for them instead of starting them")
    p.add_argument("--no-inject-service", action="store_true",
                   help="the fault node offers no /gra/faults/inject; it applies the "
                        "scenario's faults itself")
    p.add_argument("--compose", action="store_true",
                   help="run the plant, fault, observer and controller nodes in one process "
                        "(still separate nodes over DDS; the recorder stays apart): faster")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the run live to Foxglove/Lichtblick (WebSocket; a port alone "
                        "binds 127.0.0.1); default: no server")
    p.add_argument("--foxglove-reference", metavar="BAG",
                   help="with --foxglove: serve this bag's loads (e.g. the open-loop run) beside "
                        "the run's, step for step, as /gra/reference/plant/loads")
    p.set_defaults(func=_cmd_run)


def _add_fault_parser(sub: Any) -> None:
    """``fault inject|clear|status``."""
    p = sub.add_parser("fault", help="inject, clear or list faults of a running graph")
    fsub = p.add_subparsers(dest="action", required=True)
    fi = fsub.add_parser("inject", help="inject a fault (values may carry units: 5deg)")
    fi.add_argument("--surface", required=True, choices=SURFACES)
    fi.add_argument("--kind", required=True, choices=INJECTABLE_KINDS)
    fi.add_argument("--value", default="0", help="lip: locked deflection; loe: effectiveness")
    fi.add_argument("--amplitude", default="0", help="ofc amplitude (e.g. 2deg)")
    fi.add_argument("--frequency", default="0", help="ofc frequency in Hz")
    fc = fsub.add_parser("clear", help="heal a surface")
    fc.add_argument("--surface", required=True, choices=SURFACES)
    fsub.add_parser("status", help="list active and pending faults")
    for q in (fi, fc):
        q.add_argument("--at", default=None,
                       help="simulated start time, s (default, or 0: the next step)")
    for q in fsub.choices.values():
        q.add_argument("--domain", type=int, help="ROS_DOMAIN_ID of the graph")
    p.set_defaults(func=_cmd_fault)


def main(argv: Sequence[str] | None = None) -> int:
    # The console script sets these before numpy loads; a caller of main() has numpy loaded
    # already, and these still reach its child processes and a scipy loaded later.
    default_blas_threads(os.environ)
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except CliError as exc:
        print(f"gra-sil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, KeyError) as exc:
        # Domain errors (ModelError, ConfigError, FaultError ...) carry a message naming the
        # bad value; show it without a traceback.
        print(f"gra-sil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"gra-sil {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Ctrl-C: one line and the shell's status for SIGINT, not a traceback.
        print(f"gra-sil {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    from gra_sil.exits import exit_now

    exit_now(main())
