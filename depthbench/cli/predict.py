"""``depthbench predict``: write per-frame metric depth (NNNNNN.npy) of a trained run for a sequence (not built yet)."""

from __future__ import annotations

import argparse

from depthbench.core.errors import NotBuiltError

HELP = "write per-frame metric depth (NNNNNN.npy) of a trained run for a sequence [not built yet]"
EXAMPLES = """\
  depthbench predict --run runs/selftune-euroc --data data/euroc/V2_01_easy.h5 --out preds
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    raise NotBuiltError("'depthbench predict' is not built yet")
