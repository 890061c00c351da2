"""ResNet encoder + MiDaS fusion decoder: the teacher and the tiny test network.

MiDaS v2.1's large model is a ResNeXt-101 encoder with the same RefineNet-style decoder as the
small one; :class:`FusionDepthNet` is that family with a configurable BasicBlock ResNet encoder
(:mod:`~depthbench.methods.networks.resnet`) feeding the decoder of
:mod:`~depthbench.methods.networks.midas` (``scratch``) at strides 4, 8, 16 and 32.

* :class:`TeacherLarge` (``teacher_large``) — the stand-in for the paper's large teacher when
  no pretrained large model is available: encoder stages (2, 3, 4, 2) BasicBlocks of widths
  (64, 128, 192, 320), decoder widths (64, 128, 192, 256); 11,546,209 parameters (23.1 MB in
  float16), about as fast as MiDaS small on a CPU, so that it can be pretrained on synthetic
  data at 128x160 to 256x384 without a GPU.
* :class:`TinyDepthNet` (``tiny``) — one block per stage, widths (16, 24, 32, 48), decoder
  widths (16, 24, 32, 48); 222,369 parameters, for fast CPU tests of the methods.

Unlike MiDaS small, the coarsest fusion block has no skip unit (it never gets a skip input).

Both take (B, 3, H, W) RGB in [0, 1], normalise with the ImageNet mean/std internally and
return (B, 1, H, W) relative inverse depth ≥ 0 (final ReLU), like :class:`MidasSmall`.
"""

from __future__ import annotations

import torch

from depthbench.core.errors import ConfigError
from depthbench.methods.networks.base import IMAGENET_MEAN, IMAGENET_STD, DepthNetwork
from depthbench.methods.networks.midas import Scratch
from depthbench.methods.networks.resnet import ResNetEncoder

__all__ = ["FusionDepthNet", "TeacherLarge", "TinyDepthNet"]


class FusionDepthNet(DepthNetwork):
    """BasicBlock ResNet encoder + MiDaS fusion decoder.

    Args:
        layers: BasicBlocks per encoder stage.
        widths: encoder widths at strides 4, 8, 16, 32.
        stem_width: width of the stride-2 stem.
        decoder_widths: decoder widths at strides 4, 8, 16, 32.
    """

    network_name = "fusion"

    def __init__(self, layers: tuple[int, ...] = (2, 2, 2, 2), widths: tuple[int, ...] = (64, 128, 256, 512),
                 stem_width: int = 64, decoder_widths: tuple[int, ...] = (64, 128, 192, 256),
                 output_activation: str = "relu"):
        super().__init__(IMAGENET_MEAN, IMAGENET_STD)
        self.config = {"layers": list(layers), "widths": list(widths), "stem_width": stem_width,
                       "decoder_widths": list(decoder_widths), "output_activation": output_activation}
        self.encoder = ResNetEncoder(tuple(layers), tuple(widths), stem_width)
        if output_activation not in ("relu", "softplus"):
            raise ConfigError(f"output_activation must be 'relu' or 'softplus', got {output_activation!r}")
        self.scratch = Scratch(self.encoder.channels[1:], tuple(decoder_widths), non_negative=True,
                               output_activation=output_activation,
                               coarse_skip_unit=False)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) ImageNet-normalised → (B, 1, H, W) relative inverse depth ≥ 0."""
        return self.scratch(*self.encoder(x)[1:])


class TeacherLarge(FusionDepthNet):
    """The large teacher (defaults below; keyword arguments override them)."""

    network_name = "teacher_large"

    def __init__(self, layers: tuple[int, ...] = (2, 3, 4, 2), widths: tuple[int, ...] = (64, 128, 192, 320),
                 stem_width: int = 64, decoder_widths: tuple[int, ...] = (64, 128, 192, 256),
                 output_activation: str = "relu"):
        super().__init__(layers, widths, stem_width, decoder_widths, output_activation)


class TinyDepthNet(FusionDepthNet):
    """A tiny network for tests (defaults below; keyword arguments override them)."""

    network_name = "tiny"

    def __init__(self, layers: tuple[int, ...] = (1, 1, 1, 1), widths: tuple[int, ...] = (16, 24, 32, 48),
                 stem_width: int = 16, decoder_widths: tuple[int, ...] = (16, 24, 32, 48),
                 output_activation: str = "relu"):
        super().__init__(layers, widths, stem_width, decoder_widths, output_activation)
