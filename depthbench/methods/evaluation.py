"""Evaluate any method's predictor on test sequences and write the run directory's results.

Every method calls :func:`evaluate_and_record` after training: it predicts each test frame at
the method's working size, scores the predictions at the GT resolution with the one metrics
engine (``depthbench.metrics``) under each requested scaling (unscaled and median-scaled side by
side), and writes per-frame metrics, bins, a few qualitative samples and the material of a fused
metric point cloud into the run directory.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from depthbench.core.heap import reusing_heap, set_heap_policy
from depthbench.datasets.format import Sequence
from depthbench.datasets.loader import SnippetDataset
from depthbench.metrics import combine_results, evaluate, protocol_for
from depthbench.metrics.evaluate import Evaluator, default_bin_edges

__all__ = ["Predictor", "predict_sequence", "iter_predictions", "evaluate_and_record", "SAMPLES_PER_RUN",
           "CLOUD_FRAMES", "EVAL_CHUNK", "count_at_bounds", "range_report", "bounds_warning",
           "BOUNDS_WARNING_FRACTION"]

#: Predictor signature: (images (B, 3, h, w) float32 in [0, 1], K (B, 3, 3) float32 pixels,
#: extras dict of batch tensors) -> (B, h, w) float32 depth in metres (> 0 where predicted).
Predictor = Callable[[torch.Tensor, torch.Tensor, dict], torch.Tensor]

#: Test frames saved for the qualitative figure (evenly spaced over the first test sequence).
SAMPLES_PER_RUN = 4
#: Consecutive-ish test frames whose predictions are kept to fuse the metric point cloud.
CLOUD_FRAMES = 24
#: A prediction with more than this fraction of its pixels at the depth bounds is reported: the
#: model is pinned at its range (e.g. a scale far off), whatever its metrics say.
BOUNDS_WARNING_FRACTION = 0.05
#: Relative tolerance of "at a bound".
BOUNDS_TOLERANCE = 1e-4


def count_at_bounds(depth_m: np.ndarray | torch.Tensor, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    """``[predicted pixels, at min_depth_m, at max_depth_m]`` (int64) of a prediction.

    Args:
        depth_m: any shape, metres; pixels <= 0 or non-finite are not predicted (not counted).
    """
    d = depth_m.detach().cpu().numpy() if isinstance(depth_m, torch.Tensor) else np.asarray(depth_m)
    ok = np.isfinite(d) & (d > 0)
    return np.array([ok.sum(), (ok & (d <= min_depth_m * (1 + BOUNDS_TOLERANCE))).sum(),
                     (ok & (d >= max_depth_m * (1 - BOUNDS_TOLERANCE))).sum()], np.int64)


def range_report(counts: np.ndarray, min_depth_m: float, max_depth_m: float) -> dict:
    """The ``prediction_range`` summary field from :func:`count_at_bounds` totals."""
    n, low, high = (int(x) for x in counts)
    fraction = (low + high) / n if n else 0.0
    return {"min_depth_m": float(min_depth_m), "max_depth_m": float(max_depth_m), "pixels": n,
            "at_min_fraction": low / n if n else 0.0, "at_max_fraction": high / n if n else 0.0,
            "at_bounds_fraction": fraction, "warning": fraction > BOUNDS_WARNING_FRACTION}


def run_depth_range(summary: dict) -> tuple[float, float] | None:
    """``(min_depth_m, max_depth_m)`` of a run whose predictions are metric and bounded (its
    summary has ``prediction_range``, as SelfTune's do), else None: the runs whose predictions
    get the bounds check, at training time and by ``predict``."""
    report = summary.get("prediction_range")
    if not isinstance(report, dict) or "min_depth_m" not in report or "max_depth_m" not in report:
        return None
    return float(report["min_depth_m"]), float(report["max_depth_m"])


def bounds_warning(report: dict) -> str | None:
    """One line when a :func:`range_report` says the prediction is pinned at its bounds, else None."""
    if not report.get("warning"):
        return None
    return (f"WARNING: {100 * report['at_bounds_fraction']:.1f} % of predicted pixels are at the depth bounds "
            f"({100 * report['at_min_fraction']:.1f} % at {report['min_depth_m']:g} m, "
            f"{100 * report['at_max_fraction']:.1f} % at {report['max_depth_m']:g} m): the metric scale is "
            "not trustworthy")
#: Frames scored per metrics-engine batch (the chunks the evaluation streams in).
EVAL_CHUNK = 16


def iter_predictions(predict: Predictor, path: Path, *, size: tuple[int, int] | None, frames: np.ndarray,
                     sparse_source: str | None = None, batch: int = 8, device: torch.device | str = "cpu",
                     with_depth: bool = False):
    """Yield ``(frame_indices (b,), depth (b, h, w) float32 metres)`` of ``frames``, ``batch`` at a time.

    ``with_depth`` adds the GT depth to the extras (``"depth_m"``, (B, 1, h, w)): for oracles.

    The images, K and extras are given to ``predict`` on ``device`` (where its networks are),
    under ``torch.inference_mode`` with one torch thread per available core: the depth networks
    take their inference path (batch norm folded, channels_last;
    :mod:`~depthbench.methods.networks.inference`). The passes run in a
    :func:`~depthbench.core.heap.reusing_heap` block; the yielded depth is a copy made outside it.
    """
    from depthbench.methods.networks.inference import set_inference_threads

    set_inference_threads()
    frames = np.asarray(frames)
    ds = SnippetDataset([path], offsets=(0,), sparse_source=sparse_source, size=size, candidates=[frames],
                        with_depth=with_depth)
    for start in range(0, len(ds), batch):
        items = [ds[k] for k in range(start, min(len(ds), start + batch))]
        with torch.inference_mode():
            images = torch.stack([it["images"][0] for it in items]).to(device)
            K = torch.stack([it["K"] for it in items]).to(device)
            extras = {k: torch.stack([it[k] for it in items]).to(device) for k in ("sparse_depth_m", "depth_m")
                      if k in items[0]}
            with reusing_heap():  # the network passes reuse their freed activations batch after batch
                out = predict(images, K, extras).float()
            # the prediction outlives the passes: copied out of the reused heap, where a block kept
            # across batches would fragment it
            depth = out.cpu().numpy().copy()
            del out
        yield frames[start:start + len(items)], depth


def predict_sequence(predict: Predictor, path: Path, *, size: tuple[int, int] | None, frames: np.ndarray,
                     sparse_source: str | None = None, batch: int = 8,
                     device: torch.device | str = "cpu", with_depth: bool = False) -> np.ndarray:
    """(n, h, w) float32 predicted depth (metres) of ``frames`` of one sequence (see :func:`iter_predictions`)."""
    out = [d for _, d in iter_predictions(predict, path, size=size, frames=frames, sparse_source=sparse_source,
                                          batch=batch, device=device, with_depth=with_depth)]
    return np.concatenate(out) if out else np.zeros((0, 1, 1), np.float32)


def _chunks(predict: Predictor, path: Path, seq: Sequence, frames: np.ndarray, *, size, sparse_source, device,
            with_depth: bool = False):
    """Yield ``(frames (b,), pred (b, h, w), gt (b, H, W))`` numpy chunks of :data:`EVAL_CHUNK` frames."""
    pending_f, pending_d = [], []
    stream = iter_predictions(predict, path, size=size, frames=frames, sparse_source=sparse_source, device=device,
                              with_depth=with_depth)
    for f, d in stream:
        pending_f.append(f)
        pending_d.append(d)
        while sum(len(x) for x in pending_f) >= EVAL_CHUNK:
            fa, da = np.concatenate(pending_f), np.concatenate(pending_d)
            yield fa[:EVAL_CHUNK], da[:EVAL_CHUNK], seq.read_depth(fa[:EVAL_CHUNK])
            pending_f, pending_d = [fa[EVAL_CHUNK:]], [da[EVAL_CHUNK:]]
    if pending_f and sum(len(x) for x in pending_f):
        fa, da = np.concatenate(pending_f), np.concatenate(pending_d)
        yield fa, da, seq.read_depth(fa)


def evaluate_and_record(predict: Predictor, test_paths: list[Path], *, dataset: str, writer,
                        size: tuple[int, int] | None, scalings: tuple[str, ...] = ("none", "median"),
                        primary: str = "none", eval_stride: int = 1, sparse_source: str | None = None,
                        pose_source_for_cloud: str = "gt", device: torch.device | str = "cpu",
                        oracle_depth: bool = False) -> dict:
    """Predict every test frame that has GT (on ``device``), score it under each scaling, write the results.

    Test sequences without GT depth (users' own recordings) are not scored; when none has GT the
    result is empty (the run is trained but not scored). ``oracle_depth`` gives the predictor
    each frame's GT depth (``extras["depth_m"]``): oracle networks only.

    The frames stream through the metrics engine in chunks of :data:`EVAL_CHUNK`, every scaling
    fed from one prediction pass: only the per-frame rows, the figure samples and the point-cloud
    frames are kept, so memory does not grow with the sequence length. ``median-seq`` needs its
    sequence ratio before scoring: its predictions are spilled to a temporary file on disk and
    read back in a second pass. The process's heap policy is ``map`` from here on
    (:mod:`depthbench.core.heap`), so that freed temporaries do not pile up in the heap.

    Returns:
        ``{scaling: EvalResult}``; the results are also given to ``writer`` (a RunWriter), with
        samples and point-cloud material under the ``primary`` scaling.
    """
    set_heap_policy("map")
    per_scaling: dict[str, list] = {s: [] for s in scalings}
    cloud_written = False
    scored = [p for p in test_paths if Sequence(p).has_depth]
    if not scored:
        return {}
    for k, path in enumerate(scored):
        seq = Sequence(path)
        frames = np.arange(0, seq.num_frames, eval_stride)
        keep = set(frames[np.linspace(0, len(frames) - 1, min(SAMPLES_PER_RUN, len(frames))).astype(int)].tolist()) \
            if k == 0 else set()
        want_cloud = not cloud_written and primary in scalings and pose_source_for_cloud in seq.pose_sources
        pick = np.linspace(0, len(frames) - 1, min(CLOUD_FRAMES, len(frames))).astype(int) if want_cloud \
            else np.zeros(0, int)
        cloud_frames = set(frames[pick].tolist())
        streamed = [s for s in scalings if s != "median-seq"]
        evaluators = {s: Evaluator(protocol_for(dataset, scaling=s), bin_edges_m=_edges(dataset, s),
                                   keep_frames=keep if s == primary else ()) for s in streamed}
        gt_kept: dict[int, np.ndarray] = {}
        cloud_pred: dict[int, np.ndarray] = {}
        with tempfile.TemporaryDirectory(prefix="depthbench-eval-") as tmp:
            spill = _Spill(Path(tmp) / "pred.f32") if "median-seq" in scalings else None
            for f, d, g in _chunks(predict, path, seq, frames, size=size, sparse_source=sparse_source,
                                   device=device, with_depth=oracle_depth):
                pred_t, gt_t = torch.from_numpy(d), torch.from_numpy(g)
                for ev in evaluators.values():
                    ev.add(f, pred_t, gt_t, sequence=seq.sequence)
                for j, i in enumerate(f.tolist()):
                    if i in keep:
                        gt_kept[i] = g[j].copy()
                    if i in cloud_frames:
                        cloud_pred[i] = d[j].copy()
                if spill is not None:
                    spill.append(d)
            results = {s: ev.result() for s, ev in evaluators.items()}
            if "median-seq" in scalings:
                results["median-seq"] = _evaluate_spilled(spill, seq, frames, dataset,
                                                          keep if primary == "median-seq" else set())
                if primary == "median-seq":
                    for i in cloud_frames:
                        cloud_pred[i] = spill.read(list(frames).index(i), 1)[0]
                spill.close()
        for scaling in scalings:
            result = results[scaling]
            per_scaling[scaling].append(result)
            if scaling == primary:
                images = seq.read_images(sorted(keep)) if keep else None
                for j, f in enumerate(sorted(keep)):
                    img = images[j][..., 0] if images.shape[-1] == 1 else images[j]
                    writer.write_samples(int(f), image=img, gt_m=gt_kept[f],
                                         pred_m=result.samples[(seq.sequence, int(f))], sequence=seq.sequence,
                                         scaling=scaling)
                if want_cloud:
                    pred_pick = np.stack([cloud_pred[int(i)] for i in frames[pick]])
                    _write_cloud(writer, seq, pred_pick, frames[pick], result, size, pose_source_for_cloud,
                                 pick)
                    cloud_written = True
    results = {s: combine_results(r) for s, r in per_scaling.items()}
    for r in results.values():
        writer.write_evaluation(r)
    return results


def _edges(dataset: str, scaling: str):
    return default_bin_edges(protocol_for(dataset, scaling=scaling))


class _Spill:
    """Predictions of one sequence in a plain float32 file, appended and read back in chunks.

    Unlike a memory map, the written pages stay in the page cache and never count in the
    process's resident memory, so the evaluation's peak does not grow with the sequence length.
    """

    def __init__(self, path: Path):
        self._file = open(path, "w+b")  # noqa: SIM115 (closed by close(), after the second pass)
        self.frame_shape: tuple[int, ...] | None = None
        self.n_frames = 0

    def append(self, depth: np.ndarray) -> None:
        """Append (b, h, w) float32 predictions (every chunk of a sequence has the same h, w)."""
        if self.frame_shape is None:
            self.frame_shape = tuple(depth.shape[1:])
        self._file.seek(0, 2)
        self._file.write(np.ascontiguousarray(depth, dtype=np.float32).tobytes())
        self.n_frames += len(depth)

    def read(self, start: int, count: int) -> np.ndarray:
        """(n, h, w) float32 predictions ``start`` to ``start + count`` (fewer at the end)."""
        if self.frame_shape is None:
            return np.zeros((0, 1, 1), np.float32)
        n = max(0, min(count, self.n_frames - start))
        per_frame = int(np.prod(self.frame_shape))
        self._file.seek(start * per_frame * 4)
        data = np.frombuffer(self._file.read(n * per_frame * 4), dtype=np.float32)
        return data.reshape(n, *self.frame_shape).copy()

    def close(self) -> None:
        self._file.close()


def _evaluate_spilled(spill: _Spill | None, seq: Sequence, frames: np.ndarray, dataset: str, keep: set):
    """The ``median-seq`` result of predictions spilled to disk (two passes of :func:`evaluate`)."""

    def batches():
        for s in range(0, len(frames), EVAL_CHUNK):
            idx = frames[s:s + EVAL_CHUNK]
            pred = np.zeros((0, 1, 1), np.float32) if spill is None else spill.read(s, EVAL_CHUNK)
            yield idx, torch.from_numpy(pred), torch.from_numpy(seq.read_depth(idx))

    return evaluate(batches, protocol_for(dataset, scaling="median-seq"), sequence=seq.sequence, keep_frames=keep)


def _write_cloud(writer, seq: Sequence, pred_pick: np.ndarray, frames_pick: np.ndarray, result, size,
                 pose_source: str, pick: np.ndarray):
    """Predicted depth (aligned as scored) of up to CLOUD_FRAMES test frames, with poses and K.

    ``pred_pick`` (n, h, w) float32 metres are the predictions of ``frames_pick``, the rows
    ``pick`` of the sequence's scored frames (and of ``result.frames``).
    """
    from depthbench.geometry.cameras import resize_intrinsics

    scale = result.frames["scale"][pick] if result.scaling in ("median", "median-seq") else np.ones(len(pick))
    scale = np.where(np.isfinite(scale), scale, 1.0)
    depth = pred_pick * scale[:, None, None].astype(np.float32)
    h, w = depth.shape[1:]
    K = resize_intrinsics(seq.K, (seq.height, seq.width), (h, w))
    import cv2

    imgs = seq.read_images(frames_pick)
    imgs = np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA).reshape(h, w, -1) for im in imgs])
    if imgs.shape[-1] == 1:
        imgs = np.repeat(imgs, 3, axis=-1)
    writer.write_point_cloud_source(depth, seq.poses(pose_source)[frames_pick], K, image=imgs,
                                    frames=frames_pick, sequence=seq.sequence)
