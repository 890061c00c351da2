"""``prepare euroc`` frames/s against a bare floor loop, and the cost of the GT-depth projection.

Writes a synthetic Machine-Hall-like sequence (``synth euroc-asl``, 752 x 480, no point cloud) and
measures, in the same run:

- the floor: a bare loop over the same frames doing only cv2.imread + remap (undistortion maps
  built once) + resize + an h5py write of each frame (gzip 1, one chunk per frame);
- ``depthbench prepare euroc`` on the sequence with ``--workers 1`` and ``--workers 2`` (in this
  process), and once as a command in a fresh interpreter (start-up and imports included).

Targets: at least 0.8x the floor with one worker, close to 2x with two. Separately it times the
GT-depth projection of a Vicon-room point cloud per frame, with the point count stated, against
the z-buffer drawn square by square (``splat.zbuffer_squares_loop``) in the same run.

    python benchmarks/bench_prepare.py [--frames 120]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np

from depthbench.cli.main import main as cli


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


def prepare_fps(src: Path, out: Path, workers: int, frames: int) -> float:
    start = time.perf_counter()
    code = cli(["prepare", "euroc", "--src", str(src), "--out", str(out), "--workers", str(workers), "--no-progress"])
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
    parser.add_argument("--frames", type=int, default=120)
    args = parser.parse_args()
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
        floor = floor_loop(mav0, tmp / "floor.h5")
        one = prepare_fps(src, tmp / "out1", 1, n)
        two = prepare_fps(src, tmp / "out2", 2, n)
        command = command_fps(src, tmp / "out3", n)
        points, per_frame, per_frame_loop = projection_cost(tmp)
    print(f"{n} frames of 752x480 -> 256x384 (grey, gzip 1)")
    print(f"floor loop (imread + remap + resize + h5py write)  {floor:7.1f} frames/s")
    print(f"prepare euroc --workers 1                          {one:7.1f} frames/s  ({one / floor:.2f}x floor)")
    print(f"prepare euroc --workers 2                          {two:7.1f} frames/s  ({two / floor:.2f}x floor)")
    print(f"prepare euroc as a command (fresh interpreter)      {command:7.1f} frames/s  "
          f"({command / floor:.2f}x floor, {command / one:.2f}x in-process: the start-up's share)")
    print(f"GT-depth projection of {points} points: {per_frame * 1000:.1f} ms per 256x384 frame, "
          f"{per_frame_loop * 1000:.1f} ms drawing every square ({per_frame_loop / per_frame:.2f}x; depths equal)")


if __name__ == "__main__":
    main()
