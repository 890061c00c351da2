"""Entry point of the ``depthbench`` command.

Each command lives in ``depthbench/cli/<command>.py`` and defines ``HELP`` (one line),
``EXAMPLES`` (shown by ``--help``), ``add_arguments(parser)`` and ``run(args) -> int``. Command
modules import their heavy dependencies inside ``run``, so building the parser stays fast.

Exit codes: 0 success; 2 a project error (bad input, missing file, unknown name, not built yet,
an output that cannot be written), printed as one line; 1 an unexpected error, printed with its
traceback. Warnings about the input (:class:`~depthbench.core.errors.InputWarning`) are printed
as one line each, ``depthbench COMMAND: warning: ...``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from depthbench import __version__
from depthbench.core.errors import DepthbenchError, InputWarning

__all__ = ["main", "build_parser", "COMMANDS"]

#: Command name -> module under depthbench.cli, in the order ``--help`` lists them.
COMMANDS: dict[str, str] = {
    "list": "list",
    "synth": "synth",
    "prepare": "prepare",
    "poses": "poses",
    "run": "run",
    "predict": "predict",
    "eval": "eval",
    "report": "report",
    "inspect": "inspect",
    "sparse": "sparse",
    "validate": "validate",
    "diagnose": "diagnose",
    "demo": "demo",
}

_EPILOG = """\
examples:
  depthbench synth euroc-asl --out native/euroc --preset tiny
  depthbench prepare euroc --src native/euroc --out data
  depthbench poses add data/euroc/V1_01_easy.h5 native/euroc/V1_01_easy/vins_result_no_loop.csv:vins
  depthbench validate data/euroc/V1_01_easy.h5
  depthbench run selftune --dataset euroc --ablation no-lc --preset cpu
  depthbench eval --data data/euroc/V2_01_easy.h5 --pred preds/ --json
  depthbench report --runs runs --out my-leaderboards
  depthbench diagnose scale --dataset euroc --set data.root=data

Run 'depthbench COMMAND --help' for a command's options and examples.
"""


def _load(command: str):
    return importlib.import_module(f"depthbench.cli.{COMMANDS[command]}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="depthbench",
        description="Metric monocular depth from visual-inertial data: convert datasets into one "
        "HDF5 format, train and compare depth methods, regenerate the leaderboards.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"depthbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = _load(name)
        examples = getattr(module, "EXAMPLES", "").strip("\n")
        p = sub.add_parser(
            name,
            help=module.HELP,
            description=module.HELP,
            epilog=("examples:\n" + examples) if examples else None,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the command and return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from depthbench.core.io import OUTPUT_ERRNOS, output_error

    with warnings.catch_warnings():
        warnings.simplefilter("always", InputWarning)
        warnings.showwarning = _one_line_warnings(args.command, warnings.showwarning)
        try:
            return int(_load(args.command).run(args) or 0)
        except DepthbenchError as exc:
            return _error(args.command, exc)
        except OSError as exc:
            # a write the file system refused (disk full, read-only, a file where a folder goes)
            if exc.errno in OUTPUT_ERRNOS and getattr(exc, "filename", None):
                return _error(args.command, output_error(exc.filename, exc))
            raise
        except KeyboardInterrupt:
            print(f"depthbench {args.command}: interrupted", file=sys.stderr)
            return 130


def _one_line_warnings(command: str, fallback):
    """A ``warnings.showwarning`` printing each InputWarning as one line (others as before)."""

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InputWarning):
            print(f"depthbench {command}: warning: {' '.join(str(message).split())}", file=sys.stderr)
        else:
            fallback(message, category, filename, lineno, file, line)

    return show


def _error(command: str, exc: DepthbenchError) -> int:
    message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    print(f"depthbench {command}: error: {message}", file=sys.stderr)
    return 2


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    entry()
