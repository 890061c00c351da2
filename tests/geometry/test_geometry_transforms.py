"""Tests of depthbench.geometry.transforms: golden values, round trips, warps, gradcheck, bad shapes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from depthbench.core.errors import ShapeError
from depthbench.geometry.cameras import scale_intrinsics
from depthbench.geometry.errors import GeometryError
from depthbench.geometry.rotations import invert_pose_np, so3_exp
from depthbench.geometry.transforms import (
    INVALID_UV,
    backproject,
    compose,
    inverse_warp,
    invert_pose,
    pixel_grid,
    project,
    transform_points,
    warp_depth,
)

F64 = torch.float64


def _K(fx: float, fy: float, cx: float, cy: float, B: int = 1, dtype=F64) -> torch.Tensor:
    K = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=dtype)
    return K.expand(B, 3, 3).clone()


def _translation(x: float, y: float, z: float, B: int = 1, dtype=F64) -> torch.Tensor:
    T = torch.eye(4, dtype=dtype).repeat(B, 1, 1)
    T[:, :3, 3] = torch.tensor([x, y, z], dtype=dtype)
    return T


def _random_poses(B: int, seed: int) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (B, 1, 1))
    T[:, :3, :3] = so3_exp(rng.uniform(-1.0, 1.0, (B, 3)))
    T[:, :3, 3] = rng.normal(size=(B, 3))
    return torch.from_numpy(T)


# ----- golden values ------------------------------------------------------------------------------


def test_pixel_grid_golden():
    g = pixel_grid(2, 3, dtype=F64)
    assert g.shape == (1, 3, 2, 3)
    torch.testing.assert_close(g[0, 0], torch.tensor([[0.0, 1.0, 2.0], [0.0, 1.0, 2.0]], dtype=F64))
    torch.testing.assert_close(g[0, 1], torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], dtype=F64))
    assert (g[0, 2] == 1.0).all()


def test_backproject_depth_two_with_identity_K():
    depth = torch.full((2, 1, 3, 4), 2.0)
    points = backproject(depth, torch.eye(3).expand(2, 3, 3))
    u = torch.arange(4.0).expand(3, 4)
    v = torch.arange(3.0)[:, None].expand(3, 4)
    for b in range(2):
        torch.testing.assert_close(points[b, 0], 2 * u, rtol=0, atol=0)
        torch.testing.assert_close(points[b, 1], 2 * v, rtol=0, atol=0)
        assert (points[b, 2] == 2.0).all()


def test_project_optical_axis_and_points_behind():
    K = _K(100.0, 110.0, 31.5, 23.5)
    points = torch.tensor([[0.0, 0.0, 3.0], [1.0, 2.0, 4.0], [1.0, 1.0, 0.0], [1.0, 1.0, -2.0]], dtype=F64)
    uv, z = project(points.T.reshape(1, 3, 1, 4), K)
    torch.testing.assert_close(uv[0, :, 0, 0], torch.tensor([31.5, 23.5], dtype=F64), rtol=0, atol=0)
    torch.testing.assert_close(uv[0, :, 0, 1], torch.tensor([56.5, 78.5], dtype=F64), rtol=0, atol=1e-12)
    assert (uv[0, :, 0, 2:] == INVALID_UV).all()
    torch.testing.assert_close(z[0, 0, 0], torch.tensor([3.0, 4.0, 0.0, -2.0], dtype=F64))


def test_transform_points_golden():
    points = torch.tensor([1.0, 2.0, 3.0], dtype=F64).reshape(1, 3, 1, 1)
    T = _translation(0.5, 0.0, -1.0)
    T[0, :3, :3] = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=F64)  # yaw 90
    torch.testing.assert_close(
        transform_points(T, points).flatten(), torch.tensor([-1.5, 1.0, 2.0], dtype=F64)
    )


# ----- round trips --------------------------------------------------------------------------------


@pytest.mark.parametrize(("dtype", "atol"), [(torch.float32, 2e-4), (F64, 1e-11)])
def test_project_after_backproject_is_the_pixel_grid(dtype, atol):
    torch.manual_seed(0)
    depth = torch.rand(2, 1, 12, 16, dtype=dtype) * 9.0 + 0.5
    K = torch.stack([_K(20.0, 21.0, 7.5, 5.5, dtype=dtype)[0], _K(30.0, 28.0, 8.0, 6.0, dtype=dtype)[0]])
    uv, z = project(backproject(depth, torch.linalg.inv(K)), K)
    torch.testing.assert_close(
        uv, pixel_grid(12, 16, dtype=dtype)[:, :2].expand(2, 2, 12, 16), rtol=0, atol=atol
    )
    torch.testing.assert_close(z, depth, rtol=1e-6, atol=0)


def test_invert_and_compose_give_identity():
    T = _random_poses(8, seed=1)
    torch.testing.assert_close(
        compose(invert_pose(T), T), torch.eye(4, dtype=F64).expand(8, 4, 4), atol=1e-12, rtol=0
    )
    torch.testing.assert_close(
        compose(T, invert_pose(T)), torch.eye(4, dtype=F64).expand(8, 4, 4), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(invert_pose(T).numpy(), invert_pose_np(T.numpy()), atol=1e-14)


# ----- inverse_warp -------------------------------------------------------------------------------


def test_identity_pose_reproduces_the_image():
    torch.manual_seed(1)
    img = torch.rand(2, 3, 10, 14)
    depth = torch.rand(2, 1, 10, 14) * 4.0 + 1.0
    depth[0, 0, 3, 5] = 0.0  # invalid target depth
    K = _K(12.0, 12.0, 6.5, 4.5, B=2, dtype=torch.float32)
    warped, valid, extra = inverse_warp(img, depth, torch.eye(4).expand(2, 4, 4), K)
    assert valid.sum() == 2 * 10 * 14 - 1 and not valid[0, 0, 3, 5]  # border pixels stay valid
    torch.testing.assert_close(warped * valid, img * valid, rtol=0, atol=1e-5)
    torch.testing.assert_close(extra.z_src, depth)
    assert (extra.uv_src[0, :, 3, 5] == INVALID_UV).all()  # depth 0 backprojects to z = 0


def test_plane_translated_in_x_shifts_by_an_exact_number_of_pixels():
    # Powers of two make every step exact: fx = 32, plane at 2 m, baseline 0.125 m -> 2 px.
    H, W = 6, 16
    img = torch.arange(H * W, dtype=F64).reshape(1, 1, H, W)
    depth = torch.full((1, 1, H, W), 2.0, dtype=F64)
    T_world_tgt = torch.eye(4, dtype=F64)[None]
    T_world_src = _translation(0.125, 0.0, 0.0)  # the source camera sits 0.125 m to the right
    T_src_tgt = compose(invert_pose(T_world_src), T_world_tgt)
    warped, valid, extra = inverse_warp(img, depth, T_src_tgt, _K(32.0, 32.0, 8.0, 3.0))
    u = torch.arange(W, dtype=F64)
    assert (extra.uv_src[0, 0] == u - 2.0).all()  # bit-exact
    assert (extra.uv_src[0, 1] == torch.arange(H, dtype=F64)[:, None]).all()
    assert (~valid[..., :2]).all() and valid[..., 2:].all()
    torch.testing.assert_close(warped[..., 2:], img[..., :-2], rtol=0, atol=1e-12)


def test_plane_at_2m_with_10cm_baseline_shifts_by_fx_times_0_05():
    H, W = 8, 20
    torch.manual_seed(2)
    img = torch.rand(1, 2, H, W, dtype=F64)
    depth = torch.full((1, 1, H, W), 2.0, dtype=F64)
    warped, valid, extra = inverse_warp(img, depth, _translation(-0.1, 0.0, 0.0), _K(40.0, 40.0, 9.5, 3.5))
    torch.testing.assert_close(
        extra.uv_src[0, 0], torch.arange(W, dtype=F64).expand(H, W) - 2.0, rtol=0, atol=1e-12
    )
    assert (~valid[..., :2]).all() and valid[..., 2:].all()
    torch.testing.assert_close(warped[..., 2:], img[..., :-2], rtol=0, atol=1e-12)


def test_z_src_is_the_depth_in_the_source_frame():
    depth = torch.full((1, 1, 4, 5), 3.0, dtype=F64)
    _, valid, extra = inverse_warp(
        torch.zeros(1, 1, 4, 5, dtype=F64), depth, _translation(0.0, 0.0, 0.5), _K(5, 5, 2, 1.5)
    )
    assert (extra.z_src == 3.5).all()
    # moving the source camera 4 m forward puts the plane behind it: nothing valid, sentinel uv
    _, valid, extra = inverse_warp(
        torch.zeros(1, 1, 4, 5, dtype=F64), depth, _translation(0.0, 0.0, -4.0), _K(5, 5, 2, 1.5)
    )
    assert not valid.any() and (extra.z_src == -1.0).all() and (extra.uv_src == INVALID_UV).all()


def test_source_with_other_size_and_intrinsics():
    # Source at twice the resolution, K_src from the pixel-centre convention: sampling a ramp
    # I_src(u_s) = u_s at target pixel u gives u_s = (u + 0.5) * 2 - 0.5.
    K = _K(10.0, 10.0, 4.5, 2.5)
    K_src = torch.from_numpy(scale_intrinsics(K.numpy(), 2.0, 2.0))
    ramp = torch.arange(20, dtype=F64).expand(1, 1, 12, 20).clone()
    warped, valid, _ = inverse_warp(
        ramp, torch.full((1, 1, 6, 10), 1.5, dtype=F64), torch.eye(4, dtype=F64)[None], K, K_src
    )
    assert valid.all()
    torch.testing.assert_close(
        warped[0, 0], (2.0 * torch.arange(10, dtype=F64) + 0.5).expand(6, 10), rtol=0, atol=1e-12
    )


def test_warp_depth_samples_source_depth_and_masks_invalid_sources():
    H, W = 6, 16
    depth_tgt = torch.full((1, 1, H, W), 2.0, dtype=F64)
    depth_src = torch.full((1, 1, H, W), 2.0, dtype=F64)
    depth_src[0, 0, 3, 7] = 0.0  # one invalid source pixel
    out = warp_depth(depth_src, depth_tgt, _translation(-0.125, 0.0, 0.0), _K(32.0, 32.0, 8.0, 3.0))
    # target pixel (3, 9) lands on the invalid source pixel (3, 7)
    assert not out.valid[0, 0, 3, 9]
    ok = out.valid[0, 0]
    assert ok[:, :2].sum() == 0 and ok[:, 2:].sum() >= (H * (W - 2) - 3)  # at most its neighbours too
    assert ok[0, 2:].all() and ok[3, 12:].all()
    torch.testing.assert_close(out.depth_src_sampled[out.valid], out.z_src[out.valid], rtol=0, atol=1e-12)
    assert (out.z_src == 2.0).all()


# ----- gradients ----------------------------------------------------------------------------------


def test_gradcheck_inverse_warp_wrt_depth_translation_and_image():
    torch.manual_seed(3)
    H, W = 5, 6
    img = torch.rand(1, 2, H, W, dtype=F64, requires_grad=True)
    depth = (torch.rand(1, 1, H, W, dtype=F64) + 2.0).requires_grad_()
    t = torch.tensor([0.031, -0.017, 0.023], dtype=F64, requires_grad=True)
    R = torch.from_numpy(so3_exp([0.01, -0.02, 0.015]))
    K = _K(4.0, 4.2, 2.4, 2.1)

    def f(img, depth, t):
        T = torch.cat([torch.cat([R, t[:, None]], dim=1), torch.tensor([[0.0, 0, 0, 1]], dtype=F64)], dim=0)[
            None
        ]
        warped, valid, extra = inverse_warp(img, depth, T, K)
        return warped * valid, extra.z_src

    assert torch.autograd.gradcheck(f, (img, depth, t), eps=1e-6, atol=1e-6)


def test_gradcheck_backproject_and_project():
    torch.manual_seed(4)
    depth = (torch.rand(2, 1, 3, 4, dtype=F64) + 1.0).requires_grad_()
    K = _K(5.0, 6.0, 1.5, 1.0, B=2).requires_grad_()
    assert torch.autograd.gradcheck(lambda d, k: backproject(d, torch.linalg.inv(k)), (depth, K))
    points = torch.rand(2, 3, 3, 4, dtype=F64) + torch.tensor([0.0, 0.0, 1.0], dtype=F64).view(1, 3, 1, 1)
    assert torch.autograd.gradcheck(lambda p, k: project(p, k), (points.requires_grad_(), K))


# ----- bad input ----------------------------------------------------------------------------------


_I3, _I4 = torch.eye(3)[None], torch.eye(4)[None]
_D = torch.ones(1, 1, 4, 5)


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: backproject(torch.ones(1, 4, 5), _I3), r"^depth_m: expected 4 dimensions"),
        (lambda: backproject(torch.ones(2, 1, 4, 5), _I3), r"^K_inv: expected shape \(2, 3, 3\)"),
        (lambda: backproject(_D.long(), _I3), r"^depth_m: expected a floating-point tensor"),
        (lambda: project(torch.ones(1, 2, 4, 5), _I3), r"^points: expected shape \(B, 3, H, W\)"),
        (lambda: transform_points(_I3, torch.ones(1, 3, 2, 2)), r"^T_dst_src: expected shape"),
        (lambda: invert_pose(torch.eye(4)), r"^T: expected 3 dimensions"),
        (lambda: compose(_I4, torch.eye(4).repeat(2, 1, 1)), r"^T_b_c: expected shape \(1, 4, 4\)"),
        (lambda: inverse_warp(torch.ones(2, 3, 4, 5), _D, _I4, _I3),
         r"^src_image: expected shape \(1, C, H_src, W_src\)"),
        (lambda: inverse_warp(torch.ones(1, 3, 4, 5), _D, _I4, _I3, K_src=torch.eye(3)),
         r"^K_src: expected 3 dimensions"),
        (lambda: warp_depth(torch.ones(1, 2, 4, 5), _D, _I4, _I3),
         r"^depth_src_m: expected shape \(1, 1, H_src, W_src\)"),
    ],
)  # fmt: skip
def test_bad_shapes_raise_shape_error_naming_the_argument(call, pattern):
    with pytest.raises(ShapeError, match=pattern):
        call()


def test_bad_modes_raise():
    args = (torch.ones(1, 1, 4, 5), torch.ones(1, 1, 4, 5), torch.eye(4)[None], torch.eye(3)[None])
    with pytest.raises(GeometryError, match="padding_mode"):
        inverse_warp(*args, padding_mode="wrap")
    with pytest.raises(GeometryError, match="mode: expected one of"):
        inverse_warp(*args, mode="bicubic")
