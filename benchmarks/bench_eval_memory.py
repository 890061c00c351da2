"""Peak resident memory and frames/s of a run's evaluation, streamed vs whole-sequence, for N and 4N frames.

Writes synthetic sequences of N and 4N frames (images and GT depth, seed 0) to a temporary
folder, then in a fresh process for each (length, path) scores them under ``none``, ``median``
and ``median-seq`` with a cheap deterministic predictor:

* *streamed* — :func:`depthbench.methods.evaluation.evaluate_and_record` (chunks of 16 frames);
* *whole* (the baseline) — every prediction and GT of the sequence in memory, then scored, as the
  evaluation did before streaming.

It prints peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of the child) and
frames/s; the streamed peak should not grow with the length (the 4N / N ratio is printed), and
the slope per frame between N and 4N extrapolates the peak of a 5,000-frame sequence.
The whole-sequence baseline runs at N frames always and also at 4N with ``--whole``. ``--env
NAME=VALUE`` (repeatable) sets a variable in the children, e.g. ``MALLOC_ARENA_MAX=2`` to test
an allocator setting.

    python benchmarks/bench_eval_memory.py [--frames 50 --height 240 --width 320 --whole --env A=B]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CHILD = r"""
import json, resource, sys, time
import numpy as np, torch
from depthbench.datasets.format import Sequence
from depthbench.methods.evaluation import evaluate_and_record, predict_sequence
from depthbench.metrics import evaluate, protocol_for

path, mode = sys.argv[1], sys.argv[2]
scalings = ("none", "median", "median-seq")

def predict(images, K, extras):
    return 1.5 + 2.0 * images.mean(dim=1)

class Sink:
    def write_evaluation(self, r): pass
    def write_samples(self, *a, **k): pass
    def write_point_cloud_source(self, *a, **k): pass

start = time.perf_counter()
if mode == "streamed":
    out = evaluate_and_record(predict, [path], dataset="synthetic", writer=Sink(), size=None, scalings=scalings)
    abs_rel = float(out["none"].means()["abs_rel"])
else:
    seq = Sequence(path)
    frames = np.arange(seq.num_frames)
    pred = predict_sequence(predict, path, size=None, frames=frames)
    gt = seq.read_depth(frames)
    def batches():
        for s in range(0, len(frames), 16):
            yield frames[s:s + 16], torch.from_numpy(pred[s:s + 16]), torch.from_numpy(gt[s:s + 16])
    res = {s: evaluate(batches, protocol_for("synthetic", scaling=s), sequence=seq.sequence) for s in scalings}
    abs_rel = float(res["none"].means()["abs_rel"])
seconds = time.perf_counter() - start
n = Sequence(path).num_frames
print(json.dumps({"peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "fps": n / seconds,
                  "abs_rel": abs_rel}))
"""


def write_sequence(path: Path, n: int, height: int, width: int) -> Path:
    """A synthetic sequence of ``n`` frames: random images, GT depth 1-5 m varying over the image."""
    from depthbench.datasets.format import SequenceWriter

    rng = np.random.default_rng(0)
    K = np.array([[0.8 * width, 0.0, width / 2 - 0.5], [0.0, 0.8 * width, height / 2 - 0.5], [0.0, 0.0, 1.0]])
    ramp = np.linspace(1.0, 5.0, width, dtype=np.float32)[None, :].repeat(height, 0)
    with SequenceWriter(path, dataset="synthetic", sequence=path.stem, K=K, width=width, height=height,
                        channels=3, source="bench_eval_memory", compression="lzf") as w:
        w.declare_pose_source("gt", metric=True, description="ground truth")
        for i in range(n):
            T = np.eye(4)
            T[0, 3] = 0.05 * i
            image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
            w.add_frame(1_000_000_000 + i * 50_000_000, image, depth_m=ramp + 0.01 * (i % 50), poses={"gt": T})
    return path


#: The sequence length the peak is extrapolated to (from the slope between N and 4N).
EXTRAPOLATE_FRAMES = 5000


def measure(path: Path, mode: str, env: dict[str, str] | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(path), mode], check=True, capture_output=True, text=True,
                         env={**os.environ, **(env or {})})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    # below about 50 frames the peak is still rising to its plateau (start-up, not length): at
    # 25 / 100 the slope extrapolates to three times what 50 / 200 or 100 / 400 do
    parser.add_argument("--frames", type=int, default=50, help="N (the long sequence has 4N; default 50)")
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--whole", action="store_true", help="also measure the whole-sequence baseline at 4N")
    parser.add_argument("--env", action="append", default=[], metavar="NAME=VALUE",
                        help="environment variable for the measured processes (repeatable)")
    args = parser.parse_args()
    env = {}
    for item in args.env:
        name, sep, value = item.partition("=")
        if not sep or not name:
            parser.error(f"--env: expected NAME=VALUE, got {item!r}")
        env[name] = value
    with tempfile.TemporaryDirectory() as tmp:
        lengths = (args.frames, 4 * args.frames)
        paths = {n: write_sequence(Path(tmp) / "synthetic" / f"seq{n}.h5", n, args.height, args.width)
                 for n in lengths}
        extra = " ".join(f"{k}={v}" for k, v in env.items())
        print(f"{args.height}x{args.width}, scalings none+median+median-seq, peak RSS of a fresh process"
              + (f" ({extra})" if extra else ""))
        print(f"{'mode':<9} {'frames':>6} {'peak MB':>8} {'frames/s':>9} {'abs_rel':>9}")
        table = {}
        # the whole-sequence baseline at N frames always (a same-run baseline), at 4N with --whole
        runs = [("whole", lengths[0]), *((("whole", lengths[1]),) if args.whole else ()),
                ("streamed", lengths[0]), ("streamed", lengths[1])]
        for mode, n in runs:
            r = measure(paths[n], mode, env)
            table[mode, n] = r
            print(f"{mode:<9} {n:>6} {r['peak_mb']:>8.0f} {r['fps']:>9.1f} {r['abs_rel']:>9.5f}", flush=True)
        for mode in ("whole", "streamed") if args.whole else ("streamed",):
            a, b = table[mode, lengths[0]], table[mode, lengths[1]]
            slope = (b["peak_mb"] - a["peak_mb"]) / (lengths[1] - lengths[0])
            far = a["peak_mb"] + slope * (EXTRAPOLATE_FRAMES - lengths[0])
            print(f"{mode}: peak RSS {a['peak_mb']:.0f} MB at {lengths[0]} frames, {b['peak_mb']:.0f} MB at "
                  f"{lengths[1]} (4N/N {b['peak_mb'] / a['peak_mb']:.2f}x, slope {slope:+.3f} MB/frame, "
                  f"extrapolated {far:.0f} MB at {EXTRAPOLATE_FRAMES}); frames/s 4N/N {b['fps'] / a['fps']:.2f}x")
        for n in lengths:
            if ("whole", n) in table:
                s, w = table["streamed", n], table["whole", n]
                print(f"streamed vs whole at {n} frames: peak {s['peak_mb'] / w['peak_mb']:.2f}x, "
                      f"frames/s {s['fps'] / w['fps']:.2f}x")

if __name__ == "__main__":
    main()
