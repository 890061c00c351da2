"""The process's heap policy on glibc, set for the kind of work it does next.

glibc's ``malloc`` serves a request that no free heap memory can hold, and that is at least its
*memory-map threshold*, with a fresh memory map, unmapped again on ``free``; it gives the free top
of the heap back to the system once that exceeds the *trim threshold*. By default both float (the
map threshold is raised to the size of each mapped block freed, up to 32 MiB). depthbench's work
comes in two kinds that want different settings:

* ``"reuse"`` — network passes (training steps, teacher passes, inference). Every step allocates
  the same large activations again. A block that comes from a fresh map costs a page fault for
  each 4 KiB page touched (the kernel zeroes each one), and with glibc's defaults many do: the
  activations of a batch beyond 32 MiB always, smaller ones whenever the heap was trimmed in
  between. Under ``reuse`` the map threshold is 1 GiB (32 MiB where glibc refuses more): freed
  blocks serve the next step.
* ``"map"`` — the streaming evaluation. Its per-batch temporaries are a few MB each, allocated by
  whichever torch thread runs the operation: in the threads' heaps they fragment, and the resident
  peak creeps up batch after batch (about 0.5 MB per frame at 240 x 320, measured in
  ``benchmarks/bench_eval_memory.py``) although nothing is kept. Under ``map`` the map threshold
  is 1 MiB: such blocks get their own maps and the peak stays flat. The network passes inside the
  evaluation run in a :func:`reusing_heap` block (the ``reuse`` threshold for the block only).
  Switching from ``reuse`` to ``map`` hands what the earlier phase keeps back (``malloc_trim``).

Neither policy trims the heap on its own, so the process keeps the resident size of its largest
step, which it needs again at the next one. Neither changes a single computed value: only where
the memory comes from. Off glibc nothing changes and :func:`set_heap_policy` returns False.
Forked processes (data-loader and prepare workers) inherit the policy.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import sys

__all__ = ["HEAP_POLICIES", "set_heap_policy", "heap_policy", "reusing_heap", "MAP_THRESHOLD_BYTES",
           "REUSE_THRESHOLD_BYTES"]

#: ``map``: blocks of at least this many bytes get their own memory map.
MAP_THRESHOLD_BYTES = 1 << 20
#: ``reuse``: the memory-map threshold (blocks below it come from the heap).
REUSE_THRESHOLD_BYTES = 1 << 30
#: The largest map threshold that every glibc accepts (``HEAP_MAX_SIZE / 2`` on 64-bit; some refuse more).
_SAFE_MAX_THRESHOLD_BYTES = 32 << 20
#: The largest trim threshold ``mallopt`` takes (an ``int``): neither policy trims the heap.
_NO_TRIM_BYTES = (1 << 31) - 1
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc <malloc.h>

HEAP_POLICIES = ("reuse", "map")
#: policy -> (memory-map threshold, trim threshold)
_SETTINGS = {"reuse": (REUSE_THRESHOLD_BYTES, _NO_TRIM_BYTES), "map": (MAP_THRESHOLD_BYTES, _NO_TRIM_BYTES)}
_current: str | None = None  # None: glibc's floating defaults, never changed by this process


@functools.cache
def _libc():
    """glibc, or None (another platform or C library)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt  # noqa: B018 - not glibc (musl has no mallopt): AttributeError
        return libc
    except (OSError, AttributeError):
        return None


def _apply(policy: str) -> bool:
    libc = _libc()
    if libc is None:
        return False
    threshold, trim = _SETTINGS[policy]
    ok = libc.mallopt(_M_MMAP_THRESHOLD, threshold) == 1
    if not ok and threshold > _SAFE_MAX_THRESHOLD_BYTES:  # a glibc that refuses more than 32 MiB
        ok = libc.mallopt(_M_MMAP_THRESHOLD, _SAFE_MAX_THRESHOLD_BYTES) == 1
    return ok and libc.mallopt(_M_TRIM_THRESHOLD, trim) == 1


def set_heap_policy(policy: str) -> bool:
    """Set the process's heap policy (see the module docstring); returns whether it is in force.

    Going from ``reuse`` to ``map`` hands the free heap memory back to the system (``malloc_trim``).

    Args:
        policy: ``"reuse"`` or ``"map"``.
    Raises:
        ValueError: for another name (a programming error, not user input).
    """
    global _current
    if policy not in HEAP_POLICIES:
        raise ValueError(f"heap policy must be one of {HEAP_POLICIES}, got {policy!r}")
    if _current == policy:
        return True
    if not _apply(policy):
        return False
    if _current == "reuse":
        _libc().malloc_trim(0)
    _current = policy
    return True


def heap_policy() -> str | None:
    """The policy this process set last (None: glibc's defaults, nothing set)."""
    return _current


@contextlib.contextmanager
def reusing_heap():
    """Network passes inside a ``map`` phase: the ``reuse`` thresholds for the ``with`` block only.

    The blocks the passes free stay in the heap for the next block (nothing is trimmed on the way
    back); outside the block the process's policy is in force again. Without a policy set (or off
    glibc) it changes nothing.
    """
    outer = _current
    if outer is None or outer == "reuse" or not _apply("reuse"):
        yield
        return
    try:
        yield
    finally:
        _apply(outer)
