"""The heap policies: where large blocks come from (page faults counted), and who sets which."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from depthbench.core import heap

# Counts the minor page faults of malloc / memset / free of 16 MiB blocks, ten times after a first
# one, in a fresh process: in each policy, inside `reusing_heap` under `map`, and after it (32 MiB
# blocks: a block the free heap memory left by the scope can serve comes from there under any policy).
_PROBE = r"""
import ctypes, json, resource
from depthbench.core import heap

libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
N = 16 << 20

def block(n, k):
    p = libc.malloc(n)
    libc.memset(p, k + 1, n)
    libc.free(p)

def faults(n=N):
    block(n, 0)  # the first block may have to grow the heap: not counted
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for k in range(10):
        block(n, k + 1)
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

out = {"initial": heap.heap_policy()}
with heap.reusing_heap():  # no policy set: changes nothing
    out["scope_without_policy"] = heap.heap_policy()
out["set_map"] = heap.set_heap_policy("map")
out["map"] = faults()
with heap.reusing_heap():
    out["inside_policy"] = heap.heap_policy()
    out["reusing_heap"] = faults()
out["after_scope_policy"] = heap.heap_policy()
out["after_scope"] = faults(2 * N)  # larger than the free heap the scope left: mapped again
out["set_reuse"] = heap.set_heap_policy("reuse")
out["reuse"] = faults()
out["policy"] = heap.heap_policy()
print(json.dumps(out))
"""


def test_an_unknown_policy_is_a_programming_error():
    with pytest.raises(ValueError, match="heap policy must be one of"):
        heap.set_heap_policy("fast")


@pytest.mark.skipif(not sys.platform.startswith("linux") or heap._libc() is None, reason="glibc only")
def test_reuse_serves_large_blocks_from_the_heap_and_map_maps_them():
    out = json.loads(subprocess.run([sys.executable, "-c", _PROBE], check=True, capture_output=True,
                                    text=True).stdout)
    assert out["initial"] is None and out["scope_without_policy"] is None
    assert out["set_map"] and out["set_reuse"] and out["policy"] == "reuse"
    assert out["inside_policy"] == "map" and out["after_scope_policy"] == "map"
    # map: each of the ten 16 MiB blocks is a fresh map, faulted in page by page (fewer faults
    # only where the kernel backs it with huge pages); reuse: the first block's pages serve them all
    assert out["map"] >= 10 * 8
    assert out["after_scope"] >= 10 * 16
    assert out["reuse"] * 5 <= out["map"]
    assert out["reusing_heap"] * 5 <= out["map"]
    assert out["reuse"] <= 10 and out["reusing_heap"] <= 10


def test_the_training_loop_reuses_and_the_evaluation_maps(tmp_path, monkeypatch):
    import torch

    from depthbench.methods import evaluation, training
    from tests.conftest import write_small_sequence

    calls = []
    monkeypatch.setattr(training, "set_heap_policy", calls.append)
    monkeypatch.setattr(evaluation, "set_heap_policy", calls.append)

    class Task(training.NetworkTask):
        def __init__(self):
            super().__init__(None, torch.nn.Linear(1, 1))

        def training_step(self, batch, step):
            return {"loss": self.nets["network"](batch["x"]).mean()}

    training.fit(Task(), [{"x": torch.ones(1)}] * 2, training.LoopConfig(epochs=1, batch_size=1), tmp_path,
                 progress=False)
    assert calls == ["reuse"]
    path = write_small_sequence(tmp_path / "synthetic" / "s.h5", n=12, with_sparse=False, with_imu=False)

    class Writer:
        def __getattr__(self, name):  # write_evaluation, write_samples, write_point_cloud_source
            return lambda *args, **kwargs: None

    got = evaluation.evaluate_and_record(lambda images, K, extras: 1.0 + images.mean(dim=1), [path],
                                         dataset="synthetic", writer=Writer(), size=None, scalings=("none",))
    assert got["none"].frames["abs_rel"].shape == (12,)
    assert calls == ["reuse", "map"]


def test_a_glibc_that_refuses_a_1_gib_threshold_gets_32_mib(monkeypatch):
    calls = []

    class OldGlibc:  # accepts a memory-map threshold of at most 32 MiB, as some glibc versions do
        def mallopt(self, param, value):
            calls.append((param, value))
            return int(param != heap._M_MMAP_THRESHOLD or value <= 32 << 20)

        def malloc_trim(self, pad):
            calls.append(("trim", pad))
            return 1

    monkeypatch.setattr(heap, "_libc", lambda: OldGlibc())
    monkeypatch.setattr(heap, "_current", None)
    assert heap.set_heap_policy("reuse") and heap.heap_policy() == "reuse"
    assert calls == [(heap._M_MMAP_THRESHOLD, 1 << 30), (heap._M_MMAP_THRESHOLD, 32 << 20),
                     (heap._M_TRIM_THRESHOLD, (1 << 31) - 1)]
    calls.clear()
    assert heap.set_heap_policy("map") and heap.heap_policy() == "map"
    assert calls == [(heap._M_MMAP_THRESHOLD, 1 << 20), (heap._M_TRIM_THRESHOLD, (1 << 31) - 1), ("trim", 0)]
    calls.clear()
    with heap.reusing_heap():
        assert heap.heap_policy() == "map"
    assert calls == [(heap._M_MMAP_THRESHOLD, 1 << 30), (heap._M_MMAP_THRESHOLD, 32 << 20),
                     (heap._M_TRIM_THRESHOLD, (1 << 31) - 1),
                     (heap._M_MMAP_THRESHOLD, 1 << 20), (heap._M_TRIM_THRESHOLD, (1 << 31) - 1)]
