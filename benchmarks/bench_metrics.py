"""Benchmark of the metrics engine against the per-frame numpy loop and the streaming-read floor.

All three run in the same process on the same in-memory frames:

- engine: ``depthbench.metrics.depth_metrics`` over batches (all 13 metrics);
- numpy loop: monodepth2's way, one frame at a time (mask, index, clip, ``compute_errors`` with
  the 7 Eigen metrics, in the arrays' float32);
- floor: reading GT and prediction once (summing both), the least any evaluation must do.

It prints frames/s of each, the ratios, and the largest difference between the engine's and the
loop's frame-averaged metrics (they must agree to 1e-6).

It then times what the evaluation computes beside the metrics, each against the earlier form it
replaced, on the same batches (the results must be equal bit for bit):

- the error-against-depth bin sums (``depth_bin_sums``, chunked) against the whole-batch
  ``bincount`` form (``reference_depth_bin_sums``);
- the per-frame medians of median scaling (``masked_median``, selection per frame) against one
  batched ``nanmedian`` (``masked_median_batched``);
- the lsq-inv fit (``lsq_inverse_fit``, in place) against the formula written out
  (``reference_lsq_inverse_fit``).

    python benchmarks/bench_metrics.py                 # 2,000 frames of 480 x 640
    python benchmarks/bench_metrics.py --frames 200    # quicker
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from depthbench.metrics import EIGEN_METRICS, EvalProtocol, depth_metrics
from depthbench.metrics.depth import (
    depth_bin_sums,
    lsq_inverse_fit,
    masked_median,
    masked_median_batched,
)
from depthbench.metrics.evaluate import default_bin_edges
from depthbench.metrics.reference import reference_depth_bin_sums, reference_lsq_inverse_fit


def make_frames(n: int, h: int, w: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """GT in (0, 12) m with 15 % holes (0) and a prediction off by +-40 % per pixel, float32."""
    rng = np.random.default_rng(seed)
    gt = np.empty((n, h, w), np.float32)
    pred = np.empty((n, h, w), np.float32)
    for s in range(0, n, 50):
        e = min(n, s + 50)
        g = rng.uniform(0.0, 12.0, (e - s, h, w)).astype(np.float32)
        g[rng.random((e - s, h, w), dtype=np.float32) < 0.15] = 0.0
        gt[s:e] = g
        pred[s:e] = g * rng.uniform(0.6, 1.4, (e - s, h, w)).astype(np.float32) + np.float32(0.05)
    return gt, pred


def compute_errors(gt: np.ndarray, pred: np.ndarray) -> tuple[float, ...]:
    """monodepth2's evaluate_depth.compute_errors, written out."""
    thresh = np.maximum(gt / pred, pred / gt)
    a1 = (thresh < 1.25).mean()
    a2 = (thresh < 1.25**2).mean()
    a3 = (thresh < 1.25**3).mean()
    rmse = np.sqrt(((gt - pred) ** 2).mean())
    rmse_log = np.sqrt(((np.log(gt) - np.log(pred)) ** 2).mean())
    abs_rel = np.mean(np.abs(gt - pred) / gt)
    sq_rel = np.mean(((gt - pred) ** 2) / gt)
    return abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3


def numpy_loop(gt: np.ndarray, pred: np.ndarray, lo: float, hi: float) -> np.ndarray:
    errors = []
    for i in range(len(gt)):
        g, p = gt[i], pred[i]
        mask = (g > lo) & (g < hi)
        g = g[mask]
        p = np.clip(p[mask], lo, hi)
        errors.append(compute_errors(g, p))
    return np.array(errors, dtype=np.float64).mean(0)


def engine(gt: np.ndarray, pred: np.ndarray, protocol: EvalProtocol, batch: int) -> np.ndarray:
    sums = np.zeros(len(EIGEN_METRICS))
    for s in range(0, len(gt), batch):
        out = depth_metrics(torch.from_numpy(pred[s : s + batch]), torch.from_numpy(gt[s : s + batch]), protocol)
        sums += np.array([out[k].sum().item() for k in EIGEN_METRICS])
    return sums / len(gt)


def floor(gt: np.ndarray, pred: np.ndarray, batch: int) -> float:
    total = 0.0
    for s in range(0, len(gt), batch):
        total += torch.from_numpy(gt[s : s + batch]).sum().item() + torch.from_numpy(pred[s : s + batch]).sum().item()
    return total


def extras(gt: np.ndarray, pred: np.ndarray, batch: int, repeat: int) -> dict:
    """Seconds per frame of each evaluation extra and of its earlier form, and whether they agree
    bit for bit (every batch of the frames, the default median protocol and 1 m bins)."""
    protocol = EvalProtocol(scaling="median")
    edges = default_bin_edges(protocol)
    batches = [(torch.from_numpy(pred[s : s + batch]), torch.from_numpy(gt[s : s + batch]))
               for s in range(0, len(gt), batch)]
    valid = [(g > protocol.min_depth_m) & (g < protocol.max_depth_m) for _, g in batches]

    def bins(fn):  # both forms align the prediction themselves (median scaling): the same work
        return [fn(p, g, protocol, edges) for p, g in batches]

    def medians(fn):
        return [fn(p, v) for (p, _), v in zip(batches, valid, strict=True)]

    def fits(fn):
        return [torch.stack(fn(p.reciprocal(), g, v)) for (p, g), v in zip(batches, valid, strict=True)]

    def same(a, b):
        if isinstance(a, dict):
            return all(torch.equal(a[k], b[k]) for k in a)
        return torch.equal(a.nan_to_num(-1.0), b.nan_to_num(-1.0))

    out = {}
    for name, run, new, old in (("depth bins", bins, depth_bin_sums, reference_depth_bin_sums),
                                ("median scaling's medians", medians, masked_median, masked_median_batched),
                                ("lsq-inv fit", fits, lsq_inverse_fit, reference_lsq_inverse_fit)):
        got, t_new = timed(repeat, run, new)
        want, t_old = timed(repeat, run, old)
        out[name] = {"new_ms_per_frame": 1e3 * t_new / len(gt), "old_ms_per_frame": 1e3 * t_old / len(gt),
                     "speedup": t_old / t_new, "bit_equal": all(same(a, b) for a, b in zip(got, want, strict=True))}
    return out


def timed(repeat: int, fn, *args):
    """Result and the best wall time of ``repeat`` runs (the least disturbed by other load)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return out, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings (default 3)")
    ap.add_argument("--threads", type=int, default=None,
                    help="torch threads for the engine and the floor (default: torch's choice)")
    ap.add_argument("--extras-frames", type=int, default=160,
                    help="frames for the bins / medians / fit figures (default 160)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = ap.parse_args()
    if args.extras_frames < 1:
        ap.error(f"--extras-frames: expected at least 1, got {args.extras_frames}")

    gt, pred = make_frames(args.frames, args.height, args.width, args.seed)
    protocol = EvalProtocol()
    lo, hi = protocol.min_depth_m, protocol.max_depth_m
    n = args.frames
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    threads = torch.get_num_threads()
    # warm-up (allocator, thread pool) on a few frames, not timed
    engine(gt[:32], pred[:32], protocol, args.batch)
    floor(gt[:32], pred[:32], args.batch)

    ref, t_numpy = timed(args.repeat, numpy_loop, gt, pred, lo, hi)
    runs = {}
    for th in sorted({threads, 1}, reverse=True):
        torch.set_num_threads(th)
        _, t_floor = timed(args.repeat, floor, gt, pred, args.batch)
        got, t_engine = timed(args.repeat, engine, gt, pred, protocol, args.batch)
        diff = np.abs(got - ref)
        runs[th] = {
            "engine_fps": n / t_engine, "floor_fps": n / t_floor,
            "engine_over_numpy": t_numpy / t_engine, "engine_over_floor": t_floor / t_engine,
            "max_abs_diff": float(diff.max()),
            "max_rel_diff": float((diff / np.maximum(np.abs(ref), 1.0)).max()),
        }
    torch.set_num_threads(threads)
    n_extra = min(n, args.extras_frames)
    extra = extras(gt[:n_extra], pred[:n_extra], args.batch, args.repeat)
    result = {"frames": n, "height": args.height, "width": args.width, "batch": args.batch,
              "repeat": args.repeat, "numpy_loop_fps": n / t_numpy,
              "by_torch_threads": {str(k): v for k, v in runs.items()},
              "means_numpy": dict(zip(EIGEN_METRICS, ref.tolist(), strict=True)),
              "extras_frames": n_extra, "extras": extra}
    if args.json:
        print(json.dumps(result, indent=2))
        if not all(r["bit_equal"] for r in extra.values()):
            raise SystemExit("an evaluation extra differs from its earlier form")
        return
    print(f"{n} frames of {args.height}x{args.width}, batch {args.batch}, best of {args.repeat}")
    print(f"  numpy loop (7 metrics, monodepth2's way, 1 thread)  {result['numpy_loop_fps']:8.1f} frames/s")
    for th, r in runs.items():
        same = "equal to 1e-6" if r["max_rel_diff"] <= 1e-6 else "DIFFERENT"
        print(f"  torch threads = {th}:")
        print(f"    engine (13 metrics)          {r['engine_fps']:8.1f} frames/s")
        print(f"    streaming-read floor         {r['floor_fps']:8.1f} frames/s")
        print(f"    engine / numpy loop          {r['engine_over_numpy']:8.2f} x")
        print(f"    engine / floor               {r['engine_over_floor']:8.3f} (fraction of the floor reached)")
        print(f"    max |engine - numpy| of the 7 means  {r['max_abs_diff']:.2e} ({same})")
    print(f"  beside the metrics ({n_extra} frames, torch threads = {threads}), against the earlier form:")
    for name, r in extra.items():
        same = "equal bit for bit" if r["bit_equal"] else "DIFFERENT"
        print(f"    {name:26s} {r['new_ms_per_frame']:7.2f} ms/frame against {r['old_ms_per_frame']:7.2f}"
              f"  {r['speedup']:5.2f} x  ({same})")
    if not all(r["bit_equal"] for r in extra.values()):
        raise SystemExit("an evaluation extra differs from its earlier form")


if __name__ == "__main__":
    main()
