"""Render throughput of the synthetic world: frames per second at 480 x 752 and 256 x 384.

Usage: python benchmarks/bench_render.py [--frames N] [--json PATH]

Renders consecutive frames of the demo sequences (EuRoC V1_01_easy, OpenLORIS office1-1,
ScanNet scene0000_00, ADVIO advio-01) with noise, single process, and reports wall-clock and CPU
frames per second per size. World and trajectory construction are timed separately.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from depthbench.synthetic import SyntheticSequence, sequence_specs
from depthbench.synthetic.rigs import RIGS

SIZES = ((480, 752), (256, 384))
DATASETS = ("euroc", "openloris", "scannet", "advio")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10, help="frames per sequence and size")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    results = {"python": platform.python_version(), "machine": platform.machine(), "sizes": {}}
    seqs = []
    for ds in DATASETS:
        t = time.perf_counter()
        seqs.append((ds, SyntheticSequence(sequence_specs(ds, "demo")[0])))
        results.setdefault("build_s", {})[ds] = round(time.perf_counter() - t, 3)
    for H, W in SIZES:
        wall = cpu = 0.0
        n = 0
        for ds, seq in seqs:
            rig = RIGS[ds]
            # the same field of view as the dataset's camera, resized (ADVIO is portrait: swap)
            w, h = (W, H) if rig.width >= rig.height else (H, W)
            K = rig.K_at(w, h)
            seq.render(0, K, w, h, rig.T_body_cam)  # warm caches
            t, c = time.perf_counter(), time.process_time()
            for i in range(1, 1 + args.frames):
                seq.render(i % seq.num_frames, K, w, h, rig.T_body_cam)
            wall += time.perf_counter() - t
            cpu += time.process_time() - c
            n += args.frames
        results["sizes"][f"{H}x{W}"] = {"frames": n, "fps_wall": round(n / wall, 2), "fps_cpu": round(n / cpu, 2)}
        print(f"{H} x {W}: {n / wall:6.2f} frames/s wall, {n / cpu:6.2f} frames/s per CPU-second ({n} frames)")
    print("world + trajectory build (s):", results["build_s"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
