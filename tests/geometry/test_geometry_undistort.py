"""Tests of depthbench.geometry.undistort: cv2 agreement, target choice, distort/undistort round trip."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from depthbench.core.errors import ShapeError
from depthbench.geometry.cameras import PinholeCamera, camera_from_calibration
from depthbench.geometry.errors import GeometryError
from depthbench.geometry.undistort import CameraRemap, UndistortMap, distort_image, pinhole_target

# EuRoC cam0 at half resolution, and an illustrative T265-like fisheye at quarter resolution.
EUROC_HALF = camera_from_calibration(
    "radtan",
    752,
    480,
    [458.654, 457.296, 367.215, 248.375],
    [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
).scaled(0.5)
T265_QUARTER = camera_from_calibration(
    "kb4", 848, 800, [285.7, 285.9, 419.2, 401.1], [-0.00626, 0.0447, -0.0421, 0.00814]
).scaled(0.25)


def _pattern(camera: PinholeCamera, dtype=np.uint8) -> np.ndarray:
    """A smooth test image (periods of 23 to 61 px), values in [17.5, 237.5]."""
    uv = camera.pixel_centres()
    u, v = uv[..., 0], uv[..., 1]
    img = (
        127.5
        + 60 * np.sin(2 * np.pi * u / 37) * np.cos(2 * np.pi * v / 23)
        + 50 * np.sin(2 * np.pi * (u + v) / 61)
    )
    return img.astype(dtype)


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    err = a.astype(np.float64) - b.astype(np.float64)
    return float(10 * np.log10(255.0**2 / np.mean(err**2)))


def test_identity_remap_returns_the_image():
    cam = PinholeCamera(64, 48, 50.0, 50.0, 31.5, 23.5)
    img = _pattern(cam)
    m = UndistortMap(cam, cam)
    assert m.valid.all()
    np.testing.assert_allclose(m.map_x, np.tile(np.arange(64, dtype=np.float32), (48, 1)), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(m.apply(img), img)
    np.testing.assert_array_equal(m.apply_nearest(img), img)


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_maps_agree_with_cv2_radtan(alpha):
    target = pinhole_target(EUROC_HALF, 320, 240, alpha=alpha)
    m = UndistortMap(EUROC_HALF, target)
    mx, my = cv2.initUndistortRectifyMap(
        EUROC_HALF.K, EUROC_HALF.distortion, None, target.K, target.size, cv2.CV_32FC1
    )
    assert np.abs(mx - m.map_x)[m.valid].max() < 1e-3
    assert np.abs(my - m.map_y)[m.valid].max() < 1e-3


def test_maps_agree_with_cv2_fisheye():
    target = pinhole_target(T265_QUARTER, 160, 120, max_angle_deg=60.0)
    m = UndistortMap(T265_QUARTER, target)
    mx, my = cv2.fisheye.initUndistortRectifyMap(
        T265_QUARTER.K, T265_QUARTER.distortion, np.eye(3), target.K, target.size, cv2.CV_32FC1
    )
    assert m.valid.all()
    assert np.abs(mx - m.map_x).max() < 1e-3 and np.abs(my - m.map_y).max() < 1e-3


@pytest.mark.parametrize("camera", [EUROC_HALF, T265_QUARTER], ids=["radtan", "kb"])
def test_alpha_zero_has_no_black_border_and_alpha_one_keeps_every_source_pixel(camera):
    inner = UndistortMap(camera, pinhole_target(camera, 200, 150, alpha=0.0, max_angle_deg=60.0))
    assert inner.valid.all()
    outer_cam = pinhole_target(camera, 200, 150, alpha=1.0, max_angle_deg=60.0)
    # every source pixel within 60 degrees lands inside the alpha = 1 view
    rays = camera.unproject_unit(camera.pixel_centres().reshape(-1, 2))
    keep = rays[:, 2] > np.cos(np.radians(60.0))
    uv, valid = outer_cam.project(rays[keep])
    assert valid.all() and outer_cam.in_image(uv).all()


def test_alpha_zero_is_close_to_cv2_optimal_new_camera_matrix():
    # cv2 samples the border on a 9 x 9 grid; the rectangles agree to a fraction of a pixel.
    K_cv, _ = cv2.getOptimalNewCameraMatrix(
        EUROC_HALF.K, EUROC_HALF.distortion, EUROC_HALF.size, 0.0, (320, 240)
    )
    np.testing.assert_allclose(pinhole_target(EUROC_HALF, 320, 240).K, K_cv, rtol=2e-3)


def test_barrel_distortion_leaves_black_corners_at_alpha_one():
    m = UndistortMap(EUROC_HALF, pinhole_target(EUROC_HALF, 320, 240, alpha=1.0))
    assert 0.7 < m.valid.mean() < 0.95
    assert not m.valid[0, 0] and m.valid[120, 160]
    out = m.apply(np.full((240, 376), 200, np.uint8))
    assert out[0, 0] == 0 and (out[m.valid] == 200).all()


@pytest.mark.parametrize(
    ("camera", "max_angle", "min_psnr"),
    [(EUROC_HALF, 80.0, 50.0), (T265_QUARTER, 50.0, 42.0)],
    ids=["radtan", "kb"],
)
def test_undistort_after_distort_gives_back_the_image(camera, max_angle, min_psnr):
    wide = pinhole_target(camera, 200, 160, alpha=1.0, max_angle_deg=max_angle)
    img = _pattern(wide)
    distorted, dvalid = distort_image(img, wide, camera)
    assert distorted.shape == (camera.height, camera.width) and distorted.dtype == np.uint8
    assert (distorted[~dvalid] == 0).all()
    m = UndistortMap(camera, wide)
    back = m.apply(distorted)
    # compare where every bilinear neighbour came from inside the pinhole image
    ok = m.valid & (m.apply(dvalid.astype(np.float32)) == 1.0)
    assert ok.mean() > 0.8
    assert _psnr(back[ok], img[ok]) > min_psnr


def test_apply_nearest_does_not_mix_depth_values():
    rng = np.random.default_rng(0)
    depth = rng.choice(np.array([0.0, 1.5, 2.0, 7.25], np.float32), size=(240, 376))
    m = UndistortMap(EUROC_HALF, pinhole_target(EUROC_HALF, 188, 120))
    out = m.apply_nearest(depth)
    assert out.dtype == np.float32 and out.shape == (120, 188)
    assert set(np.unique(out)) <= {0.0, 1.5, 2.0, 7.25}
    # each output pixel is the source pixel nearest to its map coordinate
    rows, cols = np.rint(m.map_y).astype(int), np.rint(m.map_x).astype(int)
    np.testing.assert_array_equal(out, depth[rows, cols])


def test_multichannel_images():
    m = UndistortMap(EUROC_HALF, pinhole_target(EUROC_HALF, 160, 100))
    rgb = np.stack(
        [_pattern(EUROC_HALF), 255 - _pattern(EUROC_HALF), np.full((240, 376), 9, np.uint8)], axis=-1
    )
    out = m.apply(rgb)
    assert out.shape == (100, 160, 3)
    np.testing.assert_array_equal(out[..., 1], m.apply(rgb[..., 1]))
    six = np.concatenate([rgb, rgb], axis=-1)
    np.testing.assert_array_equal(m.apply(six)[..., 3:], out)
    np.testing.assert_array_equal(m.apply(rgb[..., :1])[..., 0], out[..., 0])


def test_remap_between_any_cameras_and_bad_input():
    m = CameraRemap(EUROC_HALF, T265_QUARTER)  # radtan -> fisheye: only the overlap is valid
    assert 0.0 < m.valid.mean() < 1.0
    with pytest.raises(GeometryError, match="target must be a PinholeCamera"):
        UndistortMap(EUROC_HALF, T265_QUARTER)
    with pytest.raises(ShapeError, match=r"^image: expected shape \(240, 376\[, C\]\), got \(240, 375\)"):
        UndistortMap(EUROC_HALF, pinhole_target(EUROC_HALF, 100, 80)).apply(np.zeros((240, 375), np.uint8))
    with pytest.raises(GeometryError, match="alpha must be in"):
        pinhole_target(EUROC_HALF, 100, 80, alpha=1.5)


def test_square_pixel_target_crops_instead_of_stretching():
    from depthbench.geometry.cameras import RadTanCamera
    from depthbench.geometry.undistort import UndistortMap, pinhole_target

    cam = RadTanCamera(752, 480, 458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359,
                       1.76187114e-05)
    stretched = pinhole_target(cam, 752, 501)
    square = pinhole_target(cam, 752, 501, square_pixels=True)
    assert stretched.fx != pytest.approx(stretched.fy, rel=1e-3)
    assert square.fx == square.fy == max(stretched.fx, stretched.fy)
    # still no black border: every destination pixel sees the source
    assert UndistortMap(cam, square).valid.all()


@pytest.mark.parametrize("src_name", ["euroc", "t265"])
def test_maps_are_the_whole_array_formula_bit_for_bit(src_name):
    """The maps combine the per-axis tests with & (not ``.all(axis=-1)``): the same maps, bit for
    bit, as the formula written with whole-array reductions, undistorting and distorting."""
    camera = {"euroc": EUROC_HALF, "t265": T265_QUARTER}[src_name]
    pinhole = pinhole_target(camera, 192, 128, alpha=0.0, square_pixels=True)
    for src, dst in ((camera, pinhole), (pinhole, camera)):
        with np.errstate(all="ignore"):
            rays = dst.unproject_unit(dst.pixel_centres())
            uv, ok = src.project(np.nan_to_num(rays, nan=0.0))
        ok &= np.isfinite(rays).all(axis=-1)
        uv = np.where(ok[..., None], uv, -1.0)
        upper = np.array([src.width - 1, src.height - 1], dtype=np.float64)
        ok &= ((uv >= -1e-6) & (uv <= upper + 1e-6)).all(axis=-1)
        uv = np.where(ok[..., None], np.clip(uv, 0.0, upper), -1.0).astype(np.float32)
        remap = CameraRemap(src, dst)
        assert 0 < ok.sum() and np.array_equal(remap.valid, ok)
        np.testing.assert_array_equal(remap.map_x.view(np.uint32), uv[..., 0].view(np.uint32))
        np.testing.assert_array_equal(remap.map_y.view(np.uint32), uv[..., 1].view(np.uint32))
