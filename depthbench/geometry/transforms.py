"""Batched, differentiable pinhole geometry in torch: backproject, transform, project, warp.

Conventions
-----------
- Pixels: u right, v down, pixel centres at integer coordinates (the top-left pixel centre is
  (0, 0)), the same as :mod:`depthbench.geometry.cameras`.
- Camera frame: x right, y down, z forward, metres. Depth is z-depth in metres; 0 (or any value
  <= 0) marks an invalid pixel.
- ``T_a_b`` (B, 4, 4) maps points in frame b to frame a: ``p_a = T_a_b @ p_b``. For a target
  frame t and a source frame s with world poses, ``T_src_tgt = inv(T_world_src) @ T_world_tgt``.
- No epsilons: divisions by z happen only where z > 0; elsewhere the results carry a sentinel
  and a validity mask says which pixels to use.
- All functions work for any floating dtype and device; inputs must share them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from depthbench.core.errors import ShapeError, check_shape
from depthbench.geometry.errors import GeometryError

__all__ = [
    "INVALID_UV",
    "BOUNDS_TOL_PX",
    "WarpExtra",
    "DepthWarp",
    "pixel_grid",
    "backproject",
    "transform_points",
    "project",
    "invert_pose",
    "compose",
    "inverse_warp",
    "warp_depth",
]

#: Reprojections this close (pixels) outside the source's pixel-centre rectangle are float rounding
#: of border pixels (an identity warp in float32 lands at W - 1 + 1e-5): they count as in bounds.
#: ``grid_sample`` clamps (or zero-weights) the sub-1e-3-pixel overshoot, so the value is unaffected.
BOUNDS_TOL_PX = 1.0e-3

#: Pixel coordinate given by :func:`project` to points with z <= 0: finite (safe for grid_sample
#: and float16) and outside every image, since valid coordinates are >= 0.
INVALID_UV = -1.0e4


def _check_float(name: str, t: Tensor) -> None:
    if not isinstance(t, Tensor):
        raise ShapeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    if not t.is_floating_point():
        raise ShapeError(f"{name}: expected a floating-point tensor, got dtype {t.dtype}")


def pixel_grid(H: int, W: int, device=None, dtype: torch.dtype = torch.float32) -> Tensor:
    """Homogeneous pixel-centre coordinates.

    Args:
        H, W: image size in pixels.
        device, dtype: of the result.
    Returns:
        (1, 3, H, W) tensor with channel 0 = u (column index), 1 = v (row index), 2 = 1.
    """
    if H <= 0 or W <= 0:
        raise ShapeError(f"pixel_grid: expected positive H, W, got {H} x {W}")
    v, u = torch.meshgrid(
        torch.arange(H, device=device, dtype=dtype),
        torch.arange(W, device=device, dtype=dtype),
        indexing="ij",
    )
    return torch.stack([u, v, torch.ones_like(u)], dim=0).unsqueeze(0)


def backproject(depth_m: Tensor, K_inv: Tensor) -> Tensor:
    """Lift z-depth to camera-frame points: ``X = depth * K^-1 [u, v, 1]^T``.

    Args:
        depth_m: (B, 1, H, W) float, metres, z-depth; <= 0 = invalid (gives the point 0 x ray,
            i.e. the camera centre for 0; mask it downstream).
        K_inv: (B, 3, 3) inverse pinhole intrinsics for this H x W (pixels -> normalised).
    Returns:
        (B, 3, H, W) points in metres, x right, y down, z forward (z = depth).
    """
    _check_float("depth_m", depth_m)
    _check_float("K_inv", K_inv)
    s = check_shape("depth_m", depth_m, ["B", 1, "H", "W"])
    check_shape("K_inv", K_inv, [s["B"], 3, 3])
    pix = pixel_grid(s["H"], s["W"], depth_m.device, depth_m.dtype).flatten(2)  # (1, 3, HW)
    rays = K_inv @ pix  # (B, 3, HW)
    return rays.view(s["B"], 3, s["H"], s["W"]) * depth_m


def transform_points(T_dst_src: Tensor, points: Tensor) -> Tensor:
    """Apply rigid transforms to point maps: ``p_dst = R p_src + t``.

    Args:
        T_dst_src: (B, 4, 4) poses mapping src-frame points to the dst frame.
        points: (B, 3, H, W) points in the src frame, metres.
    Returns:
        (B, 3, H, W) points in the dst frame, metres.
    """
    _check_float("T_dst_src", T_dst_src)
    _check_float("points", points)
    s = check_shape("points", points, ["B", 3, "H", "W"])
    check_shape("T_dst_src", T_dst_src, [s["B"], 4, 4])
    flat = points.flatten(2)
    out = T_dst_src[:, :3, :3] @ flat + T_dst_src[:, :3, 3:]
    return out.view_as(points)


def project(points: Tensor, K: Tensor) -> tuple[Tensor, Tensor]:
    """Project camera-frame points with pinhole intrinsics.

    Args:
        points: (B, 3, H, W) points in metres in the camera frame.
        K: (B, 3, 3) pinhole intrinsics in pixels.
    Returns:
        ``(uv, z)``: (B, 2, H, W) pixel coordinates (u, v), and (B, 1, H, W) the points' z in
        metres. Where z <= 0 the point is behind the camera: ``uv`` is :data:`INVALID_UV` there
        (finite, out of bounds, zero gradient); callers mask ``z <= 0``.
    """
    _check_float("points", points)
    _check_float("K", K)
    s = check_shape("points", points, ["B", 3, "H", "W"])
    check_shape("K", K, [s["B"], 3, 3])
    cam = (K @ points.flatten(2)).view_as(points)
    z = points[:, 2:3]
    front = z > 0
    safe_z = torch.where(front, z, torch.ones_like(z))  # no division where z <= 0
    uv = cam[:, :2] / safe_z
    uv = torch.where(front, uv, torch.full_like(uv, INVALID_UV))
    return uv, z


def invert_pose(T: Tensor) -> Tensor:
    """Invert rigid poses: ``T_a_b`` (B, 4, 4) -> ``T_b_a`` (B, 4, 4), via (R^T, -R^T t)."""
    _check_float("T", T)
    s = check_shape("T", T, ["B", 4, 4])
    Rt = T[:, :3, :3].transpose(1, 2)
    t = -Rt @ T[:, :3, 3:]
    bottom = torch.zeros(s["B"], 1, 4, dtype=T.dtype, device=T.device)
    bottom[:, 0, 3] = 1.0
    return torch.cat([torch.cat([Rt, t], dim=2), bottom], dim=1)


def compose(T_a_b: Tensor, T_b_c: Tensor) -> Tensor:
    """Compose poses: ``T_a_c = T_a_b @ T_b_c``, each (B, 4, 4)."""
    _check_float("T_a_b", T_a_b)
    _check_float("T_b_c", T_b_c)
    s = check_shape("T_a_b", T_a_b, ["B", 4, 4])
    check_shape("T_b_c", T_b_c, [s["B"], 4, 4])
    return T_a_b @ T_b_c


@dataclass(frozen=True)
class WarpExtra:
    """By-products of :func:`inverse_warp`, per target pixel.

    Attributes:
        z_src: (B, 1, H, W) metres, z-depth of the target pixel's 3-D point in the source frame
            (SelfTune's d_{t->t'}); meaningful where ``valid``.
        uv_src: (B, 2, H, W) pixels, where that point lands in the source image; :data:`INVALID_UV`
            where z_src <= 0.
    """

    z_src: Tensor
    uv_src: Tensor


@dataclass(frozen=True)
class DepthWarp:
    """Result of :func:`warp_depth`, per target pixel.

    Attributes:
        depth_src_sampled: (B, 1, H, W) metres, the source depth map sampled bilinearly at
            ``uv_src`` (SelfTune's \\hat d_{t'}); meaningful where ``valid``.
        z_src: (B, 1, H, W) metres, depth of the target point in the source frame (d_{t->t'}).
        uv_src: (B, 2, H, W) pixels in the source image.
        valid: (B, 1, H, W) bool: :func:`inverse_warp`'s mask and all source pixels that
            contribute to the bilinear sample have depth > 0.
    """

    depth_src_sampled: Tensor
    z_src: Tensor
    uv_src: Tensor
    valid: Tensor


_PADDING_MODES = ("border", "zeros", "reflection")
_SAMPLE_MODES = ("bilinear", "nearest")


def inverse_warp(
    src_image: Tensor,
    depth_tgt_m: Tensor,
    T_src_tgt: Tensor,
    K: Tensor,
    K_src: Tensor | None = None,
    padding_mode: str = "border",
    mode: str = "bilinear",
) -> tuple[Tensor, Tensor, WarpExtra]:
    """Synthesise the target view by sampling the source image at the target pixels' reprojections.

    Each target pixel is backprojected with its depth and ``K``, moved into the source frame
    with ``T_src_tgt``, projected with ``K_src`` and the source image is sampled there with
    ``grid_sample(align_corners=True)`` (coordinates normalised by W_src - 1 and H_src - 1, so
    pixel centres at integers map exactly). Any per-pixel map can be warped: a source depth map
    passed as ``src_image`` gives the source depth at the same coordinates (see
    :func:`warp_depth`, which also masks invalid source depth).

    Args:
        src_image: (B, C, H_src, W_src) float source image (any units).
        depth_tgt_m: (B, 1, H, W) float metres, target z-depth; <= 0 = invalid.
        T_src_tgt: (B, 4, 4) maps target-camera points to the source camera,
            ``inv(T_world_src) @ T_world_tgt``.
        K: (B, 3, 3) target intrinsics in pixels (for H x W).
        K_src: (B, 3, 3) source intrinsics for H_src x W_src; defaults to ``K``.
        padding_mode: ``grid_sample`` padding for out-of-bounds samples ("border", "zeros",
            "reflection"); such pixels are invalid anyway.
        mode: ``grid_sample`` interpolation, "bilinear" (differentiable in the coordinates) or
            "nearest".
    Returns:
        ``(warped, valid, extra)``: (B, C, H, W) sampled source values; (B, 1, H, W) bool, True
        where ``depth_tgt_m > 0``, ``z_src > 0`` and ``0 <= u <= W_src - 1``,
        ``0 <= v <= H_src - 1`` (each up to :data:`BOUNDS_TOL_PX` of rounding); and a
        :class:`WarpExtra` with ``z_src`` and ``uv_src``.
    """
    for name, t in (
        ("src_image", src_image),
        ("depth_tgt_m", depth_tgt_m),
        ("T_src_tgt", T_src_tgt),
        ("K", K),
    ):
        _check_float(name, t)
    s = check_shape("depth_tgt_m", depth_tgt_m, ["B", 1, "H", "W"])
    src = check_shape("src_image", src_image, [s["B"], "C", "H_src", "W_src"])
    check_shape("T_src_tgt", T_src_tgt, [s["B"], 4, 4])
    check_shape("K", K, [s["B"], 3, 3])
    if K_src is None:
        K_src = K
    else:
        _check_float("K_src", K_src)
        check_shape("K_src", K_src, [s["B"], 3, 3])
    if padding_mode not in _PADDING_MODES:
        raise GeometryError(f"padding_mode: expected one of {_PADDING_MODES}, got {padding_mode!r}")
    if mode not in _SAMPLE_MODES:
        raise GeometryError(f"mode: expected one of {_SAMPLE_MODES}, got {mode!r}")
    H_src, W_src = src["H_src"], src["W_src"]
    if H_src < 2 or W_src < 2:
        raise ShapeError(
            f"src_image: need at least 2 x 2 pixels to normalise coordinates, got {tuple(src_image.shape)}"
        )

    points_tgt = backproject(depth_tgt_m, torch.linalg.inv(K))
    points_src = transform_points(T_src_tgt, points_tgt)
    uv_src, z_src = project(points_src, K_src)
    u, v = uv_src[:, 0:1], uv_src[:, 1:2]
    tol = BOUNDS_TOL_PX
    in_bounds = (u >= -tol) & (u <= W_src - 1 + tol) & (v >= -tol) & (v <= H_src - 1 + tol)
    valid = (depth_tgt_m > 0) & (z_src > 0) & in_bounds
    grid = torch.stack(
        [2.0 * uv_src[:, 0] / (W_src - 1) - 1.0, 2.0 * uv_src[:, 1] / (H_src - 1) - 1.0], dim=-1
    )
    warped = F.grid_sample(src_image, grid, mode=mode, padding_mode=padding_mode, align_corners=True)
    return warped, valid, WarpExtra(z_src=z_src, uv_src=uv_src)


def warp_depth(
    depth_src_m: Tensor, depth_tgt_m: Tensor, T_src_tgt: Tensor, K: Tensor, K_src: Tensor | None = None
) -> DepthWarp:
    """Sample the source depth map where the target pixels land (for depth-consistency losses).

    Args:
        depth_src_m: (B, 1, H_src, W_src) float metres, source z-depth; <= 0 = invalid.
        depth_tgt_m, T_src_tgt, K, K_src: as in :func:`inverse_warp`.
    Returns:
        A :class:`DepthWarp`. A pixel is valid where :func:`inverse_warp` says so and every
        source pixel with non-zero bilinear weight has depth > 0 (so invalid zeros are never
        blended in). The loss ``|z_src - depth_src_sampled|`` over ``valid`` is SelfTune's L_c.
    """
    _check_float("depth_src_m", depth_src_m)
    s = check_shape("depth_tgt_m", depth_tgt_m, ["B", 1, "H", "W"])
    check_shape("depth_src_m", depth_src_m, [s["B"], 1, "H_src", "W_src"])
    invalid_src = (depth_src_m <= 0).to(depth_src_m.dtype)
    stacked = torch.cat([depth_src_m, invalid_src], dim=1)
    sampled, valid, extra = inverse_warp(stacked, depth_tgt_m, T_src_tgt, K, K_src, padding_mode="zeros")
    # The sampled invalid-indicator is exactly 0 only when all weighted neighbours are valid.
    valid = valid & (sampled[:, 1:2] == 0)
    return DepthWarp(sampled[:, 0:1], extra.z_src, extra.uv_src, valid)
