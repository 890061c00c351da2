"""``depthbench diagnose scale``: the scale-recovery ladder of one dataset (Table V).

Runs the ladder's rungs as SelfTune ablations (``ladder-A`` ... ``ladder-D-oracle0.2``, see
:mod:`depthbench.methods.ladder`) and the two references (SelfTune ``full``, which is rung D with
the release teacher, and Monodepth2), ``--jobs`` at a time (default 2; rung B is left out where
``data.pose_source=gt`` is set: it would repeat A); runs that are complete are reused; each
run's output goes to ``logs/`` beside the runs folder.
Then prints Table V for the dataset; ``depthbench report`` puts it in the leaderboards with the
figure of RMSE against teacher quality.
"""

from __future__ import annotations

import argparse

HELP = "diagnose where the metric scale is lost: the scale-recovery ladder (Table V)"
EXAMPLES = """\
  depthbench diagnose scale --dataset euroc --set data.root=data
  depthbench diagnose scale --dataset scannet --set data.root=data --set data.pose_source=gt
  depthbench diagnose scale --dataset euroc --rungs A,B --preset tiny --runs runs-ladder
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", choices=["scale"], help="what to diagnose: 'scale' (the scale-recovery ladder)")
    parser.add_argument("--dataset", required=True, help="dataset (data.dataset), e.g. euroc")
    parser.add_argument("--preset", default="cpu", help="SelfTune / Monodepth2 preset (default cpu)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override given to every run (e.g. data.root=data); repeatable")
    parser.add_argument("--runs", default="runs", help="root of the run directories (default runs)")
    parser.add_argument("--rungs", help="comma-separated rungs (default all: A,B,C,D-oracle0,...)")
    parser.add_argument("--no-references", action="store_true",
                        help="skip SelfTune full and Monodepth2 (the table's reference rows)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--fresh", action="store_true", help="redo complete runs")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from depthbench.cli.jobs import ladder_jobs, pending_run, run_dir_of, run_jobs
    from depthbench.core.errors import InputError
    from depthbench.core.runs import read_runs
    from depthbench.report.tables import group_runs, ladder_table, render_markdown

    if args.jobs < 1:
        raise InputError(None, f"--jobs must be >= 1, got {args.jobs}")
    data_args = ["--dataset", args.dataset] + [x for s in args.set for x in ("--set", s)]
    common = ["--preset", args.preset, "--runs", args.runs, "--no-progress"]
    rungs = [r.strip() for r in args.rungs.split(",") if r.strip()] if args.rungs else None
    jobs = ladder_jobs(args.dataset, data_args, common, rungs=rungs, references=not args.no_references)
    wanted = {run_dir_of(job).name for job in jobs}
    todo = [j for j in (pending_run(j, args.fresh) for j in jobs) if j is not None]
    if todo:
        logs = Path(args.runs).parent / "logs"  # beside the runs, as the demo's OUT/runs and OUT/logs
        print(f"[ladder] {len(todo)} job(s); logs in {logs}/")
        run_jobs(todo, args.jobs, log_dir=logs)
    else:
        print(f"every run of the ladder is complete in {args.runs} (--fresh redoes them)")
    runs, _ = read_runs(Path(args.runs))
    runs = [r for r in runs if r.run_id in wanted and r.summary.get("evaluations")]
    table = ladder_table(group_runs(runs))
    print(render_markdown(table) if table.rows else "no ladder rung was scored (do the test sequences have GT depth?)")
    return 0
