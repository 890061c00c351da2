"""The one small training loop every method shares.

A method supplies a :class:`TrainTask` (its modules, its parameter groups and a
``training_step(batch) -> {"loss": total, term: value, ...}``); :func:`fit` does the rest:
seeded data order, Adam + StepLR, a progress bar showing the loss terms, training curves in the
run directory, a checkpoint after every epoch, ``resume`` to continue an interrupted run to the
same result, and DistributedDataParallel when started by ``torchrun`` (gloo on CPU, nccl on GPU).
Its parts are separate functions: :func:`build_optimizer`, :func:`save_checkpoint` /
:func:`load_checkpoint` and :func:`train_step` (one optimisation step, with the non-finite skip
agreed across ranks).

Device and precision are explicit: ``loop.device`` and ``loop.amp``
(:mod:`depthbench.methods.device`); mixed precision applies to the forward passes of the task's
modules, not to the losses and geometry computed from their outputs; fp16 uses a gradient scaler.

Determinism: the data order of epoch ``e`` depends only on ``(seed, e)``; worker processes are
seeded from it; the RNG states are checkpointed. On CPU a resumed run reproduces the
uninterrupted one exactly.

The run checkpoint holds only tensors and plain Python data (the numpy and Python RNG states
are stored as lists and tensors), and is read with ``weights_only=True``
(:func:`~depthbench.methods.networks.checkpoint.read_checkpoint`): a crafted ``checkpoint.pt``
in a run folder is refused, never executed.
"""

from __future__ import annotations

import os
import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler

from depthbench.core.errors import InputError
from depthbench.core.heap import set_heap_policy
from depthbench.core.io import atomic_path
from depthbench.methods.device import AMP_MODES, Autocast, amp_dtype, autocast_module, check_device, resolve_device

__all__ = ["LoopConfig", "TrainTask", "fit", "seed_everything", "DistContext", "dist_context", "CHECKPOINT_NAME",
           "load_modules", "unwrap", "NetworkTask", "build_optimizer", "save_checkpoint", "load_checkpoint",
           "train_step", "all_ranks_agree", "FP16_OVERFLOW"]

CHECKPOINT_NAME = "checkpoint.pt"


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the shared loop (part of every method's config under ``loop``).

    Attributes:
        epochs: passes over the training set.
        batch_size: frames per step (per process under DDP).
        lr: Adam learning rate.
        lr_step_epochs: StepLR period in epochs (0 = constant).
        lr_gamma: StepLR factor.
        max_steps_per_epoch: cap on steps per epoch (0 = the whole set), for quick presets.
        num_workers: DataLoader worker processes.
        log_every: steps between logged curve rows.
        seed: seeds the data order, initialisation and augmentation.
        grad_clip: max gradient norm (0 = none).
        device: ``auto`` (CUDA when available, else CPU), ``cpu``, ``cuda`` or ``cuda:N``.
        amp: mixed precision of the networks' forward passes: ``off``, ``bf16``, ``fp16`` or
            ``auto`` (bf16 on a GPU that supports it, off on a CPU).
        cache_mb: MiB (per process) for each cache of what every epoch would compute again the
            same: the training frames as read and resized, and a frozen teacher's outputs
            (SelfTune); 0 keeps nothing.
    """

    epochs: int = 1
    batch_size: int = 8
    lr: float = 1e-4
    lr_step_epochs: int = 0
    lr_gamma: float = 0.1
    max_steps_per_epoch: int = 0
    num_workers: int = 0
    log_every: int = 10
    seed: int = 0
    grad_clip: float = 0.0
    device: str = "auto"
    amp: str = "off"
    cache_mb: int = 1024

    def __post_init__(self):
        for name in ("epochs", "batch_size", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if self.cache_mb < 0:
            raise ValueError(f"cache_mb must be >= 0, got {self.cache_mb}")
        check_device(self.device, "loop.device")
        if self.amp not in AMP_MODES:
            raise ValueError(f"loop.amp must be one of {', '.join(AMP_MODES)}, got {self.amp!r}")


class TrainTask(Protocol):
    """What a method gives the loop."""

    def modules(self) -> dict[str, nn.Module]:
        """Named modules whose state is checkpointed (trainable or not).

        Return the very dict the task reads its modules from in ``training_step``: under DDP the
        loop replaces the trainable entries in place by their ``DistributedDataParallel``
        wrappers, so gradients are synchronised without the task knowing, and puts the modules
        themselves back when it returns.
        """

    def param_groups(self) -> list[dict]:
        """Adam parameter groups (``{"params": [...], "lr": ...}``); may change with the epoch."""

    def training_step(self, batch: dict[str, torch.Tensor], step: int) -> dict[str, torch.Tensor]:
        """Losses of one batch: ``"loss"`` (the total, differentiated) and any logged terms."""


class NetworkTask:
    """A :class:`TrainTask` that trains one network (``self.nets["network"]``) with one Adam group;
    subclasses write ``training_step``."""

    def __init__(self, cfg, net: nn.Module):
        self.cfg = cfg
        self.nets = {"network": net}

    def modules(self) -> dict[str, nn.Module]:
        return self.nets

    def param_groups(self) -> list[dict]:
        return [{"params": [p for p in self.nets["network"].parameters() if p.requires_grad]}]


def unwrap(module: nn.Module) -> nn.Module:
    """The module inside DistributedDataParallel and :class:`Autocast` wrappers (the module itself otherwise)."""
    while isinstance(module, (nn.parallel.DistributedDataParallel, Autocast)):
        module = module.module
    return module


def seed_everything(seed: int) -> None:
    """Seed Python, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


@dataclass
class DistContext:
    """Where this process stands under ``torchrun`` (world size 1 when not distributed)."""

    rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def dist_context(device: str = "auto") -> DistContext:
    """Initialise torch.distributed from the ``torchrun`` environment, once (gloo on CPU, nccl on GPU).

    Args:
        device: the device spec (:func:`resolve_device`); under ``torchrun`` a GPU spec selects
            the process's ``LOCAL_RANK`` GPU.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext(device=resolve_device(device))
    import torch.distributed as dist

    rank = int(os.environ["RANK"])
    local = int(os.environ.get("LOCAL_RANK", "0"))
    dev = resolve_device(device, local_rank=local)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    return DistContext(rank, world, dev)


class _EpochSampler(Sampler):
    """A permutation of the dataset that depends only on (seed, epoch)."""

    def __init__(self, n: int, seed: int):
        self.n, self.seed, self.epoch = n, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        return iter(torch.randperm(self.n, generator=g).tolist())

    def __len__(self) -> int:
        return self.n


def _worker_init(worker_id: int) -> None:
    info = torch.utils.data.get_worker_info()
    base = info.seed % 2**32 if info is not None else worker_id
    np.random.seed(base)
    random.seed(base)


def _rng_state() -> dict:
    """The torch, numpy and Python RNG states as tensors and plain data (safe to load)."""
    kind, key, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    return {"rng_torch": torch.get_rng_state(),
            "rng_numpy": {"kind": str(kind), "key": torch.from_numpy(key.astype(np.int64)), "pos": int(pos),
                          "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
            "rng_python": {"version": int(version), "internal": [int(v) for v in internal],
                           "gauss_next": gauss_next}}


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["rng_torch"])
    n = state["rng_numpy"]
    np.random.set_state((n["kind"], n["key"].cpu().numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    py = state["rng_python"]
    random.setstate((py["version"], tuple(py["internal"]), py["gauss_next"]))


def _read_run_checkpoint(path: Path, map_location) -> dict:
    from depthbench.methods.networks.checkpoint import read_checkpoint

    state = read_checkpoint(path, map_location=map_location, what="run checkpoint")
    if not isinstance(state, dict) or not isinstance(state.get("modules"), dict):
        raise InputError(path, "not a depthbench run checkpoint (no 'modules' state)")
    return state


def _load_module_states(path: Path, state: dict, modules: dict[str, nn.Module]) -> None:
    for name, module in modules.items():
        if name not in state["modules"]:
            raise InputError(path, f"run checkpoint has no module {name!r} (has: {', '.join(state['modules'])})")
        try:
            module.load_state_dict(state["modules"][name])
        except (RuntimeError, TypeError, AttributeError) as exc:
            detail = " ".join(str(exc).split())[:200]
            raise InputError(path, f"module {name!r} does not match this run's network ({detail})") from None


def _to(batch: dict, device: torch.device) -> dict:
    return {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}


def build_optimizer(task: TrainTask, config: LoopConfig):
    """Adam over ``task.param_groups()`` and, when ``config.lr_step_epochs`` > 0, a StepLR schedule.

    Returns:
        (optimizer, scheduler or None).
    """
    optimizer = torch.optim.Adam(task.param_groups(), lr=config.lr)
    scheduler = (torch.optim.lr_scheduler.StepLR(optimizer, config.lr_step_epochs, config.lr_gamma)
                 if config.lr_step_epochs > 0 else None)
    return optimizer, scheduler


def save_checkpoint(path: Path, *, modules: dict[str, nn.Module], optimizer, scheduler, task, epoch: int,
                    step: int) -> None:
    """Write the state after ``epoch`` (modules, optimiser, schedule, task extras, RNGs) atomically,
    as tensors and plain data only (so that :func:`load_checkpoint` reads it with ``weights_only``)."""
    state = {
        "modules": {k: m.state_dict() for k, m in modules.items()},
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "task": task.extra_state() if hasattr(task, "extra_state") else {},
        "epoch": epoch,
        "step": step,
        **_rng_state(),
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: Path, *, modules: dict[str, nn.Module], optimizer, scheduler, task,
                    device: torch.device) -> tuple[int, int]:
    """Restore what :func:`save_checkpoint` wrote; returns (first epoch to run, global step).

    Raises:
        InputError (one line naming the file): no checkpoint; one that is unsafe or corrupt
            (:func:`~depthbench.methods.networks.checkpoint.read_checkpoint`), of another network,
            incomplete or of an earlier format.
    """
    if not path.exists():
        raise InputError(path, "no checkpoint to resume from")
    state = _read_run_checkpoint(path, device)
    _load_module_states(path, state, modules)
    try:
        optimizer.load_state_dict(state["optimizer"])
        if scheduler is not None and state.get("scheduler") is not None:
            scheduler.load_state_dict(state["scheduler"])
        if hasattr(task, "load_extra_state"):
            task.load_extra_state(state.get("task", {}))
        start_epoch, step = int(state["epoch"]) + 1, int(state["step"])
        state["rng_torch"] = state["rng_torch"].cpu()
        _set_rng_state(state)
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
        raise InputError(path, f"run checkpoint is incomplete or from another version "
                               f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None
    return start_epoch, step


def finish_distributed(ctx: DistContext) -> None:
    """End a ``torchrun`` process's part: every rank waits for the others, then the process group
    is destroyed (nothing when not distributed).

    The loop's ``DistributedDataParallel`` wrappers must be gone first (:func:`fit` drops them
    when it returns; the garbage collector frees the reference cycles of their hooks here). With a
    wrapper alive past ``destroy_process_group``, a process that had skipped a backward (a
    non-finite batch) aborted at exit in about one run of twenty ("terminate called without an
    active exception", exit -6), after its results were written.
    """
    if not ctx.distributed:
        return
    import gc

    import torch.distributed as dist

    gc.collect()
    dist.barrier()
    dist.destroy_process_group()


def all_ranks_agree(flag: bool, ctx: DistContext) -> bool:
    """True only if ``flag`` is True on every rank (an all-reduce of the flag, MIN); ``flag`` itself
    when not distributed. Every rank must call it at the same point."""
    if not ctx.distributed:
        return flag
    import torch.distributed as dist

    t = torch.tensor([1.0 if flag else 0.0], device=ctx.device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item() > 0.5)


#: What :func:`train_step` returns for a batch skipped because fp16 gradients overflowed.
FP16_OVERFLOW = "fp16-overflow"


def train_step(task: TrainTask, batch: dict, step: int, optimizer, config: LoopConfig,
               ctx: DistContext, scaler: torch.amp.GradScaler | None = None) -> dict[str, float] | str | None:
    """One optimisation step: losses, backward, gradient clipping, update.

    A batch whose loss or gradient norm is not finite on *any* rank is skipped by every rank (the
    flags are all-reduced before ``backward`` and before the update), so no rank waits in an
    all-reduce that the others never enter. With an enabled fp16 ``scaler`` the loss is scaled
    for backward; a non-finite gradient while the scale is above 1 is an overflow: the scaler
    lowers its scale and the batch is skipped without counting as non-finite.

    Returns:
        the logged values (``{"loss": ..., term: ...}`` as floats); :data:`FP16_OVERFLOW`; or None
        if the batch was skipped as non-finite.
    """
    losses = task.training_step(_to(batch, ctx.device), step)
    loss = losses["loss"]
    optimizer.zero_grad(set_to_none=True)
    if not all_ranks_agree(bool(torch.isfinite(loss)), ctx):
        return None
    scaling = scaler is not None and scaler.is_enabled()
    (scaler.scale(loss) if scaling else loss).backward()
    if scaling:
        scaler.unscale_(optimizer)
    params = [p for g in optimizer.param_groups for p in g["params"]]
    max_norm = config.grad_clip if config.grad_clip > 0 else float("inf")
    norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
    if not all_ranks_agree(bool(torch.isfinite(norm)), ctx):
        optimizer.zero_grad(set_to_none=True)
        if scaling:
            overflow = scaler.get_scale() > 1.0  # at scale 1 a non-finite gradient is a real one
            scaler.update()
            if overflow:
                return FP16_OVERFLOW
        return None
    if scaling:
        scaler.step(optimizer)
        scaler.update()
    else:
        optimizer.step()
    return {name: float(v.detach()) if torch.is_tensor(v) else float(v) for name, v in losses.items()}


def fit(
    task: TrainTask,
    dataset: Dataset,
    config: LoopConfig,
    run_dir: str | os.PathLike,
    *,
    run_writer=None,
    resume: bool = False,
    progress: bool = True,
    ctx: DistContext | None = None,
    on_epoch_end: Callable[[int], None] | None = None,
    wrap_ddp: bool = True,
) -> dict[str, Any]:
    """Train ``task`` on ``dataset``; returns ``{"epochs": E, "steps": S, "last": {term: value},
    "skipped_non_finite": n}``.

    Args:
        task: the method's :class:`TrainTask`.
        dataset: yields dicts of tensors (see ``depthbench.datasets.loader``).
        config: loop settings.
        run_dir: where ``checkpoint.pt`` is written after each epoch.
        run_writer: a ``depthbench.core.runs.RunWriter`` receiving curve rows (rank 0 only).
        resume: continue from ``run_dir/checkpoint.pt`` (missing checkpoint: an error).
        ctx: the distributed context (default: from the environment).
        on_epoch_end: called with the finished epoch index (e.g. to validate).
    """
    from tqdm import tqdm

    ctx = ctx or dist_context(config.device)
    # the steps allocate the same large activations again and again: freed blocks serve the next
    # step instead of fresh, page-faulted memory maps (the same values; depthbench.core.heap)
    set_heap_policy("reuse")
    run_dir = Path(run_dir)
    ckpt_path = run_dir / CHECKPOINT_NAME
    if len(dataset) == 0:
        raise InputError(None, "the training set is empty (no frame has its neighbours and poses)")
    nets = task.modules()
    for m in nets.values():
        m.to(ctx.device)
    modules = dict(nets)  # the unwrapped modules, for checkpoints
    if ctx.distributed and wrap_ddp:
        for k, m in modules.items():
            if any(p.requires_grad for p in m.parameters()):
                nets[k] = nn.parallel.DistributedDataParallel(
                    m, device_ids=[ctx.device] if ctx.device.type == "cuda" else None)
    precision = amp_dtype(config.amp, ctx.device)
    for k in nets:
        nets[k] = autocast_module(nets[k], precision, ctx.device)
    # fp16 gradients underflow without loss scaling (bf16 has float32's range and needs none)
    scaler = torch.amp.GradScaler(ctx.device.type, enabled=precision == torch.float16)
    optimizer, scheduler = build_optimizer(task, config)

    if ctx.distributed:
        sampler: Sampler = DistributedSampler(dataset, num_replicas=ctx.world_size, rank=ctx.rank,
                                              shuffle=True, seed=config.seed, drop_last=True)
    else:
        sampler = _EpochSampler(len(dataset), config.seed)
    # workers that keep a frame cache (SnippetDataset's cache_mb) live for the whole run, so that
    # what they kept serves the later epochs
    keeps = config.num_workers > 0 and getattr(dataset, "cache_bytes", 0) > 0
    loader = DataLoader(dataset, batch_size=config.batch_size, sampler=sampler,
                        drop_last=len(dataset) >= config.batch_size,
                        num_workers=config.num_workers, worker_init_fn=_worker_init,
                        persistent_workers=keeps, pin_memory=ctx.device.type == "cuda")

    start_epoch, step = 0, 0
    if resume:
        start_epoch, step = load_checkpoint(ckpt_path, modules=modules, optimizer=optimizer, scheduler=scheduler,
                                            task=task, device=ctx.device)
        if run_writer is not None:
            run_writer.truncate_curves(step)  # drop rows logged after the checkpoint

    last: dict[str, float] = {}
    skipped = 0
    steps_per_epoch = len(loader) if config.max_steps_per_epoch <= 0 else min(len(loader), config.max_steps_per_epoch)
    try:
        for epoch in range(start_epoch, config.epochs):
            sampler.set_epoch(epoch)
            for m in modules.values():
                m.train(any(p.requires_grad for p in m.parameters()))
            if hasattr(task, "on_epoch_start"):
                task.on_epoch_start(epoch)
            bar = tqdm(total=steps_per_epoch, desc=f"epoch {epoch + 1}/{config.epochs}", unit="step",
                       disable=not (progress and ctx.is_main), leave=False)
            for k, batch in enumerate(loader):
                if k >= steps_per_epoch:
                    break
                values = train_step(task, batch, step, optimizer, config, ctx, scaler)
                if values == FP16_OVERFLOW:
                    # the scaler lowered its scale: the batch is skipped, not counted
                    step += 1
                    bar.update()
                    continue
                if values is None:
                    # a batch with a non-finite loss or gradient (on any rank) is skipped and counted; a
                    # run where it keeps happening fails
                    skipped += 1
                    if skipped > max(3, steps_per_epoch // 10):
                        raise FloatingPointError(f"non-finite loss or gradient at step {step} "
                                                 f"({skipped} batches skipped)")
                    step += 1
                    bar.update()
                    continue
                last = values
                if ctx.is_main and run_writer is not None and step % config.log_every == 0:
                    run_writer.append_curve(step, epoch=epoch, lr=optimizer.param_groups[0]["lr"],
                                            **{("total" if n == "loss" else n): v for n, v in last.items()})
                bar.set_postfix({n: f"{v:.4f}" for n, v in last.items()}, refresh=False)
                bar.update()
                step += 1
            bar.close()
            if scheduler is not None:
                scheduler.step()
            if ctx.is_main:
                save_checkpoint(ckpt_path, modules=modules, optimizer=optimizer, scheduler=scheduler, task=task,
                                epoch=epoch, step=step)
                if run_writer is not None:
                    run_writer.flush_curves()
            if on_epoch_end is not None:
                on_epoch_end(epoch)
    finally:
        # the task gets its own modules back: the wrappers (and DDP's hooks on the process group)
        # live for the run only; predictors and checkpoints use the modules themselves
        nets.update(modules)
    return {"epochs": config.epochs, "steps": step, "last": last, "skipped_non_finite": skipped}


def load_modules(run_dir: str | os.PathLike, modules: dict[str, nn.Module]) -> None:
    """Load the modules' weights from a run's last checkpoint (``checkpoint.pt``)."""
    path = Path(run_dir) / CHECKPOINT_NAME
    if not path.exists():
        raise InputError(path, "no checkpoint in the run directory")
    _load_module_states(path, _read_run_checkpoint(path, "cpu"), modules)
