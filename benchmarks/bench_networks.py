"""Parameter count, size, and CPU frames/s of every registered depth network: eval forward vs inference path.

For each network: parameters, state_dict entries, float16 checkpoint size, then the frames/s of
one 1x3xHxW image (one warm-up call, then the median of ``--repeats`` calls), *before* = the
plain eval-mode forward under ``torch.no_grad``, *after* = the inference path (batch norm
folded, channels_last, ``torch.inference_mode``; :mod:`depthbench.methods.networks.inference`),
their ratio, and the largest difference of the two outputs relative to the largest output
magnitude (``max |after - before| / max |before|``; target <= 1e-5). Then the share of the inference
path's time spent inside its convolution modules (timed by hooks around each ``Conv2d``) and the
frames/s ceiling that share sets: the inference path's frames/s were every other operation free
(``after fps / share``). Batch-norm statistics are
randomised (seed 0) so that folding is exercised with non-trivial values, and the last
convolution's bias is raised by 1 so that the non-negative output is not all zero (else the
difference is trivially 0). A network that reads ground truth (the oracle) is given a GT depth
map of the image's size (uniform in 0.5-10.5 m, seed 0), as a run on data with GT gives it; it
has no variants (a traced copy takes the image alone).

With ``--variants`` the inference copy is also timed without channels_last (``no-cl``) and
through TorchScript (``jit``: trace, freeze, ``optimize_for_inference``; ``jit-no-cl``), each
against the current path in the same run. Every figure is the median over ``--rounds`` rounds
(the variants interleaved in each round) of the per-round medians. The process runs under the
``reuse`` heap policy (:mod:`depthbench.core.heap`), as ``depthbench run`` and ``predict-images``
do; ``--heap glibc`` leaves glibc's defaults (freshly mapped, page-faulted activations).

    python benchmarks/bench_networks.py [--height 256 --width 384 --repeats 5 --rounds 3
                                         --threads N --networks midas_small,tiny --variants
                                         --heap reuse|glibc]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from depthbench.core.heap import set_heap_policy
from depthbench.methods.networks import NETWORKS, build_network
from depthbench.methods.networks.inference import (
    inference_network,
    max_relative_difference,
    set_inference_threads,
)
from depthbench.methods.selfsup import needs_gt_depth


def _median_seconds(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def conv_seconds(net: torch.nn.Module, fn, repeats: int) -> tuple[float, float]:
    """(seconds inside the convolutions, seconds in all) of one call of ``fn``, the medians of
    ``repeats`` calls (after one untimed), with hooks around every ``Conv2d`` of ``net``'s
    inference copy (the module ``fn`` runs). (0, seconds) for a network without convolutions."""
    copy = net.inference_copy()
    inside = [0.0]
    started: dict[int, float] = {}

    def before(module, args):
        started[id(module)] = time.perf_counter()

    def after(module, args, output):
        inside[0] += time.perf_counter() - started.pop(id(module))

    convs = [m for m in copy.modules() if isinstance(m, torch.nn.Conv2d)]
    handles = [h for m in convs for h in (m.register_forward_pre_hook(before), m.register_forward_hook(after))]
    try:
        with torch.inference_mode():
            fn()
            conv, total = [], []
            for _ in range(repeats):
                inside[0] = 0.0
                start = time.perf_counter()
                fn()
                total.append(time.perf_counter() - start)
                conv.append(inside[0])
    finally:
        for h in handles:
            h.remove()
    return statistics.median(conv), statistics.median(total)


def randomise_batchnorm(net: torch.nn.Module, seed: int = 0) -> None:
    """Give every batch norm of ``net`` random statistics and affine parameters (reproducible)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                n = m.num_features
                m.running_mean.copy_(0.2 * torch.randn(n, generator=g))
                m.running_var.copy_(0.5 + torch.rand(n, generator=g))
                m.weight.copy_(0.5 + torch.rand(n, generator=g))
                m.bias.copy_(0.1 * torch.randn(n, generator=g))
        convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d) and m.bias is not None]
        if convs:
            convs[-1].bias.add_(1.0)


VARIANTS = {"no-cl": {"channels_last": False}, "jit": {"jit": True},
            "jit-no-cl": {"jit": True, "channels_last": False}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--height", type=int, default=256)
    parser.add_argument("--width", type=int, default=384)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3, help="rounds of all timings; the median is reported")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = one per available core)")
    parser.add_argument("--networks", default="", help="comma-separated names (default: all but hf)")
    parser.add_argument("--variants", action="store_true", help="also time the no-cl / jit inference copies")
    parser.add_argument("--heap", choices=("reuse", "glibc"), default="reuse",
                        help="the process's heap policy: reuse (as runs and predict-images set it) or glibc's defaults")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    else:
        set_inference_threads()
    heap = "reuse" if args.heap == "reuse" and set_heap_policy("reuse") else "glibc defaults"
    torch.manual_seed(0)
    image = torch.rand(1, 3, args.height, args.width, generator=torch.Generator().manual_seed(0))
    gt_depth_m = 0.5 + 10.0 * torch.rand(1, 1, args.height, args.width, generator=torch.Generator().manual_seed(0))
    names = [n for n in args.networks.split(",") if n] or [n for n in NETWORKS.names() if n != "hf"]
    print(f"input 1x3x{args.height}x{args.width}, {torch.get_num_threads()} threads, torch {torch.__version__}, "
          f"heap {heap}, median of {args.rounds} rounds")
    extra = "".join(f" {v + ' fps':>14} {'diff':>8}" for v in VARIANTS) if args.variants else ""
    print(f"{'network':<14} {'parameters':>12} {'keys':>5} {'fp16 MB':>8} {'before fps':>10} {'after fps':>10} "
          f"{'ratio':>6} {'max rel diff':>12} {'conv share':>10} {'ceiling fps':>11}{extra}")
    for name in names:
        net = build_network(name).eval()
        randomise_batchnorm(net)
        params = net.num_parameters()
        kw = {"gt_depth_m": gt_depth_m} if needs_gt_depth(net) else {}
        with torch.no_grad():
            reference = net(image, **kw)
        with torch.inference_mode():
            fast = net(image, **kw)
        timed = {"before": (torch.no_grad, lambda net=net, kw=kw: net(image, **kw)),
                 "after": (torch.inference_mode, lambda net=net, kw=kw: net(image, **kw))}
        diffs = {}
        variants = args.variants and not kw  # a traced copy takes the image alone
        if variants:
            for variant, options in VARIANTS.items():
                copy = inference_network(net, **options)
                x = image.contiguous(memory_format=torch.channels_last) if options.get("channels_last", True) else image
                with torch.inference_mode():
                    diffs[variant] = max_relative_difference(copy(x, **kw), reference)
                timed[variant] = (torch.inference_mode, lambda copy=copy, x=x, kw=kw: copy(x, **kw))
        rounds: dict[str, list[float]] = {k: [] for k in timed}
        for _ in range(args.rounds):
            for key, (mode, fn) in timed.items():
                with mode():
                    rounds[key].append(_median_seconds(fn, args.repeats))
        seconds = {k: statistics.median(v) for k, v in rounds.items()}
        before, after = seconds["before"], seconds["after"]
        diff = max_relative_difference(fast, reference)
        conv, total = conv_seconds(net, timed["after"][1], args.repeats)
        # the share from the hooked calls, applied to the inference path's median time (the hooks'
        # calls are fewer and timed apart: a share drifts less with the machine's speed than a time)
        share = f"{conv / total:>9.0%} {total / conv / after:>11.2f}" if conv > 0 else f"{'-':>10} {'-':>11}"
        row = "".join(f" {1 / seconds[v]:>8.2f} {seconds['after'] / seconds[v]:>4.2f}x {diffs[v]:>8.1e}"
                      for v in VARIANTS) if variants else ""
        if args.variants and not variants:
            row = "".join(f" {'-':>14} {'-':>8}" for _ in VARIANTS)
        print(f"{name:<14} {params:>12,} {len(net.state_dict()):>5} {2 * params / 1e6:>8.1f} {1 / before:>10.2f} "
              f"{1 / after:>10.2f} {before / after:>5.2f}x {diff:>12.1e} {share}{row}", flush=True)


if __name__ == "__main__":
    main()
