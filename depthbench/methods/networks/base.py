"""The interface every depthbench depth network implements.

A depth network maps an RGB image to a *relative inverse depth* (affine-invariant disparity):

* input ``image``: (B, 3, H, W) floating point (float32 unless the module was cast), RGB in
  [0, 1]; H and W multiples of :attr:`DepthNetwork.multiple_of` (32) and at least
  :attr:`DepthNetwork.min_size` (32; 64 for ``resnet18_md2``);
* output: (B, 1, H, W), same dtype, non-negative, larger = nearer; its scale and shift are
  unknown (methods fit or learn them). A network that predicts depth instead (LeReS) says so in
  :attr:`DepthNetwork.output_space`.

Each network normalises the image itself (``(image - input_mean) / input_std`` per channel,
kept as non-persistent buffers so the state_dict holds only the weights); :meth:`predict` takes
the normalised tensor. A wrong shape, dtype or size raises
:class:`~depthbench.core.errors.ShapeError`.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from depthbench.core.errors import ShapeError, check_shape

__all__ = ["DepthNetwork", "IMAGENET_MEAN", "IMAGENET_STD", "check_image"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def check_image(image: torch.Tensor, multiple_of: int = 32, name: str = "image",
                min_size: int = 32) -> tuple[int, int]:
    """Check a (B, 3, H, W) floating-point image whose H and W are multiples of ``multiple_of``.

    H and W must also be at least ``min_size``.

    Returns:
        ``(H, W)``. Raises :class:`ShapeError` naming the problem.
    """
    if not isinstance(image, torch.Tensor):
        raise ShapeError(f"{name}: expected a torch.Tensor of shape (B, 3, H, W), got {type(image).__name__}")
    sizes = check_shape(name, image, ["B", 3, "H", "W"])
    if not image.dtype.is_floating_point:
        raise ShapeError(f"{name}: expected a floating-point tensor with values in [0, 1], got {image.dtype}")
    h, w = sizes["H"], sizes["W"]
    if h % multiple_of or w % multiple_of or h == 0 or w == 0:
        raise ShapeError(
            f"{name}: height {h} and width {w} must be positive multiples of {multiple_of} "
            f"(resize or pad the input), got shape {tuple(image.shape)}"
        )
    if min(h, w) < min_size:
        raise ShapeError(f"{name}: height {h} and width {w} must be at least {min_size}, "
                         f"got shape {tuple(image.shape)}")
    return h, w


class DepthNetwork(nn.Module):
    """Base class: input checks, normalisation, the common forward.

    Subclasses set :attr:`network_name` (their registry name), call ``super().__init__(mean,
    std)``, store their constructor arguments in :attr:`config` (so that
    ``build_network(network_name, **config)`` rebuilds them) and implement :meth:`predict`.

    Args:
        mean, std: per-channel input normalisation, RGB order.
    """

    network_name: str = ""
    multiple_of: int = 32
    min_size: int = 32
    #: what the output is when the architecture fixes it: ``"inverse"`` (relative inverse depth),
    #: ``"depth"`` (depth up to scale and shift, or metric); None when it depends on training
    #: (the depthbench families are trained either way)
    output_space: str | None = None

    def __init__(self, mean: tuple[float, float, float], std: tuple[float, float, float]):
        super().__init__()
        self.config: dict[str, Any] = {}
        self.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1),
                             persistent=False)
        self.register_buffer("input_std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1),
                             persistent=False)

    def normalise(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in [0, 1] → (B, 3, H, W) normalised network input."""
        return (image - self.input_mean.to(image.dtype)) / self.input_std.to(image.dtype)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) *normalised* input → (B, 1, H, W) relative inverse depth, ≥ 0."""
        raise NotImplementedError

    def forward(self, image: torch.Tensor, *, multiscale: bool = False):
        """Relative inverse depth of an image.

        Args:
            image: (B, 3, H, W) float RGB in [0, 1], H and W multiples of 32.
            multiscale: return :meth:`forward_multiscale` instead (through ``forward``, so that a
                DistributedDataParallel wrapper sees the call).
        Returns:
            (B, 1, H, W) relative inverse depth, non-negative, same dtype as ``image``.

        In eval mode under ``torch.inference_mode`` the call goes to :meth:`inference_copy`
        (equal to float rounding, faster).
        """
        if not self.training and torch.is_inference_mode_enabled() \
                and not self.__dict__.get("_is_inference_copy", False):
            out = self.inference_copy()(image.contiguous(memory_format=torch.channels_last),
                                        multiscale=multiscale)
            return [o.contiguous() for o in out] if multiscale else out.contiguous()
        if multiscale:
            return self.forward_multiscale(image)
        check_image(image, self.multiple_of, min_size=self.min_size)
        return self.predict(self.normalise(image))

    def inference_copy(self) -> DepthNetwork:
        """This network's inference copy (batch norm folded, channels_last; see
        :mod:`~depthbench.methods.networks.inference`), cached and rebuilt when a parameter or
        buffer changed since it was made. ``forward`` uses it under ``torch.inference_mode`` in
        eval mode.
        """
        from depthbench.methods.networks.inference import inference_network

        key = tuple((t.data_ptr(), t._version, t.dtype, t.device)
                    for t in (*self.parameters(), *self.buffers()))
        cached = self.__dict__.get("_inference_cache")
        if cached is None or cached[0] != key:
            with torch.inference_mode(False):
                self.__dict__["_inference_cache"] = (key, inference_network(self))
        return self.__dict__["_inference_cache"][1]

    def forward_multiscale(self, image: torch.Tensor) -> list[torch.Tensor]:
        """Predictions at several scales, finest first: element ``s`` is (B, 1, H/2^s, W/2^s).

        Single-scale networks return ``[forward(image)]``; the monodepth2 network returns its
        four sigmoid disparities.
        """
        return [self.forward(image)]

    def num_parameters(self) -> int:
        """Number of parameters (trainable or not; buffers excluded)."""
        return sum(p.numel() for p in self.parameters())
