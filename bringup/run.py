#!/usr/bin/env python3
"""Bring up the gra-sil node graph for one scenario: the same as ``gra-sil run``.

Example: ``bringup/run.py bringup/scenarios/lip.yaml --controller sof``
"""

import sys

from gra_sil.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", *sys.argv[1:]]))
