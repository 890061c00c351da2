"""Calibrated camera models in numpy (float64): pinhole, radial-tangential and Kannala-Brandt.

Conventions
-----------
- Camera frame: x right, y down, z forward (optical axis), metres.
- Pixel coordinates ``(u, v)``: u right, v down, **pixel centres at integer coordinates** (the
  centre of the top-left pixel is (0, 0), the image spans [-0.5, W - 0.5] x [-0.5, H - 0.5]). This
  is OpenCV's convention. COLMAP puts the centre of the top-left pixel at (0.5, 0.5): a COLMAP
  principal point is ours plus 0.5 (see :meth:`to_colmap` and :func:`camera_from_colmap`).
- Resizing an image by factors (sx, sy) maps ``u -> (u + 0.5) * sx - 0.5``, so
  ``fx' = sx fx`` and ``cx' = (cx + 0.5) sx - 0.5``; cropping at (x0, y0) maps ``u -> u - x0``.
  Distortion coefficients act on normalised coordinates and do not change.
- ``project`` marks a point valid when z > 0 and the point lies inside the range where the
  distortion model is one-to-one (its radial distortion function increasing; see
  ``max_undistorted_radius`` / ``max_theta``). Points outside that range would fold back into the
  image at a wrong place.
- ``unproject`` returns rays with **z = 1** for every model, so ``point = depth_m * ray`` for a
  z-depth. For Kannala-Brandt pixels whose ray is at or beyond 90 degrees off-axis no z = 1 ray
  exists; those rows are NaN. ``unproject_unit`` returns unit-norm rays and works for those
  pixels too. Rows that cannot be unprojected (outside the model's one-to-one range, or where
  the iteration did not reach a residual below ``UNPROJECT_TOL_PX``) are NaN in both.

The distorted models invert the distortion by Newton's method (2-D for radial-tangential, 1-D in
the angle for Kannala-Brandt), starting from the distorted coordinates; it converges to below
1e-9 px for every pixel whose undistorted ray lies inside the one-to-one range (tested across
whole images for EuRoC-, phone- and T265-like calibrations).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import sys
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from depthbench.core.errors import ShapeError
from depthbench.geometry._checks import as_float_array, check_trailing
from depthbench.geometry.errors import GeometryError

__all__ = [
    "UNPROJECT_TOL_PX",
    "PinholeCamera",
    "RadTanCamera",
    "KannalaBrandtCamera",
    "Camera",
    "camera_from_calibration",
    "camera_from_colmap",
    "scale_intrinsics",
    "resize_intrinsics",
    "crop_intrinsics",
]

#: Largest accepted reprojection residual (pixels) of an iterative unprojection.
UNPROJECT_TOL_PX = 1e-9

_MAX_NEWTON_ITERATIONS = 50


def _smallest_positive_root(coeffs_low_to_high: list[float]) -> float:
    """Smallest positive real root of a polynomial in s (coefficients s^0, s^1, ...), or inf."""
    c = list(coeffs_low_to_high)
    while len(c) > 1 and c[-1] == 0.0:
        c.pop()
    if len(c) == 1:
        return math.inf
    roots = np.roots(c[::-1])
    real = roots[np.abs(roots.imag) <= 1e-12 * np.maximum(1.0, np.abs(roots))].real
    positive = real[real > 0.0]
    return float(positive.min()) if positive.size else math.inf


@dataclass(frozen=True)
class PinholeCamera:
    """An undistorted pinhole camera.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels; cx, cy: principal point in pixels (pixel centres at
            integer coordinates).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) <= 0:
                raise GeometryError(
                    f"{type(self).__name__}.{name}: expected a positive integer, got {value!r}"
                )
            object.__setattr__(self, name, int(value))
        for f in dataclasses.fields(self):
            if f.name in ("width", "height"):
                continue
            value = float(getattr(self, f.name))
            if not math.isfinite(value):
                raise GeometryError(
                    f"{type(self).__name__}.{f.name}: expected a finite number, got {value!r}"
                )
            object.__setattr__(self, f.name, value)
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0.0:
                raise GeometryError(f"{type(self).__name__}.{name}: expected > 0, got {getattr(self, name)}")

    # ----- description -------------------------------------------------------------------------
    @property
    def model(self) -> str:
        """The COLMAP model name of this camera (``PINHOLE``)."""
        return "PINHOLE"

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV distortion coefficients (float64 vector; empty for a pinhole camera)."""
        return np.zeros(0)

    @property
    def params(self) -> tuple[float, ...]:
        """Parameters in COLMAP / OpenCV order for :attr:`model` (principal point in our convention)."""
        return (self.fx, self.fy, self.cx, self.cy) + tuple(float(d) for d in self._colmap_distortion())

    def _colmap_distortion(self) -> tuple[float, ...]:
        return ()

    @property
    def is_distorted(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return bool(np.any(self.distortion != 0.0))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix in pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels (OpenCV's order)."""
        return (self.width, self.height)

    def to_colmap(self) -> tuple[str, tuple[float, ...]]:
        """``(model, params)`` for ``pycolmap.Camera``: principal point shifted by +0.5 px to
        COLMAP's pixel convention (top-left pixel centre at (0.5, 0.5))."""
        p = list(self.params)
        p[2] += 0.5
        p[3] += 0.5
        return self.model, tuple(p)

    # ----- new cameras for transformed images --------------------------------------------------
    def scaled(self, sx: float, sy: float | None = None):
        """The camera of this image resized by factors (sx, sy) (sy defaults to sx).

        ``width * sx`` and ``height * sy`` must be integers (use :meth:`resized` otherwise).
        Pixel-centre convention: ``cx' = (cx + 0.5) sx - 0.5``.
        """
        sy = sx if sy is None else sy
        w, h = self.width * sx, self.height * sy
        if abs(w - round(w)) > 1e-6 or abs(h - round(h)) > 1e-6 or round(w) <= 0 or round(h) <= 0:
            raise GeometryError(
                f"scaled: {self.width}x{self.height} scaled by ({sx}, {sy}) is not a whole positive "
                "number of pixels; use resized(new_width, new_height)"
            )
        return self._rescaled(int(round(w)), int(round(h)), sx, sy)

    def resized(self, new_width: int, new_height: int):
        """The camera of this image resized to ``new_width x new_height`` pixels (any aspect)."""
        if int(new_width) != new_width or int(new_height) != new_height or new_width <= 0 or new_height <= 0:
            raise GeometryError(
                f"resized: expected positive integer sizes, got {new_width!r} x {new_height!r}"
            )
        return self._rescaled(
            int(new_width), int(new_height), new_width / self.width, new_height / self.height
        )

    def _rescaled(self, w: int, h: int, sx: float, sy: float):
        return dataclasses.replace(
            self,
            width=w,
            height=h,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def cropped(self, x0: int, y0: int, width: int, height: int):
        """The camera of the crop ``image[y0:y0 + height, x0:x0 + width]`` (integer pixels, inside)."""
        for name, v in (("x0", x0), ("y0", y0), ("width", width), ("height", height)):
            if int(v) != v:
                raise GeometryError(f"cropped: {name} must be an integer, got {v!r}")
        if (
            x0 < 0
            or y0 < 0
            or width <= 0
            or height <= 0
            or x0 + width > self.width
            or y0 + height > self.height
        ):
            raise GeometryError(
                f"cropped: crop x0={x0}, y0={y0}, {width}x{height} is not inside the "
                f"{self.width}x{self.height} image"
            )
        return dataclasses.replace(
            self, width=int(width), height=int(height), cx=self.cx - x0, cy=self.cy - y0
        )

    # ----- projection --------------------------------------------------------------------------
    def project(self, points_cam) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixels.

        Args:
            points_cam: (N, 3) float64 points in metres in this camera's frame (any leading shape
                ``(..., 3)`` works and is kept).
        Returns:
            ``(uv, valid)``: (N, 2) float64 pixel coordinates and (N,) bool; valid = z > 0 and
            inside the model's one-to-one range. ``uv`` rows with z <= 0 are NaN; other invalid
            rows hold the model formula's value. Bounds are not checked (see :meth:`in_image`).
        """
        p = as_float_array("points_cam", points_cam)
        check_trailing("points_cam", p, (3,))
        z = p[..., 2]
        front = z > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            xd, yd, in_range = self._distort_points(p)
        u, v = self.fx * xd + self.cx, self.fy * yd + self.cy
        valid = front & in_range & np.isfinite(u) & np.isfinite(v)
        uv = np.stack([u, v], axis=-1)
        uv[~front] = np.nan
        return uv, valid

    def _distort_points(self, p: np.ndarray):
        z = np.where(p[..., 2] > 0.0, p[..., 2], np.nan)
        x, y = p[..., 0] / z, p[..., 1] / z
        return x, y, np.ones(x.shape, dtype=bool)

    def unproject(self, uv) -> np.ndarray:
        """Rays through pixels, scaled to z = 1.

        Args:
            uv: (N, 2) pixel coordinates (any leading shape ``(..., 2)``).
        Returns:
            (N, 3) float64 rays with z = 1 (``point = depth_m * ray``); NaN rows where the pixel
            cannot be unprojected (see the module notes).
        """
        uv = as_float_array("uv", uv)
        check_trailing("uv", uv, (2,))
        xd = (uv[..., 0] - self.cx) / self.fx
        yd = (uv[..., 1] - self.cy) / self.fy
        with np.errstate(all="ignore"):
            return self._undistort_rays(xd, yd)

    def _undistort_rays(self, xd: np.ndarray, yd: np.ndarray) -> np.ndarray:
        return np.stack([xd, yd, np.ones_like(xd)], axis=-1)

    def unproject_unit(self, uv) -> np.ndarray:
        """Unit-norm rays through pixels: (N, 2) -> (N, 3) float64; NaN rows where not invertible."""
        rays = self.unproject(uv)
        sq = rays * rays  # the norm summed as np.linalg.norm sums three terms: (x^2 + y^2) + z^2
        return rays / np.sqrt((sq[..., 0] + sq[..., 1]) + sq[..., 2])[..., None]

    def in_image(self, uv) -> np.ndarray:
        """(N, 2) pixels -> (N,) bool: inside the pixel-centre rectangle [0, W-1] x [0, H-1]."""
        uv = as_float_array("uv", uv)
        check_trailing("uv", uv, (2,))
        u, v = uv[..., 0], uv[..., 1]
        return (u >= 0.0) & (u <= self.width - 1) & (v >= 0.0) & (v <= self.height - 1)

    def pixel_centres(self) -> np.ndarray:
        """(H, W, 2) float64 ``(u, v)`` of every pixel centre."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        return np.stack([u, v], axis=-1)


@dataclass(frozen=True)
class RadTanCamera(PinholeCamera):
    """A pinhole camera with OpenCV radial-tangential (Brown-Conrady) distortion.

    ``x_d = x R + 2 p1 x y + p2 (r^2 + 2 x^2)``, ``y_d = y R + p1 (r^2 + 2 y^2) + 2 p2 x y`` with
    ``R = 1 + k1 r^2 + k2 r^4 + k3 r^6`` on normalised coordinates (x, y) = (X/Z, Y/Z). This is
    EuRoC's and Kalibr's ``radial-tangential``, ROS ``plumb_bob``, and COLMAP ``OPENCV``
    (k3 = 0) / ``FULL_OPENCV`` (k4 = k5 = k6 = 0).
    """

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    @property
    def model(self) -> str:
        """``OPENCV`` when k3 = 0, else ``FULL_OPENCV`` (COLMAP names)."""
        return "OPENCV" if self.k3 == 0.0 else "FULL_OPENCV"

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV ``distCoeffs``: (k1, k2, p1, p2) or (k1, k2, p1, p2, k3) when k3 != 0."""
        d = [self.k1, self.k2, self.p1, self.p2]
        return np.array(d + ([self.k3] if self.k3 != 0.0 else []))

    def _colmap_distortion(self) -> tuple[float, ...]:
        d = (self.k1, self.k2, self.p1, self.p2)
        return d if self.k3 == 0.0 else d + (self.k3, 0.0, 0.0, 0.0)

    @cached_property
    def max_undistorted_radius(self) -> float:
        """Radius (normalised units) up to which the radial distortion ``r R(r)`` increases; inf if
        everywhere. Points at or beyond it are invalid (tangential terms are not considered)."""
        s = _smallest_positive_root([1.0, 3.0 * self.k1, 5.0 * self.k2, 7.0 * self.k3])
        return math.sqrt(s)

    def distort_normalised(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply the distortion to normalised coordinates (same-shape float arrays)."""
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def _distort_points(self, p: np.ndarray):
        x, y, _ = super()._distort_points(p)
        xd, yd = self.distort_normalised(x, y)
        return xd, yd, (x * x + y * y) < self.max_undistorted_radius**2

    def _undistort_rays(self, xd: np.ndarray, yd: np.ndarray) -> np.ndarray:
        shape = xd.shape
        xd, yd = xd.ravel(), yd.ravel()
        x, y = xd.copy(), yd.copy()
        active = np.arange(x.size)  # entries still moving; converged ones drop out
        for _ in range(_MAX_NEWTON_ITERATIONS):
            dx, dy = self._newton_step(x[active], y[active], xd[active], yd[active])
            x[active] -= dx
            y[active] -= dy
            active = active[np.abs(dx) + np.abs(dy) > 1e-15]  # NaN steps drop out too
            if active.size == 0:
                break
        fx_, fy_ = self.distort_normalised(x, y)
        residual_px = np.maximum(np.abs(fx_ - xd) * self.fx, np.abs(fy_ - yd) * self.fy)
        ok = (residual_px < UNPROJECT_TOL_PX) & ((x * x + y * y) < self.max_undistorted_radius**2)
        rays = np.stack([x, y, np.ones_like(x)], axis=-1)
        rays[~ok] = np.nan
        return rays.reshape(shape + (3,))

    def _newton_step(self, x, y, xd, yd):
        """One Newton step of ``distort_normalised(x, y) = (xd, yd)``: returns (dx, dy) to subtract."""
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3)  # d radial / d r2
        fx_, fy_ = self.distort_normalised(x, y)
        ex, ey = fx_ - xd, fy_ - yd
        j00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        j01 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        j11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        det = j00 * j11 - j01 * j01  # the Jacobian is symmetric
        return (j11 * ex - j01 * ey) / det, (j00 * ey - j01 * ex) / det


@dataclass(frozen=True)
class KannalaBrandtCamera(PinholeCamera):
    """An equidistant (Kannala-Brandt, 4 coefficients) fisheye camera.

    With ``theta`` the angle between the ray and the optical axis,
    ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)`` and the normalised
    image point is ``theta_d`` along the ray's azimuth. This is ``cv2.fisheye``, COLMAP
    ``OPENCV_FISHEYE``, Kalibr's ``equidistant`` and the RealSense T265's ``Kannala-Brandt4``.
    """

    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0

    @property
    def model(self) -> str:
        """``OPENCV_FISHEYE`` (COLMAP name)."""
        return "OPENCV_FISHEYE"

    @property
    def distortion(self) -> np.ndarray:
        """``cv2.fisheye`` coefficients (k1, k2, k3, k4)."""
        return np.array([self.k1, self.k2, self.k3, self.k4])

    def _colmap_distortion(self) -> tuple[float, ...]:
        return (self.k1, self.k2, self.k3, self.k4)

    @cached_property
    def max_theta(self) -> float:
        """Angle (radians, at most pi) up to which ``theta_d(theta)`` increases."""
        s = _smallest_positive_root([1.0, 3.0 * self.k1, 5.0 * self.k2, 7.0 * self.k3, 9.0 * self.k4])
        return min(math.sqrt(s), math.pi)

    def theta_d(self, theta: np.ndarray) -> np.ndarray:
        """The distorted angle ``theta_d(theta)`` (same-shape float array, radians)."""
        t2 = theta * theta
        return theta * (1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    def _distort_points(self, p: np.ndarray):
        r = np.hypot(p[..., 0], p[..., 1])
        z = p[..., 2]
        theta = np.arctan2(r, z)
        # theta_d / r -> 1 / z on the optical axis (r = 0, z > 0).
        scale = np.where(r > 0.0, self.theta_d(theta) / np.where(r > 0.0, r, 1.0), 1.0 / z)
        return scale * p[..., 0], scale * p[..., 1], theta < self.max_theta

    def _solve_theta(self, theta_d: np.ndarray) -> np.ndarray:
        """Invert theta_d(theta) by Newton's method; NaN where not invertible."""
        k1, k2, k3, k4 = self.k1, self.k2, self.k3, self.k4
        theta = np.minimum(theta_d, self.max_theta)
        for _ in range(_MAX_NEWTON_ITERATIONS):
            t2 = theta * theta
            deriv = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
            step = (self.theta_d(theta) - theta_d) / deriv
            theta = theta - step
            if not np.nanmax(np.abs(step), initial=0.0) > 1e-15:
                break
        residual_px = np.abs(self.theta_d(theta) - theta_d) * max(self.fx, self.fy)
        ok = (residual_px < UNPROJECT_TOL_PX) & (theta >= 0.0) & (theta < self.max_theta)
        return np.where(ok, theta, np.nan)

    def _azimuth(self, xd: np.ndarray, yd: np.ndarray):
        theta_d = np.hypot(xd, yd)
        theta = self._solve_theta(theta_d)
        safe = np.where(theta_d > 0.0, theta_d, 1.0)
        return theta, np.where(theta_d > 0.0, xd / safe, 0.0), np.where(theta_d > 0.0, yd / safe, 0.0)

    def _undistort_rays(self, xd: np.ndarray, yd: np.ndarray) -> np.ndarray:
        theta, cx, cy = self._azimuth(xd, yd)
        t = np.where(theta < math.pi / 2.0, np.tan(theta), np.nan)
        return np.stack([t * cx, t * cy, np.where(np.isnan(t), np.nan, 1.0)], axis=-1)

    def unproject_unit(self, uv) -> np.ndarray:
        """Unit-norm rays through pixels, (N, 2) -> (N, 3) float64, also beyond 90 degrees
        off-axis; NaN rows outside the one-to-one range."""
        uv = as_float_array("uv", uv)
        check_trailing("uv", uv, (2,))
        with np.errstate(all="ignore"):
            theta, cx, cy = self._azimuth((uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy)
            s = np.sin(theta)
            return np.stack([s * cx, s * cy, np.cos(theta)], axis=-1)


Camera = PinholeCamera | RadTanCamera | KannalaBrandtCamera
"""Any of the camera models (all derive from :class:`PinholeCamera`)."""

_MODEL_ALIASES = {
    "pinhole": "pinhole",
    "none": "pinhole",
    "radial-tangential": "radtan",
    "radtan": "radtan",
    "plumb-bob": "radtan",
    "opencv": "radtan",
    "full-opencv": "radtan",
    "brown-conrady": "radtan",
    "equidistant": "kb",
    "kannala-brandt": "kb",
    "kannala-brandt4": "kb",
    "kb4": "kb",
    "fisheye": "kb",
    "opencv-fisheye": "kb",
}


def camera_from_calibration(model: str, width: int, height: int, intrinsics, distortion=()) -> PinholeCamera:
    """Build a camera from a dataset calibration.

    Args:
        model: distortion model name, case-insensitive, ``_`` = ``-``: ``pinhole``/``none``;
            ``radial-tangential``/``radtan``/``plumb_bob``/``opencv``/``full_opencv``;
            ``equidistant``/``Kannala-Brandt``/``kb4``/``fisheye``/``opencv_fisheye``.
        width, height: image size in pixels.
        intrinsics: ``(fx, fy, cx, cy)`` in pixels, pixel centres at integer coordinates
            (reorder OpenLORIS's ``[fx, cx, fy, cy]`` before calling).
        distortion: radtan (k1, k2, p1, p2[, k3[, k4, k5, k6]]) with k4..k6 = 0 (the rational
            model is not supported); Kannala-Brandt (k1, k2, k3, k4); pinhole: empty or all zero.
    Returns:
        A :class:`PinholeCamera`, :class:`RadTanCamera` or :class:`KannalaBrandtCamera`.
    Raises:
        GeometryError: unknown model (with suggestions) or wrong number of coefficients.
    """
    key = str(model).strip().lower().replace("_", "-").replace(" ", "-")
    kind = _MODEL_ALIASES.get(key)
    if kind is None:
        close = difflib.get_close_matches(key, list(_MODEL_ALIASES), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise GeometryError(f"unknown camera model {model!r}: expected one of {sorted(_MODEL_ALIASES)}{hint}")
    intr = as_float_array("intrinsics", intrinsics).ravel()
    if intr.shape != (4,):
        raise ShapeError(f"intrinsics: expected (fx, fy, cx, cy), got {intr.shape[0]} values")
    dist = as_float_array("distortion", distortion).ravel()
    fx, fy, cx, cy = (float(v) for v in intr)
    base = dict(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy)
    if kind == "pinhole":
        if np.any(dist != 0.0):
            raise GeometryError(
                f"camera model {model!r} takes no distortion, got coefficients {dist.tolist()}"
            )
        return PinholeCamera(**base)
    if kind == "radtan":
        if dist.shape[0] not in (4, 5, 8) or (dist.shape[0] == 8 and np.any(dist[5:] != 0.0)):
            raise GeometryError(
                f"camera model {model!r}: expected distortion (k1, k2, p1, p2[, k3]) "
                f"(rational k4..k6 must be 0), got {dist.tolist()}"
            )
        k3 = float(dist[4]) if dist.shape[0] > 4 else 0.0
        return RadTanCamera(**base, k1=dist[0], k2=dist[1], p1=dist[2], p2=dist[3], k3=k3)
    if dist.shape[0] != 4:
        raise GeometryError(
            f"camera model {model!r}: expected distortion (k1, k2, k3, k4), got {dist.tolist()}"
        )
    return KannalaBrandtCamera(**base, k1=dist[0], k2=dist[1], k3=dist[2], k4=dist[3])


def camera_from_colmap(model: str, width: int, height: int, params) -> PinholeCamera:
    """Build a camera from a COLMAP camera (``cameras.txt`` row or ``pycolmap.Camera``).

    Args:
        model: COLMAP model name: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV,
            FULL_OPENCV (k4..k6 = 0) or OPENCV_FISHEYE.
        width, height: image size in pixels.
        params: the COLMAP parameters; the principal point is in COLMAP's convention (top-left
            pixel centre at (0.5, 0.5)) and is shifted by -0.5 px here.
    """
    p = [float(v) for v in as_float_array("params", params).ravel()]
    expected = {
        "SIMPLE_PINHOLE": 3,
        "PINHOLE": 4,
        "SIMPLE_RADIAL": 4,
        "RADIAL": 5,
        "OPENCV": 8,
        "FULL_OPENCV": 12,
        "OPENCV_FISHEYE": 8,
    }
    name = str(model).upper()
    if name not in expected:
        raise GeometryError(f"unsupported COLMAP camera model {model!r}: expected one of {sorted(expected)}")
    if len(p) != expected[name]:
        raise GeometryError(f"COLMAP model {name}: expected {expected[name]} params, got {len(p)}")
    if name in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        f, cx, cy, *k = p
        intr = (f, f, cx - 0.5, cy - 0.5)
        if name == "SIMPLE_PINHOLE":
            return camera_from_calibration("pinhole", width, height, intr)
        k = k + [0.0] * (2 - len(k))
        return camera_from_calibration("radtan", width, height, intr, [k[0], k[1], 0.0, 0.0])
    intr = (p[0], p[1], p[2] - 0.5, p[3] - 0.5)
    kind = {"PINHOLE": "pinhole", "OPENCV": "radtan", "FULL_OPENCV": "radtan", "OPENCV_FISHEYE": "kb4"}
    return camera_from_calibration(kind[name], width, height, intr, p[4:])


# ----- helpers on plain intrinsic matrices ---------------------------------------------------------


def _copy_K(K):
    # a tensor exists only where torch is imported already: a numpy caller (prepare) never pays
    # the seconds of importing it
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(K, torch.Tensor):
        check_trailing("K", K, (3, 3))
        return K.clone()
    K = as_float_array("K", K)
    check_trailing("K", K, (3, 3))
    return K.copy()


def scale_intrinsics(K, sx: float, sy: float):
    """Intrinsics of an image resized by factors (sx, sy), pixel centres at integer coordinates.

    Args:
        K: (..., 3, 3) intrinsic matrices in pixels (numpy float64 or a torch tensor; the type
            is kept).
        sx, sy: new_width / width and new_height / height.
    Returns:
        (..., 3, 3) with ``fx, skew *= sx``, ``fy *= sy``, ``cx' = (cx + 0.5) sx - 0.5``,
        ``cy' = (cy + 0.5) sy - 0.5``.
    """
    out = _copy_K(K)
    out[..., 0, 0] = K[..., 0, 0] * sx
    out[..., 0, 1] = K[..., 0, 1] * sx
    out[..., 1, 1] = K[..., 1, 1] * sy
    out[..., 0, 2] = (K[..., 0, 2] + 0.5) * sx - 0.5
    out[..., 1, 2] = (K[..., 1, 2] + 0.5) * sy - 0.5
    return out


def resize_intrinsics(K, old_hw: tuple[int, int], new_hw: tuple[int, int]):
    """Intrinsics (..., 3, 3) of an image resized from ``old_hw = (h0, w0)`` to ``new_hw = (h1, w1)``."""
    (h0, w0), (h1, w1) = old_hw, new_hw
    if min(h0, w0, h1, w1) <= 0:
        raise GeometryError(f"resize_intrinsics: sizes must be positive, got {old_hw} -> {new_hw}")
    return scale_intrinsics(K, w1 / w0, h1 / h0)


def crop_intrinsics(K, x0: float, y0: float):
    """Intrinsics (..., 3, 3) of the crop whose top-left pixel is (x0, y0) of the original:
    ``cx' = cx - x0``, ``cy' = cy - y0``."""
    out = _copy_K(K)
    out[..., 0, 2] = K[..., 0, 2] - x0
    out[..., 1, 2] = K[..., 1, 2] - y0
    return out
