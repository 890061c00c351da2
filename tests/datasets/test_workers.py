"""``prepare --workers N``: frames worked in threads or worker processes, in order, bounded."""

from __future__ import annotations

import os
import threading
import time
import zlib

import numpy as np
import pytest

from depthbench.datasets import adapter
from depthbench.datasets.adapter import THREAD_WINDOW_PER_WORKER, ImagePipeline, _FrameWork, _threaded_map
from depthbench.datasets.format import ChunkEncoder
from depthbench.geometry.cameras import PinholeCamera


def _frame_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("depthbench-frame")]


def test_threaded_map_returns_in_order_with_at_most_the_window_ahead():
    received = [0]
    ahead = []

    def work(i):
        ahead.append(i - received[0])  # items started beyond the ones the caller holds
        time.sleep(0.002 * ((7 * i) % 5))  # finish out of order
        return i * i

    out = []
    for value in _threaded_map(work, range(40), 2):
        out.append(value)
        received[0] += 1
    assert out == [i * i for i in range(40)]
    assert max(ahead) <= 2 * THREAD_WINDOW_PER_WORKER and len(ahead) == 40
    assert not _frame_threads()


def test_threaded_map_raises_at_the_failing_item_and_starts_no_more():
    started = []

    def work(i):
        started.append(i)
        if i == 3:
            raise ValueError("frame 3 is bad")
        return i

    got = []
    with pytest.raises(ValueError, match="frame 3 is bad"):
        for value in _threaded_map(work, range(1000), 2):
            got.append(value)
    assert got == [0, 1, 2]
    assert max(started) <= 2 + 2 * THREAD_WINDOW_PER_WORKER  # the window after 3 results; the rest never started
    assert not _frame_threads()


def test_threaded_map_closed_early_cancels_what_has_not_started():
    started = []
    results = _threaded_map(lambda i: started.append(i) or i, range(1000), 2)
    assert [next(results), next(results)] == [0, 1]
    results.close()
    assert len(started) <= 2 + 2 * THREAD_WINDOW_PER_WORKER
    assert not _frame_threads()


def _where_worked(ref):
    """A 4 x 6 grey frame holding the process id and whether a frame thread made it (top-level:
    picklable for worker processes)."""
    image = np.full((4, 6), ref, np.uint8)
    image[1, :4] = np.frombuffer(np.uint32(os.getpid()).tobytes(), np.uint8)
    image[2, 0] = threading.current_thread().name.startswith("depthbench-frame")
    return image, None


@pytest.mark.parametrize("threads", [True, False])
def test_processed_frames_in_threads_or_processes_come_in_order_with_their_chunks(threads):
    work = _FrameWork(_where_worked, ImagePipeline(PinholeCamera(6, 4, 5.0, 5.0, 2.5, 1.5), None))
    items = [(i, 10 + i) for i in range(12)]
    encoder = ChunkEncoder("gzip")
    with adapter._processed_frames(items, work, 2, encoder, threads=threads) as frames:
        out = list(frames)
    assert "work" not in adapter._WORKER  # only worker processes hold their work in module state
    pids = {int(np.frombuffer(image[1, :4].tobytes(), np.uint32)[0]) for image, *_ in out}
    in_threads = {bool(image[2, 0]) for image, *_ in out}
    if threads:
        assert pids == {os.getpid()} and in_threads == {True}
    else:
        assert os.getpid() not in pids and in_threads == {False}
    for (_, ref), (image, depth, sparse, image_chunk, depth_chunk) in zip(items, out, strict=True):
        assert int(image[0, 0]) == ref and depth is None and sparse is None and depth_chunk is None
        # encoded where the frame was worked: the frame's bytes deflated (compared inflated: ISA-L
        # may encode the same bytes in another valid way in another thread)
        assert zlib.decompress(image_chunk) == image.tobytes()


def test_two_conversions_in_threads_at_once_keep_their_own_frame_work():
    # a program converting two sequences in two threads: each conversion's frame threads work with
    # its own loaders (held by the conversion, not in module state where the other would replace them)
    pipeline = ImagePipeline(PinholeCamera(6, 4, 5.0, 5.0, 2.5, 1.5), None)
    both_started, got = threading.Barrier(2, timeout=10), {}

    def conversion(offset):
        def load(ref):
            time.sleep(0.001)
            return np.full((4, 6), ref + offset, np.uint8), None

        items = [(i, i) for i in range(40)]
        with adapter._processed_frames(items, _FrameWork(load, pipeline, f"seq{offset}"), 2, ChunkEncoder("none"),
                                       threads=True) as frames:
            both_started.wait()
            got[offset] = [int(image[0, 0]) for image, *_ in frames]

    threads = [threading.Thread(target=conversion, args=(offset,)) for offset in (0, 100)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert got == {0: list(range(40)), 100: list(range(100, 140))}
