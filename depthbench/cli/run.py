"""``depthbench run``: train and evaluate a method (or pretrain the teacher), writing a run directory (not built yet)."""

from __future__ import annotations

import argparse

from depthbench.core.errors import NotBuiltError

HELP = "train and evaluate a method (or pretrain the teacher), writing a run directory [not built yet]"
EXAMPLES = """\
  depthbench run selftune --dataset euroc --ablation no-lc --preset cpu
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("'depthbench run' is not built yet")
