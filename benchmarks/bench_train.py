"""SelfTune's training step against the network passes it cannot avoid, all in one run.

Measures, at the ``cpu`` preset's sizes (working size 128 x 192, student input 64 x 96, teacher
input 128 x 192, batch 4, snippets t-1, t, t+1) or the paper's with ``--paper``:

- the full SelfTune step (data already in memory: warps, losses, optimiser included);
- the unavoidable network passes alone: teacher forward on the target frames, student forward
  and backward on the frames L_c needs (all three);
- a Monodepth2-style step with the same student, size and batch (photometric + smoothness only);
- the SelfTune step of a later epoch, the frozen teacher's outputs kept (``loop.cache_mb``), against
  the passes it cannot avoid then (the student's forward and backward);
- student inference frames/s at 256 x 384.

Target: the SelfTune step within 1.25x of its unavoidable network passes. The process runs under
the ``reuse`` heap policy, as the training loop does (:mod:`depthbench.core.heap`).

On a GPU, ``--paper --device cuda`` gives the step time of the paper preset (MiDaS v2.1 small
and large at their official sizes; random weights, which cost the same), ``--amp bf16`` with
the networks' forward passes in mixed precision as ``loop.amp`` does.

    python benchmarks/bench_train.py [--steps 10] [--rounds 5] [--paper] [--device cuda] [--amp bf16]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from depthbench.core.errors import DepthbenchError
from depthbench.core.heap import set_heap_policy
from depthbench.methods.base import build_config
from depthbench.methods.device import AMP_MODES, amp_dtype, autocast_module, resolve_device
from depthbench.methods.networks import build_network
from depthbench.methods.selfsup import MetricHead, load_network, resize_images
from depthbench.methods.selftune import SelfTune, _SelfTuneTask


def synthetic_batch(B: int, H: int, W: int, seed: int = 0, grey: bool = True) -> dict:
    """A batch shaped like SnippetDataset's: images (B, 3, 3, H, W), K, T_world_cam (B, 3, 4, 4);
    ``grey`` as EuRoC's (one channel replicated to three)."""
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(B, 3, 1 if grey else 3, H, W, generator=g).expand(-1, -1, 3, -1, -1).contiguous()
    K = torch.tensor([[0.6 * W, 0, (W - 1) / 2], [0, 0.6 * W, (H - 1) / 2], [0, 0, 1.0]]).expand(B, 3, 3).clone()
    T = torch.eye(4).expand(B, 3, 4, 4).clone()
    T[:, 0, 0, 3], T[:, 2, 0, 3] = -0.05, 0.05
    return {"images": images, "K": K, "T_world_cam": T, "grey": torch.full((B,), grey)}


def timed(fn, steps: int, device: torch.device = torch.device("cpu")) -> float:
    fn()  # warm-up (allocations, oneDNN primitives, cuDNN algorithms)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    sync()
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    sync()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="steps per timing")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds of the three timings")
    parser.add_argument("--paper", action="store_true", help="the paper preset's sizes (slow on a CPU)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto")
    parser.add_argument("--amp", default="off", choices=AMP_MODES, help="mixed precision of the networks")
    args = parser.parse_args()
    set_heap_policy("reuse")  # as the training loop sets it (depthbench.core.heap)
    device = resolve_device(args.device)
    preset = "paper" if args.paper else "cpu"
    cfg = build_config(SelfTune, preset=preset, overrides=["student.checkpoint=", "teacher.checkpoint=",
                                                           "norm.warmup_steps=0"])
    H, W = cfg.data.size
    B = cfg.loop.batch_size
    torch.manual_seed(0)
    student = build_network(cfg.student.network)
    try:  # the release teacher's architecture where it exists, else the registry default
        teacher = load_network(cfg.teacher.network, "release:teacher").eval()
    except DepthbenchError:
        teacher = build_network(cfg.teacher.network).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    precision = amp_dtype(args.amp, device)
    student, teacher = student.to(device), autocast_module(teacher.to(device), precision, device)
    head = MetricHead(cfg.min_depth_m, cfg.max_depth_m).to(device)
    task = _SelfTuneTask(cfg, student, head, teacher, ref=1)
    task.nets["student"] = autocast_module(student, precision, device)  # as the loop does
    batch = {k: v.to(device) for k, v in synthetic_batch(B, H, W).items()}
    params = [p for g in task.param_groups() for p in g["params"]]
    opt = torch.optim.Adam(params, lr=1e-4)

    def selftune_step():
        loss = task.training_step(batch, step=10**6)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    frames = batch["images"].reshape(B * 3, 3, H, W)

    def network_passes():
        with torch.no_grad():
            teacher(resize_images(batch["images"][:, 1], cfg.teacher.size))
        s = task.nets["student"](resize_images(frames, cfg.student.size))
        opt.zero_grad()
        s.mean().backward()
        opt.step()

    md2_cfg = build_config(SelfTune, preset=preset, ablation="photo-only",
                           overrides=["student.checkpoint=", "teacher.checkpoint=", "norm.warmup_steps=0"])
    md2_task = _SelfTuneTask(md2_cfg, student, head, None, ref=1)
    md2_task.nets["student"] = task.nets["student"]

    def monodepth2_step():
        loss = md2_task.training_step(batch, step=10**6)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    # a later epoch: the batch's frames carry their indices and the teacher's outputs are kept
    kept_task = _SelfTuneTask(cfg, task.nets["student"], head, teacher, ref=1)
    keyed = {**batch, "sequence_id": torch.zeros(B, dtype=torch.int64), "index": torch.arange(B)}
    kept_task.teacher_inverse(keyed, (H, W))

    def kept_step():
        loss = kept_task.training_step(keyed, step=10**6)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    def student_passes():
        s = task.nets["student"](resize_images(frames, cfg.student.size))
        opt.zero_grad()
        s.mean().backward()
        opt.step()

    # the timings interleaved round by round (a shared machine's speed drifts within a minute):
    # each figure is the median over rounds, a ratio the median of per-round ratios
    timings = {"step": selftune_step, "nets": network_passes, "md2": monodepth2_step, "kept": kept_step,
               "student": student_passes}
    rounds = {k: [] for k in timings}
    for _ in range(args.rounds):
        for k, fn in timings.items():
            rounds[k].append(timed(fn, args.steps, device))
    t_step, t_nets, t_md2, t_kept, t_student = (statistics.median(rounds[k]) for k in timings)

    def ratio_of(a, b):
        return statistics.median(x / y for x, y in zip(rounds[a], rounds[b], strict=True))

    ratio, ratio_kept = ratio_of("step", "nets"), ratio_of("kept", "student")
    student.eval()
    x = torch.rand(1, 3, 256, 384, device=device)
    with torch.no_grad():
        t_inf = timed(lambda: student(x), args.steps, device)
    print(f"preset {preset}: batch {B}, working size {H}x{W}, student {cfg.student.network} at "
          f"{cfg.student.size[0]}x{cfg.student.size[1]}, teacher {cfg.teacher.network} at "
          f"{cfg.teacher.size[0]}x{cfg.teacher.size[1]} ({sum(p.numel() for p in teacher.parameters()) / 1e6:.1f} M "
          f"parameters), grey images, {torch.get_num_threads()} thread(s), device {device}"
          + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else "") + f", amp {args.amp}")
    print(f"SelfTune step                      {t_step * 1000:8.1f} ms")
    print(f"unavoidable network passes         {t_nets * 1000:8.1f} ms")
    print(f"Monodepth2-style step (same net)   {t_md2 * 1000:8.1f} ms")
    print(f"ratio SelfTune / network passes    {ratio:8.2f}x   (target <= 1.25x; median of {args.rounds} "
          "interleaved rounds)")
    print(f"SelfTune step, teacher output kept {t_kept * 1000:8.1f} ms   (a later epoch: loop.cache_mb)")
    print(f"its passes (student fwd + bwd)     {t_student * 1000:8.1f} ms   ratio {ratio_kept:.2f}x")
    print(f"student inference at 256x384       {1.0 / t_inf:8.1f} frames/s")


if __name__ == "__main__":
    main()
