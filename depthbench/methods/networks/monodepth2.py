"""The monodepth2 depth network: ResNet-18 encoder + multi-scale disparity decoder.

Decoder (Godard et al., ICCV 2019): widths [16, 32, 64, 128, 256] at strides 1, 2, 4, 8, 16;
for ``i = 4 … 0``: ``upconv_i_0`` (ConvBlock to width i), nearest x2 upsampling, concatenation
with encoder map ``i - 1`` (skip, for ``i > 0``), ``upconv_i_1``; at scales 0–3 ``dispconv_s``
(3x3 conv to one channel) and a sigmoid give the disparity at stride ``2^s``. A ConvBlock is a
reflection-padded 3x3 conv with bias followed by ELU (modules ``conv.pad``, ``conv.conv``,
``nonlin``). The encoder normalises its input with monodepth2's constants, (x − 0.45) / 0.225.

Keys: ``encoder.*`` (torchvision ResNet-18 names, see
:mod:`depthbench.methods.networks.resnet`) and ``decoder.convs.upconv_4_0.conv.conv.weight``,
…, ``decoder.convs.dispconv_3.conv.conv.weight``. The official monodepth2 files number the
decoder convolutions instead (``decoder.0`` … ``decoder.13`` in the order upconv 4_0, 4_1, …,
0_1, dispconv 0–3); :func:`monodepth2_decoder_keys` maps those names to these.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from depthbench.core.errors import ConfigError
from depthbench.methods.networks.base import DepthNetwork, check_image
from depthbench.methods.networks.resnet import ResNetEncoder

__all__ = ["ConvBlock", "Conv3x3", "DepthDecoder", "Resnet18Monodepth2", "monodepth2_decoder_keys"]

DECODER_WIDTHS = (16, 32, 64, 128, 256)
MONODEPTH2_MEAN = (0.45, 0.45, 0.45)
MONODEPTH2_STD = (0.225, 0.225, 0.225)


class Conv3x3(nn.Module):
    """Reflection padding 1 then a 3x3 conv with bias (modules ``pad``, ``conv``)."""

    def __init__(self, in_ch: int, out_ch: int):
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(in_ch, out_ch, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, H, W) → (B, out_ch, H, W)."""
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    """:class:`Conv3x3` then ELU (modules ``conv``, ``nonlin``)."""

    def __init__(self, in_ch: int, out_ch: int):
        super().__init__()
        self.conv = Conv3x3(in_ch, out_ch)
        self.nonlin = nn.ELU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, H, W) → (B, out_ch, H, W)."""
        return self.nonlin(self.conv(x))


class DepthDecoder(nn.Module):
    """Multi-scale sigmoid disparity decoder with skip connections.

    Args:
        encoder_channels: widths of the five encoder maps (strides 2 … 32).
        scales: output scales, a subset of 0–3.
    """

    def __init__(self, encoder_channels: list[int], scales: tuple[int, ...] = (0, 1, 2, 3)):
        super().__init__()
        self.scales = tuple(sorted(scales))
        convs: dict[str, nn.Module] = {}
        for i in range(4, -1, -1):
            in_ch = encoder_channels[-1] if i == 4 else DECODER_WIDTHS[i + 1]
            convs[f"upconv_{i}_0"] = ConvBlock(in_ch, DECODER_WIDTHS[i])
            skip = encoder_channels[i - 1] if i > 0 else 0
            convs[f"upconv_{i}_1"] = ConvBlock(DECODER_WIDTHS[i] + skip, DECODER_WIDTHS[i])
        for s in self.scales:
            convs[f"dispconv_{s}"] = Conv3x3(DECODER_WIDTHS[s], 1)
        self.convs = nn.ModuleDict(convs)

    def forward(self, features: list[torch.Tensor]) -> list[torch.Tensor]:
        """Five encoder maps of an (H, W) input → disparities in (0, 1), one per scale.

        Returns:
            list aligned with :attr:`scales`; the entry of scale ``s`` is (B, 1, H/2^s, W/2^s).
        """
        outputs: dict[int, torch.Tensor] = {}
        x = features[-1]
        for i in range(4, -1, -1):
            x = F.interpolate(self.convs[f"upconv_{i}_0"](x), scale_factor=2, mode="nearest")
            if i > 0:
                x = torch.cat([x, features[i - 1]], dim=1)
            x = self.convs[f"upconv_{i}_1"](x)
            if i in self.scales:
                outputs[i] = torch.sigmoid(self.convs[f"dispconv_{i}"](x))
        return [outputs[s] for s in self.scales]


def monodepth2_decoder_keys(state_dict: dict[str, torch.Tensor],
                            scales: tuple[int, ...] = (0, 1, 2, 3)) -> dict[str, torch.Tensor]:
    """Rename an official monodepth2 ``depth.pth`` state_dict (``decoder.N.…``) to ours.

    Returns:
        the entries renamed to ``decoder.convs.<name>.…`` (prefixed with ``decoder.`` so that
        together with the encoder entries, prefixed ``encoder.``, they load into
        :class:`Resnet18Monodepth2`).
    """
    names = [f"upconv_{i}_{j}" for i in range(4, -1, -1) for j in (0, 1)] + [f"dispconv_{s}" for s in scales]
    renamed = {}
    for key, value in state_dict.items():
        _, index, rest = key.split(".", 2)
        renamed[f"decoder.convs.{names[int(index)]}.{rest}"] = value
    return renamed


class Resnet18Monodepth2(DepthNetwork):
    """ResNet-18 encoder + monodepth2 decoder (the self-supervised baseline's depth network).

    ``forward(image)`` returns the finest disparity, (B, 1, H, W) in (0, 1) (a relative inverse
    depth; monodepth2 maps it to depth with ``disp_to_depth``); :meth:`forward_multiscale`
    returns all four, finest first. Normalisation (x − 0.45) / 0.225 is internal. Random
    initialisation (no ImageNet weights are bundled; a torchvision ``resnet18`` state_dict can
    be loaded with ``net.encoder.load_torchvision(sd)``).

    Inputs must be at least 64 pixels high and wide (reflection padding at stride 32).

    Args:
        scales: disparity scales to predict (must include 0).
    """

    network_name = "resnet18_md2"
    min_size = 64  # reflection padding needs at least 2 pixels at stride 32

    def __init__(self, scales: tuple[int, ...] = (0, 1, 2, 3)):
        super().__init__(MONODEPTH2_MEAN, MONODEPTH2_STD)
        scales = tuple(sorted(set(scales)))
        if 0 not in scales or not set(scales) <= {0, 1, 2, 3}:
            raise ConfigError(f"resnet18_md2: scales must include 0 and lie in 0-3, got {list(scales)}")
        self.config = {"scales": list(scales)}
        self.encoder = ResNetEncoder()
        self.decoder = DepthDecoder(self.encoder.channels, scales)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) normalised → (B, 1, H, W) disparity in (0, 1)."""
        return self.decoder(self.encoder(x))[0]

    def predict_multiscale(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) normalised → disparities at the configured scales, finest first."""
        return self.decoder(self.encoder(x))

    def forward_multiscale(self, image: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) RGB in [0, 1] → list of (B, 1, H/2^s, W/2^s) disparities in (0, 1)."""
        check_image(image, self.multiple_of, min_size=self.min_size)
        return self.predict_multiscale(self.normalise(image))
