"""``depthbench report``: regenerate the leaderboards (Tables I-III, scale check, figures) from runs."""

from __future__ import annotations

import argparse

HELP = "regenerate tables (LaTeX, Markdown, CSV) and figures from run directories alone"
EXAMPLES = """\
  depthbench report
  depthbench report --runs runs --out leaderboards
  depthbench report --runs runs --out /tmp/lb --no-figures

The output folder is replaced as a whole (it must be new, empty, or an earlier report's);
the same runs always give byte-identical files."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", default="runs", metavar="DIR", help="folder of run directories (default runs/)")
    parser.add_argument("--out", default="leaderboards", metavar="DIR",
                        help="output folder (default leaderboards/)")
    parser.add_argument("--no-figures", action="store_true", help="tables only (faster)")


def run(args: argparse.Namespace) -> int:
    from depthbench.report import build_report

    result = build_report(args.runs, args.out, figures_on=not args.no_figures)
    print(f"report: {len(result.runs)} run(s) -> {result.out_dir} ({len(result.files)} files: "
          f"{', '.join(result.tables) or 'no tables'})")
    if result.incomplete:
        print(f"report: skipped {len(result.incomplete)} incomplete run folder(s) without summary.json: "
              + ", ".join(result.incomplete))
    return 0
