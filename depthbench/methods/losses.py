"""The losses every method composes, each a function documented with shapes and tested alone.

- :func:`photometric_error`: SSIM + L1 per pixel (monodepth2's, alpha = 0.85).
- :func:`min_reprojection_loss`: per-pixel minimum over source frames, with auto-masking.
- :func:`ssi_trimmed_loss` + :func:`gradient_matching_loss`: MiDaS's scale-and-shift-invariant
  loss with the largest 20 % of residuals trimmed, and its multi-scale gradient matching term.
- :func:`scale_consistency_loss`: SelfTune's L_c (L1 in metres) or SC-SfMLearner's normalised
  form.
- :func:`edge_aware_smoothness`: on mean-normalised disparity.
- :func:`disp_to_depth`: monodepth2's mapping of a sigmoid output to a depth range.

Invalid pixels are always excluded by masks, never by adding an epsilon.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from depthbench.core.errors import ShapeError, check_shape

__all__ = [
    "disp_to_depth",
    "ssim_loss_map",
    "ssim_target_stats",
    "identity_error",
    "photometric_error",
    "min_reprojection_loss",
    "ReprojectionResult",
    "ssi_normalise",
    "ssi_trimmed_loss",
    "gradient_matching_loss",
    "ssi_distillation_loss",
    "scale_consistency_loss",
    "edge_aware_smoothness",
    "masked_mean",
    "AUTOMASK_TIE_BREAK",
]

#: Added to the identity (un-warped) error in auto-masking so that a pixel is masked only when
#: the static source is strictly better; monodepth2 adds N(0, 1e-5) noise instead, which makes
#: CPU runs irreproducible.
AUTOMASK_TIE_BREAK = 1e-5


def masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``x`` over ``mask`` (same shape, bool); 0 (with gradient) when the mask is empty."""
    m = mask.to(x.dtype)
    return (x * m).sum() / m.sum().clamp(min=1.0)


def disp_to_depth(sigma: Tensor, min_depth_m: float, max_depth_m: float) -> tuple[Tensor, Tensor]:
    """Map a [0, 1] output to inverse depth and depth in a range (monodepth2's ``disp_to_depth``).

    Args:
        sigma: (B, 1, H, W) float in [0, 1].
        min_depth_m, max_depth_m: the depth range, metres (0 < min < max).
    Returns:
        ``(disp, depth_m)``: disp = 1/max + (1/min - 1/max) sigma in 1/m, depth_m = 1 / disp.
    """
    if not 0 < min_depth_m < max_depth_m:
        raise ShapeError(f"disp_to_depth: need 0 < min_depth_m < max_depth_m, got {min_depth_m}, {max_depth_m}")
    min_disp, max_disp = 1.0 / max_depth_m, 1.0 / min_depth_m
    disp = min_disp + (max_disp - min_disp) * sigma
    return disp, 1.0 / disp


def _box3(x: Tensor) -> Tensor:
    """3 x 3 mean of every interior pixel of (B, C, H + 2, W + 2) -> (B, C, H, W): the same numbers
    as ``avg_pool2d(x, 3, 1)``, as separable sums of shifted views (several times faster on CPU)."""
    rows = x[..., :-2, :] + x[..., 1:-1, :] + x[..., 2:, :]
    return (rows[..., :-2] + rows[..., 1:-1] + rows[..., 2:]) / 9.0


def ssim_target_stats(y: Tensor) -> tuple[Tensor, Tensor]:
    """The target's share of :func:`ssim_loss_map`: its 3 x 3 local means of ``y`` and ``y²``
    (after reflection padding), computed once when one target is compared with several images.

    Args:
        y: (B, C, H, W) float image in [0, 1].
    Returns:
        ``(mu_y, mean_yy)``, each (B, C, H, W).
    """
    C = y.shape[1]
    stack = F.pad(torch.cat([y, y * y], dim=1), (1, 1, 1, 1), mode="reflect")
    mu_y, yy = _box3(stack).split(C, dim=1)
    return mu_y, yy


def ssim_loss_map(x: Tensor, y: Tensor, y_stats: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """(1 - SSIM) / 2 per pixel and channel, clamped to [0, 1].

    3 x 3 average pooling after reflection padding, C1 = 0.01², C2 = 0.03² (images in [0, 1]).

    Args:
        x, y: (B, C, H, W) float images in [0, 1].
        y_stats: :func:`ssim_target_stats` of ``y`` if already computed (the same numbers).
    Returns:
        (B, C, H, W).
    """
    c1, c2 = 0.01**2, 0.03**2
    C = x.shape[1]
    mu_y, yy = ssim_target_stats(y) if y_stats is None else y_stats
    # the local means of x in one pooling call (the pooling dominates the cost of the loss); every
    # output pixel is the same sum of the same nine values whichever channels are stacked
    stack = F.pad(torch.cat([x, x * x, x * y], dim=1), (1, 1, 1, 1), mode="reflect")
    mu_x, xx, xy = _box3(stack).split(C, dim=1)
    sigma_x = xx - mu_x * mu_x
    sigma_y = yy - mu_y * mu_y
    sigma_xy = xy - mu_x * mu_y
    num = (2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2)
    den = (mu_x * mu_x + mu_y * mu_y + c1) * (sigma_x + sigma_y + c2)
    return torch.clamp((1 - num / den) / 2, 0, 1)


def photometric_error(pred: Tensor, target: Tensor, alpha: float = 0.85,
                      target_stats: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """alpha · SSIM loss + (1 - alpha) · L1, averaged over channels.

    Args:
        pred, target: (B, C, H, W) float images in [0, 1].
        target_stats: :func:`ssim_target_stats` of ``target`` if already computed.
    Returns:
        (B, 1, H, W) per-pixel error.
    """
    s = check_shape("target", target, ["B", "C", "H", "W"])
    check_shape("pred", pred, [s["B"], s["C"], s["H"], s["W"]])
    l1 = (pred - target).abs().mean(1, keepdim=True)
    ssim = ssim_loss_map(pred, target, target_stats).mean(1, keepdim=True)
    return alpha * ssim + (1 - alpha) * l1


def identity_error(target: Tensor, sources: list[Tensor], alpha: float = 0.85,
                   target_stats: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """monodepth2's identity reprojection error: the least :func:`photometric_error` of the
    un-warped sources (it does not depend on depth: one computation serves every depth tried).

    Args:
        target: (B, C, H, W) target image in [0, 1].
        sources: S tensors (B, C, H, W), the source images.
        target_stats: :func:`ssim_target_stats` of ``target`` if already computed.
    Returns:
        (B, 1, H, W).
    """
    if target_stats is None:
        target_stats = ssim_target_stats(target)
    errors = torch.cat([photometric_error(s, target, alpha, target_stats) for s in sources], dim=1)
    return errors.min(dim=1, keepdim=True).values


class ReprojectionResult:
    """What :func:`min_reprojection_loss` computed.

    Attributes:
        loss: scalar, mean of the per-pixel minimum over used pixels.
        error: (B, 1, H, W) the per-pixel minimum reprojection error (inf where no source valid).
        used: (B, 1, H, W) bool, pixels that count (some warp valid, not auto-masked).
        automask: (B, 1, H, W) bool, True where a warp beats the identity (monodepth2's mask).
        best: (B, 1, H, W) int64, index of the winning source frame.
    """

    def __init__(self, loss, error, used, automask, best):
        self.loss, self.error, self.used, self.automask, self.best = loss, error, used, automask, best


def min_reprojection_loss(
    target: Tensor,
    warped: list[Tensor],
    valid: list[Tensor],
    sources: list[Tensor] | None = None,
    *,
    alpha: float = 0.85,
    every_pixel: bool = False,
    target_stats: tuple[Tensor, Tensor] | None = None,
    identity: Tensor | None = None,
) -> ReprojectionResult:
    """monodepth2's per-pixel minimum reprojection with auto-masking.

    With ``every_pixel`` (and auto-masking), the loss is monodepth2's own form: the mean over
    *every* pixel of min(reprojection errors, identity errors), so a pixel that no warp explains
    (out of bounds in every source, or auto-masked) costs its identity error. Without it, such
    pixels leave the mean, and a depth that pushes hard pixels out of view or into the auto-mask
    lowers the loss: a pull on the scale that the photometric signal does not justify.

    Args:
        target: (B, C, H, W) target image in [0, 1].
        warped: S tensors (B, C, H, W): each source image warped into the target view.
        valid: S tensors (B, 1, H, W) bool: where each warp is geometrically valid (in bounds,
            in front); invalid warps never win the minimum.
        sources: S tensors (B, C, H, W) un-warped source images for auto-masking, or None to
            disable it.
        every_pixel: average over every pixel, unexplained ones at their identity error (above).
        target_stats: :func:`ssim_target_stats` of ``target`` if already computed.
        identity: (B, 1, H, W) :func:`identity_error` of ``sources`` if already computed (used
            only with ``sources``).
    Returns:
        :class:`ReprojectionResult`.
    """
    if len(warped) == 0 or len(warped) != len(valid):
        raise ShapeError(f"min_reprojection_loss: {len(warped)} warped images and {len(valid)} masks")
    if target_stats is None:
        target_stats = ssim_target_stats(target)
    inf = torch.tensor(float("inf"), dtype=target.dtype, device=target.device)
    errors = [torch.where(v, photometric_error(w, target, alpha, target_stats), inf) for w, v in zip(warped, valid)]
    stacked = torch.cat(errors, dim=1)
    error, best = stacked.min(dim=1, keepdim=True)
    used = torch.isfinite(error)
    automask = torch.ones_like(used)
    if sources is not None:
        if identity is None:
            identity = identity_error(target, sources, alpha, target_stats)
        identity = identity + AUTOMASK_TIE_BREAK
        automask = error < identity
        used = used & automask
    safe = torch.where(used, error, torch.zeros_like(error))
    if sources is not None and every_pixel:
        per_pixel = torch.where(used, error, identity - AUTOMASK_TIE_BREAK)
        return ReprojectionResult(per_pixel.mean(), error, used, automask, best)
    return ReprojectionResult(masked_mean(safe, used), error, used, automask, best)


def _check_maps(pred: Tensor, target: Tensor, mask: Tensor | None) -> Tensor:
    s = check_shape("pred", pred, ["B", 1, "H", "W"])
    check_shape("target", target, [s["B"], 1, s["H"], s["W"]])
    if mask is None:
        return torch.ones_like(pred, dtype=torch.bool)
    check_shape("mask", mask, [s["B"], 1, s["H"], s["W"]])
    return mask.bool()


def _masked_values(x: Tensor, mask: Tensor) -> Tensor:
    """``x[mask]``: the values of ``x`` where ``mask`` is True, in row-major order.

    Where every pixel is valid it is ``x.reshape(-1)``, a view: the same values in the same order
    (so the same medians, means and top-k, and the same gradients), without the boolean gather and
    its scatter in the backward pass.
    """
    return x.reshape(-1) if bool(mask.all()) else x[mask]


def ssi_normalise(d: Tensor, mask: Tensor) -> Tensor:
    """MiDaS's per-image alignment η(d) = (d - median d) / mean |d - median d| over ``mask``.

    Args:
        d: (B, 1, H, W) float (inverse depth or depth, any scale and shift).
        mask: (B, 1, H, W) bool valid pixels (at least one per image).
    Returns:
        (B, 1, H, W); values outside the mask are meaningless (left as computed).
    """
    out = []
    for b in range(d.shape[0]):
        v = _masked_values(d[b], mask[b])
        if v.numel() == 0:
            out.append(torch.zeros_like(d[b]))
            continue
        t = v.median()
        s = (v - t).abs().mean()
        out.append((d[b] - t) / s if s > 0 else d[b] - t)
    return torch.stack(out)


def ssi_trimmed_loss(pred: Tensor, target: Tensor, mask: Tensor | None = None, *, trim: float = 0.2,
                     normalised: bool = False) -> Tensor:
    """Trimmed scale-and-shift-invariant loss (MiDaS): (1 / 2M) Σ of the smallest (1 - trim) M
    absolute residuals of η(pred) - η(target), averaged over the batch.

    Args:
        pred, target: (B, 1, H, W) float; any scale and shift (both are normalised by
            :func:`ssi_normalise` unless ``normalised``).
        mask: (B, 1, H, W) bool valid pixels; None = all.
        trim: fraction of the largest residuals ignored (0.2 as MiDaS).
    Returns:
        scalar.
    """
    mask = _check_maps(pred, target, mask)
    if not normalised:
        pred, target = ssi_normalise(pred, mask), ssi_normalise(target, mask)
    losses = []
    for b in range(pred.shape[0]):
        r = _masked_values(pred[b] - target[b], mask[b]).abs()
        m = r.numel()
        if m == 0:
            losses.append(pred.sum() * 0)
            continue
        keep = max(1, int(round((1 - trim) * m)))
        kept = torch.topk(r, keep, largest=False, sorted=False).values
        losses.append(kept.sum() / (2 * m))
    return torch.stack(losses).mean()


def gradient_matching_loss(pred: Tensor, target: Tensor, mask: Tensor | None = None, *, scales: int = 4,
                           normalised: bool = False) -> Tensor:
    """Multi-scale gradient matching of the residual R = η(pred) - η(target) (MiDaS's L_reg).

    L = (1 / M) Σ_k Σ_i (|∇x R^k_i| + |∇y R^k_i|), R^k subsampled by 2^k, k = 0 .. scales-1;
    a gradient counts only where both pixels are valid. Averaged over the batch.

    Args:
        pred, target, mask: as :func:`ssi_trimmed_loss`.
    Returns:
        scalar.
    """
    mask = _check_maps(pred, target, mask)
    if not normalised:
        pred, target = ssi_normalise(pred, mask), ssi_normalise(target, mask)
    residual = pred - target
    m = mask.flatten(1).sum(1).clamp(min=1).to(pred.dtype)
    total = torch.zeros(pred.shape[0], dtype=pred.dtype, device=pred.device)
    for k in range(scales):
        step = 2**k
        r = residual[:, :, ::step, ::step]
        v = mask[:, :, ::step, ::step]
        if r.shape[-1] > 1:
            gx = (r[..., 1:] - r[..., :-1]).abs() * (v[..., 1:] & v[..., :-1])
            total = total + gx.flatten(1).sum(1)
        if r.shape[-2] > 1:
            gy = (r[..., 1:, :] - r[..., :-1, :]).abs() * (v[..., 1:, :] & v[..., :-1, :])
            total = total + gy.flatten(1).sum(1)
    return (total / m).mean()


def ssi_distillation_loss(student: Tensor, teacher: Tensor, mask: Tensor | None = None, *,
                          trim: float = 0.2, w_reg: float = 0.5) -> Tensor:
    """SelfTune's L_d = L_ssi(trimmed) + w_reg · L_reg between η(student) and η(teacher)."""
    mask = _check_maps(student, teacher, mask)
    s, t = ssi_normalise(student, mask), ssi_normalise(teacher, mask)
    return ssi_trimmed_loss(s, t, mask, trim=trim, normalised=True) + w_reg * gradient_matching_loss(
        s, t, mask, normalised=True)


def scale_consistency_loss(z_src_m: Tensor, depth_src_sampled_m: Tensor, valid: Tensor, *,
                           mode: str = "l1") -> Tensor:
    """Depth consistency between a frame's points seen from a source frame and that frame's depth.

    Args:
        z_src_m: (B, 1, H, W) metres, depth of the target pixels' points in the source frame
            (d_{t→t'}).
        depth_src_sampled_m: (B, 1, H, W) metres, the source frame's predicted depth sampled
            where those points land (d̂_{t'}).
        valid: (B, 1, H, W) bool, matched in-bounds, not auto-masked pixels (Ω).
        mode: "l1" — SelfTune's mean |d_{t→t'} − d̂_{t'}| in metres; "sc" — SC-SfMLearner's
            bounded, scale-invariant |a − b| / (a + b).
    Returns:
        scalar (mean over Ω).
    """
    s = check_shape("z_src_m", z_src_m, ["B", 1, "H", "W"])
    check_shape("depth_src_sampled_m", depth_src_sampled_m, [s["B"], 1, s["H"], s["W"]])
    diff = (z_src_m - depth_src_sampled_m).abs()
    if mode == "sc":
        total = (z_src_m + depth_src_sampled_m)
        diff = torch.where(valid, diff / torch.where(valid, total, torch.ones_like(total)), torch.zeros_like(diff))
        diff = diff.clamp(0, 1)
    elif mode != "l1":
        raise ShapeError(f"scale_consistency_loss: mode must be 'l1' or 'sc', got {mode!r}")
    return masked_mean(torch.where(valid, diff, torch.zeros_like(diff)), valid)


def edge_aware_smoothness(disp: Tensor, image: Tensor) -> Tensor:
    """Edge-aware smoothness of mean-normalised disparity (monodepth2).

    Args:
        disp: (B, 1, H, W) positive disparity.
        image: (B, C, H, W) image in [0, 1].
    Returns:
        scalar: mean of |∂x d*| e^{-mean_c |∂x I|} + mean of |∂y d*| e^{-mean_c |∂y I|}, d* = d / mean(d).
    """
    s = check_shape("disp", disp, ["B", 1, "H", "W"])
    check_shape("image", image, [s["B"], "C", s["H"], s["W"]])
    d = disp / disp.mean(dim=(2, 3), keepdim=True)
    dx = (d[..., :, 1:] - d[..., :, :-1]).abs()
    dy = (d[..., 1:, :] - d[..., :-1, :]).abs()
    ix = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True)
    iy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-ix)).mean() + (dy * torch.exp(-iy)).mean()
