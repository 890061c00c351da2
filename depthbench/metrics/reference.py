"""References for the metrics engine: a plain per-frame numpy form of the metrics (monodepth2's
way, in float64), and the earlier forms of the depth-bin sums (whole batch at once) and of the
inverse-depth least-squares fit (a fresh temporary per step).

They exist to check the torch engine (:func:`depthbench.metrics.depth.depth_metrics`,
:func:`depthbench.metrics.depth.depth_bin_sums`, :func:`depthbench.metrics.depth.lsq_inverse_fit`),
which must give the same numbers (the last two the same bits), and as the baselines of
``benchmarks/bench_metrics.py``. Nothing else should call them: evaluation goes through the
engine. The numpy form takes predictions already at the GT size.
"""

from __future__ import annotations

import math

import numpy as np

from depthbench.metrics.protocol import EvalProtocol

__all__ = ["compute_errors", "reference_frame_metrics", "reference_depth_bin_sums", "reference_lsq_inverse_fit"]


def compute_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """The metrics of one frame from its valid pixels.

    Args:
        gt: (n,) GT depth in metres, valid pixels only.
        pred: (n,) aligned, clipped prediction in metres at the same pixels.
    Returns:
        A dict with every metric of :data:`depthbench.metrics.depth.METRIC_NAMES`.
    """
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    thresh = np.maximum(gt / pred, pred / gt)
    out = {
        "abs_rel": float(np.mean(np.abs(gt - pred) / gt)),
        "sq_rel": float(np.mean((gt - pred) ** 2 / gt)),
        "rmse": float(np.sqrt(np.mean((gt - pred) ** 2))),
        "rmse_log": float(np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2))),
        "a1": float(np.mean(thresh < 1.25)),
        "a2": float(np.mean(thresh < 1.25**2)),
        "a3": float(np.mean(thresh < 1.25**3)),
        "log10": float(np.mean(np.abs(np.log10(gt) - np.log10(pred)))),
    }
    e = np.log(pred) - np.log(gt)
    out["silog"] = float(100.0 * np.sqrt(max(np.mean(e**2) - np.mean(e) ** 2, 0.0)))
    out["mae_mm"] = float(np.mean(np.abs(1000.0 * gt - 1000.0 * pred)))
    out["rmse_mm"] = float(np.sqrt(np.mean((1000.0 * gt - 1000.0 * pred) ** 2)))
    out["imae_per_km"] = float(np.mean(np.abs(1.0 / (0.001 * gt) - 1.0 / (0.001 * pred))))
    out["irmse_per_km"] = float(np.sqrt(np.mean((1.0 / (0.001 * gt) - 1.0 / (0.001 * pred)) ** 2)))
    return out


def reference_frame_metrics(pred: np.ndarray, gt: np.ndarray, protocol: EvalProtocol,
                            scale: float | None = None) -> dict[str, float]:
    """One frame the plain way: crop, mask, align, clip, :func:`compute_errors`.

    Args:
        pred: (H, W) predicted depth in metres at the GT size.
        gt: (H, W) GT depth in metres, 0 = invalid.
        protocol: the protocol (``median``, ``none`` and ``lsq-inv``; ``median-seq`` needs ``scale``).
        scale: a fixed ratio replacing the protocol's own alignment.
    Returns:
        The metrics plus ``n_valid``, ``scale`` and ``shift``; NaN metrics without valid GT.
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    r0, r1, c0, c1 = protocol.crop_box(*gt.shape)
    gt = gt[r0:r1, c0:c1]
    pred = pred[r0:r1, c0:c1]
    mask = (gt > protocol.min_depth_m) & (gt < protocol.max_depth_m)
    g = gt[mask]
    p = pred[mask]
    lo, hi = protocol.pred_range_m
    shift = 0.0
    if g.size == 0:
        out = {k: math.nan for k in compute_errors(np.ones(1), np.ones(1))}
        out.update(n_valid=0, scale=math.nan if protocol.scaling != "none" else 1.0, shift=0.0)
        return out
    if scale is not None:
        ratio = float(scale)
        p = p * ratio
    elif protocol.scaling == "median":
        ratio = float(np.median(g) / np.median(p))
        p = p * ratio
    elif protocol.scaling == "lsq-inv":
        x = 1.0 / p
        y = 1.0 / g
        dx = x - x.mean()
        sxx = float(np.sum(dx * dx))
        ratio = float(np.sum(dx * (y - y.mean())) / sxx) if sxx > 0 else 0.0
        shift = float(y.mean() - ratio * x.mean())
        z = ratio * x + shift
        if protocol.clip_pred:
            z = np.clip(z, 1.0 / hi, 1.0 / lo)
        p = np.where(z > 0, 1.0 / np.where(z > 0, z, 1.0), np.inf)
    elif protocol.scaling == "none":
        ratio = 1.0
    else:
        raise ValueError(f"reference: scaling {protocol.scaling!r} needs an explicit scale")
    if protocol.clip_pred:
        p = np.clip(p, lo, hi)
    out = compute_errors(g, p)
    out.update(n_valid=int(g.size), scale=ratio, shift=shift)
    return out


def reference_depth_bin_sums(pred, gt, protocol: EvalProtocol, edges_m, *, scale=None, pred_inverse: bool = False):
    """The depth-bin sums of the whole batch at once, as :func:`depthbench.metrics.depth.depth_bin_sums`
    computed them before it worked chunk by chunk: every pixel's bin (valid pixels outside every
    bin and invalid ones into a dropped extra bin) and one ``bincount`` per sum over the flattened
    batch. Arguments and result as that function's; it must return the same bits."""
    import torch

    from depthbench.metrics.depth import DELTA_THRESHOLDS, aligned_batch

    p, g, frame_scale, _, _ = aligned_batch(pred, gt, protocol, scale=scale, pred_inverse=pred_inverse)
    edges = torch.as_tensor(edges_m, dtype=torch.float64, device=g.device)
    dtype = torch.promote_types(p.dtype, g.dtype)
    g = g.to(dtype)
    p = p.to(dtype)
    if frame_scale is not None:
        p = p * frame_scale.to(dtype)[:, None, None]
    if protocol.clip_pred:
        lo, hi = protocol.pred_range_m
        p = p.clamp(lo, hi)
    v = (g > protocol.min_depth_m) & (g < protocol.max_depth_m)
    k = edges.numel() - 1
    gv = g.double()
    pv = p.double()
    b = torch.bucketize(gv, edges, right=True) - 1
    b = torch.where(v & (b >= 0) & (b < k), b, k)
    d = gv - pv
    th = torch.maximum(gv / pv, pv / gv)

    def total(w):
        return torch.bincount(b.flatten(), weights=w.flatten(), minlength=k + 1)[:k].double()

    return {
        "n": torch.bincount(b.flatten(), minlength=k + 1)[:k].double(),
        "abs_rel": total(d.abs() / gv),
        "sq_rel": total(d * d / gv),
        "sq": total(d * d),
        "c1": total((th < DELTA_THRESHOLDS[0]).double()),
    }


def reference_lsq_inverse_fit(pred_inv, gt, valid):
    """:func:`depthbench.metrics.depth.lsq_inverse_fit` written out as a formula, one fresh
    float64 temporary per step (how it was computed before it worked in place); it must return
    the same bits."""
    import torch

    B = gt.shape[0]
    m = valid.reshape(B, -1)
    w = m.double()
    n = w.sum(1)
    zero = torch.zeros((), dtype=torch.float64, device=gt.device)
    x = torch.where(m, pred_inv.reshape(B, -1).double(), zero)
    y = torch.where(m, gt.reshape(B, -1).double(), torch.ones((), dtype=torch.float64, device=gt.device))
    y = torch.where(m, y.reciprocal(), zero)
    mx = x.sum(1) / n
    my = y.sum(1) / n
    dx = (x - mx[:, None]) * w
    dy = (y - my[:, None]) * w
    sxx = (dx * dx).sum(1)
    sxy = (dx * dy).sum(1)
    scale = torch.where(sxx > 0, sxy / torch.where(sxx > 0, sxx, torch.ones_like(sxx)), zero)
    shift = my - scale * mx
    return scale, shift
