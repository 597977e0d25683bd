"""``gra-sil bag``: tools for recorded bags.

``gra-sil bag repair BAG [--out FIXED]`` rewrites a bag whose recorder was killed (no summary,
no footer: other tools refuse it) into a complete file from its complete chunks, and says how
many messages it kept (:func:`gra_bag.repair.repair_bag`).
"""

from __future__ import annotations

import argparse


def _cmd_repair(args: argparse.Namespace) -> int:
    from gra_bag.repair import repair_bag

    print(repair_bag(args.bag, args.out).summary())
    return 0


def add_bag_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``bag`` and its subcommands to the ``gra-sil`` parser; returns the ``bag`` parser.

    Errors (a missing, empty or foreign file, an existing ``--out``) are
    :class:`gra_bag.BagError`, a ``ValueError``: the CLI prints them as one line, status 2.
    """
    p = subparsers.add_parser("bag", help="tools for recorded bags (repair)")
    bsub = p.add_subparsers(dest="action", required=True)
    r = bsub.add_parser(
        "repair", help="rewrite a bag whose recorder was killed into a complete file",
        description="Rewrite BAG, left without its summary and footer by a recorder that was "
                    "killed, into a complete MCAP file from its complete chunks (what "
                    "`ros2 bag reindex` does); BAG itself is not changed.")
    r.add_argument("bag", metavar="BAG", help="the damaged .mcap file")
    r.add_argument("--out", metavar="FIXED",
                   help="the file to write (default: BAG's name with .repaired.mcap)")
    r.set_defaults(func=_cmd_repair)
    return p
