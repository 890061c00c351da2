"""Evaluate any method's predictor on test sequences and write the run directory's results.

Every method calls :func:`evaluate_and_record` after training: it predicts each test frame at
the method's working size, scores the predictions at the GT resolution with the one metrics
engine (``depthbench.metrics``) under each requested scaling (unscaled and median-scaled side by
side), and writes per-frame metrics, bins, a few qualitative samples and the material of a fused
metric point cloud into the run directory.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from depthbench.datasets.format import Sequence
from depthbench.datasets.loader import SnippetDataset
from depthbench.metrics import combine_results, evaluate, protocol_for

__all__ = ["Predictor", "predict_sequence", "evaluate_and_record", "SAMPLES_PER_RUN", "CLOUD_FRAMES"]

#: Predictor signature: (images (B, 3, h, w) float32 in [0, 1], K (B, 3, 3) float32 pixels,
#: extras dict of batch tensors) -> (B, h, w) float32 depth in metres (> 0 where predicted).
Predictor = Callable[[torch.Tensor, torch.Tensor, dict], torch.Tensor]

#: Test frames saved for the qualitative figure (evenly spaced over the first test sequence).
SAMPLES_PER_RUN = 4
#: Consecutive-ish test frames whose predictions are kept to fuse the metric point cloud.
CLOUD_FRAMES = 24


@torch.inference_mode()
def predict_sequence(predict: Predictor, path: Path, *, size: tuple[int, int] | None, frames: np.ndarray,
                     sparse_source: str | None = None, batch: int = 8,
                     device: torch.device | str = "cpu") -> np.ndarray:
    """(n, h, w) float32 predicted depth (metres) of ``frames`` of one sequence.

    The images, K and extras are given to ``predict`` on ``device`` (where its networks are),
    under ``torch.inference_mode`` with one torch thread per available core: the depth networks
    take their inference path (batch norm folded, channels_last;
    :mod:`~depthbench.methods.networks.inference`).
    """
    from depthbench.methods.networks.inference import set_inference_threads

    set_inference_threads()
    ds = SnippetDataset([path], offsets=(0,), sparse_source=sparse_source, size=size, candidates=[frames])
    out = []
    for start in range(0, len(ds), batch):
        items = [ds[k] for k in range(start, min(len(ds), start + batch))]
        images = torch.stack([it["images"][0] for it in items]).to(device)
        K = torch.stack([it["K"] for it in items]).to(device)
        extras = {k: torch.stack([it[k] for it in items]).to(device) for k in ("sparse_depth_m",) if k in items[0]}
        out.append(predict(images, K, extras).float().cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, 1, 1), np.float32)


def evaluate_and_record(predict: Predictor, test_paths: list[Path], *, dataset: str, writer,
                        size: tuple[int, int] | None, scalings: tuple[str, ...] = ("none", "median"),
                        primary: str = "none", eval_stride: int = 1, sparse_source: str | None = None,
                        pose_source_for_cloud: str = "gt", device: torch.device | str = "cpu") -> dict:
    """Predict every test frame that has GT (on ``device``), score it under each scaling, write the results.

    Test sequences without GT depth (users' own recordings) are not scored; when none has GT the
    result is empty (the run is trained but not scored).

    Returns:
        ``{scaling: EvalResult}``; the results are also given to ``writer`` (a RunWriter), with
        samples and point-cloud material under the ``primary`` scaling.
    """
    per_scaling: dict[str, list] = {s: [] for s in scalings}
    cloud_written = False
    scored = [p for p in test_paths if Sequence(p).has_depth]
    if not scored:
        return {}
    for k, path in enumerate(scored):
        seq = Sequence(path)
        frames = np.arange(0, seq.num_frames, eval_stride)
        pred = predict_sequence(predict, path, size=size, frames=frames, sparse_source=sparse_source, device=device)
        gt = seq.read_depth(frames)
        keep = set(frames[np.linspace(0, len(frames) - 1, min(SAMPLES_PER_RUN, len(frames))).astype(int)].tolist()) \
            if k == 0 else set()

        def batches(pred=pred, gt=gt, frames=frames):
            for s in range(0, len(frames), 16):
                yield frames[s:s + 16], torch.from_numpy(pred[s:s + 16]), torch.from_numpy(gt[s:s + 16])

        for scaling in scalings:
            result = evaluate(batches, protocol_for(dataset, scaling=scaling), sequence=seq.sequence,
                              keep_frames=keep if scaling == primary else ())
            per_scaling[scaling].append(result)
            if scaling == primary:
                images = seq.read_images(sorted(keep)) if keep else None
                for j, f in enumerate(sorted(keep)):
                    img = images[j][..., 0] if images.shape[-1] == 1 else images[j]
                    writer.write_samples(int(f), image=img, gt_m=gt[list(frames).index(f)],
                                         pred_m=result.samples[(seq.sequence, int(f))], sequence=seq.sequence,
                                         scaling=scaling)
                if not cloud_written and pose_source_for_cloud in seq.pose_sources:
                    _write_cloud(writer, seq, pred, frames, result, size, pose_source_for_cloud)
                    cloud_written = True
    results = {s: combine_results(r) for s, r in per_scaling.items()}
    for r in results.values():
        writer.write_evaluation(r)
    return results


def _write_cloud(writer, seq: Sequence, pred: np.ndarray, frames: np.ndarray, result, size, pose_source: str):
    """Predicted depth (aligned as scored) of up to CLOUD_FRAMES test frames, with poses and K."""
    from depthbench.geometry.cameras import resize_intrinsics

    pick = np.linspace(0, len(frames) - 1, min(CLOUD_FRAMES, len(frames))).astype(int)
    scale = result.frames["scale"][pick] if result.scaling in ("median", "median-seq") else np.ones(len(pick))
    scale = np.where(np.isfinite(scale), scale, 1.0)
    depth = pred[pick] * scale[:, None, None].astype(np.float32)
    h, w = depth.shape[1:]
    K = resize_intrinsics(seq.K, (seq.height, seq.width), (h, w))
    import cv2

    imgs = seq.read_images(frames[pick])
    imgs = np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA).reshape(h, w, -1) for im in imgs])
    if imgs.shape[-1] == 1:
        imgs = np.repeat(imgs, 3, axis=-1)
    writer.write_point_cloud_source(depth, seq.poses(pose_source)[frames[pick]], K, image=imgs,
                                    frames=frames[pick], sequence=seq.sequence)
