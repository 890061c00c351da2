"""Private argument checks shared by the geometry modules (not part of the public API)."""

from __future__ import annotations

import numpy as np

from depthbench.core.errors import ShapeError

__all__: list[str] = []


def check_trailing(name: str, array, trailing: tuple[int, ...]) -> tuple[int, ...]:
    """Check that ``array`` has shape ``(..., *trailing)``; return the leading (batch) shape."""
    shape = tuple(np.shape(array))
    n = len(trailing)
    if len(shape) < n or shape[len(shape) - n :] != trailing:
        want = "(..., " + ", ".join(str(d) for d in trailing) + ")"
        raise ShapeError(f"{name}: expected shape {want}, got {shape}")
    return shape[: len(shape) - n]


def as_float_array(name: str, array) -> np.ndarray:
    """Convert ``array`` to a float64 numpy array, rejecting non-numeric input with a ShapeError."""
    a = np.asarray(array)
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise ShapeError(f"{name}: expected a numeric array, got dtype {a.dtype}")
    return a.astype(np.float64, copy=False)
