"""``prepare euroc`` frames/s against a bare floor loop, and the cost of the GT-depth projection.

Writes a synthetic Machine-Hall-like sequence (``synth euroc-asl``, 752 x 480, no point cloud) and
measures, in the same run:

- the floor: a bare loop over the same frames doing only cv2.imread + remap (undistortion maps
  built once) + resize + an h5py write of each frame (gzip 1, one chunk per frame);
- ``depthbench prepare euroc`` on the sequence with ``--workers 1`` and ``--workers 2`` (in this
  process), and once as a command in a fresh interpreter (start-up and imports included).

Each figure is the best of ``--repeat`` timings (the least disturbed by other load). Then the same
three on a sequence of realistic length, ``--long`` frames (default 1,200; a real EuRoC sequence has
2,000 to 3,700): the rendered frames and the matching stretch of GT and IMU rows again and again at
later times (the images hard-linked under their new names). The per-frame work is the same, so
the two lengths show how much of the short sequence's ratio is the fixed per-sequence start-up
(reading the CSVs, the undistortion maps, the workers' start, the closing validation).

For each length it then times the conversion of the first frame alone (``--stride`` the length:
the CSVs, the maps, the writer and the closing validation, and one frame) against the one-worker
run of every frame, which gives the fixed start-up s and the work per frame w of one process
(``T1 = s + n w``), and prints the ceiling of two workers on two cores: the start-up serial and
the frames' work split perfectly, ``s + n w / 2``, as a ratio to the floor.

Targets: at least 0.8x the floor with one worker, 1.6x with two. Separately it times the
GT-depth projection of a Vicon-room point cloud per frame, with the point count stated, against
the z-buffer drawn square by square (``splat.zbuffer_squares_loop``) in the same run.

    python benchmarks/bench_prepare.py [--frames 120 --long 1200 --repeat 2]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np

from depthbench.cli.main import main as cli
from depthbench.datasets.format import ISAL_LEVEL


def floor_loop(mav0: Path, out: Path) -> float:
    """cv2.imread + remap + resize + h5py write of every cam0 frame; returns frames/s."""
    from depthbench.datasets.adapter import ImagePipeline
    from depthbench.datasets.euroc import _camera_from_sensor, read_sensor_yaml

    camera, _, _ = _camera_from_sensor(read_sensor_yaml(mav0 / "cam0" / "sensor.yaml"), mav0)
    pipe = ImagePipeline(camera, (256, 384))  # the maps, built once (not timed per frame)
    files = sorted((mav0 / "cam0" / "data").glob("*.png"))
    start = time.perf_counter()
    with h5py.File(out, "w") as f:
        ds = f.create_dataset("image", shape=(len(files), 256, 384), dtype=np.uint8, chunks=(1, 256, 384),
                              compression="gzip", compression_opts=1)
        for i, path in enumerate(files):
            img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            und = cv2.remap(img, pipe.undistort.map_x, pipe.undistort.map_y, cv2.INTER_LINEAR)
            ds[i] = cv2.resize(und, (384, 256), interpolation=cv2.INTER_AREA)
    return len(files) / (time.perf_counter() - start)


def repeated_sequence(mav0: Path, out: Path, frames: int) -> Path:
    """``out/<sequence>/mav0``: the sequence of ``mav0`` made ``frames`` long (see the docstring);
    its cam0 frames, and the GT and IMU rows of their time span, repeated at later times."""
    rows = [line.split(",") for line in (mav0 / "cam0" / "data.csv").read_text().splitlines()[1:]]
    t_cam = [int(r[0]) for r in rows]
    t0, period = t_cam[0], t_cam[-1] - t_cam[0] + t_cam[1] - t_cam[0]
    dst = out / mav0.parent.name / "mav0"
    shutil.copytree(mav0, dst, ignore=shutil.ignore_patterns("*.png", "data.csv"))
    (dst / "cam0" / "data").mkdir(exist_ok=True)
    names = ["#timestamp [ns],filename"]
    for k in range(frames):
        t = t_cam[k % len(rows)] + (k // len(rows)) * period
        os.link(mav0 / "cam0" / "data" / rows[k % len(rows)][1].strip(), dst / "cam0" / "data" / f"{t}.png")
        names.append(f"{t},{t}.png")
    (dst / "cam0" / "data.csv").write_text("\n".join(names) + "\n")
    repeats = -(-frames // len(rows))
    for stream in ("imu0", "state_groundtruth_estimate0"):
        header, *lines = (mav0 / stream / "data.csv").read_text().splitlines()
        span = [(int(line.split(",", 1)[0]), line.split(",", 1)[1]) for line in lines]
        span = [(t, rest) for t, rest in span if t0 <= t < t0 + period]
        text = [header] + [f"{t + k * period},{rest}" for k in range(repeats) for t, rest in span]
        (dst / stream / "data.csv").write_text("\n".join(text) + "\n")
    return dst


def two_worker_ceiling(frames: int, one_fps: float, floor_fps: float, first_frame_s: float) -> tuple:
    """(start-up ms, work ms a frame, the two-worker ceiling as a ratio to the floor) of one length,
    from its one-worker frames/s and the seconds of converting its first frame alone (see the
    module docstring)."""
    w = (frames / one_fps - first_frame_s) / (frames - 1)
    s = first_frame_s - w
    return 1e3 * s, 1e3 * w, (frames / floor_fps) / (s + frames * w / 2)


def best(repeat: int, fn) -> float:
    """The highest frames/s of ``repeat`` calls of ``fn(out)``, each writing under a fresh ``out``."""
    fps = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            fps.append(fn(Path(tmp) / "out"))
    return max(fps)


def prepare_fps(src: Path, out: Path, workers: int, frames: int, stride: int = 1) -> float:
    start = time.perf_counter()
    code = cli(["prepare", "euroc", "--src", str(src), "--out", str(out), "--workers", str(workers), "--no-progress",
                "--stride", str(stride)])
    if code != 0:
        raise SystemExit(f"prepare failed with exit {code}")
    return frames / (time.perf_counter() - start)


def command_fps(src: Path, out: Path, frames: int) -> float:
    """``depthbench prepare euroc`` as a user runs it: a fresh interpreter, imports included."""
    import os
    import subprocess
    import sys

    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "depthbench.cli.main", "prepare", "euroc", "--src", str(src), "--out",
                    str(out), "--no-progress"], check=True, capture_output=True,
                   env=dict(os.environ, OMP_NUM_THREADS="1"))
    return frames / (time.perf_counter() - start)


def projection_cost(tmp: Path) -> tuple[int, float, float]:
    """(points, seconds per frame, seconds per frame of the reference z-buffer) of the GT-depth
    projection on a synthetic Vicon room; the two forms interleaved, their depths equal bit for bit."""
    from depthbench.datasets.euroc import _PointCloudDepth
    from depthbench.geometry import splat

    src = tmp / "vicon"
    cli(["synth", "euroc-asl", "--out", str(src), "--preset", "demo", "--sequences", "V1_01_easy", "--frames", "3",
         "--quiet"])
    depth = _PointCloudDepth(src / "V1_01_easy" / "mav0" / "pointcloud0" / "data.ply")
    K = np.array([[223.0, 0, 191.5], [0, 223.0, 127.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = depth.points.mean(axis=0)
    fast = splat.zbuffer_squares
    seconds = {"now": 0.0, "loop": 0.0}
    out = {}
    for _ in range(5):
        for form in ("now", "loop"):
            splat.zbuffer_squares = fast if form == "now" else splat.zbuffer_squares_loop
            try:
                start = time.perf_counter()
                out[form] = depth(T, K, 256, 384)
                seconds[form] += time.perf_counter() - start
            finally:
                splat.zbuffer_squares = fast
        if not np.array_equal(out["now"].view(np.uint32), out["loop"].view(np.uint32)):
            raise SystemExit("bench_prepare: the two z-buffers rendered different depths")
    return depth.count, seconds["now"] / 5, seconds["loop"] / 5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120, help="frames rendered (default 120)")
    parser.add_argument("--long", type=int, default=1200, help="frames of the long sequence (default 1200)")
    parser.add_argument("--repeat", type=int, default=2, help="best of this many timings (default 2)")
    args = parser.parse_args()
    if args.long < args.frames or args.repeat < 1:
        parser.error("expected --long >= --frames and --repeat >= 1")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = tmp / "native"
        # MH sequences have no point cloud: the image path alone
        code = cli(["synth", "euroc-asl", "--out", str(src), "--preset", "full", "--sequences", "MH_01_easy",
                    "--frames", str(args.frames), "--quiet"])
        if code != 0:
            raise SystemExit("synth failed")
        mav0 = src / "MH_01_easy" / "mav0"
        n = len(list((mav0 / "cam0" / "data").glob("*.png")))
        long_src = tmp / "long"
        repeated_sequence(mav0, long_src, args.long)
        runs = {}
        for label, root, frames in ((f"{n}", src, n), (f"{args.long} (repeated)", long_src, args.long)):
            runs[label] = (frames,
                           best(args.repeat, lambda out, root=root: floor_loop(root / "MH_01_easy" / "mav0", out)),
                           *(best(args.repeat, lambda out, w=w, root=root, frames=frames:
                                  prepare_fps(root, out, w, frames)) for w in (1, 2)),
                           1 / best(args.repeat, lambda out, root=root, frames=frames:
                                    prepare_fps(root, out, 1, 1, stride=frames)))
        command = command_fps(src, tmp / "out3", n)
        points, per_frame, per_frame_loop = projection_cost(tmp)
    print(f"752x480 -> 256x384 (grey; the floor deflates with h5py's gzip 1, prepare with ISA-L's level "
          f"{ISAL_LEVEL}), best of {args.repeat}")
    for label, (frames, floor, one, two, first_frame_s) in runs.items():
        s_ms, w_ms, ceiling = two_worker_ceiling(frames, one, floor, first_frame_s)
        print(f"{label} frames:")
        print(f"  floor loop (imread + remap + resize + h5py write)  {floor:7.1f} frames/s")
        print(f"  prepare euroc --workers 1                          {one:7.1f} frames/s  ({one / floor:.2f}x floor)")
        print(f"  prepare euroc --workers 2                          {two:7.1f} frames/s  ({two / floor:.2f}x floor)")
        print(f"  two workers' ceiling on 2 cores: start-up {s_ms:.0f} ms + {w_ms:.2f} ms a frame / 2  "
              f"{ceiling:.2f}x floor")
    _, floor, one, _, _ = runs[f"{n}"]
    print(f"prepare euroc as a command (fresh interpreter, {n} frames) {command:7.1f} frames/s  "
          f"({command / floor:.2f}x floor, {command / one:.2f}x in-process: the start-up's share)")
    print(f"GT-depth projection of {points} points: {per_frame * 1000:.1f} ms per 256x384 frame, "
          f"{per_frame_loop * 1000:.1f} ms drawing every square ({per_frame_loop / per_frame:.2f}x; depths equal)")


if __name__ == "__main__":
    main()
