"""``depthbench prepare``: convert a dataset from its native format into sequence files."""

from __future__ import annotations

import argparse

HELP = "convert a dataset from its native format into depthbench sequence files"
EXAMPLES = """\
  depthbench prepare euroc                       # where to get EuRoC and the layout expected
  depthbench prepare euroc --src /data/euroc --out data --sequences V1_01_easy V2_01_easy
  depthbench prepare euroc --src /data/euroc/V1_01_easy --poses vins_result_no_loop.csv:vins
  depthbench prepare euroc --src /data/euroc --poses '/data/vins/{sequence}.csv:vins'
  depthbench prepare euroc --src /data/euroc --poses '/data/vins/{sequence}.bag@/vins_estimator/odometry:vins' \
      --sparse '/data/vins/{sequence}.bag@/vins_estimator/keyframe_point:vins'
  depthbench prepare folder --src my_run --poses 'my_run/{sequence}/vio.txt:vio' --intrinsics camera.yaml
  depthbench prepare tum-rgbd --src /data/tum --sequences rgbd_dataset_freiburg1_xyz
  depthbench prepare scannet --src /data/scannet/scans --out data --stride 10
  depthbench prepare synthetic --out data --preset demo
  depthbench prepare euroc --src /data/euroc --out data --force   # reconvert existing files

An existing OUT/DATASET/SEQUENCE.h5 is never overwritten without --force (add a pose source to it
with 'depthbench poses add' instead). The pose source name 'gt' is reserved for the dataset's
ground truth."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="dataset adapter name (see 'depthbench list datasets')")
    parser.add_argument("--src", help="the native dataset (a folder of sequences, one sequence, or a bag)")
    parser.add_argument("--out", default="data", help="data root; files go to OUT/DATASET/SEQUENCE.h5 (default: data)")
    parser.add_argument("--sequences", nargs="+", help="only these sequences")
    parser.add_argument("--size", help="stored image size HxW, at most 8192 per side (default: the adapter's, e.g. "
                                       "256x384 for EuRoC)")
    parser.add_argument("--poses", action="append", default=[], metavar="FILE[@TOPIC][:NAME]",
                        help="import a trajectory (TUM, EuRoC CSV, VINS-Mono csv, or a pose topic of a ROS1/ROS2 "
                             "bag) as /poses/NAME; '{sequence}' in FILE becomes each sequence's name; repeatable")
    parser.add_argument("--sparse", action="append", default=[], metavar="SOURCE[:NAME]",
                        help="import SLAM points as /sparse/NAME: FILE.bag@TOPIC (VINS-Mono/Fusion point clouds), "
                             "a CSV (t_ns,u,v,depth_m or t_ns,x,y,z), a PLY with times, or a COLMAP model; "
                             "'{sequence}' as for --poses; repeatable (docs/datasets.md)")
    parser.add_argument("--sparse-poses", metavar="NAME",
                        help="pose source that world points are projected with (default: the one named like the "
                             "sparse source, else the only non-gt one)")
    parser.add_argument("--sparse-tolerance-ms", type=float, default=5.0, metavar="MS",
                        help="largest time difference between a point's observation and its frame (default 5)")
    parser.add_argument("--intrinsics", metavar="FILE",
                        help="camera calibration for folder / tum-rgbd (depthbench YAML, OpenCV or Kalibr file)")
    parser.add_argument("--stride", type=int, default=1, help="keep every N-th frame")
    parser.add_argument("--workers", type=int, default=1,
                        help="workers decoding frames (default 1): threads for EuRoC folders and "
                             "OpenLORIS packages, processes for the other sources")
    parser.add_argument("--scale", type=float, help="metric scale for up-to-scale reconstructions (colmap)")
    parser.add_argument("--preset", help="synthetic only: tiny | demo | full")
    parser.add_argument("--seed", type=int, help="synthetic only: world seed offset")
    parser.add_argument("--frames", type=int, help="synthetic only: frames per sequence (replaces the preset's)")
    parser.add_argument("--force", action="store_true", help="overwrite existing sequence files")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from depthbench.core.io import check_output_folder
    from depthbench.datasets.adapter import (
        PrepareOptions,
        convert,
        find_sequences,
        parse_pose_arg,
        parse_size,
        refuse_existing,
    )
    from depthbench.datasets.format import sequence_path
    from depthbench.datasets.registry import DATASETS
    from depthbench.datasets.sparsefiles import parse_sparse_arg

    adapter = DATASETS.get(args.dataset)()
    if hasattr(adapter, "configure"):
        adapter.configure(preset=args.preset, seed=args.seed, frames=args.frames)
    elif args.preset is not None or args.seed is not None or args.frames is not None:
        from depthbench.core.errors import InputError

        raise InputError(None, f"--preset, --seed and --frames apply to 'prepare synthetic' only, not {args.dataset}")
    if args.src is None and getattr(adapter, "needs_src", True):
        print(adapter.help_text)
        print(f"\nThen: depthbench prepare {args.dataset} --src PATH --out ROOT")
        return 2
    options = PrepareOptions(
        size=parse_size(args.size) if args.size else None,
        stride=args.stride,
        poses=tuple(args.poses),
        workers=args.workers,
        sequences=tuple(args.sequences) if args.sequences else None,
        scale=args.scale,
        force=args.force,
        sparse=tuple(args.sparse),
        sparse_poses=args.sparse_poses,
        sparse_tolerance_ns=int(round(args.sparse_tolerance_ms * 1e6)),
        intrinsics=args.intrinsics,
    )
    for arg in options.poses:
        parse_pose_arg(arg)  # a reserved or malformed name fails before anything is converted
    for arg in options.sparse:
        parse_sparse_arg(arg)
    src = Path(args.src) if args.src else None
    check_output_folder(Path(args.out) / args.dataset)
    sources = find_sequences(adapter, src, options.sequences)
    for source in sources:  # refuse before converting any of them
        refuse_existing(sequence_path(args.out, adapter.name, source.name), args.force)
    for source in sources:
        report = convert(adapter, source, Path(args.out), options, progress=not args.no_progress)
        print(report.summary_line())
        for note in report.notes:
            print(f"  note: {note}")
    return 0
