"""``depthbench prepare``: convert a dataset from its native format into depthbench sequence files (not built yet)."""

from __future__ import annotations

import argparse

from depthbench.core.errors import NotBuiltError

HELP = "convert a dataset from its native format into depthbench sequence files [not built yet]"
EXAMPLES = """\
  depthbench prepare euroc --src /data/euroc --out data --size 256x384
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("'depthbench prepare' is not built yet")
