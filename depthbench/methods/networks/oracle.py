"""The oracle relative-depth network: the true inverse depth, degraded on purpose (diagnostics only).

An oracle is not a method: it reads the target frame's ground-truth depth, so it exists only on
synthetic or GT-bearing data, to measure what the rest of a pipeline (metric head, poses,
photometric loss) recovers when the relative structure is perfect or degraded by a known amount.
Every run that uses one is an oracle run (``needs_gt_depth``; reports mark it, it never takes
the bold).

The degradation, applied to ``x = 1 / depth_m`` (invalid GT pixels are filled from their valid
neighbourhood by normalised convolution), in this order:

1. blur: a Gaussian of standard deviation ``blur`` pixels (at the input's size; 0 = none);
2. noise: multiplicative log-normal ``x · exp(σ · n)``, ``n`` a zero-mean unit-variance Gaussian
   field correlated over ``corr`` pixels (a real network's errors are smooth, not per pixel),
   seeded per frame from ``seed`` and the frame's GT bytes, so the same frame always gets the
   same noise;
3. an unknown affine: ``out = scale · x + shift``, with ``scale`` log-uniform in [0.5, 2] and
   ``shift`` uniform in [0, 0.3] 1/m, drawn once from ``seed`` (like a relative network's
   arbitrary output units). ``out`` is non-negative, larger = nearer.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from depthbench.core.errors import ShapeError, check_shape
from depthbench.methods.networks.base import IMAGENET_MEAN, IMAGENET_STD, DepthNetwork, check_image

__all__ = ["OracleDepth", "gaussian_blur", "fill_invalid"]


def _kernel(sigma_px: float) -> Tensor:
    radius = max(1, int(math.ceil(3.0 * sigma_px)))
    x = torch.arange(-radius, radius + 1, dtype=torch.float64)
    k = torch.exp(-0.5 * (x / sigma_px) ** 2)
    return k / k.sum()


def gaussian_blur(x: Tensor, sigma_px: float, weight: Tensor | None = None) -> Tensor:
    """Separable Gaussian blur of (B, 1, H, W), normalised by the blurred ``weight`` (same shape,
    1 = valid, 0 = ignore) so that invalid pixels do not leak in; reflect padding."""
    if sigma_px <= 0:
        return x
    k = _kernel(sigma_px).to(x.dtype)
    r = (k.numel() - 1) // 2
    w = torch.ones_like(x) if weight is None else weight.to(x.dtype)

    def conv(t):
        pad_w = min(r, t.shape[-1] - 1)
        pad_h = min(r, t.shape[-2] - 1)
        kw = k[r - pad_w:r + pad_w + 1] if pad_w < r else k
        kh = k[r - pad_h:r + pad_h + 1] if pad_h < r else k
        t = F.conv2d(F.pad(t, (pad_w, pad_w, 0, 0), mode="reflect"), kw.view(1, 1, 1, -1))
        return F.conv2d(F.pad(t, (0, 0, pad_h, pad_h), mode="reflect"), kh.view(1, 1, -1, 1))

    num, den = conv(x * w), conv(w)
    return torch.where(den > 1e-12, num / den.clamp_min(1e-12), x)


def fill_invalid(x: Tensor, valid: Tensor) -> Tensor:
    """(B, 1, H, W) values with (B, 1, H, W) bool ``valid``: invalid pixels take the normalised
    Gaussian average of the valid ones around them (widening until every pixel is covered; a
    frame without any valid pixel becomes 1)."""
    out = torch.where(valid, x, torch.zeros_like(x))
    missing = ~valid
    sigma = 2.0
    while bool(missing.any()) and sigma < 4 * max(x.shape[-2:]):
        filled = gaussian_blur(torch.where(valid, x, torch.zeros_like(x)), sigma, valid)
        den = gaussian_blur(valid.to(x.dtype), sigma)
        ok = missing & (den > 1e-6)
        out = torch.where(ok, filled, out)
        missing = missing & ~ok
        sigma *= 2.0
    return torch.where(missing, torch.ones_like(out), out)


def _resize_depth(depth_m: Tensor, size: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """GT depth (B, 1, H, W), 0 = invalid -> (inverse depth, valid) at ``size``, averaging the
    valid pixels' inverse depth over each output pixel's footprint."""
    valid = depth_m > 0
    inv = torch.where(valid, 1.0 / torch.where(valid, depth_m, torch.ones_like(depth_m)), torch.zeros_like(depth_m))
    if tuple(inv.shape[-2:]) == tuple(size):
        return inv, valid
    num = F.interpolate(inv, size=size, mode="area")
    den = F.interpolate(valid.to(inv.dtype), size=size, mode="area")
    ok = den > 0
    return torch.where(ok, num / torch.where(ok, den, torch.ones_like(den)), torch.zeros_like(num)), ok


class OracleDepth(DepthNetwork):
    """Ground-truth inverse depth through a seeded degradation (module docstring).

    Args:
        sigma: standard deviation of the log-normal noise (0 = none).
        blur: Gaussian blur, pixels at the input size (0 = none).
        corr: correlation length of the noise field, pixels.
        seed: seeds the unknown affine and (with each frame's GT) the noise.

    ``forward(image, gt_depth_m=...)``: ``image`` (B, 3, H, W) as every network (only its size
    is used), ``gt_depth_m`` (B, 1, H', W') float32 metres, 0 = invalid (any size; resized to
    H x W). Output (B, 1, H, W) relative inverse depth. It has no trainable weights.
    """

    network_name = "oracle"
    output_space = "inverse"
    multiple_of = 1  # it has no strides: any size
    min_size = 1
    #: reads ground truth: the runs and pipelines that use it give it ``gt_depth_m``
    needs_gt_depth = True

    def __init__(self, sigma: float = 0.0, blur: float = 0.0, corr: float = 8.0, seed: int = 0):
        super().__init__(IMAGENET_MEAN, IMAGENET_STD)
        for name, value in (("sigma", sigma), ("blur", blur), ("corr", corr)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"oracle {name} must be a finite number >= 0, got {value!r}")
        self.sigma, self.blur, self.corr, self.seed = float(sigma), float(blur), float(corr), int(seed)
        self.config = {"sigma": self.sigma, "blur": self.blur, "corr": self.corr, "seed": self.seed}
        rng = np.random.default_rng(self.seed)
        self.out_scale = float(math.exp(rng.uniform(math.log(0.5), math.log(2.0))))
        self.out_shift = float(rng.uniform(0.0, 0.3))

    def describe(self) -> str:
        return f"oracle:sigma={self.sigma:g},blur={self.blur:g}"

    def _noise(self, gt: Tensor, shape: tuple[int, int]) -> Tensor:
        """A (1, 1, H, W) unit-variance correlated Gaussian field seeded by the frame's GT."""
        key = zlib.crc32(np.ascontiguousarray(gt.detach().cpu().float().numpy()).tobytes())
        g = torch.Generator().manual_seed((self.seed * 1_000_003 + key) % (2**63))
        n = torch.randn((1, 1, *shape), generator=g, dtype=torch.float64)
        if self.corr > 0:
            n = gaussian_blur(n, self.corr)
        std = n.std()
        return (n - n.mean()) / std if std > 0 else n

    def forward(self, image: Tensor, *, multiscale: bool = False, gt_depth_m: Tensor | None = None):
        h, w = check_image(image, self.multiple_of, min_size=self.min_size)
        if gt_depth_m is None:
            raise ShapeError("the oracle network reads the frame's ground-truth depth: pass gt_depth_m "
                             "(oracles run only on data with GT depth)")
        check_shape("gt_depth_m", gt_depth_m, [image.shape[0], 1, "H", "W"])
        inv, valid = _resize_depth(gt_depth_m.double(), (h, w))
        x = fill_invalid(inv, valid)
        x = gaussian_blur(x, self.blur)
        if self.sigma > 0:
            noise = torch.cat([self._noise(gt_depth_m[b], (h, w)) for b in range(x.shape[0])])
            x = x * torch.exp(self.sigma * noise)
        out = (self.out_scale * x + self.out_shift).clamp_min(0.0).to(image.dtype)
        return [out] if multiscale else out

    def forward_multiscale(self, image: Tensor, gt_depth_m: Tensor | None = None) -> list[Tensor]:
        return [self.forward(image, gt_depth_m=gt_depth_m)]


def parse_oracle_spec(spec: str) -> dict:
    """``oracle:sigma=0.1,blur=4`` -> ``{"sigma": 0.1, "blur": 4.0}`` (``oracle`` alone: {})."""
    from depthbench.core.errors import ConfigError

    _, _, rest = spec.partition(":")
    args: dict = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        key, sep, value = part.partition("=")
        if not sep or key not in ("sigma", "blur", "corr", "seed"):
            raise ConfigError(f"network {spec!r}: expected oracle:sigma=S,blur=B[,corr=C][,seed=N], got {part!r}")
        try:
            args[key] = int(value) if key == "seed" else float(value)
        except ValueError:
            raise ConfigError(f"network {spec!r}: {key} must be a number, got {value!r}") from None
    return args
