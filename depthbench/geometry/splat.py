"""Dense depth from a point cloud: projection with a z-buffer and depth-dependent splats.

Each point is drawn as a square of side ``2r + 1`` pixels centred on its projection, with
``r = ceil(splat_scale · f · spacing_m / (2 z))`` (half the point spacing as seen at depth z, so
neighbouring squares touch; ``spacing_m`` may be given per point, for clouds of uneven density)
clipped to ``[0, max_radius_px]`` (``spacing_m`` is
the cloud's typical point spacing, ``f`` the focal length), and every pixel keeps the smallest z
that covers it. Near surfaces therefore cover the gaps between their points and far points do
not show through them. A last pass removes pixels much farther than the nearest depth in their
neighbourhood (``occlusion_ratio``): far points that slipped through a near surface's holes.

The z-buffer of the squares (:func:`zbuffer_squares`) is built with erosions instead of drawing
every square: a square of radius r around each point is a min-filter of radius r of the points'
own pixels, and a min-filter of radius r is r min-filters of radius 1. So the points are put on
one canvas from the largest radius down, and the canvas is eroded by one pixel between radii.
The minimum does not depend on the order, so every pixel keeps the same candidate set and the
same value as drawing each square (:func:`zbuffer_squares_loop`, kept as the reference).
"""

from __future__ import annotations

import cv2
import numpy as np

from depthbench.core.errors import ShapeError

__all__ = ["splat_depth", "zbuffer_squares", "zbuffer_squares_loop"]


def splat_depth(
    points_world: np.ndarray,
    T_world_cam: np.ndarray,
    K: np.ndarray,
    height: int,
    width: int,
    *,
    spacing_m: float,
    splat_scale: float = 1.0,
    max_radius_px: int = 32,
    min_depth_m: float = 0.05,
    occlusion_ratio: float = 1.15,
    occlusion_window_px: int = 3,
) -> np.ndarray:
    """Render z-depth of a world point cloud into a pinhole camera.

    Args:
        points_world: (M, 3) float64 metres, world frame.
        T_world_cam: (4, 4) camera-to-world pose.
        K: (3, 3) pinhole intrinsics for a ``height x width`` image.
        spacing_m: distance between neighbouring points of the cloud, metres: a scalar, or (M,)
            per point (e.g. the mean distance to its nearest neighbours).
        splat_scale: multiplies the splat radius (1 = just close the gaps of an even cloud).
        max_radius_px: largest splat radius, pixels.
        min_depth_m: points nearer than this are ignored.
        occlusion_ratio: a pixel whose depth exceeds ``ratio x`` the minimum depth within
            ``occlusion_window_px`` is cleared (0 disables the pass).
    Returns:
        (height, width) float32 z-depth in metres, 0 = no point.
    """
    points_world = np.asarray(points_world, dtype=np.float64)
    if points_world.ndim != 2 or points_world.shape[1] != 3:
        raise ShapeError(f"points_world: expected shape (M, 3), got {points_world.shape}")
    T_cam_world = np.linalg.inv(np.asarray(T_world_cam, dtype=np.float64))
    p = points_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = p[:, 2]
    front = z > min_depth_m
    p, z = p[front], z[front]
    spacing = np.broadcast_to(np.asarray(spacing_m, dtype=np.float64), front.shape)[front]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    u = np.rint(fx * p[:, 0] / z + cx).astype(np.int64)
    v = np.rint(fy * p[:, 1] / z + cy).astype(np.int64)
    r = np.clip(np.ceil(splat_scale * max(fx, fy) * spacing / (2.0 * z)), 0, max_radius_px).astype(np.int64)
    inside = (u + r >= 0) & (u - r < width) & (v + r >= 0) & (v - r < height)
    u, v, z, r = u[inside], v[inside], z[inside], r[inside]
    zbuf = zbuffer_squares(u, v, z, r, height, width)
    if occlusion_ratio > 0:
        k = 2 * occlusion_window_px + 1
        nearest = cv2.erode(zbuf.astype(np.float32), np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
        zbuf[zbuf > occlusion_ratio * nearest] = np.inf
    zbuf[~np.isfinite(zbuf)] = 0.0
    return zbuf.astype(np.float32)


def zbuffer_squares(u: np.ndarray, v: np.ndarray, z: np.ndarray, r: np.ndarray, height: int,
                    width: int) -> np.ndarray:
    """The smallest z of the squares covering each pixel (see the module docstring).

    Args:
        u, v: (N,) int64 pixel column and row of each point's centre; a centre may lie outside
            the image by up to its radius (its square is clipped).
        z: (N,) float64 depth of each point, metres.
        r: (N,) int64 radius of each point's square, pixels (>= 0; side ``2r + 1``).
        height, width: the image size.
    Returns:
        (height, width) float64: the smallest z whose square covers the pixel, inf where none.
    """
    if len(z) == 0:
        return np.full((height, width), np.inf)
    top = int(r.max())
    # a canvas with a margin of the largest radius holds every centre whose square meets the image
    ch, cw = height + 2 * top, width + 2 * top
    canvas = np.full((ch, cw), np.inf)
    flat = canvas.reshape(-1)
    index = (v + top) * cw + (u + top)
    kernel = np.ones((3, 3), np.uint8)
    for radius in range(top, -1, -1):
        if radius < top:
            # one pixel more for every point already placed (the margin keeps the canvas's border
            # out of the image's pixels)
            canvas = cv2.erode(canvas, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
            flat = canvas.reshape(-1)
        sel = r == radius
        if sel.any():
            np.minimum.at(flat, index[sel], z[sel])
    return canvas[top : top + height, top : top + width].copy()


def zbuffer_squares_loop(u: np.ndarray, v: np.ndarray, z: np.ndarray, r: np.ndarray, height: int,
                         width: int) -> np.ndarray:
    """:func:`zbuffer_squares` by drawing every square, offset by offset (the reference form: the
    tests and ``benchmarks/bench_prepare.py`` compare the two)."""
    zbuf = np.full(height * width, np.inf)
    for radius in np.unique(r):
        sel = r == radius
        us, vs, zs = u[sel], v[sel], z[sel]
        for dv in range(-radius, radius + 1):
            vv = vs + dv
            for du in range(-radius, radius + 1):
                uu = us + du
                ok = (uu >= 0) & (uu < width) & (vv >= 0) & (vv < height)
                np.minimum.at(zbuf, vv[ok] * width + uu[ok], zs[ok])
    return zbuf.reshape(height, width)
