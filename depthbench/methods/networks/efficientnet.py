"""EfficientNet-Lite in plain torch, with the module names of the TF-ported weights.

The layout follows the ``tf_efficientnet_lite*`` models of gen-efficientnet, whose ImageNet
weights are ports of the TensorFlow EfficientNet-Lite checkpoints:

* stem: 3x3 stride-2 convolution with 32 channels (not scaled in the Lite variants), batch
  norm, ReLU6 — modules ``conv_stem``, ``bn1``, ``act1``;
* seven stages (``blocks[0]`` … ``blocks[6]``), each an ``nn.Sequential`` of blocks;
  stage 0 is a depthwise-separable block, the others are inverted residuals;
* every convolution is bias-free, every batch norm has eps 1e-3 (the TensorFlow default),
  activations are ReLU6 and there is no squeeze-and-excitation (removed in Lite);
* 'SAME' padding: symmetric ``k // 2`` for stride 1, :class:`Conv2dSame` for stride 2.

Channel counts are the base widths times ``channel_multiplier`` rounded to a multiple of 8
(never more than 10 % down); repeats are ``ceil(repeats * depth_multiplier)``, except for the
first and the last stage, which Lite keeps at one block. The classifier head (``conv_head``,
``bn2``, pooling, fc) is not built: depth networks use the stages only.

For EfficientNet-Lite3 (``channel_multiplier=1.2, depth_multiplier=1.4``) the stages have
1, 3, 3, 5, 5, 6, 1 blocks, output widths 24, 32, 48, 96, 136, 232, 384 and strides
(relative to the input) 2, 4, 8, 16, 16, 32, 32.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from depthbench.methods.networks.layers import Conv2dSame

__all__ = ["make_divisible", "DepthwiseSeparable", "InvertedResidual", "efficientnet_lite", "LITE_STAGES"]

#: (block kind, repeats, depthwise kernel, stride of the first block, expansion, base channels)
LITE_STAGES: tuple[tuple[str, int, int, int, int, int], ...] = (
    ("ds", 1, 3, 1, 1, 16),
    ("ir", 2, 3, 2, 6, 24),
    ("ir", 2, 5, 2, 6, 40),
    ("ir", 3, 3, 2, 6, 80),
    ("ir", 3, 5, 1, 6, 112),
    ("ir", 4, 5, 2, 6, 192),
    ("ir", 1, 3, 1, 6, 320),
)

#: batch-norm epsilon of the TensorFlow ports (PyTorch's default is 1e-5)
TF_BN_EPS = 1e-3


def make_divisible(value: float, divisor: int = 8) -> int:
    """Round ``value`` to the nearest multiple of ``divisor``, never more than 10 % down.

    >>> make_divisible(16 * 1.2), make_divisible(112 * 1.2), make_divisible(192 * 1.2)
    (24, 136, 232)
    """
    rounded = max(divisor, int(value + divisor / 2) // divisor * divisor)
    if rounded < 0.9 * value:
        rounded += divisor
    return rounded


def _tf_conv(in_ch: int, out_ch: int, kernel: int, stride: int = 1, groups: int = 1) -> nn.Conv2d:
    """Bias-free convolution with TF 'SAME' padding (static when stride is 1)."""
    if stride == 1:
        return nn.Conv2d(in_ch, out_ch, kernel, stride=1, padding=kernel // 2, groups=groups, bias=False)
    return Conv2dSame(in_ch, out_ch, kernel, stride=stride, groups=groups, bias=False)


class DepthwiseSeparable(nn.Module):
    """Depthwise kxk conv → BN → ReLU6 → pointwise 1x1 conv → BN (no activation after it).

    A residual connection is added when the stride is 1 and the width is unchanged.
    Modules: ``conv_dw``, ``bn1``, ``act1``, ``conv_pw``, ``bn2``.
    """

    def __init__(self, in_ch: int, out_ch: int, kernel: int, stride: int, bn_eps: float = TF_BN_EPS):
        super().__init__()
        self.has_residual = stride == 1 and in_ch == out_ch
        self.conv_dw = _tf_conv(in_ch, in_ch, kernel, stride, groups=in_ch)
        self.bn1 = nn.BatchNorm2d(in_ch, eps=bn_eps)
        self.act1 = nn.ReLU6(inplace=True)
        self.conv_pw = _tf_conv(in_ch, out_ch, 1)
        self.bn2 = nn.BatchNorm2d(out_ch, eps=bn_eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, H, W) → (B, out_ch, ceil(H/stride), ceil(W/stride))."""
        y = self.bn2(self.conv_pw(self.act1(self.bn1(self.conv_dw(x)))))
        return y + x if self.has_residual else y


class InvertedResidual(nn.Module):
    """1x1 expansion → BN → ReLU6 → depthwise kxk → BN → ReLU6 → 1x1 projection → BN.

    The expanded width is ``make_divisible(in_ch * expansion)``. A residual connection is added
    when the stride is 1 and the width is unchanged. Modules: ``conv_pw``, ``bn1``, ``act1``,
    ``conv_dw``, ``bn2``, ``act2``, ``conv_pwl``, ``bn3``.
    """

    def __init__(self, in_ch: int, out_ch: int, kernel: int, stride: int, expansion: float,
                 bn_eps: float = TF_BN_EPS):
        super().__init__()
        mid = make_divisible(in_ch * expansion)
        self.has_residual = stride == 1 and in_ch == out_ch
        self.conv_pw = _tf_conv(in_ch, mid, 1)
        self.bn1 = nn.BatchNorm2d(mid, eps=bn_eps)
        self.act1 = nn.ReLU6(inplace=True)
        self.conv_dw = _tf_conv(mid, mid, kernel, stride, groups=mid)
        self.bn2 = nn.BatchNorm2d(mid, eps=bn_eps)
        self.act2 = nn.ReLU6(inplace=True)
        self.conv_pwl = _tf_conv(mid, out_ch, 1)
        self.bn3 = nn.BatchNorm2d(out_ch, eps=bn_eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, H, W) → (B, out_ch, ceil(H/stride), ceil(W/stride))."""
        y = self.act1(self.bn1(self.conv_pw(x)))
        y = self.act2(self.bn2(self.conv_dw(y)))
        y = self.bn3(self.conv_pwl(y))
        return y + x if self.has_residual else y


def efficientnet_lite(
    channel_multiplier: float = 1.2, depth_multiplier: float = 1.4, stem_width: int = 32,
    bn_eps: float = TF_BN_EPS,
) -> tuple[nn.Module, nn.Module, nn.Module, list[nn.Sequential], list[int]]:
    """Build the stem and stages of an EfficientNet-Lite (defaults: Lite3).

    Returns:
        ``(conv_stem, bn1, act1, stages, widths)``: the stem modules, the seven stages (each an
        ``nn.Sequential`` of blocks) and the output width of each stage.
    """
    conv_stem = _tf_conv(3, stem_width, 3, stride=2)
    bn1 = nn.BatchNorm2d(stem_width, eps=bn_eps)
    act1 = nn.ReLU6(inplace=True)
    stages: list[nn.Sequential] = []
    widths: list[int] = []
    in_ch = stem_width
    last = len(LITE_STAGES) - 1
    for index, (kind, repeats, kernel, stride, expansion, base) in enumerate(LITE_STAGES):
        if 0 < index < last:
            repeats = int(math.ceil(repeats * depth_multiplier))
        out_ch = make_divisible(base * channel_multiplier)
        blocks = []
        for i in range(repeats):
            s = stride if i == 0 else 1
            if kind == "ds":
                blocks.append(DepthwiseSeparable(in_ch, out_ch, kernel, s, bn_eps))
            else:
                blocks.append(InvertedResidual(in_ch, out_ch, kernel, s, expansion, bn_eps))
            in_ch = out_ch
        stages.append(nn.Sequential(*blocks))
        widths.append(out_ch)
    return conv_stem, bn1, act1, stages, widths
