"""Fixtures of the metrics tests: sequence files with chosen GT depth."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.datasets.format import SequenceWriter

K_TEST = np.array([[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]])


def write_depth_sequence(path, depth_m: np.ndarray, *, dataset: str = "synthetic", splits=None):
    """A sequence whose GT depth is ``depth_m`` (N, H, W) float32 metres (0 = invalid)."""
    n, h, w = depth_m.shape
    rng = np.random.default_rng(0)
    with SequenceWriter(path, dataset=dataset, sequence=path.stem, K=K_TEST, width=w, height=h, channels=3,
                        source="tests") as wr:
        for i in range(n):
            T = np.eye(4)
            T[0, 3] = 0.05 * i
            wr.add_frame(1_000_000 + i * 50_000_000, rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                         depth_m=depth_m[i], poses={"gt": T})
        for name, idx in (splits or {}).items():
            wr.add_split(name, idx)
    return path


@pytest.fixture
def depth_sequence():
    """The helper :func:`write_depth_sequence` (fixtures cannot be imported by name)."""
    return write_depth_sequence
