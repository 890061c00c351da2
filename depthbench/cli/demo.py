"""``depthbench demo``: the main job on the embedded synthetic default (what ``make demo`` runs)."""

from __future__ import annotations

import argparse

HELP = "run the end-to-end demo on the embedded synthetic world"
EXAMPLES = """\
  depthbench demo --out demo-out
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-out", help="working folder (default: demo-out)")


def run(args: argparse.Namespace) -> int:
    from depthbench.core.errors import NotBuiltError

    raise NotBuiltError("the demo is not built yet")
