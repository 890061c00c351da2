"""``depthbench inspect``: summarise a sequence file."""

from __future__ import annotations

import argparse

HELP = "summarise a sequence file (frames, size, intrinsics, pose and sparse sources, IMU, splits)"
EXAMPLES = """\
  depthbench inspect data/euroc/V1_01_easy.h5
  depthbench inspect data/euroc/V1_01_easy.h5 --json
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="a depthbench .h5 sequence file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    import json

    from depthbench.datasets.format import Sequence

    info = Sequence(args.file).info()
    if args.json:
        print(json.dumps(info))
        return 0
    K = info["K"]
    print(f"{args.file}")
    print(f"  dataset / sequence : {info['dataset']} / {info['sequence']}")
    print(f"  frames             : {info['num_frames']} x {info['height']}x{info['width']}x{info['channels']}")
    print(f"  K (px)             : fx {K[0][0]:.3f} fy {K[1][1]:.3f} cx {K[0][2]:.3f} cy {K[1][2]:.3f}")
    print(f"  GT depth           : {'yes' if info['has_depth'] else 'no'}")
    print(f"  pose sources       : {', '.join(info['pose_sources']) or 'none'}")
    print(f"  sparse sources     : {', '.join(info['sparse_sources']) or 'none'}")
    print(f"  IMU samples        : {info['imu_samples']}")
    print(f"  splits             : {', '.join(info['splits']) or 'none'}")
    return 0
