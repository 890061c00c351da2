"""Dense depth from a point cloud: projection with a z-buffer and depth-dependent splats.

Each point is drawn as a square of side ``2r + 1`` pixels centred on its projection, with
``r = ceil(splat_scale · f · spacing_m / (2 z))`` (half the point spacing as seen at depth z, so
neighbouring squares touch; ``spacing_m`` may be given per point, for clouds of uneven density)
clipped to ``[0, max_radius_px]`` (``spacing_m`` is
the cloud's typical point spacing, ``f`` the focal length), and every pixel keeps the smallest z
that covers it. Near surfaces therefore cover the gaps between their points and far points do
not show through them. A last pass removes pixels much farther than the nearest depth in their
neighbourhood (``occlusion_ratio``): far points that slipped through a near surface's holes.
"""

from __future__ import annotations

import numpy as np

from depthbench.core.errors import ShapeError

__all__ = ["splat_depth"]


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
    zbuf = zbuf.reshape(height, width)
    if occlusion_ratio > 0:
        import cv2

        k = 2 * occlusion_window_px + 1
        nearest = cv2.erode(zbuf.astype(np.float32), np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
        zbuf[zbuf > occlusion_ratio * nearest] = np.inf
    zbuf[~np.isfinite(zbuf)] = 0.0
    return zbuf.astype(np.float32)
