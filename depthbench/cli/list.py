"""``depthbench list``: the registered datasets and methods (imports no plug-in)."""

from __future__ import annotations

import argparse

HELP = "list the dataset adapters and methods, and whether each is built"
EXAMPLES = """\
  depthbench list
  depthbench list methods
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", nargs="?", choices=["datasets", "methods", "all"], default="all")


def run(args: argparse.Namespace) -> int:
    from depthbench.datasets.registry import DATASETS
    from depthbench.methods.registry import METHODS

    groups = [("datasets", DATASETS), ("methods", METHODS)]
    for title, registry in groups:
        if args.what not in (title, "all"):
            continue
        print(f"{title}:")
        for entry in registry.entries():
            mark = "" if entry.status == "ready" else f"  [{entry.status}]"
            print(f"  {entry.name:<18} {entry.summary}{mark}")
    return 0
