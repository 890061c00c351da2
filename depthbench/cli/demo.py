"""``depthbench demo``: the whole mission end to end on the embedded synthetic world.

1. ``depthbench synth`` writes the native datasets (EuRoC-like ASL folders V1_01_easy,
   V1_02_medium, V2_01_easy; an OpenLORIS-like office setting; ScanNet-like .sens scenes), with
   the simulated VIO's output beside each EuRoC and OpenLORIS sequence as VINS-Mono writes it
   (``vins_result_no_loop.csv``, ``vins_estimator.bag``);
2. ``depthbench prepare`` converts them through the real adapters, importing the VIO trajectory
   (``--poses``, pose source ``vins``) and its SLAM points (``--sparse`` from the bag's
   ``/vins_estimator/keyframe_point`` topic, sparse source ``vins``), as a user of real data does;
3. the release teacher and student are used (committed, or cached; pretrained only if neither
   exists);
4. every method and SelfTune's ablations run with the ``cpu`` preset, and the scale-recovery
   ladder of each dataset (``depthbench diagnose scale``; Table V);
5. ``depthbench report`` writes the tables and figures into ``OUT/leaderboards`` (never the
   committed ``leaderboards/`` unless asked: ``make leaderboards``).

A second demo reuses what is done: native data and sequence files that exist, runs that are
complete (an interrupted one starts over); ``--fresh`` redoes everything.

The jobs form one graph (each sequence synthesised by its own job, each dataset prepared once its
sequences exist, its runs started once it is prepared) run ``--jobs`` at a time (default 2),
each in its own process on one thread (on a two-core machine that is faster than one process on
two threads), the job with the most work waiting behind it first (:mod:`depthbench.cli.jobs`);
every job's output is kept in ``OUT/logs/``. ``--quick`` runs a subset (EuRoC only,
fewer frames, the main rows of Tables I and II).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from depthbench.cli.jobs import Job

HELP = "run the end-to-end demo on the embedded synthetic world (synth, prepare, every method, report)"
EXAMPLES = """\
  depthbench demo                       # 14-16 minutes on two cores (a fifth less once the native data exist)
  depthbench demo --quick --out demo-quick
  depthbench demo --data-only
"""

#: (dataset, native format, sequences, split setting) of the demo.
DATASETS = [
    ("euroc", "euroc-asl", ["V1_01_easy", "V1_02_medium", "V2_01_easy"], "paper"),
    ("openloris", "openloris-package", ["office1-1", "office1-2"], "OL-Office"),
    ("scannet", "scannet-sens", ["scene0000_00", "scene0001_00"], "demo"),
]
#: SelfTune ablations run on EuRoC (Table II, plus the normalisation and auto-mask checks and the
#: depth-space teacher of Table III).
EUROC_ABLATIONS = ["full", "no-lc", "photo-only", "scratch", "norm-per-image", "no-automask", "teacher=depth"]
BASELINES = ["teacher-median", "vi-depth-ga", "monodepth2", "sparse-completion"]
#: Baselines of ``--quick`` (vi-depth-ga is training-free: seconds).
QUICK_BASELINES = ["teacher-median", "vi-depth-ga", "monodepth2"]
#: The sparse source each dataset's sparse baselines use: the VIO's points imported from the VINS
#: bag on EuRoC and OpenLORIS (the paper's Table I rows), ``gt-sample-100`` on ScanNet (the paper's
#: protocol, GT-derived and marked so).
SPARSE_SOURCES = {"euroc": "vins", "openloris": "vins", "scannet": "gt-sample-100"}
#: The VINS-Mono point topic imported as sparse source ``vins``.
VINS_POINT_TOPIC = "/vins_estimator/keyframe_point"
RELEASE_NAMES = ("teacher", "student", "teacher-depth")
#: Datasets whose native sequences come with the simulated VIO's output (trajectory and points).
VIO_DATASETS = ("euroc", "openloris")
#: Methods that read a sparse depth source.
SPARSE_METHODS = ("vi-depth-ga", "sparse-completion")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo-out",
                        help="working folder: native/, data/, runs/, logs/ (default demo-out)")
    parser.add_argument("--leaderboards", help="where the report goes (default OUT/leaderboards)")
    parser.add_argument("--quick", action="store_true", help="EuRoC only, fewer frames and runs")
    parser.add_argument("--frames", type=int, help="frames per synthetic sequence (default 120; quick 48)")
    parser.add_argument("--jobs", type=int, default=2, help="jobs run at once (default 2)")
    parser.add_argument("--data-only", action="store_true", help="stop after synth and prepare")
    parser.add_argument("--fresh", action="store_true",
                        help="re-synthesise and re-prepare even where the demo's data already exist")


#: Expected seconds per rendered camera frame on one core, by native format (for the order of the
#: jobs only): EuRoC renders a stereo pair, OpenLORIS colour, aligned depth and two fisheyes.
_SYNTH_COST_S = {"euroc-asl": 0.7, "openloris-package": 2.0, "scannet-sens": 0.75}


def _jobs(args, out) -> list[list[Job]]:
    """Stages of jobs (synth, prepare, methods). Each sequence is synthesised by its own job, each
    dataset is prepared once its sequences exist and its runs start once it is prepared, so the
    stages overlap (see :func:`depthbench.cli.jobs.run_jobs`).

    What is done is not redone (unless ``--fresh``): native data and sequence files that exist,
    complete runs. An interrupted run (``<id>.partial``) starts over (``--force``).
    """
    from depthbench.cli.jobs import Job, ladder_jobs, pending_run, run_cost

    frames = args.frames or (48 if args.quick else 120)
    datasets = DATASETS[:1] if args.quick else DATASETS
    native, data, runs = out / "native", out / "data", out / "runs"
    def have(paths):
        return not args.fresh and all(p.exists() for p in paths)

    def native_files(name, fmt, seq):
        folder = native / name / ("scans" if fmt == "scannet-sens" else "") / seq
        return [folder / "vins_estimator.bag"] if name in VIO_DATASETS else [folder]

    synth = [Job(f"synth {fmt} {seq}", ("synth", fmt, "--out", str(native / name), "--preset", "demo", "--frames",
                                         str(frames), "--sequences", seq, "--quiet"), cost=_SYNTH_COST_S[fmt] * frames)
             for name, fmt, seqs, _ in datasets for seq in seqs if not have(native_files(name, fmt, seq))]
    synth_of = {name: tuple(f"synth {fmt} {seq}" for seq in seqs) for name, fmt, seqs, _ in datasets}
    # the simulated VIO is imported as the users of real data import theirs (VINS-Mono's csv and the
    # points of its bag); ScanNet has no VIO: its own (GT) camera poses supervise, as in the paper
    vio = {name: ["--poses", str(native / name / "{sequence}" / "vins_result_no_loop.csv") + ":vins",
                  "--sparse", str(native / name / "{sequence}" / "vins_estimator.bag") + f"@{VINS_POINT_TOPIC}:vins",
                  "--sparse-poses", "vins"]
           for name in VIO_DATASETS}
    prepare = []
    for name, _, seqs, _ in datasets:
        # only the sequences not converted yet, or converted without their sparse source (prepare never
        # overwrites unless asked: those are replaced with --force)
        todo = [seq for seq in seqs if args.fresh or not _prepared(data / name / f"{seq}.h5", SPARSE_SOURCES[name])]
        if todo:
            stale = args.fresh or any((data / name / f"{seq}.h5").exists() for seq in todo)
            prepare.append(Job(f"prepare {name}", ("prepare", name, "--src", str(native / name), "--out", str(data),
                                                   "--size", "256x384", "--sequences", *todo, *vio.get(name, []),
                                                   "--no-progress", *(["--force"] if stale else [])),
                               synth_of[name], 10.0 * len(todo)))
    common = ["--preset", "cpu", "--runs", str(runs), "--no-progress"]
    method_jobs = []
    for name, _, _, setting in datasets:
        after = (f"prepare {name}",)
        data_args = ["--dataset", name, "--set", f"data.root={data}", "--set", f"data.setting={setting}"]
        if name == "scannet":
            data_args += ["--set", "data.pose_source=gt"]
        ablations = (["full", "no-lc", "photo-only", "scratch"] if args.quick else EUROC_ABLATIONS) \
            if name == "euroc" else ["full"]
        for ablation in ablations:
            method_jobs.append(Job(f"selftune {ablation} {name}", ("run", "selftune", "--ablation", ablation,
                                                                    *data_args, *common), after,
                                   run_cost("selftune", name)))
        baselines = QUICK_BASELINES if args.quick else BASELINES
        for method in baselines:
            sparse = ["--set", f"data.sparse_source={SPARSE_SOURCES[name]}"] if method in SPARSE_METHODS else []
            method_jobs.append(Job(f"{method} {name}", ("run", method, *data_args, *sparse, *common), after,
                                   run_cost(method, name)))
        if name == "euroc" and not args.quick:
            method_jobs.append(Job("teacher-median teacher=depth euroc", ("run", "teacher-median", "--ablation",
                                                                          "teacher=depth", *data_args, *common),
                                   after, run_cost("teacher-median", name)))
        if not args.quick:  # Table V: the scale-recovery ladder (SelfTune full and Monodepth2 are above)
            method_jobs += ladder_jobs(name, data_args, common, references=False, after=after)
    method_jobs = [job for job in (pending_run(j, args.fresh) for j in method_jobs) if job is not None]
    return [synth, prepare, method_jobs]


def _report_argv(args, out) -> list[str]:
    """The demo's report: into ``OUT/leaderboards`` (replaced freely: the demo owns it) unless
    ``--leaderboards`` names a folder, which is then checked like any report folder."""
    from pathlib import Path

    leaderboards = Path(args.leaderboards) if args.leaderboards else out / "leaderboards"
    own = leaderboards.resolve().is_relative_to(out.resolve())
    return ["report", "--runs", str(out / "runs"), "--out", str(leaderboards), *(["--force"] if own else [])]


def _prepared(path, sparse: str) -> bool:
    """True when ``path`` is a converted sequence that already holds the sparse source ``sparse``."""
    from depthbench.core.errors import DepthbenchError
    from depthbench.datasets.format import Sequence

    if not path.exists():
        return False
    try:
        with Sequence(path) as seq:
            return sparse in seq.sparse_sources
    except DepthbenchError:
        return False


def _missing_release() -> list[str]:
    from depthbench.core.errors import InputError
    from depthbench.methods.selfsup import resolve_checkpoint

    missing = []
    for name in RELEASE_NAMES:
        try:
            resolve_checkpoint(f"release:{name}")
        except InputError:
            missing.append(name)
    return missing


def _pretrain_missing(missing: list[str], out) -> list[Job]:
    from depthbench.cli.jobs import Job
    from depthbench.methods.pretrain_teacher import default_cache_dir

    cache = default_cache_dir() / "pretrained"
    return [Job(f"pretrain {name}", ("run", "pretrain-teacher", "--preset", f"release-{name}", "--run-dir",
                                     str(out / "pretrain" / name), "--no-progress", "--set",
                                     f"export={cache / name}.pt"), cost=3600.0)
            for name in missing]


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import os
    import time
    from pathlib import Path

    from depthbench.cli.jobs import run_jobs
    from depthbench.core.errors import InputError

    if args.jobs < 1:
        raise InputError(None, f"--jobs must be >= 1, got {args.jobs}")
    out = Path(args.out)
    start = time.perf_counter()
    synth, prepare, methods = _jobs(args, out)
    if args.data_only:
        methods = []
    pretrain = _pretrain_missing(_missing_release(), out) if methods else []
    if pretrain:
        print(f"no release checkpoint for {', '.join(j.label.split()[-1] for j in pretrain)}: pretraining (this "
              "takes long; 'make teacher' regenerates the committed ones)")
        methods = [dataclasses.replace(j, after=(*j.after, *(p.label for p in pretrain))) for j in methods]
    stages = {"pretrain": pretrain, "synth": synth, "prepare": prepare, "methods": methods}
    for label, jobs in stages.items():
        if jobs:
            print(f"[{label}] {len(jobs)} job(s)")
        elif label != "pretrain" and not (label == "methods" and args.data_only):
            print(f"[{label}] already done in {out} (--fresh redoes it)")
    jobs = [j for stage in stages.values() for j in stage]
    t0 = time.perf_counter()
    seconds = run_jobs(jobs, args.jobs, log_dir=out / "logs") if jobs else {}
    wall = time.perf_counter() - t0
    busy = {label: sum(seconds[j.label] for j in stage) for label, stage in stages.items() if stage}
    timings = ", ".join(f"{k} {v / 60:.1f}" for k, v in busy.items())
    if jobs:
        print(f"demo jobs: {wall / 60:.1f} min on {args.jobs} slot(s), {sum(busy.values()) / 60:.1f} job-minutes "
              f"({timings}; {100 * sum(busy.values()) / max(wall * args.jobs, 1e-9):.0f} % of the slots busy); "
              f"logs in {out / 'logs'}/")
    if args.data_only:
        print(f"demo data ready in {(time.perf_counter() - start) / 60:.1f} min")
        return 0
    from depthbench.cli.main import main as cli_main

    report = _report_argv(args, out)
    leaderboards = report[report.index("--out") + 1]
    t0 = time.perf_counter()
    code = cli_main(report)
    total = time.perf_counter() - start
    print(f"demo total: {total / 60:.1f} min on {os.cpu_count()} cores (report {(time.perf_counter() - t0) / 60:.1f} "
          f"min); tables and figures in {leaderboards}/")
    return code
