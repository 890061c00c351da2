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

    Args:
        x: (B, ...) float.
        mask: (B, ...) bool, True = counted.
    Returns:
        (B,) float64; NaN for a frame with no counted value.
    """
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
        pixel both are NaN.
    """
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
        lo, hi = protocol.pred_range_m
        z = x.double() * s[:, None, None] + t[:, None, None]
        z = z.clamp(1.0 / hi, 1.0 / lo) if protocol.clip_pred else z
        return _to_depth(z).to(p.dtype), g, None, s, t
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
        z = x.double() * s[:, None, None] + t[:, None, None]
        z = z.clamp(1.0 / hi, 1.0 / lo) if protocol.clip_pred else z
        out = _to_depth(z).to(full.dtype)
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
        om = torch.mul(bm, -1.0, out=bo).add_(1.0)
        # GT NaN/inf are zeroed first so that x*0 stays 0 in invalid pixels
        torch.nan_to_num(gsrc, nan=0.0, posinf=0.0, neginf=0.0, out=bg).mul_(bm).add_(om)
        if protocol.clip_pred:  # the clipped prediction is finite: x*0 + 1 is exact
            bp.mul_(bm).add_(om)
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


@torch.no_grad()
def depth_bin_sums(pred: torch.Tensor, gt: torch.Tensor, protocol: EvalProtocol, edges_m, *, scale=None,
                   pred_inverse: bool = False, aligned: tuple | None = None) -> dict[str, torch.Tensor]:
    """Error sums per GT-depth bin over all valid pixels of a batch (pooled over pixels).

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
    edges = torch.as_tensor(edges_m, dtype=torch.float64, device=g.device)
    if edges.ndim != 1 or edges.numel() < 2 or not bool((edges[1:] > edges[:-1]).all()):
        raise ShapeError(f"edges_m: expected at least 2 increasing values, got {edges.tolist()}")
    dtype = torch.promote_types(p.dtype, g.dtype)
    g = g.to(dtype)
    p = p.to(dtype)
    if frame_scale is not None:
        p = p * frame_scale.to(dtype)[:, None, None]
    if protocol.clip_pred:
        lo, hi = protocol.pred_range_m
        p = p.clamp(lo, hi)
    v = _valid(g, protocol)
    k = edges.numel() - 1
    gv = g.double()
    pv = p.double()
    # every pixel that counts nowhere (invalid, or outside every bin) goes to an extra last bin
    # that is dropped: the other bins add the same values in the same order as over the valid
    # pixels alone, without gathering them first
    if k < 255:  # bin = (edges at or below gt) - 1, counted edge by edge: faster than a binary search
        count = torch.zeros(gv.shape, dtype=torch.uint8, device=g.device)
        for edge in edges.tolist():
            count.add_(gv >= edge)
        b = count.long() - 1
    else:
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
