"""Parameter count, float16 size and CPU forward time of every registered depth network.

For each network: parameters, state_dict entries, float16 checkpoint size, and the forward
time (no gradient, eval mode) of one 1x3xHxW image — one warm-up call, then the median of
``--repeats`` calls.

    python benchmarks/bench_networks.py [--height 256 --width 384 --repeats 3 --threads N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from depthbench.methods.networks import NETWORKS, build_network


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--height", type=int, default=256)
    parser.add_argument("--width", type=int, default=384)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    image = torch.rand(1, 3, args.height, args.width, generator=torch.Generator().manual_seed(0))
    print(f"input 1x3x{args.height}x{args.width}, {torch.get_num_threads()} threads, torch {torch.__version__}")
    print(f"{'network':<14} {'parameters':>12} {'keys':>5} {'fp16 MB':>8} {'forward s':>10}")
    for name in NETWORKS.names():
        net = build_network(name).eval()
        params = net.num_parameters()
        times = []
        with torch.no_grad():
            net(image)
            for _ in range(args.repeats):
                start = time.perf_counter()
                net(image)
                times.append(time.perf_counter() - start)
        print(f"{name:<14} {params:>12,} {len(net.state_dict()):>5} {2 * params / 1e6:>8.1f} "
              f"{statistics.median(times):>10.3f}")


if __name__ == "__main__":
    main()
