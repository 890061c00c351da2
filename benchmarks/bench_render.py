"""Render throughput of the synthetic world at 480 x 752 and 256 x 384, against the reference forms.

Usage: python benchmarks/bench_render.py [--frames N] [--rounds R] [--json PATH]

Renders consecutive frames of the demo sequences (EuRoC V1_01_easy, OpenLORIS office1-1,
ScanNet scene0000_00, ADVIO advio-01) with noise, single process, twice in each round: with the
renderer as it is and with its earlier forms (``depthbench.synthetic.reference``: whole-image
shading with (P, 3) rows and ``einsum``, the z-test through boolean gathers, the box's slab test
reduced over a trailing axis). The two are interleaved round by round (a shared machine's speed
drifts), the images must be equal bit for bit, and the ratio of the median round times is the gain.
World and trajectory construction are timed separately.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from contextlib import nullcontext

import numpy as np

from depthbench.synthetic import SyntheticSequence, sequence_specs
from depthbench.synthetic.reference import reference_forms
from depthbench.synthetic.rigs import RIGS

SIZES = ((480, 752), (256, 384))
DATASETS = ("euroc", "openloris", "scannet", "advio")


def views(seqs, H: int, W: int):
    """(sequence, K, width, height, T_body_cam) per dataset at the size (ADVIO is portrait: swapped)."""
    out = []
    for ds, seq in seqs:
        rig = RIGS[ds]
        w, h = (W, H) if rig.width >= rig.height else (H, W)
        out.append((seq, rig.K_at(w, h), w, h, rig.T_body_cam))
    return out


def render_all(cams, frames: int, reference: bool) -> tuple[float, float, list[np.ndarray]]:
    """Wall and CPU seconds to render ``frames`` frames of every view, and the images."""
    images = []
    with reference_forms() if reference else nullcontext():
        t, c = time.perf_counter(), time.process_time()
        for seq, K, w, h, T_body_cam in cams:
            for i in range(1, 1 + frames):
                images.append(seq.render(i % seq.num_frames, K, w, h, T_body_cam).image)
        return time.perf_counter() - t, time.process_time() - c, images


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=5, help="frames per sequence, size and round (default 5)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of both forms (default 3)")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    if args.frames < 1 or args.rounds < 1:
        ap.error("--frames and --rounds must be at least 1")
    results = {"python": platform.python_version(), "machine": platform.machine(), "sizes": {}}
    seqs = []
    for ds in DATASETS:
        t = time.perf_counter()
        seqs.append((ds, SyntheticSequence(sequence_specs(ds, "demo")[0])))
        results.setdefault("build_s", {})[ds] = round(time.perf_counter() - t, 3)
    print(f"{args.frames} frames of each of {len(DATASETS)} sequences per round, {args.rounds} rounds, "
          "medians; reference = the earlier forms")
    for H, W in SIZES:
        cams = views(seqs, H, W)
        for seq, K, w, h, T_body_cam in cams:  # warm caches (texture atlas, buffers)
            seq.render(0, K, w, h, T_body_cam)
        wall = {"now": [], "reference": []}
        cpu = {"now": [], "reference": []}
        same = True
        for r in range(args.rounds):
            order = ("now", "reference") if r % 2 == 0 else ("reference", "now")
            got = {}
            for form in order:
                tw, tc, got[form] = render_all(cams, args.frames, form == "reference")
                wall[form].append(tw)
                cpu[form].append(tc)
            same &= all(np.array_equal(a, b) for a, b in zip(got["now"], got["reference"], strict=True))
        n = args.frames * len(cams)
        med = {k: statistics.median(v) for k, v in wall.items()}
        med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
        row = {"frames": n, "fps_wall": round(n / med["now"], 2), "fps_cpu": round(n / med_cpu["now"], 2),
               "reference_fps_wall": round(n / med["reference"], 2),
               "now_over_reference": round(med["reference"] / med["now"], 3),
               "now_over_reference_cpu": round(med_cpu["reference"] / med_cpu["now"], 3),
               "images_equal": bool(same)}
        results["sizes"][f"{H}x{W}"] = row
        print(f"{H} x {W}: {row['fps_wall']:6.2f} frames/s wall ({row['fps_cpu']:.2f} per CPU-second), "
              f"reference {row['reference_fps_wall']:6.2f}: {row['now_over_reference']:.2f}x "
              f"({row['now_over_reference_cpu']:.2f}x in CPU time); images "
              f"{'equal bit for bit' if same else 'DIFFERENT'} ({n} frames)")
    print("world + trajectory build (s):", results["build_s"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    if not all(r["images_equal"] for r in results["sizes"].values()):
        raise SystemExit("bench_render: the reference forms rendered different images")


if __name__ == "__main__":
    main()
