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
