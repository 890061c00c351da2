"""Resampling images between cameras that share a centre and orientation (undistort, distort, resize).

A :class:`CameraRemap` is built once from a source camera and a destination camera and then
applied to every frame with ``cv2.remap``. For each destination pixel centre it unprojects the
ray with the destination model and projects it with the source model (both from
:mod:`depthbench.geometry.cameras`, in float64), so undistortion agrees exactly with the
``project`` / ``unproject`` used everywhere else (and with ``cv2.initUndistortRectifyMap`` /
``cv2.fisheye.initUndistortRectifyMap`` to < 1e-3 px, see the tests). The maps are stored as
float32 (CV_32FC1): on a 752 x 480 image ``cv2.remap`` with float32 maps was as fast as or faster
than with the fixed-point CV_16SC2 maps (bilinear uint8 about 0.7 ms vs 0.8 ms, float32 0.7 ms vs
1.2 ms, single thread) and keeps full sub-pixel precision, so the fixed-point form is not used.

Destination pixels whose ray does not land inside the source image's pixel-centre rectangle
``[0, W-1] x [0, H-1]`` (or is outside a model's one-to-one range) are invalid: :attr:`valid`
is False there and the output holds 0. Coordinates within 1e-6 px outside the rectangle are
float rounding of border pixels; they count as inside and are clamped onto it.
"""

from __future__ import annotations

import cv2
import numpy as np

from depthbench.core.errors import ShapeError
from depthbench.geometry.cameras import PinholeCamera
from depthbench.geometry.errors import GeometryError

__all__ = ["CameraRemap", "UndistortMap", "pinhole_target", "distort_image"]

# Source coordinates this close (pixels) outside the pixel-centre rectangle are float rounding of
# a border pixel (e.g. remapping a camera onto itself gives W - 1 + 1e-14): they count as inside
# and are clamped onto the border.
_BOUNDS_TOL_PX = 1e-6


class CameraRemap:
    """Resample images of ``src_camera`` into ``dst_camera`` (same optical centre and axes).

    Attributes:
        src_camera, dst_camera: the two cameras (any models).
        map_x, map_y: (H_dst, W_dst) float32 source pixel coordinates of each destination pixel
            centre (pixel centres at integer coordinates); NaN-free (invalid entries hold -1).
        valid: (H_dst, W_dst) bool, True where the destination pixel sees the source image.
    """

    def __init__(self, src_camera: PinholeCamera, dst_camera: PinholeCamera):
        if not isinstance(src_camera, PinholeCamera) or not isinstance(dst_camera, PinholeCamera):
            raise GeometryError(
                f"CameraRemap: expected depthbench cameras, got {type(src_camera).__name__} and "
                f"{type(dst_camera).__name__}"
            )
        self.src_camera = src_camera
        self.dst_camera = dst_camera
        rays = dst_camera.unproject_unit(dst_camera.pixel_centres())
        uv, ok = src_camera.project(np.nan_to_num(rays, nan=0.0))  # NaN rays -> z = 0 -> invalid
        # (the per-axis tests are combined with & rather than .all(axis=-1): the same booleans,
        # without numpy's slow reduction over a trailing axis of 2 or 3)
        ok &= np.isfinite(rays[..., 0]) & np.isfinite(rays[..., 1]) & np.isfinite(rays[..., 2])
        sizes = (src_camera.width, src_camera.height)
        for axis, size in enumerate(sizes):
            ok &= (uv[..., axis] >= -_BOUNDS_TOL_PX) & (uv[..., axis] <= size - 1 + _BOUNDS_TOL_PX)
        self.valid = ok
        self.map_x, self.map_y = (np.where(ok, np.clip(uv[..., axis], 0.0, size - 1), -1.0).astype(np.float32)
                                  for axis, size in enumerate(sizes))

    def _check_image(self, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        want = (self.src_camera.height, self.src_camera.width)
        if image.ndim not in (2, 3) or image.shape[:2] != want:
            raise ShapeError(f"image: expected shape ({want[0]}, {want[1]}[, C]), got {image.shape}")
        return image

    def apply(self, image, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """Resample one image.

        Args:
            image: (H_src, W_src) or (H_src, W_src, C) array of any dtype ``cv2.remap`` takes
                (uint8, uint16, int16, float32, float64).
            interpolation: a ``cv2.INTER_*`` flag. Bilinear mixes neighbours, so use
                :meth:`apply_nearest` for depth maps (0 = invalid) and label maps.
        Returns:
            (H_dst, W_dst[, C]) array of the same dtype; 0 where :attr:`valid` is False.
        """
        image = self._check_image(image)
        channels = 1 if image.ndim == 2 else image.shape[2]
        if channels > 4:  # cv2.remap handles at most 4 channels at once
            return np.stack([self.apply(image[..., c], interpolation) for c in range(channels)], axis=-1)
        out = cv2.remap(
            image, self.map_x, self.map_y, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
        if out.ndim < image.ndim:  # cv2 drops a trailing channel axis of size 1
            out = out[..., None]
        out[~self.valid] = 0
        return out

    def apply_nearest(self, image) -> np.ndarray:
        """Resample a depth map (0 = invalid) or label map with nearest-neighbour lookup.

        Each destination pixel takes the source pixel nearest to its source coordinate, so no
        values are mixed; z-depth is unchanged by the resampling because both cameras share one
        frame. Same shapes and dtype rules as :meth:`apply`.
        """
        return self.apply(image, cv2.INTER_NEAREST)


class UndistortMap(CameraRemap):
    """Undistort images of a (distorted) source camera into a :class:`PinholeCamera`.

    Build it once per camera, e.g. ``UndistortMap(cam, pinhole_target(cam, 384, 256))``, then
    call :meth:`apply` for images and :meth:`apply_nearest` for depth maps. See
    :class:`CameraRemap` for the attributes.
    """

    def __init__(self, src_camera: PinholeCamera, dst_camera: PinholeCamera):
        if type(dst_camera) is not PinholeCamera:
            raise GeometryError(
                f"UndistortMap: the target must be a PinholeCamera, got {type(dst_camera).__name__}"
            )
        super().__init__(src_camera, dst_camera)


def _border_pixels(camera: PinholeCamera, step: float = 0.25) -> dict[str, np.ndarray]:
    """Sample points (u, v) on the four borders of the pixel-centre rectangle, including the
    points level with the principal point (where barrel distortion bends the border most)."""
    w1, h1 = camera.width - 1, camera.height - 1
    us = np.unique(np.concatenate([np.arange(0.0, w1, step), [w1], [min(max(camera.cx, 0.0), w1)]]))
    vs = np.unique(np.concatenate([np.arange(0.0, h1, step), [h1], [min(max(camera.cy, 0.0), h1)]]))
    return {
        "left": np.stack([np.zeros_like(vs), vs], axis=-1),
        "right": np.stack([np.full_like(vs, w1), vs], axis=-1),
        "top": np.stack([us, np.zeros_like(us)], axis=-1),
        "bottom": np.stack([us, np.full_like(us, h1)], axis=-1),
    }


# Sub-pixel margin (destination pixels) by which the chosen rectangle is shrunk (or, for
# alpha = 1, grown), so that float rounding cannot put the outermost destination pixels a hair
# outside the source image (or the outermost source pixels a hair outside the destination).
_VIEW_MARGIN_PX = 1e-6


def pinhole_target(
    src_camera: PinholeCamera, width: int, height: int, *, alpha: float = 0.0, max_angle_deg: float = 80.0,
    square_pixels: bool = False,
) -> PinholeCamera:
    """A pinhole camera for the undistorted view of ``src_camera``, sized ``width x height``.

    The field of view is chosen on the plane z = 1 from the unprojected border of the source
    image (pixel centres): ``alpha = 0`` takes the largest axis-aligned rectangle inside it, so
    every destination pixel sees the source (no black borders); ``alpha = 1`` takes the bounding
    rectangle of the whole border, so every source pixel is kept (black corners); values in
    between interpolate. This is the role of ``cv2.getOptimalNewCameraMatrix``, done here for
    every model. Border rays further than ``max_angle_deg`` off-axis (fisheye corners, which a
    pinhole view cannot hold) are pulled in to that angle along their azimuth. The rectangle is
    mapped onto the destination pixel centres ``0 .. width-1`` and ``0 .. height-1``, so fx / fy
    follow the requested aspect ratio (fx != fy when it differs from the field of view's). With
    ``square_pixels`` both focal lengths take the larger value and the view is centred on the
    rectangle: it is cropped along one axis instead of stretched (with ``alpha = 0`` every pixel
    still sees the source).

    Args:
        src_camera: any camera model.
        width, height: destination size in pixels (>= 2).
        alpha: in [0, 1].
        max_angle_deg: in (0, 90), the widest off-axis angle kept.
        square_pixels: force fx == fy.
    Returns:
        A :class:`PinholeCamera`.
    """
    if not 0.0 <= alpha <= 1.0:
        raise GeometryError(f"pinhole_target: alpha must be in [0, 1], got {alpha}")
    if not 0.0 < max_angle_deg < 90.0:
        raise GeometryError(f"pinhole_target: max_angle_deg must be in (0, 90), got {max_angle_deg}")
    if int(width) != width or int(height) != height or width < 2 or height < 2:
        raise GeometryError(f"pinhole_target: expected integer width, height >= 2, got {width} x {height}")
    points = {}
    for side, uv in _border_pixels(src_camera).items():
        ray = src_camera.unproject_unit(uv)  # NaN rows: outside the model's one-to-one range
        sin_theta = np.hypot(ray[:, 0], ray[:, 1])
        theta = np.arctan2(sin_theta, ray[:, 2])
        radius = np.tan(np.minimum(theta, np.radians(max_angle_deg)))  # on the plane z = 1
        with np.errstate(invalid="ignore", divide="ignore"):
            azimuth = np.where(sin_theta[:, None] > 0.0, ray[:, :2] / sin_theta[:, None], 0.0)
        points[side] = radius[:, None] * azimuth
    every = np.concatenate(list(points.values()))
    if np.isnan(every).all() or any(np.isnan(p).all() for p in points.values()):
        raise GeometryError("pinhole_target: a border of the source image cannot be unprojected")
    inner = np.array(
        [np.nanmax(points["left"][:, 0]), np.nanmin(points["right"][:, 0]),
         np.nanmax(points["top"][:, 1]), np.nanmin(points["bottom"][:, 1])]
    )  # fmt: skip
    outer = np.array(
        [np.nanmin(every[:, 0]), np.nanmax(every[:, 0]), np.nanmin(every[:, 1]), np.nanmax(every[:, 1])]
    )
    x0, x1, y0, y1 = inner + alpha * (outer - inner)
    if not (x1 > x0 and y1 > y0):
        raise GeometryError(f"pinhole_target: the source border gives an empty view ({x0}, {x1}, {y0}, {y1})")
    # Shrink the view by the margin (alpha < 1: every pixel sees the source) or grow it
    # (alpha = 1: every border ray lands inside).
    m = _VIEW_MARGIN_PX if alpha < 1.0 else -_VIEW_MARGIN_PX
    fx = (width - 1 + 2.0 * m) / (x1 - x0)
    fy = (height - 1 + 2.0 * m) / (y1 - y0)
    cx, cy = -x0 * fx - m, -y0 * fy - m
    if square_pixels:
        fx = fy = max(fx, fy)
        cx = (width - 1) / 2.0 - fx * (x0 + x1) / 2.0
        cy = (height - 1) / 2.0 - fy * (y0 + y1) / 2.0
    return PinholeCamera(int(width), int(height), fx, fy, cx, cy)


def distort_image(
    pinhole_image,
    pinhole_cam: PinholeCamera,
    distorted_cam: PinholeCamera,
    interpolation: int = cv2.INTER_LINEAR,
) -> tuple[np.ndarray, np.ndarray]:
    """Render the image a distorted camera would see, from a (wider) pinhole rendering.

    Each distorted pixel's ray (:meth:`unproject_unit` of ``distorted_cam``) is projected into
    ``pinhole_cam`` and the pinhole image is sampled there with ``cv2.remap``. For a whole
    sequence build ``CameraRemap(pinhole_cam, distorted_cam)`` once instead.

    Args:
        pinhole_image: (H_p, W_p[, C]) image of ``pinhole_cam`` (same centre and axes); for a
            z-depth map (0 = invalid) pass ``interpolation=cv2.INTER_NEAREST``.
        pinhole_cam: the rendering camera; make it wide enough to cover ``distorted_cam``.
        distorted_cam: the target camera (any model).
        interpolation: a ``cv2.INTER_*`` flag.
    Returns:
        ``(image, valid)``: (H_d, W_d[, C]) image of ``distorted_cam`` with 0 where invalid,
        and (H_d, W_d) bool, True where the pixel came from inside the pinhole image.
    """
    remap = CameraRemap(pinhole_cam, distorted_cam)
    return remap.apply(pinhole_image, interpolation), remap.valid.copy()
