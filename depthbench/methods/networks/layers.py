"""Small building blocks shared by the depth networks.

:class:`Conv2dSame` reproduces TensorFlow's ``'SAME'`` padding, which the TF-ported EfficientNet
weights were trained with: the output has ``ceil(size / stride)`` samples and the padding needed
for that is split with the smaller half before (top/left) and the larger half after
(bottom/right). For stride 1 and odd kernels this is the symmetric ``kernel // 2`` padding of
PyTorch; for stride 2 it depends on the input size (one extra row/column at the bottom/right for
even sizes), so it is computed on every call.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["same_padding", "Conv2dSame", "Upsample2x"]


def same_padding(size: int, kernel: int, stride: int, dilation: int = 1) -> tuple[int, int]:
    """TF 'SAME' padding ``(before, after)`` of one spatial dimension.

    Args:
        size: input length in pixels.
        kernel, stride, dilation: of the convolution along this dimension.
    Returns:
        ``(before, after)`` zero padding; ``before + after`` is the smallest total that gives
        ``ceil(size / stride)`` outputs, and ``after - before`` is 0 or 1.

    >>> same_padding(8, 3, 2), same_padding(7, 3, 2), same_padding(8, 5, 2)
    ((0, 1), (1, 1), (1, 2))
    """
    out = -(-size // stride)
    total = max((out - 1) * stride + (kernel - 1) * dilation + 1 - size, 0)
    return total // 2, total - total // 2


class Conv2dSame(nn.Conv2d):
    """``nn.Conv2d`` with TF 'SAME' padding computed from each input's size.

    Same parameters (and state_dict keys: ``weight``, ``bias``) as ``nn.Conv2d``; the
    ``padding`` argument is ignored.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 dilation: int = 1, groups: int = 1, bias: bool = True):
        super().__init__(in_channels, out_channels, kernel_size, stride=stride, padding=0,
                         dilation=dilation, groups=groups, bias=bias)

    #: Pad inside the convolution and crop its output instead of padding a copy of the input (the
    #: same values; set on inference copies, see :meth:`forward`).
    pad_by_cropping = False

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) → (B, C_out, ceil(H / stride), ceil(W / stride)).

        With :attr:`pad_by_cropping` the uneven padding ``(before, after)`` of a dimension becomes
        the convolution's own symmetric padding ``P = before + stride * ceil((after - before) /
        stride)`` (never less than ``after``, and ``P - before`` a whole number of strides), and the
        ``(P - before) / stride`` leading outputs are cropped: each kept output reads the same
        input samples and zeros as with the padded copy, without writing that copy (for the
        stride-2 depthwise convolutions of EfficientNet, a full-size tensor per call). The extra
        row and column it computes cost about ``1 / ceil(H / stride)`` of the convolution.
        """
        pads = [same_padding(x.shape[d], self.kernel_size[k], self.stride[k], self.dilation[k])
                for k, d in enumerate((-2, -1))]
        if self.pad_by_cropping:
            symmetric, crops = [], []
            for (before, after), stride, size in zip(pads, self.stride, x.shape[-2:]):
                pad = before + stride * -(-(after - before) // stride)
                symmetric.append(pad)
                crops.append(slice((pad - before) // stride, (pad - before) // stride + -(-size // stride)))
            y = F.conv2d(x, self.weight, self.bias, self.stride, tuple(symmetric), self.dilation, self.groups)
            return y[..., crops[0], crops[1]]
        (top, bottom), (left, right) = pads
        if top or bottom or left or right:
            x = F.pad(x, (left, right, top, bottom))
        return F.conv2d(x, self.weight, self.bias, self.stride, 0, self.dilation, self.groups)


class Upsample2x(nn.Module):
    """Bilinear x2 upsampling as a module (no parameters).

    Args:
        align_corners: passed to ``F.interpolate``.
    """

    def __init__(self, align_corners: bool = False):
        super().__init__()
        self.align_corners = align_corners

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) → (B, C, 2H, 2W)."""
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=self.align_corners)

    def extra_repr(self) -> str:
        return f"align_corners={self.align_corners}"
