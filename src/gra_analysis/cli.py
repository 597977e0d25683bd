"""The ``replay`` and ``play`` subcommands, for ``gra-sil`` to register.

``gra_sil.cli`` calls :func:`add_replay_parser` and :func:`add_play_parser` on its subparsers;
each sets ``func`` to a handler that returns the exit status and prints user errors as one
line on stderr, without a traceback.  ``python -m gra_analysis.cli replay|play ...`` runs the
same handlers on their own.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``replay BAG... [--out DIR] [--no-figures] [--accept-truncated]``."""
    p = subparsers.add_parser(
        "replay",
        help="metrics, figures and a report from recorded runs (.mcap bags or .npz runs)",
        description=(
            "Group the runs by scenario, compute the Section 5 metrics, compare the "
            "controllers against the open loop, and write reports, figures, JSON and CSV. "
            "Exit status: 0 all files complete, 1 some bag was truncated (analysed from what "
            "was recovered) or repeats steps (two runs shared a ROS domain), 2 some file "
            "could not be read."
        ),
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".mcap bags and/or .npz runs")
    p.add_argument("--out", default="reports", metavar="DIR",
                   help="output directory (default: reports/)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--accept-truncated", action="store_true",
                   help="exit 0 when a truncated bag was analysed from its recovered part")
    p.add_argument("--band", type=float, default=None, metavar="DEG",
                   help="settling band of theta and alpha in degrees (default 0.1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_replay)
    return p


def run_replay(args: argparse.Namespace) -> int:
    """Handler of ``replay``."""
    import math

    from gra_analysis.metrics import MetricError, MetricOptions
    from gra_analysis.replay import EXIT_OK, EXIT_TRUNCATED, EXIT_UNREADABLE, ReplayError, replay

    try:
        options = MetricOptions()
        if args.band is not None:
            if not (math.isfinite(args.band) and args.band > 0):
                raise MetricError(f"--band: must be > 0 degrees, got {args.band:g}")
            band = math.radians(args.band)
            options = options.with_changes(theta_band=band, alpha_band=band)
        summary = replay(args.files, args.out, options=options, figures=not args.no_figures,
                         progress=len(args.files) > 1 and not args.quiet)
    except ReplayError as exc:
        if len(exc.failures) > 1:
            for _, why in exc.failures:
                print(f"gra-sil replay: error: {why}", file=sys.stderr)
        print(f"gra-sil replay: error: {exc}", file=sys.stderr)
        return EXIT_UNREADABLE
    except MetricError as exc:
        print(f"gra-sil replay: error: {exc}", file=sys.stderr)
        return EXIT_UNREADABLE
    except OSError as exc:
        print(f"gra-sil replay: error: {exc}", file=sys.stderr)
        return EXIT_UNREADABLE
    for _, why in summary.failures:
        print(f"gra-sil replay: error: {why} (left out)", file=sys.stderr)
    for path, note in (*summary.truncated, *summary.repeated):
        print(f"gra-sil replay: warning: {path}: {note}", file=sys.stderr)
    code = summary.exit_code
    # Accepting a cut-off bag is not accepting two runs mixed in one.
    if code == EXIT_TRUNCATED and args.accept_truncated and not summary.repeated:
        return EXIT_OK
    return code


def add_play_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``play BAG [--rate X] [--topics T...] [--start S] [--domain N] ...``."""
    p = subparsers.add_parser(
        "play",
        help="republish a bag's topics onto a live ROS graph, like ros2 bag play",
        description=(
            "Republish the recorded messages (raw CDR, recorded types, contract QoS) and "
            "/clock at the recorded timing times --rate (0: as fast as possible, recorded "
            "order), after every publisher is matched by subscribers."
        ),
    )
    p.add_argument("bag", help="MCAP bag")
    p.add_argument("--rate", type=float, default=1.0,
                   help="playback speed factor (default 1; 0: as fast as possible)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="only these topics (default: all recorded topics)")
    p.add_argument("--start", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of recorded time")
    p.add_argument("--domain", type=int,
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or a free one)")
    p.add_argument("--wait-for", type=int, default=1, metavar="N",
                   help="subscribers each publisher needs before the first message (default 1; "
                        "0: do not wait)")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                   help="give up waiting for subscribers after S seconds (default 30)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the bag to Foxglove/Lichtblick over a WebSocket instead of DDS "
                        "(a port alone binds 127.0.0.1; --wait-for counts viewers' "
                        "subscriptions)")
    p.add_argument("--foxglove-reference", metavar="BAG",
                   help="with --foxglove: serve this bag's loads (e.g. the open-loop run) beside "
                        "the played ones, step for step, as /gra/reference/plant/loads")
    p.set_defaults(func=run_play)
    return p


def run_play(args: argparse.Namespace) -> int:
    """Handler of ``play``."""
    from gra_analysis.play import PlayError, PlayOptions, play

    try:
        opts = PlayOptions(
            bag=args.bag, rate=args.rate, topics=tuple(args.topics or ()), start=args.start,
            domain_id=args.domain, wait_for=args.wait_for, wait_timeout=args.wait_timeout,
            progress=not args.quiet, foxglove=args.foxglove,
            foxglove_reference=args.foxglove_reference,
        )
        result = play(opts)
    except PlayError as exc:
        print(f"gra-sil play: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gra-sil play: interrupted", file=sys.stderr)
        return 130
    if not args.quiet:
        print(result.describe())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gra_analysis.cli replay|play ...``."""
    parser = argparse.ArgumentParser(prog="gra-sil")
    sub = parser.add_subparsers(dest="command", required=True)
    add_replay_parser(sub)
    add_play_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
