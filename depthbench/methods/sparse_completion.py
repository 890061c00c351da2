"""``sparse-completion``: self-supervised depth completion from an image and sparse VIO depth.

A reimplementation **after the SelfDeco paper** (Choi et al., ICRA 2021), whose code is not
public. Like SelfDeco it completes a dense depth map from the image and the sparse depth of a
SLAM / VIO front end, trained without GT depth by photometric reprojection on given poses, a
sparse-depth consistency term and smoothness. Where it may differ: SelfDeco fuses the two
modalities with pixel-adaptive convolutions and its own sparse-convolution stack; here the
sparse branch is a stack of sparsity-invariant convolutions (Uhrig et al., 2017) on the sparse
inverse depth, whose features are concatenated with a small ResNet image encoder's at strides
4–32 and decoded by the MiDaS-style fusion decoder; the sparse term is an L1 on relative depth
error at the sparse points; loss weights are ours (:class:`CompletionConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from depthbench.methods.base import Method
from depthbench.methods.data import DataConfig, training_set
from depthbench.methods.losses import disp_to_depth, edge_aware_smoothness, masked_mean
from depthbench.methods.selfsup import is_grey, photometric_terms, relative_poses
from depthbench.methods.training import LoopConfig, NetworkTask

__all__ = ["SparseCompletion", "CompletionConfig", "CompletionNet", "SparseConv"]


class SparseConv(nn.Module):
    """Sparsity-invariant convolution: the convolution of valid inputs normalised by how many
    valid inputs the kernel saw; the output mask is the max-pooled input mask.

    Args:
        cin, cout: channels; kernel: odd kernel size; stride: stride.
    Inputs: x (B, cin, H, W), mask (B, 1, H, W) float in {0, 1}.
    """

    def __init__(self, cin: int, cout: int, kernel: int, stride: int = 1):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, kernel, stride, kernel // 2, bias=False)
        self.bias = nn.Parameter(torch.zeros(1, cout, 1, 1))
        self.register_buffer("ones", torch.ones(1, 1, kernel, kernel), persistent=False)
        self.kernel, self.stride = kernel, stride

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        y = self.conv(x * mask)
        count = F.conv2d(mask, self.ones, stride=self.stride, padding=self.kernel // 2)
        y = torch.where(count > 0, y / torch.where(count > 0, count, torch.ones_like(count)), torch.zeros_like(y))
        out_mask = F.max_pool2d(mask, self.kernel, self.stride, self.kernel // 2)
        return F.relu(y + self.bias) * out_mask, out_mask


class CompletionNet(nn.Module):
    """Image + sparse depth -> sigmoid disparity (B, 1, H, W) in (0, 1).

    Args:
        widths: image-encoder widths at strides 4, 8, 16, 32.
        sparse_widths: sparse-branch widths at the same strides.
        decoder_widths: fusion-decoder widths.
    """

    def __init__(self, widths=(32, 48, 64, 96), sparse_widths=(16, 16, 24, 32), decoder_widths=(32, 48, 64, 96)):
        super().__init__()
        from depthbench.methods.networks.base import IMAGENET_MEAN, IMAGENET_STD
        from depthbench.methods.networks.midas import Scratch
        from depthbench.methods.networks.resnet import ResNetEncoder

        self.encoder = ResNetEncoder((1, 1, 1, 1), tuple(widths), 32)
        self.sparse = nn.ModuleList()
        cin = 1
        for k, w in enumerate(sparse_widths):
            self.sparse.append(SparseConv(cin, w, 7 if k == 0 else 3, 4 if k == 0 else 2))
            cin = w
        channels = [a + b for a, b in zip(widths, sparse_widths)]
        self.decoder = Scratch(channels, tuple(decoder_widths), non_negative=False, coarse_skip_unit=False)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor, sparse_depth_m: torch.Tensor) -> torch.Tensor:
        """image (B, 3, H, W) in [0, 1] (H, W multiples of 32); sparse_depth_m (B, 1, H, W), 0 = none."""
        feats = self.encoder((image - self.mean) / self.std)[1:]
        mask = (sparse_depth_m > 0).to(image.dtype)
        x = torch.where(sparse_depth_m > 0, 1.0 / torch.where(sparse_depth_m > 0, sparse_depth_m,
                                                              torch.ones_like(sparse_depth_m)), sparse_depth_m)
        fused = []
        for f, layer in zip(feats, self.sparse):
            x, mask = layer(x, mask)
            fused.append(torch.cat([f, x], dim=1))
        return torch.sigmoid(self.decoder(*fused))


@dataclass(frozen=True)
class CompletionConfig:
    """Loss weights and data (see the module docstring)."""

    data: DataConfig = field(default_factory=lambda: DataConfig(size=(128, 192)))
    min_depth_m: float = 0.1
    max_depth_m: float = 10.0
    w_sparse: float = 1.0
    w_sm: float = 1e-3
    automask: bool = True
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(epochs=20, batch_size=8, lr=2e-4))
    scalings: tuple[str, ...] = ("none", "median")
    ablation: str = "full"


class _CompletionTask(NetworkTask):

    def training_step(self, batch, step):
        cfg = self.cfg
        images, sparse = batch["images"], batch["sparse_depth_m"]
        target = images[:, 1]
        disp = self.nets["network"](target, sparse)
        _, depth = disp_to_depth(disp, cfg.min_depth_m, cfg.max_depth_m)
        reproj = photometric_terms(images, 1, depth, relative_poses(batch["T_world_cam"], 1), batch["K"],
                                   automask=cfg.automask, grey=is_grey(batch))
        has = sparse > 0
        rel = torch.where(has, (depth - sparse).abs() / torch.where(has, sparse, torch.ones_like(sparse)),
                          torch.zeros_like(depth))
        out = {"photo": reproj.loss, "sparse": masked_mean(rel, has), "smooth": edge_aware_smoothness(disp, target)}
        out["loss"] = out["photo"] + cfg.w_sparse * out["sparse"] + cfg.w_sm * out["smooth"]
        return out


class SparseCompletion(Method):
    """SelfDeco-style self-supervised depth completion (a reimplementation)."""

    name = "sparse-completion"
    config_class = CompletionConfig
    trains = True
    uses_sparse = True

    @staticmethod
    def predictor(net: CompletionNet, cfg: CompletionConfig):
        @torch.no_grad()
        def predict(images, K, extras):
            disp = net(images, extras["sparse_depth_m"])
            return disp_to_depth(disp, cfg.min_depth_m, cfg.max_depth_m)[1][:, 0]

        return predict

    def run(self, cfg: CompletionConfig, run_dir: Path, *, resume: bool = False, progress: bool = True,
            preset: str | None = None) -> dict:
        from depthbench.methods.base import train_and_evaluate

        data = self.preamble(cfg)
        net = CompletionNet()
        train = training_set(data, cfg.data, with_sparse=True, cache_mb=cfg.loop.cache_mb)
        return train_and_evaluate(method=self.name, cfg=cfg, run_dir=run_dir, data=data,
                                  task=_CompletionTask(cfg, net), train_set=train,
                                  predictor=lambda: self.predictor(net, cfg), ablation=cfg.ablation,
                                  scalings=tuple(cfg.scalings), sparse_source=data.sparse_source,
                                  extra={"sparse_source": data.sparse_source, "from_scratch": True,
                                         "reimplementation": "after the SelfDeco paper (no public code)"},
                                  resume=resume, progress=progress, preset=preset)

    @classmethod
    def load_predictor(cls, run_dir: Path, *, device: str = "cpu"):
        from depthbench.methods.base import load_run_config
        from depthbench.methods.device import resolve_device
        from depthbench.methods.training import load_modules

        cfg = load_run_config(cls, run_dir)
        net = CompletionNet()
        load_modules(run_dir, {"network": net})
        return cls.predictor(net.to(resolve_device(device)).eval(), cfg), cfg
