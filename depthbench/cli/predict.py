"""``depthbench predict``: per-frame depth of a finished run for a sequence, with a manifest."""

from __future__ import annotations

import argparse

HELP = ("write depth of a trained run for a sequence (NNNNNN.npy, metres; optionally a fused PLY), or for any "
        "images, folder, glob or video (--images; metric with --run, relative with --network)")
EXAMPLES = """\
  depthbench predict --run runs/selftune_full_euroc_cpu_s0 --data data/euroc/V2_01_easy.h5 --out preds
  depthbench eval --data data/euroc/V2_01_easy.h5 --pred preds --json
  depthbench predict --run runs/selftune_full_euroc_cpu_s0 --data data/euroc/V2_01_easy.h5 --out preds \\
      --cloud preds/cloud.ply --cloud-poses vio-sim
  depthbench predict --run runs/vi-depth-ga_full_scannet_cpu --data data/scannet/scene0001_00.h5 --out preds \\
      --sparse gt-sample-100
  depthbench predict --run runs/selftune_full_folder_cpu_s0 --images photos/ --out depth --colorbar --side-by-side
  depthbench predict --run runs/selftune_full_folder_cpu_s0 --images 'shots/*.jpg' --out depth \\
      --intrinsics 600,600,320,240
  depthbench predict --network teacher_large --checkpoint release:teacher --images clip.mp4 --stride 5 --out rel

OUT receives NNNNNN.npy (float32 metres at the stored size) and manifest.json (the sequence, its
frame count, a hash of its timestamps, the run): 'depthbench eval' refuses predictions made for
another sequence. OUT must be new, empty or hold this run's predictions of this sequence
(--force replaces others). A run whose headline scaling is not 'none' (teacher-median) predicts
relative depth: score it with 'eval --scaling median'. With --images, OUT receives per-image depth
files and predictions.json (see docs/own-data.md)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", help="a finished run directory (metric depth)")
    parser.add_argument("--data", help="a depthbench .h5 sequence")
    parser.add_argument("--images", metavar="DIR|GLOB|VIDEO",
                        help="predict any images instead of a sequence: a folder, a glob pattern, an image or a video")
    parser.add_argument("--network", help="with --images: a registered network (relative inverse depth)")
    parser.add_argument("--checkpoint", help="with --network: its weights (a file or release:NAME)")
    parser.add_argument("--out", required=True, help="output folder (--data: NNNNNN.npy, float32 metres at the "
                                                     "stored size; --images: see 'predictions.json')")
    parser.add_argument("--stride", type=int, default=1, help="every N-th frame (or image)")
    parser.add_argument("--size", metavar="HxW", help="with --images: working size (multiples of 32; default: the "
                                                      "input's aspect ratio at the model's size)")
    parser.add_argument("--colorbar", action="store_true", help="with --images: add a scale to the colour maps")
    parser.add_argument("--side-by-side", action="store_true", help="with --images: also write input | depth")
    parser.add_argument("--intrinsics", metavar="FX,FY,CX,CY|FILE",
                        help="with --images and --run: write a metric point cloud per image")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--sparse", metavar="NAME", help="sparse source for methods that read one "
                                                         "(default: the one the run used)")
    parser.add_argument("--force", action="store_true", help="replace other predictions in OUT")
    parser.add_argument("--device", default="auto", help="auto (CUDA when available; the default), cpu, cuda or cuda:N")
    parser.add_argument("--cloud", help="also write a fused metric point cloud (PLY) here")
    parser.add_argument("--cloud-poses", default="gt", help="pose source for the cloud (default gt)")
    parser.add_argument("--cloud-max-depth", type=float, default=6.0, help="drop points farther than this (m)")


def _claim_out(out, seq, run_id: str, force: bool) -> None:
    """Refuse an OUT holding other predictions (unless ``force``); with ``force``, remove the
    frame files an earlier manifest lists (they were written by predict)."""
    import re

    from depthbench.core.errors import InputError
    from depthbench.core.predictions import MANIFEST_NAME, read_manifest, timestamps_sha256

    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    manifest = read_manifest(out)
    frame_files = sorted(f for f in out.iterdir() if re.fullmatch(r"\d+\.(npy|png)", f.name))
    if manifest is None:
        if frame_files and not force:
            raise InputError(out, f"holds {len(frame_files)} prediction file(s) without a {MANIFEST_NAME} "
                                  "(not written by depthbench predict); --force writes over them")
        return
    same = (manifest["dataset"], manifest["sequence"], manifest["t_ns_sha256"], manifest.get("run_id")) == \
        (seq.dataset, seq.sequence, timestamps_sha256(seq.t_ns), run_id)
    if not same and not force:
        raise InputError(out / MANIFEST_NAME, f"holds predictions of {manifest['dataset']}/{manifest['sequence']} "
                                              f"by run {manifest.get('run_id')}; --force replaces them")
    for i in manifest.get("frames", []):
        for ext in ("npy", "png"):
            (out / f"{int(i):06d}.{ext}").unlink(missing_ok=True)


def run(args: argparse.Namespace) -> int:
    from depthbench.core.errors import InputError

    if args.stride < 1:
        raise InputError(None, f"--stride must be >= 1, got {args.stride}")
    from pathlib import Path

    import cv2
    import numpy as np

    from depthbench.cli.predict_images import read_run_summary
    from depthbench.core.heap import set_heap_policy
    from depthbench.core.io import atomic_path, check_output_folder, make_dirs
    from depthbench.core.predictions import write_manifest
    from depthbench.core.runs import run_id_of
    from depthbench.datasets.format import Sequence
    from depthbench.methods.device import resolve_device
    from depthbench.methods.evaluation import predict_sequence
    from depthbench.methods.registry import METHODS

    check_output_folder(args.out)
    if args.images is not None:
        if args.data is not None:
            raise InputError(None, "give --data FILE.h5 or --images, not both")
        from depthbench.cli.predict_images import run_images

        return run_images(args)
    if args.data is None or args.run is None:
        raise InputError(None, "give --run RUN with --data FILE.h5 (a sequence) or with --images (any images)")
    if args.network is not None:
        raise InputError(None, "--network predicts --images only; a sequence is predicted with --run")
    run_dir = Path(args.run)
    summary = read_run_summary(run_dir)
    method = summary["method"]
    method_cls = METHODS.get(method)
    if not method_cls.predicts_depth:
        raise InputError(run_dir, f"a {method} run has no depth predictor")
    seq = Sequence(args.data)
    sparse = None
    if method_cls.uses_sparse:
        sparse = args.sparse or summary.get("sparse_source")
        if sparse not in seq.sparse_sources:
            raise InputError(seq.path, f"has no sparse source {sparse!r} (the run used "
                                       f"{summary.get('sparse_source')!r}); available: "
                                       f"{', '.join(seq.sparse_sources) or 'none'} (--sparse NAME picks one)")
    device = resolve_device(args.device)
    predict, cfg = method_cls.load_predictor(run_dir, device=str(device))
    set_heap_policy("reuse")  # network passes, batch after batch (depthbench.core.heap)
    frames = np.arange(0, seq.num_frames, args.stride)
    out = Path(args.out)
    run_id = summary.get("run_id", run_id_of(run_dir))
    _claim_out(out, seq, run_id, args.force)
    make_dirs(out)
    primary = summary.get("primary_scaling", "none")
    fields = {"frames": frames.tolist(), "dataset": seq.dataset, "sequence": seq.sequence, "t_ns": seq.t_ns,
              "data": str(seq.path), "run_id": run_id, "run": str(run_dir), "method": method,
              "primary_scaling": primary, "metric": primary == "none", "sparse_source": sparse}
    write_manifest(out, complete=False, **fields)
    size = cfg.data.resize if hasattr(cfg, "data") else None
    pred = predict_sequence(predict, seq.path, size=size, frames=frames, sparse_source=sparse, device=device)
    full = []
    for i, d in zip(frames, pred):
        d = cv2.resize(d, (seq.width, seq.height), interpolation=cv2.INTER_LINEAR).astype(np.float32)
        full.append(d)
        with atomic_path(out / f"{int(i):06d}.npy") as tmp:
            with open(tmp, "wb") as f:
                np.save(f, d)
    write_manifest(out, complete=True, **fields)
    note = "" if primary == "none" else f" (relative depth: score it with 'eval --scaling {primary}')"
    print(f"{len(frames)} depth maps -> {out}{note}")
    from depthbench.methods.evaluation import bounds_warning, count_at_bounds, range_report, run_depth_range

    depth_range = run_depth_range(summary)
    if depth_range is not None:
        warning = bounds_warning(range_report(count_at_bounds(pred, *depth_range), *depth_range))
        if warning:
            print(warning)
    if args.cloud:
        from depthbench.geometry.pointcloud import fuse_depth_maps, write_ply

        images = seq.read_images(frames)
        if images.shape[-1] == 1:
            images = np.repeat(images, 3, axis=-1)
        points, colors = fuse_depth_maps(np.stack(full), seq.poses(args.cloud_poses)[frames], seq.K, images,
                                         max_depth_m=args.cloud_max_depth)
        write_ply(Path(args.cloud), points, colors)
        print(f"{len(points)} points -> {args.cloud}")
    return 0
