"""``depthbench validate``: check sequence files against the format."""

from __future__ import annotations

import argparse

HELP = "check sequence files against every invariant of the format; exit 0 if all are valid, 2 otherwise"
EXAMPLES = """\
  depthbench validate data/euroc/*.h5
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", help="depthbench .h5 sequence files")


def run(args: argparse.Namespace) -> int:
    from depthbench.datasets.validate import validate_file

    status = 0
    for path in args.files:
        problems = validate_file(path)
        if problems:
            status = 2
            for problem in problems:
                # a problem about the file as a whole already starts with its path
                print(problem if problem.startswith(str(path)) else f"{path}: {problem}")
        else:
            print(f"{path}: valid")
    return status
