"""A ResNet encoder with BasicBlocks and torchvision's module names.

With the defaults it is ResNet-18 without the classifier, and a torchvision ``resnet18``
state_dict loads into it through :meth:`ResNetEncoder.load_torchvision` (which drops the
``fc.*`` entries). Keys: ``conv1.weight`` (64, 3, 7, 7), ``bn1.*``, ``layer{1..4}.{j}.conv1``,
``.bn1``, ``.conv2``, ``.bn2`` and, where the width or stride changes,
``layer{2..4}.0.downsample.0`` (1x1 conv) and ``.downsample.1`` (batch norm). Other depths
and widths (the teacher, the tiny test network) use the same layout.

No ImageNet weights ship with depthbench: the default initialisation is random (He normal for
convolutions, batch norm weight 1 and bias 0).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from depthbench.core.errors import ConfigError

__all__ = ["BasicBlock", "ResNetEncoder"]


class BasicBlock(nn.Module):
    """conv3x3(stride) → BN → ReLU → conv3x3 → BN, plus the (projected) input, then ReLU."""

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.downsample = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride=stride, bias=False),
                                            nn.BatchNorm2d(out_ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, H, W) → (B, out_ch, H/stride, W/stride)."""
        identity = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(y)) + identity)


class ResNetEncoder(nn.Module):
    """Stem (7x7 stride-2 conv, BN, ReLU, 3x3 stride-2 max-pool) and four BasicBlock stages.

    Args:
        layers: blocks per stage ((2, 2, 2, 2) = ResNet-18, (3, 4, 6, 3) = ResNet-34).
        widths: channels per stage.
        stem_width: channels of the stem.
    Attributes:
        channels: widths of the five feature maps returned by :meth:`forward`,
            ``[stem_width, *widths]`` (ResNet-18: [64, 64, 128, 256, 512]).
    """

    def __init__(self, layers: tuple[int, ...] = (2, 2, 2, 2), widths: tuple[int, ...] = (64, 128, 256, 512),
                 stem_width: int = 64):
        super().__init__()
        self.conv1 = nn.Conv2d(3, stem_width, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(stem_width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        if len(layers) != 4 or len(widths) != 4 or min(layers) < 1:
            raise ConfigError(f"ResNetEncoder: expected 4 stages of >= 1 blocks, got layers={list(layers)}, "
                              f"widths={list(widths)}")
        in_ch = stem_width
        for index, (n, width) in enumerate(zip(layers, widths, strict=True)):
            stride = 1 if index == 0 else 2
            blocks = [BasicBlock(in_ch, width, stride)]
            blocks += [BasicBlock(width, width) for _ in range(n - 1)]
            setattr(self, f"layer{index + 1}", nn.Sequential(*blocks))
            in_ch = width
        self.channels = [stem_width, *widths]
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) normalised → five maps at strides 2, 4, 8, 16, 32 (widths :attr:`channels`)."""
        f0 = self.relu(self.bn1(self.conv1(x)))
        f1 = self.layer1(self.maxpool(f0))
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        return [f0, f1, f2, f3, self.layer4(f3)]

    def load_torchvision(self, state_dict: Mapping[str, torch.Tensor]) -> None:
        """Load a torchvision ResNet state_dict, ignoring its classifier (``fc.*``); strict otherwise."""
        self.load_state_dict({k: v for k, v in state_dict.items() if not k.startswith("fc.")}, strict=True)
