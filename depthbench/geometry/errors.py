"""The geometry package's exception class.

Shape and dtype problems raise :class:`depthbench.core.errors.ShapeError`; value problems that are
not about shape (timestamps out of order, a zero-norm quaternion, an unknown camera model's
parameters) raise :class:`GeometryError`. Both derive from ``DepthbenchError`` and ``ValueError``, so
file readers can catch them and re-raise an :class:`~depthbench.core.errors.InputError` naming the
file and line.
"""

from __future__ import annotations

from depthbench.core.errors import DepthbenchError

__all__ = ["GeometryError"]


class GeometryError(DepthbenchError, ValueError):
    """A geometric argument has a valid shape but an invalid value."""
