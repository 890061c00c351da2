"""SelfTune: a pretrained relative-depth student fine-tuned to metric depth on metric VIO poses.

Losses (``depthbench.methods.losses``; weights in :class:`LossConfig`):

    L = ω_photo L_photo + ω_d L_d + ω_sm L_smooth + ω_c L_c

- L_photo: monodepth2's minimum reprojection over t−1, t+1 with auto-masking (SSIM + L1,
  α = 0.85) through ρ(d̃_t) and the poses of ``data.pose_source`` (the dataset's VIO source by
  default; never GT depth).
- L_d: distillation from the frozen teacher, trimmed SSI + ½ gradient matching between η(d̃) and
  η(D̃) (``teacher.space: depth`` compares depths instead, the paper's LeReS experiment).
- L_c: scale consistency |d_{t→t'} − d̂_{t'}| over matched, in-bounds, not auto-masked pixels,
  averaged over the source frames (``loss.c_mode: sc`` for SC-SfMLearner's normalised form).
- L_smooth: edge-aware, on mean-normalised disparity.

Normalisation (the one change from the paper, which min-max normalises each image and so removes
all scale): d̃ uses *frozen* statistics — robust quantiles of the pretrained student's output over
the training split, computed once — followed by a global scale and shift ``a, b`` that are fitted
first by L_photo alone with the network frozen (``norm.warmup_steps``) and then refined with it.
``--ablation norm-per-image`` restores the paper's literal per-image version.

The student sees low-resolution input (``student.size``), the teacher high-resolution input
(``teacher.size``); the student's output is upsampled to the working size (``data.size``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from depthbench.core.errors import ConfigError
from depthbench.methods.base import Method
from depthbench.methods.data import DataConfig, training_set
from depthbench.methods.ladder import LADDER_ABLATIONS
from depthbench.methods.losses import edge_aware_smoothness, ssi_distillation_loss
from depthbench.methods.selfsup import (
    HEADS,
    MetricHead,
    consistency_term,
    is_grey,
    load_network,
    needs_gt_depth,
    photometric_reference,
    photometric_terms,
    relative_inverse,
    relative_poses,
    resize_images,
    search_head_affine,
)
from depthbench.methods.training import LoopConfig, unwrap

__all__ = ["SelfTune", "SelfTuneConfig", "NetConfig", "NormConfig", "LossConfig", "ABLATIONS", "FrameCache"]


@dataclass(frozen=True)
class NetConfig:
    """A network and where its weights come from.

    Attributes:
        network: registry name (``tiny``, ``teacher_large``, ``midas_small``, ``midas_large``,
            ``leres`` ...) or ``hf:<dir>`` (a transformers depth model in a local directory).
        checkpoint: ``release:<name>`` (a network depthbench ships, trained on synthetic worlds),
            ``official:<name>`` (an upstream file by its official name, e.g.
            ``official:midas_v21_384``, in ``$DEPTHBENCH_CACHE/pretrained/``), a file path, or
            ``""`` (random init; an ``hf:`` network's weights come from its directory).
        size: (height, width) of the network's input (multiples of 32).
        space: what the network outputs: ``inverse`` depth (MiDaS-like) or ``depth`` (LeReS-like).
        args: constructor arguments when built without a checkpoint (the ``scratch`` ablation's
            student must have the pretrained one's architecture); a checkpoint carries its own.
        freeze: keep the network's weights fixed (a student then learns only the metric head's
            scale and shift: the scale-recovery ladder's rungs A to C).

    ``oracle:sigma=S,blur=B`` (diagnostics on GT-bearing data) reads each frame's GT depth and
    works at the working size ``data.size`` whatever ``size`` says.
    """

    network: str = "tiny"
    checkpoint: str = ""
    size: tuple[int, int] = (128, 192)
    space: str = "inverse"
    args: dict = field(default_factory=dict)
    freeze: bool = False

    def __post_init__(self):
        if self.space not in ("inverse", "depth"):
            raise ValueError(f"space must be 'inverse' or 'depth', got {self.space!r}")


@dataclass(frozen=True)
class NormConfig:
    """How the student's relative inverse depth becomes d̃.

    Attributes:
        mode: ``frozen`` (robust statistics of the pretrained student, computed once) or
            ``per-image`` (the paper's literal min-max per image).
        low_q, high_q: the quantiles taken as min and max for ``frozen``.
        stat_frames: training frames used to compute them.
        learn_affine: learn a global scale and shift of d̃.
        warmup_steps: steps fitting only the affine (network frozen) by L_photo.
        affine_lr: learning rate of the affine parameters.
        head: the head's parametrisation, ``inverse-affine`` (``disp = e^a (d̃ + b)``) or
            ``sigma`` (the paper's ``disp_to_depth(a d̃ + b)``); see
            :class:`~depthbench.methods.selfsup.MetricHead`.
        search: before training, set ``a, b`` to the point of least L_photo on a grid
            (:func:`~depthbench.methods.selfsup.search_head_affine`; ``inverse-affine`` only).
        search_frames: training snippets the search evaluates.
    """

    mode: str = "frozen"
    low_q: float = 0.02
    high_q: float = 0.98
    stat_frames: int = 64
    learn_affine: bool = True
    warmup_steps: int = 50
    affine_lr: float = 1e-2
    head: str = "inverse-affine"
    search: bool = True
    search_frames: int = 8

    def __post_init__(self):
        if self.mode not in ("frozen", "per-image"):
            raise ValueError(f"norm.mode must be 'frozen' or 'per-image', got {self.mode!r}")
        if self.head not in HEADS:
            raise ValueError(f"norm.head must be one of {', '.join(HEADS)}, got {self.head!r}")
        if self.search and self.head != "inverse-affine":
            raise ValueError("norm.search needs norm.head=inverse-affine (set norm.search=false)")
        if self.search_frames < 1:
            raise ValueError(f"norm.search_frames must be >= 1, got {self.search_frames}")


@dataclass(frozen=True)
class LossConfig:
    """Loss weights and switches (the paper's values by default).

    ``every_pixel``: L_photo is monodepth2's mean over every pixel, a pixel that no warp explains
    at its identity error (:func:`~depthbench.methods.losses.min_reprojection_loss`)."""

    w_photo: float = 1.0
    w_d: float = 0.001
    w_sm: float = 0.01
    w_c: float = 0.01
    c_mode: str = "l1"
    automask: bool = True
    alpha: float = 0.85
    ssi_trim: float = 0.2
    w_reg: float = 0.5
    every_pixel: bool = True


@dataclass(frozen=True)
class SelfTuneConfig:
    """Everything a SelfTune run does (see the module docstring).

    ``measure_scale_limit``: also measure the photometric scale limit of the test and of the
    training data (the scale of GT depth that the photometric loss prefers;
    :func:`~depthbench.methods.ladder.photometric_scale_limit`).
    """

    ablation: str = "full"
    data: DataConfig = field(default_factory=lambda: DataConfig(size=(128, 192)))
    student: NetConfig = field(default_factory=lambda: NetConfig(network="tiny", checkpoint="release:student",
                                                                 size=(64, 96)))
    teacher: NetConfig = field(default_factory=lambda: NetConfig(network="teacher_large",
                                                                 checkpoint="release:teacher", size=(128, 192)))
    min_depth_m: float = 0.1
    max_depth_m: float = 10.0
    norm: NormConfig = field(default_factory=NormConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(epochs=15, batch_size=8, lr=1e-4))
    scalings: tuple[str, ...] = ("none", "median")
    measure_scale_limit: bool = False


#: The ablations of Table II and more, as config overrides.
ABLATIONS: dict[str, list[str]] = {
    "full": [],
    "no-lc": ["loss.w_c=0"],
    "photo-only": ["loss.w_c=0", "loss.w_d=0"],
    "scratch": ["student.checkpoint="],
    "norm-per-image": ["norm.mode=per-image"],
    "no-automask": ["loss.automask=false"],
    "gt-poses": ["data.pose_source=gt"],
    "teacher=depth": ["teacher.network=teacher_large", "teacher.checkpoint=release:teacher-depth",
                      "teacher.space=depth"],
    "sc-consistency": ["loss.c_mode=sc"],
    "sigma-head": ["norm.head=sigma", "norm.search=false"],
    "no-search": ["norm.search=false"],
    "masked-mean": ["loss.every_pixel=false"],
    **LADDER_ABLATIONS,
}


class FrameCache:
    """A frozen network's outputs per training frame, kept up to ``budget_mb`` MiB.

    A frozen network that sees the stored frame gives the same output for it in every epoch, so
    SelfTune keeps the frozen teacher's (and a frozen student's) outputs under the frame's
    ``(sequence_id, frame index)``. A batch whose every frame is kept is served from here; a batch
    with any frame missing goes through the network whole, as without the cache, so every output
    comes from a batch of the training batch size. The outputs are then the uncached ones bit for
    bit wherever a network's per-sample output does not depend on the other samples of its batch,
    as measured on the CPUs here (a backend that chose its kernels by a batch's contents could
    differ in the last bits; ``loop.cache_mb=0`` turns the cache off).
    """

    def __init__(self, budget_mb: float):
        self.budget = int(budget_mb * 2**20)
        self.kept: dict[tuple[int, int], torch.Tensor] = {}
        self.nbytes = 0

    def lookup(self, keys: list[tuple[int, int]] | None) -> torch.Tensor | None:
        """The kept outputs of ``keys`` stacked (N, ...), or None unless every one is kept."""
        if not keys or not self.kept:
            return None
        rows = [self.kept.get(k) for k in keys]
        return torch.stack(rows) if all(r is not None for r in rows) else None

    def keep(self, keys: list[tuple[int, int]] | None, out: torch.Tensor) -> None:
        """Keep the rows of ``out`` (N, ...) under ``keys`` (N) that are not kept yet, while the
        budget allows."""
        if keys is None:
            return
        for k, row in zip(keys, out, strict=True):
            if k not in self.kept and self.nbytes + row.nbytes <= self.budget:
                self.kept[k] = row.detach().clone()
                self.nbytes += row.nbytes


class _SelfTuneTask:
    """The training step of SelfTune (see the module docstring)."""

    def __init__(self, cfg: SelfTuneConfig, student: nn.Module, head: MetricHead, teacher: nn.Module | None,
                 ref: int):
        self.cfg, self.ref = cfg, ref
        self.nets = {"student": student, "head": head}
        self.teacher = teacher
        # the frozen networks' outputs per training frame (see FrameCache)
        self.teacher_cache = FrameCache(cfg.loop.cache_mb)
        self.student_cache = FrameCache(cfg.loop.cache_mb if cfg.student.freeze else 0)

    def modules(self):
        return self.nets

    def param_groups(self):
        groups = []
        student = [p for p in self.nets["student"].parameters() if p.requires_grad]
        if student and not self.cfg.student.freeze:
            groups.append({"params": student, "lr": self.cfg.loop.lr})
        affine = [p for p in self.nets["head"].parameters() if p.requires_grad]
        if affine:
            groups.append({"params": affine, "lr": self.cfg.norm.affine_lr})
        return groups

    def frame_keys(self, batch, *, every_frame: bool = False) -> list[tuple[int, int]] | None:
        """``(sequence_id, frame index)`` of the batch's target frames, or of every frame of its
        snippets in ``images.reshape(B * S)`` order (snippets t - k, t, t + k, k = ``data.frame_step``);
        None for a batch without frame indices."""
        if "sequence_id" not in batch or "index" not in batch:
            return None
        targets = list(zip(batch["sequence_id"].tolist(), batch["index"].tolist(), strict=True))
        if not every_frame:
            return targets
        step, S = self.cfg.data.frame_step, batch["images"].shape[1]
        return [(sid, i + (j - self.ref) * step) for sid, i in targets for j in range(S)]

    def student_inverse(self, images: torch.Tensor, size: tuple[int, int], *, grad: bool = True,
                        gt_depth_m: torch.Tensor | None = None,
                        keys: list[tuple[int, int]] | None = None) -> torch.Tensor:
        """(B, 3, H, W) -> the student's relative inverse depth upsampled to (B, 1, H, W)
        (``gt_depth_m`` (B, 1, H, W) metres: for an oracle student). A frozen student's outputs
        are kept per frame under ``keys`` (:meth:`frame_keys`; see :class:`FrameCache`)."""
        student = self.nets["student"]
        grad = grad and not self.cfg.student.freeze
        if self.cfg.student.freeze:
            student.eval()  # frozen: batch-norm statistics stay as loaded
            kept = self.student_cache.lookup(keys)
            if kept is not None:
                return kept
        with torch.set_grad_enabled(grad and torch.is_grad_enabled()):
            s = relative_inverse(student, images, student_size(self.cfg, student, size), gt_depth_m=gt_depth_m)
            s = resize_images(s, size) if tuple(s.shape[-2:]) != size else s
        if self.cfg.student.freeze:
            self.student_cache.keep(keys, s)
        return s

    def teacher_inverse(self, batch, size: tuple[int, int]) -> torch.Tensor:
        """The frozen teacher's output for the batch's target frames at ``size``: (B, 1, H, W),
        kept per frame (see :class:`FrameCache`)."""
        keys = self.frame_keys(batch)
        kept = self.teacher_cache.lookup(keys)
        if kept is not None:
            return kept
        with torch.no_grad():
            t_out = relative_inverse(self.teacher, batch["images"][:, self.ref], self.cfg.teacher.size,
                                     gt_depth_m=batch.get("depth_m"))
            t_out = resize_images(t_out, size)
        self.teacher_cache.keep(keys, t_out)
        return t_out

    def training_step(self, batch, step):
        cfg, lw, ref = self.cfg, self.cfg.loss, self.ref
        images = batch["images"]  # (B, S, 3, H, W)
        B, S, _, H, W = images.shape
        K = batch["K"]
        T_src_tgt = relative_poses(batch["T_world_cam"], ref)
        warm = step < cfg.norm.warmup_steps and cfg.norm.learn_affine
        need_sources = lw.w_c > 0
        frames = images.reshape(B * S, 3, H, W) if need_sources else images[:, ref]
        s = self.student_inverse(frames, (H, W), grad=not warm, gt_depth_m=batch.get("depth_m"),
                                 keys=self.frame_keys(batch, every_frame=need_sources))
        d_tilde, disp, depth = self.nets["head"](s)
        if need_sources:
            d_tilde, disp, depth = (x.reshape(B, S, 1, H, W) for x in (d_tilde, disp, depth))
            depth_src = [depth[:, j] for j in range(S) if j != ref]
            d_tilde, disp, depth = d_tilde[:, ref], disp[:, ref], depth[:, ref]
        reproj = photometric_terms(images, ref, depth, T_src_tgt, K, automask=lw.automask, alpha=lw.alpha,
                                    grey=is_grey(batch), every_pixel=lw.every_pixel)
        out = {"photo": reproj.loss}
        total = lw.w_photo * reproj.loss
        if warm:
            out["loss"] = total
            return out
        if lw.w_sm > 0:
            out["smooth"] = edge_aware_smoothness(disp, images[:, ref])
            total = total + lw.w_sm * out["smooth"]
        if lw.w_d > 0 and self.teacher is not None:
            t_out = self.teacher_inverse(batch, (H, W))
            mine = d_tilde if cfg.teacher.space == "inverse" else depth
            out["distill"] = ssi_distillation_loss(mine, t_out, t_out > 0, trim=lw.ssi_trim, w_reg=lw.w_reg)
            total = total + lw.w_d * out["distill"]
        if lw.w_c > 0:
            # in metres, L_c would be dominated by (and explode on) depths beyond the range, where the
            # head's soft continuation lets them go: it compares depths clipped to the range
            clip = (cfg.min_depth_m, cfg.max_depth_m)
            out["consistency"] = consistency_term(depth.clamp(*clip), [d.clamp(*clip) for d in depth_src], T_src_tgt,
                                                  K, reproj.automask, mode=lw.c_mode)
            total = total + lw.w_c * out["consistency"]
        out["loss"] = total
        head = unwrap(self.nets["head"])
        out["scale_a"], out["shift_b"] = head.a.detach().clone(), head.b.detach().clone()
        return out


def student_size(cfg: SelfTuneConfig, student: nn.Module, working: tuple[int, int]) -> tuple[int, int]:
    """The student's input size: ``student.size``, the working size for an oracle."""
    return tuple(working) if needs_gt_depth(student) else tuple(cfg.student.size)


@torch.no_grad()
def student_statistics(student: nn.Module, cfg: SelfTuneConfig, train_paths) -> tuple[float, float]:
    """Robust min and max (``norm.low_q``, ``norm.high_q`` quantiles) of the student's output over
    ``norm.stat_frames`` training frames spread over the training sequences."""
    from depthbench.datasets.loader import SnippetDataset

    oracle = needs_gt_depth(student)
    ds = SnippetDataset(train_paths, offsets=(0,), size=cfg.data.resize, with_depth=oracle)
    idx = np.linspace(0, len(ds) - 1, min(cfg.norm.stat_frames, len(ds))).round().astype(int)
    student.eval()
    device = next((p.device for p in student.parameters()), torch.device("cpu"))
    values = []
    for k in idx:
        item = ds[int(k)]
        img = item["images"].to(device)
        gt = item["depth_m"][None].to(device) if oracle and "depth_m" in item else None
        size = student_size(cfg, student, tuple(img.shape[-2:]))
        values.append(relative_inverse(student, img, size, gt_depth_m=gt).flatten().cpu())
    v = torch.cat(values).double()
    lo, hi = torch.quantile(v, cfg.norm.low_q).item(), torch.quantile(v, cfg.norm.high_q).item()
    if not hi > lo:
        hi = lo + 1.0  # a constant (untrained) network: any span serves
    return lo, hi


def _search_head(task: _SelfTuneTask, train, cfg: SelfTuneConfig, device) -> dict:
    """Grid search of the head's affine on ``norm.search_frames`` training snippets (network
    frozen, L_photo only): see :func:`~depthbench.methods.selfsup.search_head_affine`."""
    from torch.utils.data import default_collate

    n = min(cfg.norm.search_frames, len(train))
    idx = np.linspace(0, len(train) - 1, n).round().astype(int)
    head, lw = task.nets["head"], cfg.loss
    batches = []
    with torch.no_grad():
        for start in range(0, n, cfg.loop.batch_size):
            batch = default_collate([train[int(k)] for k in idx[start:start + cfg.loop.batch_size]])
            batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            images = batch["images"]
            H, W = images.shape[-2:]
            # a frozen student's outputs are kept only from batches of the training batch size
            full = images.shape[0] == cfg.loop.batch_size
            s = task.student_inverse(images[:, task.ref], (H, W), grad=False, gt_depth_m=batch.get("depth_m"),
                                     keys=task.frame_keys(batch) if full else None)
            batch["d_tilde"] = head.normalise(s)
            batch["T_src_tgt"] = relative_poses(batch["T_world_cam"], task.ref)
            # what does not depend on depth is computed once for all the grid's points
            batch["photo_ref"] = photometric_reference(images, task.ref, automask=lw.automask, alpha=lw.alpha,
                                                       grey=is_grey(batch))
            batches.append(batch)

    def photometric(batch, depth_m):
        return photometric_terms(batch["images"], task.ref, depth_m, batch["T_src_tgt"], batch["K"],
                                 automask=lw.automask, alpha=lw.alpha, grey=is_grey(batch),
                                 every_pixel=lw.every_pixel, reference=batch["photo_ref"]).loss

    return search_head_affine(head, batches, photometric)


class SelfTune(Method):
    """The SelfTune method plug-in."""

    name = "selftune"
    config_class = SelfTuneConfig
    ablations = ABLATIONS
    trains = True

    def build(self, cfg: SelfTuneConfig):
        """Student, metric head and (frozen) teacher, untrained statistics (on the CPU)."""
        if cfg.student.space != "inverse":
            raise ConfigError("the SelfTune student must predict inverse depth (student.space=inverse)")
        student = load_network(cfg.student.network, cfg.student.checkpoint, cfg.student.args,
                               key="student.checkpoint", space="inverse")
        if needs_gt_depth(student) and cfg.loss.w_c > 0:
            raise ConfigError("an oracle student reads the target frame's GT depth only: set loss.w_c=0")
        if cfg.student.freeze:
            for p in student.parameters():
                p.requires_grad_(False)
        head = MetricHead(cfg.min_depth_m, cfg.max_depth_m, per_image=cfg.norm.mode == "per-image",
                          learn_affine=cfg.norm.learn_affine, parametrisation=cfg.norm.head)
        teacher = None
        if cfg.loss.w_d > 0:
            teacher = load_network(cfg.teacher.network, cfg.teacher.checkpoint, cfg.teacher.args,
                                   key="teacher.checkpoint", space=cfg.teacher.space).eval()
            for p in teacher.parameters():
                p.requires_grad_(False)
        return student, head, teacher

    def run(self, cfg: SelfTuneConfig, run_dir: Path, *, resume: bool = False, progress: bool = True,
            preset: str | None = None) -> dict:
        from depthbench.methods import ladder
        from depthbench.methods.base import train_and_evaluate
        from depthbench.methods.device import amp_dtype, autocast_module
        from depthbench.methods.training import dist_context

        data = self.preamble(cfg)
        device = dist_context(cfg.loop.device).device
        student, head, teacher = self.build(cfg)
        student.to(device)
        oracle_student = needs_gt_depth(student)
        oracle_teacher = teacher is not None and needs_gt_depth(teacher)
        if cfg.norm.mode == "frozen":
            head.set_statistics(*student_statistics(student, cfg, data.train))
        if teacher is not None:  # frozen, not one of the task's modules: placed here
            teacher = autocast_module(teacher.to(device), amp_dtype(cfg.loop.amp, device), device)
        train = training_set(data, cfg.data, with_depth=oracle_student or oracle_teacher,
                             cache_mb=cfg.loop.cache_mb)
        task = _SelfTuneTask(cfg, student, head, teacher, ref=1)
        fixed: dict = {}
        if cfg.norm.search and cfg.norm.learn_affine and not resume:
            fixed["head_search"] = _search_head(task, train, cfg, device)
        if teacher is not None:
            fixed["teacher_quality"] = ladder.relative_quality(teacher, data.test, cfg.data.resize, cfg.teacher.size,
                                                                space=cfg.teacher.space, device=device)
        for key, paths in (("pose_scale_vs_gt", data.test), ("pose_scale_vs_gt_train", data.train)):
            pose_scale = ladder.pose_scale_vs_gt(paths, data.pose_source)
            if pose_scale is not None:
                fixed[key] = pose_scale
        if cfg.measure_scale_limit:
            for key, paths in (("scale_limit", data.test), ("scale_limit_train", data.train)):
                fixed[key] = ladder.photometric_scale_limit(
                    paths, cfg.data.resize, data.pose_source, frame_step=cfg.data.frame_step, alpha=cfg.loss.alpha,
                    every_pixel=cfg.loss.every_pixel)

        def extra():
            oracles = {role: net_cfg.network for role, net_cfg, used in
                       (("student", cfg.student, oracle_student), ("teacher", cfg.teacher, oracle_teacher)) if used}
            return {"losses": {"photo": cfg.loss.w_photo > 0, "d": cfg.loss.w_d > 0, "c": cfg.loss.w_c > 0},
                    "from_scratch": not cfg.student.checkpoint and not oracle_student,
                    "teacher_space": cfg.teacher.space, "student_frozen": cfg.student.freeze,
                    "normalisation": {"mode": cfg.norm.mode, **head.describe()},
                    **({"oracle": oracles} if oracles else {}),
                    **({"ladder": ladder.rung_of(cfg.ablation)} if ladder.rung_of(cfg.ablation) else {}),
                    **fixed}

        return train_and_evaluate(method=self.name, cfg=cfg, run_dir=run_dir, data=data, task=task, train_set=train,
                                  predictor=lambda: self.predictor(student, head, cfg), ablation=cfg.ablation,
                                  scalings=tuple(cfg.scalings), extra=extra, resume=resume, progress=progress,
                                  preset=preset, depth_range=(cfg.min_depth_m, cfg.max_depth_m),
                                  oracle_depth=oracle_student)

    @staticmethod
    def predictor(student: nn.Module, head: MetricHead, cfg: SelfTuneConfig):
        """The trained model as a predictor: (images, K, extras) -> (B, h, w) metric depth, within
        [min_depth_m, max_depth_m] (an oracle student reads ``extras["depth_m"]``)."""

        @torch.no_grad()
        def predict(images: torch.Tensor, K: torch.Tensor, extras: dict) -> torch.Tensor:
            size = student_size(cfg, student, tuple(images.shape[-2:]))
            s = relative_inverse(student, images, size, gt_depth_m=extras.get("depth_m"))
            s = resize_images(s, tuple(images.shape[-2:]))
            return head(s, clamp=True)[2][:, 0]

        return predict

    @classmethod
    def load_predictor(cls, run_dir: Path, *, device: str = "cpu"):
        """Rebuild a finished run's predictor from its config and checkpoint (``depthbench predict``).

        The predictor runs on ``device`` (a device spec; give it its inputs there).
        """
        from depthbench.core.errors import InputError
        from depthbench.methods.base import load_run_config
        from depthbench.methods.device import resolve_device
        from depthbench.methods.networks.registry import is_oracle
        from depthbench.methods.training import load_modules

        cfg = load_run_config(cls, run_dir)
        if is_oracle(cfg.student.network):
            raise InputError(run_dir, "is an oracle run (its student reads GT depth): it predicts only in its own "
                                      "evaluation")
        student = load_network(cfg.student.network, cfg.student.checkpoint, cfg.student.args,
                               key="student.checkpoint")  # the same architecture; the run's weights follow
        from depthbench.core.config import read_yaml

        saved_norm = read_yaml(Path(run_dir) / "config.yaml").get("norm") or {}
        # runs written before the head had a choice used the paper's sigma head
        parametrisation = cfg.norm.head if "head" in saved_norm else "sigma"
        head = MetricHead(cfg.min_depth_m, cfg.max_depth_m, per_image=cfg.norm.mode == "per-image",
                          parametrisation=parametrisation)
        load_modules(run_dir, {"student": student, "head": head})
        dev = resolve_device(device)
        return cls.predictor(student.to(dev).eval(), head.to(dev).eval(), cfg), cfg
