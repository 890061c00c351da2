"""Choose the sequence format's chunk compression by measurement.

For images (photographic texture at 480 x 752 with sensor noise) and float32 depth
(piecewise-smooth with invalid holes), one frame per chunk, it prints the compression ratio and
write / read frames/s of each codec h5py offers without plug-ins (none, lzf, gzip levels 1
and 4, with and without the shuffle filter), then the writer's default end to end, its chunks
deflated by ISA-L (the ``isal`` package, as installed) and by zlib (as without it), each read
back and checked. The choice is recorded in docs/format.md.

    python benchmarks/bench_format.py [--frames 40]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
from skimage import data as skdata

from depthbench.datasets import format as format_module
from depthbench.datasets.format import Sequence, SequenceWriter

CODECS = {
    "none": {},
    "lzf": {"compression": "lzf"},
    "lzf+shuffle": {"compression": "lzf", "shuffle": True},
    "gzip1": {"compression": "gzip", "compression_opts": 1},
    "gzip1+shuffle": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    "gzip4+shuffle": {"compression": "gzip", "compression_opts": 4, "shuffle": True},
}


def make_frames(n: int, h: int, w: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(n, h, w, 1) uint8 grey photographs with noise and (n, h, w) float32 depth, 0 = hole."""
    rng = np.random.default_rng(seed)
    photos = [skdata.astronaut(), skdata.coffee(), skdata.chelsea(), skdata.rocket()]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    images, depths = [], []
    for i in range(n):
        img = cv2.resize(photos[i % len(photos)], (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
        img = np.roll(img, shift=(3 * i, 5 * i), axis=(0, 1)) + rng.normal(0, 2.0, img.shape)
        images.append(cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)[..., None])
        depth = (2.0 + 0.002 * xx + 0.001 * yy * (1 + 0.1 * np.sin(i))).astype(np.float32)
        depth[(xx // 97 + yy // 61 + i) % 7 == 0] = 0.0
        depths.append(depth)
    return np.stack(images), np.stack(depths)


def codec_row(array: np.ndarray, options: dict, path: Path) -> tuple[float, float, float]:
    t0 = time.perf_counter()
    with h5py.File(path, "w") as f:
        ds = f.create_dataset("x", shape=array.shape, dtype=array.dtype, chunks=(1, *array.shape[1:]), **options)
        for i in range(len(array)):
            ds[i] = array[i]
    t_write = time.perf_counter() - t0
    with h5py.File(path, "r") as f:
        t0 = time.perf_counter()
        for i in range(len(array)):
            f["x"][i]
        t_read = time.perf_counter() - t0
    return array.nbytes / path.stat().st_size, len(array) / t_write, len(array) / t_read


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    images, depths = make_frames(args.frames, 480, 752)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for label, array in (("image uint8", images), ("depth float32", depths)):
            print(f"\n{label}: {args.frames} frames of 480x752, one chunk per frame")
            print(f"{'codec':<15}{'ratio':>7}{'write f/s':>11}{'read f/s':>10}")
            for name, options in CODECS.items():
                ratio, fw, fr = codec_row(array, options, tmp / f"{name}.h5")
                print(f"{name:<15}{ratio:7.2f}{fw:11.1f}{fr:10.1f}")
        print()
        for deflate in ("isal", "zlib"):  # the writer's chunks deflated by ISA-L, then by zlib (no isal)
            if deflate == "zlib":
                sys.modules["isal"] = None
            format_module._deflate.cache_clear()
            path = tmp / f"writer-{deflate}.h5"
            t_write, t_read = writer_round_trip(path, images, depths)
            raw = images.nbytes + depths.nbytes
            print(f"SequenceWriter default, chunks deflated by {deflate:4s}: ratio {raw / path.stat().st_size:.2f}, "
                  f"write {args.frames / t_write:.1f} f/s, read image+depth {args.frames / t_read:.1f} f/s")
        del sys.modules["isal"]
        format_module._deflate.cache_clear()


def writer_round_trip(path: Path, images: np.ndarray, depths: np.ndarray) -> tuple[float, float]:
    """Seconds to write the frames with the default SequenceWriter and to read them back (checked)."""
    K = np.array([[400.0, 0, 376], [0, 400.0, 240], [0, 0, 1]])
    t0 = time.perf_counter()
    with SequenceWriter(path, dataset="bench", sequence="s", K=K, width=752, height=480, channels=1,
                        source="bench") as writer:
        for i in range(len(images)):
            writer.add_frame(i * 50_000_000, images[i], depth_m=depths[i])
    t_write = time.perf_counter() - t0
    seq = Sequence(path)
    t0 = time.perf_counter()
    back = [(seq.image(i), seq.depth_m(i)) for i in range(len(images))]
    t_read = time.perf_counter() - t0
    seq.close()
    for i, (image, depth) in enumerate(back):
        if not (np.array_equal(image.reshape(images[i].shape), images[i]) and np.array_equal(depth, depths[i])):
            raise SystemExit(f"bench_format: frame {i} read back differs from the frame written")
    return t_write, t_read


if __name__ == "__main__":
    main()
