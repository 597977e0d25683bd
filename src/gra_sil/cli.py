"""``gra-sil`` command line.

Each subcommand is a thin wrapper: parsing here, the work in the packages' cores.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


class CliError(Exception):
    """A user error: printed as one line, exit status 2, no traceback."""


def _cmd_model(args: argparse.Namespace) -> int:
    from gra_plant.builder import build_model, load_aircraft_config
    from gra_plant.summary import summarise

    if args.matrices:
        from gra_plant.model import StateSpaceModel

        model = StateSpaceModel.load(args.matrices)
    else:
        model = build_model(load_aircraft_config(args.config))
    print(summarise(model))
    if args.export:
        path = model.save(args.export)
        print(f"wrote continuous-time model to {path}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from gra_common.scenario import load_scenario
    from gra_sil.loop import run

    scenario = load_scenario(args.scenario).with_overrides(rate=args.rate, duration=args.duration)
    result = run(scenario, controller=args.controller)
    loads = result.arrays["plant/loads"]
    print(
        f"{scenario.name} / {args.controller}: {scenario.n_steps} steps at {scenario.rate:g} Hz "
        f"in {result.wall_time:.2f} s ({scenario.n_steps / result.wall_time:,.0f} steps/s); "
        f"peak |RBM| {abs(loads[:, 2]).max() / 1e3:.1f} kN*m, peak |RTM| "
        f"{abs(loads[:, 3]).max() / 1e3:.1f} kN*m"
    )
    if args.out:
        print(f"wrote {result.save(args.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gra-sil",
        description="ROS 2 SIL bench for fault-tolerant control of a flexible aircraft",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="build the aeroelastic model, print its summary")
    p.add_argument("--config", help="aircraft config YAML (default: the packaged regional jet)")
    p.add_argument("--matrices", help="load a user's model (.npz or .mat) instead of building one")
    p.add_argument("--export", metavar="FILE.npz", help="write A, B, Bg, C, Dg and names")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("simulate", help="run a scenario in-process (no ROS), the reference loop")
    p.add_argument("scenario", help="scenario YAML or bundled name (normal, loe, lip, ofc, ...)")
    p.add_argument("--controller", choices=("ftc", "sof", "ol"), default="ftc")
    p.add_argument("--rate", type=float, help="step rate in Hz (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--out", metavar="RUN.npz", help="write every signal, one array per topic")
    p.set_defaults(func=_cmd_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except CliError as exc:
        print(f"gra-sil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, KeyError) as exc:
        # Domain errors (ModelError, ConfigError, FaultError ...) carry a message naming the
        # bad value; show it without a traceback.
        print(f"gra-sil {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
