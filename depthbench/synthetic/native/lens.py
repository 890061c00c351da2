"""Rendering through a real lens: a wide pinhole view, resampled into a distorted camera.

The renderer is pinhole. To write what a distorted camera (EuRoC's radial-tangential cam0, the
T265's Kannala-Brandt fisheye, the iPhone's radial-tangential camera) records, a pinhole view is
rendered that covers every ray the distorted image sees, at the distorted camera's centre
resolution, and resampled into the distorted image with
``depthbench.geometry.undistort.CameraRemap`` (the map ``distort_image`` builds, kept per camera).
Fisheye pixels beyond ``max_half_angle_deg`` off-axis (a pinhole cannot reach 90 degrees) are left
black and reported invalid, much like the dark rim around a real fisheye image circle.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from depthbench.geometry.cameras import PinholeCamera

__all__ = ["covering_pinhole", "render_through_lens"]


def _border_and_grid(width: int, height: int, step: int = 16) -> np.ndarray:
    us = np.arange(width, dtype=np.float64)
    vs = np.arange(height, dtype=np.float64)
    edges = [
        np.stack([us, np.zeros_like(us) - 0.5], 1),
        np.stack([us, np.zeros_like(us) + height - 0.5], 1),
        np.stack([np.zeros_like(vs) - 0.5, vs], 1),
        np.stack([np.zeros_like(vs) + width - 0.5, vs], 1),
    ]
    gu, gv = np.meshgrid(np.arange(0, width, step, dtype=np.float64), np.arange(0, height, step, dtype=np.float64))
    edges.append(np.stack([gu.ravel(), gv.ravel()], 1))
    uv = np.concatenate(edges)
    uv[:, 0] = np.clip(uv[:, 0], -0.5, width - 0.5)
    uv[:, 1] = np.clip(uv[:, 1], -0.5, height - 0.5)
    return uv


def covering_pinhole(
    camera: PinholeCamera, *, max_half_angle_deg: float = 72.0, focal_scale: float = 1.0, margin_px: int = 3
) -> PinholeCamera:
    """The smallest pinhole camera, axis-aligned with ``camera``, that sees every ray it sees.

    Args:
        camera: the distorted camera (any :mod:`depthbench.geometry.cameras` model).
        max_half_angle_deg: rays further off-axis are not covered (needed for fisheyes).
        focal_scale: pinhole focal = ``focal_scale`` x the camera's; 1 keeps the centre resolution.
        margin_px: extra pixels on every side, so that bilinear resampling never reads outside.
    Returns:
        A :class:`PinholeCamera` (same optical axis, principal point placed to cover the rays).
    """
    rays = camera.unproject_unit(_border_and_grid(camera.width, camera.height))
    rays = rays[np.all(np.isfinite(rays), axis=1)]
    cap = math.radians(max_half_angle_deg)
    theta = np.arccos(np.clip(rays[:, 2], -1.0, 1.0))
    beyond = theta > cap
    if np.any(beyond):  # pull the ray back to the cap angle, same azimuth
        az = np.arctan2(rays[beyond, 1], rays[beyond, 0])
        rays[beyond] = np.stack([np.sin(cap) * np.cos(az), np.sin(cap) * np.sin(az), np.full(az.shape, np.cos(cap))], 1)
    x = rays[:, 0] / rays[:, 2]
    y = rays[:, 1] / rays[:, 2]
    fx, fy = camera.fx * focal_scale, camera.fy * focal_scale
    u0, u1 = fx * x.min(), fx * x.max()
    v0, v1 = fy * y.min(), fy * y.max()
    width = int(math.ceil(u1 - u0)) + 1 + 2 * margin_px
    height = int(math.ceil(v1 - v0)) + 1 + 2 * margin_px
    return PinholeCamera(width=width, height=height, fx=fx, fy=fy, cx=-u0 + margin_px, cy=-v0 + margin_px)


@lru_cache(maxsize=16)
def _cached_remap(camera: PinholeCamera, max_half_angle_deg: float, focal_scale: float):
    from depthbench.geometry.undistort import CameraRemap

    wide = covering_pinhole(camera, max_half_angle_deg=max_half_angle_deg, focal_scale=focal_scale)
    remap = CameraRemap(wide, camera)
    rays = camera.unproject_unit(camera.pixel_centres())
    within = np.arccos(np.clip(np.nan_to_num(rays[..., 2], nan=-1.0), -1.0, 1.0)) <= math.radians(max_half_angle_deg)
    return wide, remap, remap.valid & within


def render_through_lens(
    sequence,
    index: int,
    camera: PinholeCamera,
    T_body_cam: np.ndarray,
    *,
    noise: bool = True,
    max_half_angle_deg: float = 72.0,
    focal_scale: float = 1.0,
):
    """Render frame ``index`` of ``sequence`` as ``camera`` (distorted or not) sees it.

    Args:
        sequence: a :class:`depthbench.synthetic.sequence.SyntheticSequence`.
        index: frame index into ``sequence.t_ns``.
        camera: the camera model to write (its size is the output size).
        T_body_cam: (4, 4) camera -> body.
        noise: passed to the renderer (exposure and sensor noise).
        max_half_angle_deg, focal_scale: see :func:`covering_pinhole`.
    Returns:
        ``(image, valid)``: (H, W, 3) uint8 RGB and (H, W) bool, the pixels that a rendered ray
        reached (False beyond the fisheye cap); invalid pixels are black.
    """
    if not camera.is_distorted:
        r = sequence.render(index, camera.K, camera.width, camera.height, T_body_cam, noise=noise)
        return r.image, np.ones(r.image.shape[:2], dtype=bool)
    wide, remap, valid = _cached_remap(camera, float(max_half_angle_deg), float(focal_scale))
    r = sequence.render(index, wide.K, wide.width, wide.height, T_body_cam, noise=noise)
    image = remap.apply(np.asarray(r.image))
    image[~valid] = 0
    return image, valid.copy()
