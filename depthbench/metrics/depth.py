"""The depth metrics engine: one implementation, vectorised in torch over batches of frames.

Evaluation, ``depthbench eval``, the benchmark and training monitors all call
:func:`depth_metrics`. Its numbers equal the plain per-frame numpy loop of
:mod:`depthbench.metrics.reference` (monodepth2's ``compute_errors``), tested to 1e-6.

Order of operations for each frame (monodepth2's, written out in ``docs/evaluation.md``):

1. resize the prediction to the GT size (``protocol.resize``);
2. cut both to the crop window (``protocol.crop``);
3. valid pixels: ``min_depth_m < gt < max_depth_m`` (GT 0 / NaN / inf never count);
4. align the prediction over the valid pixels (``protocol.scaling``);
5. clip the prediction to ``protocol.pred_range_m`` (``protocol.clip_pred``);
6. compute each metric over the valid pixels of the frame; frame means are averaged later over frames.

The per-pixel work runs over row chunks of the batch so that its temporaries stay in cache, and
per-frame sums are accumulated in float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from depthbench.core.errors import ShapeError, check_shape
from depthbench.metrics.protocol import EvalProtocol

__all__ = [
    "MetricInfo",
    "METRICS",
    "METRIC_NAMES",
    "EIGEN_METRICS",
    "VOID_METRICS",
    "DELTA_THRESHOLDS",
    "metric_info",
    "depth_metrics",
    "aligned_batch",
    "align_prediction",
    "masked_median",
    "masked_median_batched",
    "median_ratios",
    "lsq_inverse_fit",
    "resize_prediction",
    "depth_bin_sums",
]

#: The inlier thresholds of a1, a2, a3: delta < 1.25, 1.25^2, 1.25^3 (all exact in binary).
DELTA_THRESHOLDS = (1.25, 1.25**2, 1.25**3)

_LN10 = math.log(10.0)


@dataclass(frozen=True)
class MetricInfo:
    """How one metric is named, read and ranked."""

    name: str
    lower_is_better: bool
    label_tex: str
    label_md: str
    unit: str
    description: str


#: Every metric :func:`depth_metrics` returns, in table order.
METRICS: tuple[MetricInfo, ...] = (
    MetricInfo("abs_rel", True, "Abs Rel", "Abs Rel", "", "mean |gt - pred| / gt"),
    MetricInfo("sq_rel", True, "Sq Rel", "Sq Rel", "m", "mean (gt - pred)^2 / gt (divides by gt, not gt^2)"),
    MetricInfo("rmse", True, "RMSE", "RMSE", "m", "sqrt(mean (gt - pred)^2)"),
    MetricInfo("rmse_log", True, "RMSE log", "RMSE log", "", "sqrt(mean (ln gt - ln pred)^2)"),
    MetricInfo("a1", False, r"$\delta_{1.25}$", "δ<1.25", "", "fraction with max(gt/pred, pred/gt) < 1.25"),
    MetricInfo("a2", False, r"$\delta_{1.25^2}$", "δ<1.25²", "", "same with 1.25^2"),
    MetricInfo("a3", False, r"$\delta_{1.25^3}$", "δ<1.25³", "", "same with 1.25^3"),
    MetricInfo("log10", True, r"log$_{10}$", "log10", "", "mean |log10 gt - log10 pred|"),
    MetricInfo("silog", True, "SILog", "SILog", "", "100 sqrt(mean e^2 - (mean e)^2), e = ln pred - ln gt"),
    MetricInfo("mae_mm", True, "MAE", "MAE [mm]", "mm", "1000 mean |gt - pred| (VOID)"),
    MetricInfo("rmse_mm", True, "RMSE", "RMSE [mm]", "mm", "1000 sqrt(mean (gt - pred)^2) (VOID)"),
    MetricInfo("imae_per_km", True, "iMAE", "iMAE [1/km]", "1/km", "mean |1/gt - 1/pred| in 1/km (VOID)"),
    MetricInfo("irmse_per_km", True, "iRMSE", "iRMSE [1/km]", "1/km",
               "sqrt(mean (1/gt - 1/pred)^2) in 1/km (VOID)"),
)
METRIC_NAMES: tuple[str, ...] = tuple(m.name for m in METRICS)
EIGEN_METRICS: tuple[str, ...] = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
VOID_METRICS: tuple[str, ...] = ("mae_mm", "rmse_mm", "imae_per_km", "irmse_per_km")
_BY_NAME = {m.name: m for m in METRICS}

#: Pixels per chunk of the per-pixel pass (summed over the batch): 2^17 float32 values are 512 KiB,
#: so the dozen temporaries of a chunk stay in a core's L2 cache. Measured in benchmarks/bench_metrics.py.
CHUNK_PIXELS = 1 << 17


def metric_info(name: str) -> MetricInfo:
    """The :class:`MetricInfo` of a metric name."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ShapeError(f"unknown metric {name!r}; known: {', '.join(METRIC_NAMES)}") from None


# --------------------------------------------------------------------------------------------
# input checks and alignment
# --------------------------------------------------------------------------------------------
def _check_inputs(pred: torch.Tensor, gt: torch.Tensor) -> None:
    if not isinstance(pred, torch.Tensor) or not isinstance(gt, torch.Tensor):
        raise ShapeError("pred and gt must be torch tensors")
    sizes = check_shape("gt", gt, ["B", "H", "W"])
    psizes = check_shape("pred", pred, ["B", "h", "w"])
    if psizes["B"] != sizes["B"]:
        raise ShapeError(f"pred has {psizes['B']} frames and gt {sizes['B']}")
    for name, t in (("pred", pred), ("gt", gt)):
        if not t.is_floating_point():
            raise ShapeError(f"{name}: expected a floating-point tensor, got {t.dtype}")
    if pred.device != gt.device:
        raise ShapeError(f"pred is on {pred.device} and gt on {gt.device}")


def resize_prediction(pred: torch.Tensor, size: tuple[int, int], mode: str = "bilinear") -> torch.Tensor:
    """Resize predictions to ``size`` = (H, W).

    Args:
        pred: (B, h, w) float, any unit (depth or inverse depth).
        size: target (H, W).
        mode: ``"bilinear"`` (``align_corners=False``, OpenCV's INTER_LINEAR sampling) or ``"nearest"``.
    Returns:
        (B, H, W) of pred's dtype; ``pred`` itself when it already has that size.
    """
    if tuple(pred.shape[-2:]) == tuple(size):
        return pred
    x = pred.unsqueeze(1)
    if mode == "bilinear":
        x = F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False)
    elif mode == "nearest":
        x = F.interpolate(x, size=tuple(size), mode="nearest")
    else:
        raise ShapeError(f"resize mode {mode!r} is not 'bilinear' or 'nearest'")
    return x.squeeze(1)


def _to_depth(pred_inv: torch.Tensor) -> torch.Tensor:
    """Inverse depth to depth; a non-positive inverse depth is infinitely far (clipped later)."""
    inf = torch.tensor(math.inf, dtype=pred_inv.dtype, device=pred_inv.device)
    return torch.where(pred_inv > 0, pred_inv.reciprocal(), inf)


def _valid(gt: torch.Tensor, protocol: EvalProtocol) -> torch.Tensor:
    return (gt > protocol.min_depth_m) & (gt < protocol.max_depth_m)


def _window(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol):
    """Resize pred to gt's size and cut both to the crop window: two (B, h, w) views."""
    H, W = gt.shape[-2:]
    pred = resize_prediction(pred, (H, W), protocol.resize)
    r0, r1, c0, c1 = protocol.crop_box(H, W)
    if (r0, r1, c0, c1) != (0, H, 0, W):
        return pred[:, r0:r1, c0:c1], gt[:, r0:r1, c0:c1]
    return pred, gt


def masked_median(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-frame median of the masked values, numpy's definition (mean of the two middle values).

    NaN values are not counted (as a masked-out value). On a CPU each frame's two middle values
    are selected with ``np.partition`` from its counted values alone; elsewhere the batch goes
    through one ``nanmedian`` (:func:`masked_median_batched`). Both select the same two order
    statistics, so they return the same bits.

    Args:
        x: (B, ...) float.
        mask: (B, ...) bool, True = counted.
    Returns:
        (B,) float64 on x's device; NaN for a frame with no counted value.
    """
    if x.device.type != "cpu" or x.dtype not in (torch.float32, torch.float64):
        return masked_median_batched(x, mask)
    B = x.shape[0]
    values = x.detach().reshape(B, -1).numpy()
    keep = mask.reshape(B, -1).to(torch.bool).numpy()
    out = np.full(B, math.nan)
    for b in range(B):
        v = values[b][keep[b]]
        if v.dtype.kind == "f":
            v = v[~np.isnan(v)]
        n = v.size
        if n == 0:
            continue
        lo, hi = (n - 1) // 2, n // 2
        part = np.partition(v, [lo, hi] if hi != lo else lo)
        out[b] = (float(part[lo]) + float(part[hi])) / 2
    return torch.from_numpy(out)


def masked_median_batched(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """:func:`masked_median` of the whole batch at once (one ``nanmedian`` per middle value):
    the form for GPUs, where one batched kernel beats a loop over frames. Arguments and result
    as :func:`masked_median`'s."""
    B = x.shape[0]
    nan = torch.tensor(math.nan, dtype=x.dtype, device=x.device)
    v = torch.where(mask, x, nan).reshape(B, -1)
    lower = v.nanmedian(dim=1).values.double()  # the ((n-1)//2)-th smallest
    upper = -((-v).nanmedian(dim=1).values.double())  # the (n//2)-th smallest
    return (lower + upper) / 2


def median_ratios(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, *,
                  pred_inverse: bool = False) -> torch.Tensor:
    """Per-frame median-scaling ratios ``median(gt) / median(pred)`` over the valid window.

    Args:
        pred: (B, h, w) float predicted depth in metres (or inverse depth if ``pred_inverse``).
        gt: (B, H, W) float GT depth in metres; 0 = invalid.
        protocol: supplies the depth range, crop and resize mode (its ``scaling`` is ignored).
    Returns:
        (B,) float64; NaN for a frame without valid GT.
    """
    _check_inputs(pred, gt)
    p, g = _window(pred, gt, protocol)
    if pred_inverse:
        p = _to_depth(p)
    valid = _valid(g, protocol)
    return masked_median(g, valid) / masked_median(p, valid)


def lsq_inverse_fit(pred_inv: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor):
    """Least-squares scale and shift in inverse depth: min_{s,t} sum_valid (s*x + t - 1/gt)^2.

    Args:
        pred_inv: (B, H, W) float predicted inverse depth (any affine-invariant unit).
        gt: (B, H, W) float GT depth in metres.
        valid: (B, H, W) bool, the pixels fitted.
    Returns:
        (scale, shift): two (B,) float64 tensors. Where the prediction is constant over the valid
        pixels (zero variance) the fit is the constant ``s = 0, t = mean(1/gt)``; with no valid
        pixel the shift is NaN and the scale 0 (such a frame has no metric: all are NaN).
    """
    # The values and every row sum are those of the formula written out
    # (:func:`depthbench.metrics.reference.reference_lsq_inverse_fit`, tested bit for bit); the
    # float64 rows are worked in place, since a fresh (B, N) float64 temporary per step costs more
    # than its arithmetic.
    B = gt.shape[0]
    m = valid.reshape(B, -1)
    w = m.double()
    n = w.sum(1)
    zero = torch.zeros((), dtype=pred_inv.dtype, device=gt.device)
    x = torch.where(m, pred_inv.reshape(B, -1), zero).double()  # converting after the where: same values
    y = gt.reshape(B, -1).to(torch.float64, copy=True).reciprocal_()  # 1/0 = inf where invalid, zeroed next
    y.masked_fill_(~m, 0.0)
    mx = x.sum(1) / n
    my = y.sum(1) / n
    dx = x.sub_(mx[:, None]).mul_(w)
    dy = y.sub_(my[:, None]).mul_(w)
    sxx = torch.mul(dx, dx, out=w).sum(1)
    sxy = dx.mul_(dy).sum(1)
    zero = torch.zeros((), dtype=torch.float64, device=gt.device)
    scale = torch.where(sxx > 0, sxy / torch.where(sxx > 0, sxx, torch.ones_like(sxx)), zero)
    shift = my - scale * mx
    return scale, shift


def _inverse_fit_depth(x: torch.Tensor, s: torch.Tensor, t: torch.Tensor, protocol: EvalProtocol) -> torch.Tensor:
    """Depth of the fitted inverse depth ``s * x + t`` (clipped to the protocol's range): (B, H, W)
    float64 from x (B, H, W) float and s, t (B,) float64. Worked in place on one float64 copy;
    the same values as ``_to_depth((x.double() * s + t).clamp(...))``."""
    z = x.to(torch.float64, copy=True).mul_(s[:, None, None]).add_(t[:, None, None])
    if protocol.clip_pred:
        lo, hi = protocol.pred_range_m
        z.clamp_(1.0 / hi, 1.0 / lo)
    far = ~(z > 0)  # a non-positive (or NaN) inverse depth is infinitely far, as in _to_depth
    return z.reciprocal_().masked_fill_(far, math.inf)


def _align(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, scale, pred_inverse: bool):
    """Windowed views and the alignment: (p, g, frame_scale or None, scale (B,), shift (B,))."""
    p, g = _window(pred, gt, protocol)
    B = g.shape[0]
    one = torch.ones(B, dtype=torch.float64, device=g.device)
    zero = torch.zeros(B, dtype=torch.float64, device=g.device)
    mode = protocol.scaling
    if mode == "lsq-inv":
        if scale is not None:
            raise ShapeError("an external scale cannot be combined with scaling 'lsq-inv'")
        x = p if pred_inverse else p.reciprocal()
        s, t = lsq_inverse_fit(x, g, _valid(g, protocol))
        return _inverse_fit_depth(x, s, t, protocol).to(p.dtype), g, None, s, t
    if pred_inverse:
        p = _to_depth(p)
    if scale is not None:
        s = torch.as_tensor(scale, dtype=torch.float64, device=g.device).reshape(-1)
        if s.numel() == 1:
            s = s.expand(B)
        if s.numel() != B:
            raise ShapeError(f"scale: expected 1 or {B} values, got {s.numel()}")
        return p, g, s, s, zero
    if mode in ("median", "median-seq"):
        if mode == "median-seq":
            raise ShapeError("scaling 'median-seq' needs the sequence ratio: pass scale= (see "
                             "depthbench.metrics.evaluate, which computes it in a first pass)")
        s = masked_median(g, _valid(g, protocol)) / masked_median(p, _valid(g, protocol))
        return p, g, s, s, zero
    return p, g, None, one, zero


def align_prediction(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, *, scale=None,
                     pred_inverse: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The prediction as it is scored: resized to the GT size, aligned and clipped (whole frame).

    The alignment is fitted in the crop window, then applied to the whole frame (for figures,
    samples and point clouds).

    Args:
        pred: (B, h, w) float predicted depth in metres (inverse depth if ``pred_inverse``).
        gt: (B, H, W) float GT depth in metres; 0 = invalid.
        protocol: the evaluation protocol.
        scale: optional fixed ratio, a float or (B,), replacing the protocol's median ratio.
    Returns:
        (pred_m (B, H, W) of pred's dtype, scale (B,) float64, shift (B,) float64).
    """
    _check_inputs(pred, gt)
    H, W = gt.shape[-2:]
    full = resize_prediction(pred, (H, W), protocol.resize)
    _, _, frame_scale, s, t = _align(full, gt, protocol, scale, pred_inverse)
    lo, hi = protocol.pred_range_m
    if protocol.scaling == "lsq-inv":
        x = full if pred_inverse else full.reciprocal()
        out = _inverse_fit_depth(x, s, t, protocol).to(full.dtype)
    else:
        out = _to_depth(full) if pred_inverse else full
        if frame_scale is not None:
            out = out * frame_scale.to(out.dtype)[:, None, None]
        if protocol.clip_pred:
            out = out.clamp(lo, hi)
    return out, s, t


# --------------------------------------------------------------------------------------------
# the metrics
# --------------------------------------------------------------------------------------------
#: The per-chunk sums of :func:`depth_metrics`, in the order of its sum table (counts last).
_SUMS = ("abs_rel", "sq_rel", "sq", "ad", "l", "l2", "labs", "iad", "isq", "c1", "c2", "c3", "valid", "clipped")
_SUM_INDEX = {k: i for i, k in enumerate(_SUMS)}


@torch.no_grad()
def aligned_batch(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, *, scale=None,
                  pred_inverse: bool = False) -> tuple:
    """The checked, resized, cropped and aligned batch that :func:`depth_metrics` and
    :func:`depth_bin_sums` score (arguments as theirs): computed once, passed to both as
    ``aligned=``, it saves the second resize and the per-frame medians (same numbers)."""
    _check_inputs(pred, gt)
    return _align(pred, gt, protocol, scale, pred_inverse)


@torch.no_grad()
def depth_metrics(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, *, scale=None,
                  pred_inverse: bool = False, aligned: tuple | None = None) -> dict[str, torch.Tensor]:
    """Per-frame depth metrics of a batch.

    Args:
        pred: (B, h, w) float32 or float64 predicted depth in metres, any resolution (resized to
            the GT size by ``protocol.resize``); with ``pred_inverse`` it is inverse depth (1/m, or
            any affine-invariant unit under ``lsq-inv``), where a value <= 0 means infinitely far.
        gt: (B, H, W) float32 or float64 GT depth in metres; 0 (and NaN, inf, anything outside
            the protocol's range) = invalid, never counted.
        protocol: the :class:`EvalProtocol`.
        scale: optional fixed ratio (float or (B,)) multiplying the prediction instead of the
            protocol's own alignment; this is how ``median-seq`` applies its sequence ratio.
        pred_inverse: the prediction is inverse depth.
        aligned: :func:`aligned_batch` of the same arguments, if already computed.
    Returns:
        A dict of (B,) tensors on gt's device: every name in :data:`METRIC_NAMES` (float64, NaN
        for a frame without valid GT), ``n_valid`` (int64 pixels counted), ``n_clipped`` (int64:
        valid pixels whose aligned prediction was outside the clip range, or NaN), ``scale`` and ``shift``
        (float64; the applied median ratio, or the lsq-inv fit in inverse depth; 1 and 0 for none).
    """
    if aligned is None:
        aligned = aligned_batch(pred, gt, protocol, scale=scale, pred_inverse=pred_inverse)
    p, g, frame_scale, scale_out, shift_out = aligned
    B, rows, width = g.shape
    dtype = torch.promote_types(p.dtype, g.dtype)
    lo, hi = protocol.pred_range_m
    gmin, gmax = protocol.min_depth_m, protocol.max_depth_m
    s_col = None if frame_scale is None else frame_scale.to(dtype)[:, None, None]
    t1, t2, t3 = DELTA_THRESHOLDS
    # On a GPU one chunk is the whole batch (fewer kernel launches); on a CPU, chunks fit in cache.
    step = max(1, rows if g.device.type != "cpu" else CHUNK_PIXELS // max(1, B * width))
    dims = (1, 2)
    # Six chunk-sized work buffers, allocated once and reused by every chunk through out= and
    # in-place ops: a fresh allocation per temporary costs more than the arithmetic (page faults).
    cap = B * min(step, rows) * width
    bufs = [torch.empty(cap, dtype=dtype, device=g.device) for _ in range(6)]
    # Each chunk's per-frame sums are written into one table (no small tensor per sum) and folded
    # into float64 chunk by chunk afterwards, in the same order as a running sum would be.
    starts = range(0, rows, step)
    one = torch.ones((), dtype=dtype, device=g.device)
    table = torch.zeros((len(starts), len(_SUMS), B), dtype=dtype, device=g.device)
    for ci, r in enumerate(starts):
        row = table[ci]

        def put(key: str, x: torch.Tensor, row=row) -> None:
            torch.sum(x, dims, out=row[_SUM_INDEX[key]])

        n_rows = min(step, rows - r)
        shape = (B, n_rows, width)
        bp, bg, bm, bo, ba, bb = (b[: B * n_rows * width].view(shape) for b in bufs)
        gsrc = g[:, r : r + n_rows].to(dtype)
        psrc = p[:, r : r + n_rows].to(dtype)
        raw = psrc if s_col is None else torch.mul(psrc, s_col, out=ba)
        if protocol.clip_pred:
            # a degenerate prediction (NaN, e.g. 0 x inf from a zero median ratio) counts as the
            # farthest allowed depth: scored as badly wrong, never as missing
            torch.clamp(raw, lo, hi, out=bp).nan_to_num_(nan=hi)
        else:
            bp.copy_(raw)
        # Masks as 0/1 floats (comparisons written into float tensors are several times faster
        # than bool tensors on CPU); NaN/inf GT compare False.
        torch.gt(gsrc, gmin, out=bm).mul_(torch.lt(gsrc, gmax, out=bo))
        put("valid", bm)
        if protocol.clip_pred:  # clamped values differ from the raw ones (NaN != NaN counts too)
            put("clipped", torch.ne(bp, raw, out=bo).mul_(bm))
        # Invalid pixels become gt = pred = 1 (x*1 + 0 and x*0 + 1 are exact): every error term
        # is exactly 0 there, and the one count each adds below (ratio 1 < threshold) is subtracted.
        om = torch.sub(one, bm, out=bo)
        # GT NaN/inf are zeroed first so that x*0 stays 0 in invalid pixels; addcmul's om + x*m
        # is exact in both cases (x*1 + 0, x*0 + 1), so it equals a multiply and then an add
        torch.addcmul(om, torch.nan_to_num(gsrc, nan=0.0, posinf=0.0, neginf=0.0, out=bg), bm, out=bg)
        if protocol.clip_pred:  # the clipped prediction is finite: x*0 + 1 is exact
            torch.addcmul(om, bp, bm, out=bp)
        else:  # NaN x 0 would leak NaN into invalid pixels
            torch.where(bm > 0, bp, om, out=bp)
        d = torch.sub(bg, bp, out=ba)
        ad = torch.abs(d, out=bb)
        rg = torch.reciprocal(bg, out=bm)
        put("ad", ad)
        put("abs_rel", ad.mul_(rg))
        dd = d.mul_(d)
        put("sq", dd)
        put("sq_rel", torch.mul(dd, rg, out=bb))
        r1 = torch.div(bg, bp, out=ba)
        th = torch.maximum(r1, torch.div(bp, bg, out=bb), out=bb)
        for key, t in (("c1", t1), ("c2", t2), ("c3", t3)):
            put(key, torch.lt(th, t, out=bo))
        lr = r1.log_()
        put("l", lr)
        put("l2", torch.mul(lr, lr, out=bo))
        put("labs", lr.abs_())
        di = rg.sub_(bp.reciprocal_())
        put("isq", torch.mul(di, di, out=bo))
        put("iad", di.abs_())
    total = torch.zeros((len(_SUMS), B), dtype=torch.float64, device=g.device)
    for row in table:
        total += row.double()
    acc = dict(zip(_SUMS, total, strict=True))
    n_valid = acc["valid"].to(torch.int64)
    n_clipped = acc["clipped"].to(torch.int64)
    # every invalid pixel (gt = pred = 1) added one count below each threshold
    n_invalid = (rows * width - n_valid).double()
    for key in ("c1", "c2", "c3"):
        acc[key] = acc[key] - n_invalid
    n = n_valid.double()
    out: dict[str, torch.Tensor] = {}
    out["abs_rel"] = acc["abs_rel"] / n
    out["sq_rel"] = acc["sq_rel"] / n
    out["rmse"] = (acc["sq"] / n).sqrt()
    out["rmse_log"] = (acc["l2"] / n).sqrt()
    out["a1"] = acc["c1"] / n
    out["a2"] = acc["c2"] / n
    out["a3"] = acc["c3"] / n
    out["log10"] = acc["labs"] / n / _LN10
    mean_l = acc["l"] / n
    out["silog"] = 100.0 * (acc["l2"] / n - mean_l * mean_l).clamp_min(0.0).sqrt()
    out["mae_mm"] = 1000.0 * acc["ad"] / n
    out["rmse_mm"] = 1000.0 * out["rmse"]
    out["imae_per_km"] = 1000.0 * acc["iad"] / n
    out["irmse_per_km"] = 1000.0 * (acc["isq"] / n).sqrt()
    out["n_valid"] = n_valid
    out["n_clipped"] = n_clipped
    out["scale"] = scale_out
    out["shift"] = shift_out
    return out


#: Pixels per chunk of :func:`depth_bin_sums` (within one frame): its float64 temporaries of 2^16
#: values (512 KiB each) stay in a core's L2 cache. Measured in benchmarks/bench_metrics.py.
BIN_CHUNK_PIXELS = 1 << 16


@torch.no_grad()
def depth_bin_sums(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, edges_m, *, scale=None,
                   pred_inverse: bool = False, aligned: tuple | None = None) -> dict[str, torch.Tensor]:
    """Error sums per GT-depth bin over all valid pixels of a batch (pooled over pixels).

    On a CPU the pixels are visited frame by frame in row-major order, in chunks of rows, and each
    bin's sums are accumulated in float64 in that order (``index_add_`` onto running sums, one
    value after another). That is the order of one ``bincount`` over the whole flattened batch, so
    the sums are bit for bit those of the whole-batch form
    (:func:`depthbench.metrics.reference.reference_depth_bin_sums`, tested), with the temporaries
    of one chunk instead of the batch's. On a GPU the batch is one piece (fewer kernel launches;
    its atomic adds have no fixed order anyway).

    Args:
        pred, gt, protocol, scale, pred_inverse, aligned: as :func:`depth_metrics`.
        edges_m: increasing bin edges in metres, K+1 values; a pixel with ``edges[k] <= gt <
            edges[k+1]`` falls in bin k, pixels outside every bin are dropped.
    Returns:
        A dict of (K,) float64 tensors: ``n`` (pixels), ``abs_rel``, ``sq_rel``, ``sq`` (sums of
        |d|/gt, d^2/gt, d^2) and ``c1`` (count with delta < 1.25). Divide by ``n`` for means.
    """
    if aligned is None:
        aligned = aligned_batch(pred, gt, protocol, scale=scale, pred_inverse=pred_inverse)
    p, g, frame_scale, _, _ = aligned
    edges = _check_edges(edges_m, g.device)
    dtype = torch.promote_types(p.dtype, g.dtype)
    k = edges.numel() - 1
    edge_list = edges.tolist()
    # A pixel's slot is the number of edges at or below its GT: 0 below the first edge, k + 1 at
    # or above the last, 1..k the bins. Invalid pixels go to slot 0. Comparing in float32 is the
    # float64 comparison when every edge is a float32 value (the default 1 m edges are).
    exact32 = g.dtype == torch.float32 and all(float(np.float32(e)) == e for e in edge_list)
    first = edge_list[0]
    unit_edges = (g.dtype in (torch.float32, torch.float64) and (exact32 or g.dtype == torch.float64)
                  and first == math.floor(first) and abs(first) + k < 2**24
                  and all(e == first + i for i, e in enumerate(edge_list)))
    scale_col = None if frame_scale is None else frame_scale.to(dtype)[:, None, None]
    lo, hi = protocol.pred_range_m
    B, rows, width = g.shape
    sums = torch.zeros((3, k + 2), dtype=torch.float64, device=g.device)  # abs_rel, sq_rel, sq
    counts = torch.zeros((k + 2, 2), dtype=torch.int64, device=g.device)  # per slot: outliers, inliers
    # pieces in the batch's row-major order: rows of one frame on a CPU, the whole batch elsewhere
    if _bins_in_chunks(g.device):
        step = max(1, BIN_CHUNK_PIXELS // max(1, width))
        pieces = [(slice(b, b + 1), slice(r, r + step)) for b in range(B) for r in range(0, rows, step)]
    else:
        pieces = [(slice(None), slice(None))]
    for frames, band in pieces:
        gc = g[frames, band].to(dtype)
        pc = p[frames, band].to(dtype)
        if scale_col is not None:
            pc = pc * scale_col[frames]
        if protocol.clip_pred:
            pc = pc.clamp(lo, hi)
        cmp = gc if exact32 or gc.dtype == torch.float64 else gc.double()
        valid = _valid(gc, protocol)
        if unit_edges:  # edges e0, e0 + 1, ..., e0 + k: the slot is floor(gt) - e0 + 1, clamped (exact)
            slot = cmp.floor().clamp_(first - 1, first + k).sub_(first - 1).nan_to_num_(0.0).mul_(valid)
        elif k < 255:  # counted edge by edge: faster than a binary search
            slot = torch.zeros(gc.shape, dtype=torch.uint8, device=g.device)
            for edge in edge_list:
                slot.add_(cmp >= edge)
            slot.mul_(valid)
        else:
            slot = torch.bucketize(cmp.double(), edges, right=True).mul_(valid)
        idx = slot.flatten().long()
        gv = gc.double().flatten()
        pv = pc.double().flatten()
        d = gv - pv
        inlier = torch.maximum(gv / pv, pv / gv) < DELTA_THRESHOLDS[0]
        # the two counts, exact in any order: one bincount of 2 * slot + inlier
        counts += torch.bincount(idx * 2 + inlier, minlength=2 * (k + 2)).view(k + 2, 2)
        sums[0].index_add_(0, idx, d.abs_().div_(gv))
        d = torch.sub(gv, pv, out=d).mul_(d)
        sums[2].index_add_(0, idx, d)
        sums[1].index_add_(0, idx, d.div_(gv))
    bins = slice(1, k + 1)
    return {"n": counts[bins].sum(1).double(), "abs_rel": sums[0, bins].clone(), "sq_rel": sums[1, bins].clone(),
            "sq": sums[2, bins].clone(), "c1": counts[bins, 1].double()}


def _bins_in_chunks(device: torch.device) -> bool:
    """Whether :func:`depth_bin_sums` works chunk by chunk on ``device`` (a CPU) or in one piece."""
    return device.type == "cpu"


def _check_edges(edges_m, device) -> torch.Tensor:
    edges = torch.as_tensor(edges_m, dtype=torch.float64, device=device)
    if edges.ndim != 1 or edges.numel() < 2 or not bool((edges[1:] > edges[:-1]).all()):
        raise ShapeError(f"edges_m: expected at least 2 increasing values, got {edges.tolist()}")
    return edges
