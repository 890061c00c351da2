"""``monodepth2``: self-supervised depth from scratch on given poses (the paper's retrained baseline).

A ResNet-18 encoder + monodepth2 decoder (``resnet18_md2``, random initialisation: ImageNet
weights are not available here) predicts sigmoid disparities at four scales; each is upsampled to
the input resolution, mapped to depth with ``disp_to_depth`` and scored with the minimum
reprojection loss over t−1, t+1 with auto-masking; edge-aware smoothness on each scale's
mean-normalised disparity is weighted ``w_sm / 2^scale``; the losses are averaged over scales.
The poses are the dataset's VIO source in place of monodepth2's PoseNet, as the paper retrained it,
so the depth it learns is metric to the extent the poses are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.nn.functional as F

from depthbench.methods.base import Method
from depthbench.methods.data import DataConfig, training_set
from depthbench.methods.losses import disp_to_depth, edge_aware_smoothness
from depthbench.methods.selfsup import (
    is_grey,
    photometric_reference,
    photometric_terms,
    relative_poses,
    resize_images,
)
from depthbench.methods.training import LoopConfig, NetworkTask

__all__ = ["Monodepth2", "Monodepth2Config"]


@dataclass(frozen=True)
class Monodepth2Config:
    """monodepth2's defaults, indoor depth range.

    ``every_pixel``: L_photo is the mean over every pixel of min(reprojection, identity) errors
    (a pixel no warp explains costs its identity error; the ``every-pixel`` ablation); the default
    averages only the explained pixels, which this baseline does better with on the synthetic
    benchmark (OL-Office-like, ``cpu``: RMSE 2.105 m against 5.195 m every-pixel), so it keeps it.
    """

    data: DataConfig = field(default_factory=lambda: DataConfig(size=(128, 192)))
    network: str = "resnet18_md2"
    scales: int = 4
    min_depth_m: float = 0.1
    max_depth_m: float = 10.0
    w_sm: float = 1e-3
    automask: bool = True
    every_pixel: bool = False
    alpha: float = 0.85
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(epochs=20, batch_size=12, lr=1e-4,
                                                                lr_step_epochs=15, lr_gamma=0.1))
    scalings: tuple[str, ...] = ("none", "median")
    ablation: str = "full"


class _Monodepth2Task(NetworkTask):
    def __init__(self, cfg: Monodepth2Config, net, ref: int):
        super().__init__(cfg, net)
        self.ref = ref

    def training_step(self, batch, step):
        cfg = self.cfg
        images = batch["images"]
        target = images[:, self.ref]
        H, W = target.shape[-2:]
        T_src_tgt = relative_poses(batch["T_world_cam"], self.ref)
        net = self.nets["network"]
        disps = net(target, multiscale=True)
        photo, smooth = [], []
        # every scale is compared at full resolution: the target's SSIM statistics and the identity
        # error are the same for all of them
        reference = photometric_reference(images, self.ref, automask=cfg.automask, alpha=cfg.alpha,
                                          grey=is_grey(batch))
        for s, disp in enumerate(disps[: cfg.scales]):
            up = F.interpolate(disp, size=(H, W), mode="bilinear", align_corners=False)
            _, depth = disp_to_depth(up, cfg.min_depth_m, cfg.max_depth_m)
            photo.append(photometric_terms(images, self.ref, depth, T_src_tgt, batch["K"], automask=cfg.automask,
                                           alpha=cfg.alpha, grey=is_grey(batch), every_pixel=cfg.every_pixel,
                                           reference=reference).loss)
            smooth.append(edge_aware_smoothness(disp, resize_images(target, tuple(disp.shape[-2:]))) / 2**s)
        out = {"photo": torch.stack(photo).mean(), "smooth": torch.stack(smooth).mean()}
        out["loss"] = out["photo"] + cfg.w_sm * out["smooth"]
        return out


class Monodepth2(Method):
    """Monodepth2-style self-supervision with given poses."""

    name = "monodepth2"
    config_class = Monodepth2Config
    trains = True
    ablations = {"full": [], "no-automask": ["automask=false"], "gt-poses": ["data.pose_source=gt"],
                 "every-pixel": ["every_pixel=true"]}

    @staticmethod
    def predictor(net, cfg: Monodepth2Config):
        @torch.no_grad()
        def predict(images, K, extras):
            disp = net.forward_multiscale(images)[0]
            return disp_to_depth(disp, cfg.min_depth_m, cfg.max_depth_m)[1][:, 0]

        return predict

    def run(self, cfg: Monodepth2Config, run_dir: Path, *, resume: bool = False, progress: bool = True,
            preset: str | None = None) -> dict:
        from depthbench.methods.base import train_and_evaluate
        from depthbench.methods.networks import build_network

        data = self.preamble(cfg)
        net = build_network(cfg.network)
        train = training_set(data, cfg.data, cache_mb=cfg.loop.cache_mb)
        task = _Monodepth2Task(cfg, net, ref=1)
        return train_and_evaluate(method=self.name, cfg=cfg, run_dir=run_dir, data=data, task=task, train_set=train,
                                  predictor=lambda: self.predictor(net, cfg), ablation=cfg.ablation,
                                  scalings=tuple(cfg.scalings), extra={"from_scratch": True},
                                  resume=resume, progress=progress, preset=preset)

    @classmethod
    def load_predictor(cls, run_dir: Path, *, device: str = "cpu"):
        from depthbench.methods.base import load_run_config
        from depthbench.methods.device import resolve_device
        from depthbench.methods.networks import build_network
        from depthbench.methods.training import load_modules

        cfg = load_run_config(cls, run_dir)
        net = build_network(cfg.network)
        load_modules(run_dir, {"network": net})
        return cls.predictor(net.to(resolve_device(device)).eval(), cfg), cfg
