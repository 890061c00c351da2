"""Tests of depthbench.geometry.cameras: golden values, round trips, pycolmap and cv2 agreement."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pycolmap
import pytest
import torch

from depthbench.core.errors import ShapeError
from depthbench.geometry.cameras import (
    KannalaBrandtCamera,
    PinholeCamera,
    RadTanCamera,
    camera_from_calibration,
    camera_from_colmap,
    crop_intrinsics,
    resize_intrinsics,
    scale_intrinsics,
)
from depthbench.geometry.errors import GeometryError

# EuRoC cam0 (sensor.yaml of the dataset).
EUROC_CAM0 = camera_from_calibration(
    "radial-tangential", 752, 480, [458.654, 457.296, 367.215, 248.375],
    [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
)  # fmt: skip
# Illustrative values (not a real calibration): a phone-like camera with k3, and a T265-like
# fisheye whose image corners lie beyond 90 degrees off-axis.
PHONE = camera_from_calibration(
    "radtan", 360, 640, [520.0, 521.0, 179.1, 318.7], [0.12, -0.31, 1e-3, -2e-3, 0.2]
)
T265 = camera_from_calibration(
    "Kannala-Brandt", 848, 800, [285.7, 285.9, 419.2, 401.1], [-0.00626, 0.0447, -0.0421, 0.00814]
)
PINHOLE = PinholeCamera(64, 48, 50.0, 51.0, 31.5, 23.5)
CAMERAS = {"pinhole": PINHOLE, "euroc": EUROC_CAM0, "phone": PHONE, "t265": T265}


def _points_in_view(camera, n: int, seed: int, max_angle_deg: float = 80.0) -> np.ndarray:
    """Random camera-frame points (0.3 .. 10 m) whose rays hit the image within max_angle."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0.0, 0.0], [camera.width - 1, camera.height - 1], (4 * n, 2))
    rays = camera.unproject_unit(uv)
    keep = np.isfinite(rays).all(axis=1) & (rays[:, 2] > math.cos(math.radians(max_angle_deg)))
    return rays[keep][:n] * rng.uniform(0.3, 10.0, (n, 1))


# ----- golden values ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CAMERAS))
def test_optical_axis_projects_to_principal_point(name):
    cam = CAMERAS[name]
    uv, valid = cam.project(np.array([[0.0, 0.0, 5.0]]))
    assert valid.all()
    np.testing.assert_array_equal(uv, [[cam.cx, cam.cy]])
    np.testing.assert_array_equal(cam.unproject([[cam.cx, cam.cy]]), [[0.0, 0.0, 1.0]])


def test_pinhole_golden():
    uv, valid = PINHOLE.project(np.array([[1.0, 2.0, 4.0], [1.0, 2.0, 0.0], [1.0, 2.0, -4.0]]))
    np.testing.assert_allclose(uv[0], [50.0 * 0.25 + 31.5, 51.0 * 0.5 + 23.5], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(valid, [True, False, False])
    assert np.isnan(uv[1:]).all()
    np.testing.assert_array_equal(PINHOLE.K, [[50.0, 0.0, 31.5], [0.0, 51.0, 23.5], [0.0, 0.0, 1.0]])


def test_radtan_golden():
    cam = RadTanCamera(100, 100, 100.0, 100.0, 50.0, 50.0, k1=0.1, p1=0.01)
    # (x, y) = (0.1, 0.2): r2 = 0.05, radial = 1.005;
    # x_d = 0.1005 + 2 * 0.01 * 0.02 = 0.1009, y_d = 0.201 + 0.01 * (0.05 + 0.08) = 0.2023
    uv, valid = cam.project(np.array([[0.2, 0.4, 2.0]]))
    assert valid.all()
    np.testing.assert_allclose(uv, [[60.09, 70.23]], rtol=0, atol=1e-12)


def test_kannala_brandt_golden():
    cam = KannalaBrandtCamera(100, 100, 100.0, 100.0, 50.0, 50.0, k1=0.1)
    # 45 deg off-axis in x: theta_d = pi/4 (1 + 0.1 (pi/4)^2)
    theta = math.pi / 4
    uv, valid = cam.project(np.array([[3.0, 0.0, 3.0]]))
    assert valid.all()
    np.testing.assert_allclose(uv, [[50.0 + 100.0 * theta * (1 + 0.1 * theta**2), 50.0]], rtol=0, atol=1e-12)


def test_params_and_model_names_follow_colmap():
    assert EUROC_CAM0.model == "OPENCV"
    assert EUROC_CAM0.params == (
        458.654,
        457.296,
        367.215,
        248.375,
        -0.28340811,
        0.07395907,
        0.00019359,
        1.76187114e-05,
    )
    assert PHONE.model == "FULL_OPENCV" and len(PHONE.params) == 12 and PHONE.params[8] == 0.2
    assert T265.model == "OPENCV_FISHEYE" and T265.params[4:] == (-0.00626, 0.0447, -0.0421, 0.00814)
    assert PINHOLE.model == "PINHOLE" and PINHOLE.params == (50.0, 51.0, 31.5, 23.5)
    np.testing.assert_array_equal(PHONE.distortion, [0.12, -0.31, 1e-3, -2e-3, 0.2])


# ----- round trips --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pinhole", "euroc", "phone"])
def test_project_after_unproject_is_identity_across_the_image(name):
    cam = CAMERAS[name]
    uv = cam.pixel_centres().reshape(-1, 2)
    rays = cam.unproject(uv)
    ok = np.isfinite(rays).all(axis=1)
    np.testing.assert_array_equal(rays[ok, 2], 1.0)
    back, valid = cam.project(rays[ok])
    assert valid.all()
    assert np.abs(back - uv[ok]).max() < 1e-9
    assert ok.all()


def test_kannala_brandt_round_trip_across_the_image_including_beyond_90_degrees():
    uv = T265.pixel_centres().reshape(-1, 2)
    unit = T265.unproject_unit(uv)
    assert np.isfinite(unit).all()
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0, rtol=0, atol=1e-12)
    z1 = T265.unproject(uv)
    behind = unit[:, 2] <= 0.0  # at or beyond 90 degrees: no z = 1 ray
    assert 0 < behind.sum() < 0.25 * behind.size
    assert np.isnan(z1[behind]).all() and np.isfinite(z1[~behind]).all()
    np.testing.assert_allclose(z1[~behind], unit[~behind] / unit[~behind, 2:], rtol=1e-12, atol=0)
    back, valid = T265.project(unit[~behind])
    assert valid.all()
    assert np.abs(back - uv[~behind]).max() < 1e-9


@pytest.mark.parametrize("name", list(CAMERAS))
def test_unproject_after_project_recovers_the_points(name):
    cam = CAMERAS[name]
    p = _points_in_view(cam, 500, seed=1)
    uv, valid = cam.project(p)
    assert valid.all()
    np.testing.assert_allclose(cam.unproject(uv) * p[:, 2:], p, rtol=1e-10, atol=1e-10)


def test_points_beyond_the_fold_are_invalid():
    cam = RadTanCamera(640, 480, 400.0, 400.0, 319.5, 239.5, k1=0.1, k2=-0.3)
    r_max = cam.max_undistorted_radius  # 1 + 0.3 s - 1.5 s^2 = 0  ->  s = (0.3 + sqrt(6.09)) / 3
    assert r_max == pytest.approx(math.sqrt((0.3 + math.sqrt(6.09)) / 3.0), abs=1e-12)
    _, valid = cam.project(np.array([[0.9 * r_max, 0.0, 1.0], [1.01 * r_max, 0.0, 1.0]]))
    np.testing.assert_array_equal(valid, [True, False])
    assert EUROC_CAM0.max_undistorted_radius == math.inf
    # Unprojection fails exactly for the pixels whose distorted radius lies beyond the fold's.
    uv = cam.pixel_centres().reshape(-1, 2)
    rays = cam.unproject(uv)
    r_d = np.hypot((uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy)
    beyond = r_d >= r_max * (1.0 + cam.k1 * r_max**2 + cam.k2 * r_max**4)
    assert 0 < beyond.sum() < 0.2 * beyond.size
    np.testing.assert_array_equal(np.isnan(rays).any(axis=1), beyond)
    back, valid = cam.project(rays[~beyond])
    assert valid.all() and np.abs(back - uv[~beyond]).max() < 1e-9


# ----- agreement with pycolmap and OpenCV ---------------------------------------------------------


@pytest.mark.parametrize("name", list(CAMERAS))
def test_projection_agrees_with_pycolmap(name):
    cam = CAMERAS[name]
    model, params = cam.to_colmap()
    pc = pycolmap.Camera(model=model, width=cam.width, height=cam.height, params=list(params))
    p = _points_in_view(cam, 500, seed=2)
    uv, _ = cam.project(p)
    # COLMAP puts the top-left pixel centre at (0.5, 0.5): its coordinates are ours + 0.5.
    assert np.abs(pc.img_from_cam(p) - (uv + 0.5)).max() < 1e-6
    # the same parameters without the shift give the same formula
    raw = pycolmap.Camera(model=cam.model, width=cam.width, height=cam.height, params=list(cam.params))
    assert np.abs(raw.img_from_cam(p) - uv).max() < 1e-6
    assert camera_from_colmap(pc.model_name, pc.width, pc.height, pc.params) == cam


@pytest.mark.parametrize("name", list(CAMERAS))
def test_unprojection_agrees_with_pycolmap(name):
    cam = CAMERAS[name]
    model, params = cam.to_colmap()
    pc = pycolmap.Camera(model=model, width=cam.width, height=cam.height, params=list(params))
    uv, _ = cam.project(_points_in_view(cam, 500, seed=3, max_angle_deg=80.0))
    # COLMAP's own iteration stops earlier than ours: ~1e-8 px reprojection residual.
    np.testing.assert_allclose(pc.cam_from_img(uv + 0.5), cam.unproject(uv)[:, :2], rtol=0, atol=1e-8)


def test_colmap_simple_models():
    cam = camera_from_colmap("SIMPLE_RADIAL", 640, 480, [500.0, 320.0, 240.0, -0.1])
    assert cam == RadTanCamera(640, 480, 500.0, 500.0, 319.5, 239.5, k1=-0.1)
    cam = camera_from_colmap("SIMPLE_PINHOLE", 640, 480, [500.0, 320.0, 240.0])
    assert type(cam) is PinholeCamera and (cam.cx, cam.cy) == (319.5, 239.5)
    with pytest.raises(GeometryError, match="expected 8 params, got 7"):
        camera_from_colmap("OPENCV", 640, 480, [1.0] * 7)


@pytest.mark.parametrize("name", ["euroc", "phone"])
def test_radtan_agrees_with_cv2(name):
    cam = CAMERAS[name]
    p = _points_in_view(cam, 500, seed=4)
    uv, _ = cam.project(p)
    cv_uv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.distortion)
    assert np.abs(cv_uv[:, 0] - uv).max() < 1e-9
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    cv_xy = cv2.undistortPoints(uv[:, None], cam.K, cam.distortion, None, None, None, crit)[:, 0]
    np.testing.assert_allclose(cv_xy, cam.unproject(uv)[:, :2], rtol=0, atol=1e-10)


def test_kannala_brandt_agrees_with_cv2_fisheye():
    p = _points_in_view(T265, 500, seed=5, max_angle_deg=89.0)
    uv, _ = T265.project(p)
    cv_uv, _ = cv2.fisheye.projectPoints(p[:, None], np.zeros(3), np.zeros(3), T265.K, T265.distortion)
    assert np.abs(cv_uv[:, 0] - uv).max() < 1e-9
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)
    cv_xy = cv2.fisheye.undistortPoints(uv[:, None], T265.K, T265.distortion, criteria=crit)[:, 0]
    np.testing.assert_allclose(cv_xy, T265.unproject(uv)[:, :2], rtol=1e-8, atol=1e-9)


# ----- resizing and cropping ----------------------------------------------------------------------


def test_resize_golden_pixel_centre_convention():
    half = EUROC_CAM0.resized(376, 240)
    assert (half.width, half.height) == (376, 240)
    assert half.fx == 458.654 / 2 and half.fy == 457.296 / 2
    assert half.cx == pytest.approx((367.215 + 0.5) / 2 - 0.5, abs=1e-12)
    assert half.cy == pytest.approx((248.375 + 0.5) / 2 - 0.5, abs=1e-12)
    assert (half.k1, half.k2, half.p1, half.p2) == (
        EUROC_CAM0.k1,
        EUROC_CAM0.k2,
        EUROC_CAM0.p1,
        EUROC_CAM0.p2,
    )
    assert EUROC_CAM0.scaled(0.5) == half
    back = half.resized(752, 480)
    np.testing.assert_allclose(back.params, EUROC_CAM0.params, rtol=1e-14)
    # a point moves from u to (u + 0.5) s - 0.5
    p = _points_in_view(EUROC_CAM0, 50, seed=6)
    np.testing.assert_allclose(half.project(p)[0], (EUROC_CAM0.project(p)[0] + 0.5) * 0.5 - 0.5, atol=1e-12)


def test_pixel_centre_convention_matches_cv2_resize():
    # Upsample a ramp I(u) = u by 2 with cv2: new pixel u' shows old position (u' + 0.5) / 2 - 0.5.
    ramp = np.tile(np.arange(16, dtype=np.float32), (4, 1))
    up = cv2.resize(ramp, (32, 8), interpolation=cv2.INTER_LINEAR)
    cam2 = PinholeCamera(16, 4, 10.0, 10.0, 7.5, 1.5).resized(32, 8)
    u_new = np.arange(2, 30, dtype=np.float64)
    # the old position of new pixel u' from the cameras: back to normalised, then old pixels
    old = ((u_new - cam2.cx) / cam2.fx) * 10.0 + 7.5
    np.testing.assert_allclose(up[0, 2:30], old, atol=1e-6)


def test_scaled_rejects_fractional_sizes():
    with pytest.raises(GeometryError, match="use resized"):
        EUROC_CAM0.scaled(0.3)


def test_crop_golden_and_bounds():
    crop = EUROC_CAM0.cropped(10, 20, 700, 400)
    assert (crop.width, crop.height, crop.cx, crop.cy, crop.fx) == (700, 400, 357.215, 228.375, 458.654)
    p = _points_in_view(EUROC_CAM0, 50, seed=7)
    np.testing.assert_allclose(crop.project(p)[0], EUROC_CAM0.project(p)[0] - [10.0, 20.0], atol=1e-12)
    with pytest.raises(GeometryError, match="not inside the 752x480 image"):
        EUROC_CAM0.cropped(100, 0, 700, 480)


def test_intrinsics_helpers_match_the_camera_methods():
    K = EUROC_CAM0.K
    np.testing.assert_allclose(scale_intrinsics(K, 0.5, 0.25), EUROC_CAM0.resized(376, 120).K, rtol=1e-15)
    np.testing.assert_allclose(
        resize_intrinsics(K, (480, 752), (120, 376)), EUROC_CAM0.resized(376, 120).K, rtol=1e-15
    )
    np.testing.assert_array_equal(crop_intrinsics(K, 10, 20), EUROC_CAM0.cropped(10, 20, 700, 400).K)
    Kt = torch.tensor(np.stack([K, K]), dtype=torch.float32)
    out = scale_intrinsics(Kt, 0.5, 0.5)
    assert isinstance(out, torch.Tensor) and out.shape == (2, 3, 3)
    np.testing.assert_allclose(out[1].numpy(), scale_intrinsics(K, 0.5, 0.5), rtol=1e-6)
    np.testing.assert_array_equal(Kt[0].numpy(), K.astype(np.float32))  # input untouched


# ----- construction and bad input -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("model", "cls"),
    [("pinhole", PinholeCamera), ("radial-tangential", RadTanCamera), ("radtan", RadTanCamera),
     ("plumb_bob", RadTanCamera), ("equidistant", KannalaBrandtCamera),
     ("Kannala-Brandt", KannalaBrandtCamera), ("kb4", KannalaBrandtCamera),
     ("OPENCV_FISHEYE", KannalaBrandtCamera)],
)  # fmt: skip
def test_camera_from_calibration_names(model, cls):
    dist = [] if cls is PinholeCamera else [0.01, 0.02, 0.003, 0.004]
    cam = camera_from_calibration(model, 640, 480, [500.0, 501.0, 319.5, 239.5], dist)
    assert type(cam) is cls and cam.fy == 501.0 and cam.cx == 319.5


def test_camera_from_calibration_errors():
    with pytest.raises(GeometryError, match="did you mean radtan"):
        camera_from_calibration("radtann", 640, 480, [500.0, 500.0, 319.5, 239.5], [0.0] * 4)
    with pytest.raises(GeometryError, match=r"expected distortion \(k1, k2, k3, k4\)"):
        camera_from_calibration("equidistant", 640, 480, [500.0, 500.0, 319.5, 239.5], [0.1] * 5)
    with pytest.raises(GeometryError, match="rational k4..k6 must be 0"):
        camera_from_calibration("radtan", 640, 480, [500.0, 500.0, 319.5, 239.5], [0.1] * 8)
    with pytest.raises(GeometryError, match="takes no distortion"):
        camera_from_calibration("pinhole", 640, 480, [500.0, 500.0, 319.5, 239.5], [0.1])
    with pytest.raises(ShapeError, match=r"intrinsics: expected \(fx, fy, cx, cy\), got 3"):
        camera_from_calibration("pinhole", 640, 480, [500.0, 319.5, 239.5])
    with pytest.raises(GeometryError, match=r"PinholeCamera.fx: expected > 0"):
        PinholeCamera(640, 480, 0.0, 500.0, 319.5, 239.5)
    with pytest.raises(GeometryError, match=r"RadTanCamera.width: expected a positive integer"):
        RadTanCamera(640.5, 480, 500.0, 500.0, 319.5, 239.5)


def test_bad_shapes_raise_shape_error_naming_the_argument():
    with pytest.raises(ShapeError, match=r"^points_cam: expected shape \(\.\.\., 3\)"):
        EUROC_CAM0.project(np.zeros((5, 2)))
    with pytest.raises(ShapeError, match=r"^uv: expected shape \(\.\.\., 2\)"):
        T265.unproject(np.zeros((5, 3)))
    with pytest.raises(ShapeError, match=r"^K: expected shape"):
        scale_intrinsics(np.eye(4), 1.0, 1.0)


def test_unit_rays_and_projection_validity_are_the_reduction_forms_bit_for_bit():
    """``unproject_unit`` divides by the norm summed as ``np.linalg.norm`` sums it, and ``project``'s
    validity is ``isfinite(uv).all(axis=-1)``: the same bits and booleans as those reductions."""
    rng = np.random.default_rng(7)
    uv = rng.uniform(-200.0, 1000.0, (300, 400, 2))
    for camera in (EUROC_CAM0, PinholeCamera(640, 480, 500.0, 510.0, 320.0, 240.0)):
        rays = camera.unproject(uv)
        want = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        np.testing.assert_array_equal(camera.unproject_unit(uv).view(np.uint64), want.view(np.uint64))
        points = rng.normal(size=(50_000, 3))
        points[::5, 2] *= -1.0
        points[::13] = np.inf
        with np.errstate(all="ignore"):
            got, valid = camera.project(points)
            in_range = camera._distort_points(points)[2]
        want_valid = (points[:, 2] > 0.0) & in_range & np.isfinite(got).all(axis=-1)
        assert 0 < valid.sum() < len(points)
        assert np.array_equal(valid, want_valid)
