"""OpenLORIS-Scene: package folders and ROS1 bags -> depthbench sequences (D435i colour + aligned depth).

What is kept:

- the D435i colour images (RGB, 848 x 480 natively, zero distortion), resized (default 256 x 384,
  the paper's resolution) with K updated;
- the aligned depth (``aligned_depth/``, registered to the colour camera; millimetres -> metres,
  0 = invalid) as GT depth, resized with nearest neighbour. Colour and depth are listed
  separately (``color.txt``, ``aligned_depth.txt``); each colour frame is paired with the
  nearest depth frame within :data:`PAIR_TOLERANCE_NS`, and colour frames without one are dropped
  and counted;
- ``/poses/gt``: ``groundtruth.txt`` (``t px py pz qx qy qz qw``, the pose of ``base_link`` in the
  map frame) slerp-interpolated at the image times and composed with the static
  ``base_link -> d400_color_optical_frame`` transform of ``trans_matrix.yaml``;
- ``/poses/odom``: the wheel odometry of ``odom.txt`` (``base_link`` in the odometry frame; metric,
  drifting), interpolated and composed the same way, so that methods can train on it;
- the D435i IMU in the ``base_link`` (body) frame: the gyroscope (400 Hz) keeps its own times and
  the accelerometer (250 Hz) is linearly interpolated at them (the format stores one time base;
  the faster sensor's times keep every gyroscope sample). Both are rotated from the
  ``d400_accelerometer`` frame into ``base_link``; the lever-arm terms of the 0.9 m offset are not
  removed (they need the angular acceleration, which the data do not give).

The T265 fisheyes, the raw (unaligned) depth and the laser scan are not kept.

Bags carry the same streams on ``/d400/color/image_raw``, ``/d400/aligned_depth_to_color/image_raw``
(``mono16`` or ``16UC1``), ``/d400/color/camera_info`` (intrinsics), ``/d400/accel/sample``,
``/d400/gyro/sample``, ``/odom``, ``/gt`` (``tf2_msgs/TFMessage``, child ``base_link``) and
``/tf_static`` (the static transforms).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import yaml

from depthbench.core.errors import DepthbenchError, InputError
from depthbench.core.io import read_text_file
from depthbench.datasets.adapter import (
    Adapter,
    NativeSequence,
    PoseSource,
    PrepareOptions,
    SourceSequence,
    check_image_size,
    load_yaml,
    rigid_transform,
)
from depthbench.datasets.format import ImuData
from depthbench.datasets.images import read_image
from depthbench.datasets.posefiles import (
    UNIT_QUAT_TOL,
    Trajectory,
    keep_later_of_repeats,
    parse_time_ns,
    poses_at_times,
)
from depthbench.datasets.splits import settings_using
from depthbench.geometry.cameras import camera_from_calibration
from depthbench.geometry.rotations import check_unit_quaternions, pose_from_translation_quat_wxyz

__all__ = [
    "OpenLorisAdapter",
    "PAIR_TOLERANCE_NS",
    "DEPTH_SCALE_M",
    "read_opencv_yaml",
    "read_numeric_table",
    "resample_to_gyro_times",
    "pair_nearest",
    "load_openloris_frame",
]

#: Colour and aligned-depth frames further apart than this are not paired (10 ms: under a third of
#: the 33 ms frame period, so a depth frame can never pair with the neighbour of its colour frame).
PAIR_TOLERANCE_NS = 10_000_000
#: Metres per unit of the 16-bit depth images (millimetres).
DEPTH_SCALE_M = 0.001

FRAME_BASE = "base_link"
FRAME_COLOR = "d400_color_optical_frame"
FRAME_IMU = "d400_accelerometer"

TOPIC_COLOR = "/d400/color/image_raw"
TOPIC_DEPTH = "/d400/aligned_depth_to_color/image_raw"
TOPIC_INFO = "/d400/color/camera_info"
TOPIC_ACCEL = "/d400/accel/sample"
TOPIC_GYRO = "/d400/gyro/sample"
TOPIC_ODOM = "/odom"
TOPIC_GT = "/gt"
TOPIC_TF_STATIC = "/tf_static"

HELP = """\
OpenLORIS-Scene: https://lifelong-robotic-vision.github.io/dataset/scene
Download the '-package' tar (or the ROS bag tar) of each scene and unpack it:
  SRC/office1-1/{color.txt, color/<t>.png, aligned_depth.txt, aligned_depth/<t>.png,
                 groundtruth.txt, odom.txt, d400_accelerometer.txt, d400_gyroscope.txt,
                 sensors.yaml, trans_matrix.yaml}
  or SRC/office1-1.bag (or SRC/office1-1/office1-1.bag) with /d400/color/image_raw,
     /d400/aligned_depth_to_color/image_raw, /d400/color/camera_info, /d400/accel/sample,
     /d400/gyro/sample, /odom, /gt, /tf_static
SRC may also be one sequence folder or bag. Splits (the paper's settings): OL-Market, OL-Home,
OL-Corridor, OL-Office (depthbench/datasets/splits/openloris/)."""


# -- text tables --------------------------------------------------------------------------------
def _read_lines(path: Path) -> list[tuple[int, list[str]]]:
    """Whitespace-separated rows of a text table as (line number, fields); ``#`` lines skipped."""
    text = read_text_file(path)
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").split()
        if fields:  # a line of separators only is blank
            rows.append((number, fields))
    return rows


def _times(rows, path: Path, *, repeats: bool = False) -> np.ndarray:
    """Column 0 of ``rows`` as exact int64 ns (seconds in the file); checks strictly increasing
    (``repeats``: equal times are left to the caller, see :func:`keep_later_of_repeats`)."""
    if rows:
        first_number, first = rows[0]
        try:
            float(first[0])
        except ValueError:
            text = " ".join(first)
            raise InputError(path, f"unexpected header {text[:60]!r} (expected rows starting with "
                                   "a time in seconds; a header line must start with '#')",
                             line=first_number) from None
    t = np.array([parse_time_ns(f[0], "s", path, n) for n, f in rows], dtype=np.int64)
    bad = np.flatnonzero(np.diff(t) < 0 if repeats else np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicate" if t[k] == t[k - 1] else "decreasing"
        raise InputError(path, f"{what} timestamp (times must be strictly increasing)", line=rows[k][0])
    return t


def read_numeric_table(path: Path, ncols: int, columns: str, *,
                       repeats: bool = False) -> tuple[list[int], np.ndarray, np.ndarray]:
    """A numeric table ``t v1 .. v{ncols-1}`` (extra columns ignored).

    Returns (line numbers, t_ns (M,) int64, values (M, ncols - 1) float64); every problem raises
    InputError naming the file and line. With ``repeats`` (trajectories), rows repeating a time
    are allowed and returned (drop them with :func:`keep_later_of_repeats`).
    """
    rows = _read_lines(path)
    t = _times(rows, path, repeats=repeats)
    values = np.empty((len(rows), ncols - 1), dtype=np.float64)
    for k, (number, fields) in enumerate(rows):
        if len(fields) < ncols:
            raise InputError(path, f"expected {ncols} values '{columns}', got {len(fields)}", line=number)
        try:
            values[k] = [float(v) for v in fields[1:ncols]]
        except ValueError:
            raise InputError(path, f"values are not numbers (expected '{columns}')", line=number) from None
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if bad.size:
        raise InputError(path, "non-finite (NaN or inf) value", line=rows[int(bad[0])][0])
    return [n for n, _ in rows], t, values


def _read_pose_table(path: Path, columns: str) -> Trajectory:
    """``t px py pz qx qy qz qw [...]`` (TUM quaternion order x, y, z, w) -> the base_link trajectory."""
    lines, t, v = read_numeric_table(path, 8, columns, repeats=True)
    if len(t) == 0:
        raise InputError(path, "no poses (the file is empty or only comments)")
    q_wxyz = np.concatenate([v[:, 6:7], v[:, 3:6]], axis=1)
    unit = check_unit_quaternions(q_wxyz, tol=UNIT_QUAT_TOL)
    if not unit.all():
        k = int(np.flatnonzero(~unit)[0])
        raise InputError(path, f"quaternion norm {np.linalg.norm(q_wxyz[k]):.6f} is not 1", line=lines[k])
    keep = keep_later_of_repeats(t, path, lines=lines)
    return Trajectory(t[keep], pose_from_translation_quat_wxyz(v[keep, 0:3], q_wxyz[keep]), "openloris", path, "s")


def _read_image_list(path: Path, folder: Path) -> tuple[np.ndarray, list[str]]:
    """``<t> <relative path>`` lines (color.txt, aligned_depth.txt) -> (t_ns, absolute paths)."""
    rows = _read_lines(path)
    for number, fields in rows:
        if len(fields) != 2:
            raise InputError(path, f"expected 2 values '<time> <image path>', got {len(fields)}", line=number)
    t = _times(rows, path)
    files = [str(folder / f[1]) for _, f in rows]
    for (number, _), name in zip(rows, files):
        if not os.path.isfile(name):
            raise InputError(path, f"listed image {name} does not exist", line=number)
    return t, files


# -- OpenCV FileStorage YAML ----------------------------------------------------------------------
class _OpenCvLoader(yaml.SafeLoader):
    """PyYAML loader that understands OpenCV's ``!!opencv-matrix`` tag."""


def _opencv_matrix(loader: yaml.SafeLoader, node) -> np.ndarray:
    fields = loader.construct_mapping(node, deep=True)
    try:
        rows, cols = int(fields["rows"]), int(fields["cols"])
        return np.asarray(fields["data"], dtype=np.float64).reshape(rows, cols)
    except (KeyError, TypeError, ValueError):
        mark = node.start_mark
        raise yaml.constructor.ConstructorError(None, None, "an opencv-matrix needs rows, cols and rows*cols data",
                                                mark) from None


_OpenCvLoader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)


def read_opencv_yaml(path: Path) -> dict:
    """Read an OpenCV FileStorage YAML file (``%YAML:1.0`` first line, ``!!opencv-matrix`` values).

    Returns a :class:`~depthbench.datasets.adapter.YamlMapping` (``line(key)`` for messages).
    """
    text = read_text_file(path)
    text = "\n".join("" if line.startswith("%YAML") else line for line in text.splitlines())
    return load_yaml(text, path, loader=_OpenCvLoader, what="OpenCV YAML")


def _numbers(value, count: int | None, path: Path, field: str, line: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value["data"] if isinstance(value, dict) else value, dtype=np.float64).ravel()
    except (KeyError, TypeError, ValueError):
        raise InputError(path, f"{field}: expected a list of numbers", line=line) from None
    if count is not None and arr.shape[0] != count:
        raise InputError(path, f"{field}: expected {count} numbers, got {arr.shape[0]}", line=line)
    if not np.isfinite(arr).all():
        raise InputError(path, f"{field}: non-finite value", line=line)
    return arr


def _camera_from_sensors_yaml(path: Path):
    """The colour camera of sensors.yaml; intrinsics are stored ``[fx, cx, fy, cy]`` there."""
    data = read_opencv_yaml(path)
    cam = data.get(FRAME_COLOR)
    line = data.line(FRAME_COLOR)
    if not isinstance(cam, dict):
        raise InputError(path, f"no {FRAME_COLOR} entry", line=line)
    if "width" not in cam or "height" not in cam:
        raise InputError(path, f"{FRAME_COLOR}: expected integer width and height", line=line)
    width, height = check_image_size(cam["width"], cam["height"], path, f"{FRAME_COLOR}.width/height", line=line)
    if "intrinsics" not in cam:
        raise InputError(path, f"{FRAME_COLOR}: no intrinsics [fx, cx, fy, cy]", line=line)
    fx, cx, fy, cy = _numbers(cam["intrinsics"], 4, path, f"{FRAME_COLOR}.intrinsics", line)
    model = str(cam.get("distortion_model", "radial-tangential"))
    dist = _numbers(cam.get("distortion_coefficients", []), None, path, f"{FRAME_COLOR}.distortion_coefficients",
                    line)
    raw = {"source": "sensors.yaml", "width": width, "height": height,
           "intrinsics_fx_cx_fy_cy": [fx, cx, fy, cy], "distortion_model": model,
           "distortion_coefficients": dist.tolist()}
    return _camera(model, width, height, (fx, fy, cx, cy), dist, path, line), raw, model


def _camera(model: str, width: int, height: int, intrinsics, dist: np.ndarray, path: Path, line: int | None = None):
    """A pinhole camera when every coefficient is zero (the D435i colour stream), else the model."""
    use = "pinhole" if not np.any(dist) else model
    try:
        return camera_from_calibration(use, width, height, intrinsics, dist if np.any(dist) else ())
    except DepthbenchError as exc:
        raise InputError(path, f"colour camera: {exc}", line=line) from None


def _read_trans_matrix(path: Path) -> list[tuple[str, str, np.ndarray]]:
    data = read_opencv_yaml(path)
    entries = data.get("trans_matrix")
    line = data.line("trans_matrix")
    if not isinstance(entries, list):
        raise InputError(path, "expected a 'trans_matrix' list of {parent_frame, child_frame, matrix}", line=line)
    out = []
    for k, entry in enumerate(entries):
        try:
            parent, child = str(entry["parent_frame"]), str(entry["child_frame"])
            T = np.asarray(entry["matrix"], dtype=np.float64).reshape(4, 4)
        except (KeyError, TypeError, ValueError, IndexError):
            raise InputError(path, f"trans_matrix entry {k}: expected parent_frame, child_frame and a 4x4 "
                                   "matrix", line=line) from None
        out.append((parent, child, T))
    return out


def _transform_between(transforms: list[tuple[str, str, np.ndarray]], parent: str, child: str, path) -> np.ndarray:
    """``T_parent_child`` from a list of ``(parent, child, T_parent_child)``, following the chain."""
    up = {}
    for p, c, T in transforms:
        up.setdefault(c, (p, T))
    T = np.eye(4)
    frame, seen = child, set()
    while frame != parent:
        if frame not in up or frame in seen:
            known = ", ".join(sorted({f"{p}->{c}" for p, c, _ in transforms}))
            raise InputError(path, f"no static transform chain {parent} -> {child} (have: {known})")
        seen.add(frame)
        p, T_pc = up[frame]
        T = rigid_transform(T_pc, path, f"transform {p} -> {frame}") @ T
        frame = p
    return T


# -- IMU and pairing ------------------------------------------------------------------------------
def resample_to_gyro_times(t_accel_ns, accel, t_gyro_ns, gyro) -> ImuData:
    """Put accelerometer and gyroscope on one time base: the gyroscope's.

    Args:
        t_accel_ns: (A,) int64 strictly increasing; accel: (A, 3) m/s^2.
        t_gyro_ns: (G,) int64 strictly increasing; gyro: (G, 3) rad/s.
    Returns:
        ImuData at the gyroscope times inside the accelerometer's time range, with the
        accelerometer linearly interpolated there (the gyroscope samples themselves unchanged).
    """
    t_a = np.asarray(t_accel_ns, dtype=np.int64)
    t_g = np.asarray(t_gyro_ns, dtype=np.int64)
    inside = (t_g >= t_a[0]) & (t_g <= t_a[-1])
    t = t_g[inside]
    x_a = (t_a - t_a[0]).astype(np.float64)
    x = (t - t_a[0]).astype(np.float64)
    acc = np.stack([np.interp(x, x_a, np.asarray(accel)[:, j]) for j in range(3)], axis=1)
    return ImuData(t, np.asarray(gyro, dtype=np.float64)[inside], acc)


def pair_nearest(t_ns: np.ndarray, t_other_ns: np.ndarray, tol_ns: int) -> np.ndarray:
    """For each time in ``t_ns`` the index of the nearest ``t_other_ns`` within ``tol_ns``, else -1.

    Each ``t_other_ns`` entry is used at most once (by the nearest of the times claiming it).
    Both inputs are strictly increasing int64 nanoseconds.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    o = np.asarray(t_other_ns, dtype=np.int64)
    match = np.full(t.shape, -1, dtype=np.int64)
    if o.size == 0 or t.size == 0:
        return match
    hi = np.clip(np.searchsorted(o, t), 0, o.size - 1)
    lo = np.clip(hi - 1, 0, o.size - 1)
    pick = np.where(np.abs(o[lo] - t) <= np.abs(o[hi] - t), lo, hi)
    gap = np.abs(o[pick] - t)
    ok = gap <= tol_ns
    best: dict[int, int] = {}
    for k in np.flatnonzero(ok):
        j = int(pick[k])
        if j not in best or gap[k] < gap[best[j]]:
            best[j] = int(k)
    for j, k in best.items():
        match[k] = j
    return match


def read_colour_png(color_path: str, width: int, height: int) -> np.ndarray:
    """An 8-bit colour (or grey) image file as (H, W, 3) uint8 RGB, checked against the calibrated size."""
    image = read_image(color_path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint8:
        raise InputError(color_path, f"expected an 8-bit colour image, got {image.dtype}")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    else:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if image.shape[:2] != (height, width):
        raise InputError(color_path, f"image is {image.shape[1]} x {image.shape[0]}, the calibration says "
                                     f"{width} x {height}")
    return image


def read_depth_png(depth_path: str, width: int, height: int) -> np.ndarray:
    """A 16-bit depth PNG registered to a W x H colour image: (H, W) uint16 in the file's units, 0 = invalid."""
    depth = read_image(depth_path, cv2.IMREAD_UNCHANGED, what="depth image")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise InputError(depth_path, f"expected a 16-bit single-channel depth PNG, got {depth.dtype} with "
                                     f"shape {depth.shape}")
    if depth.shape != (height, width):
        raise InputError(depth_path, f"depth is {depth.shape[1]} x {depth.shape[0]}, the colour image "
                                     f"{width} x {height}")
    return depth


def load_openloris_frame(ref: tuple[str, str, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Read one package frame (a worker-safe frame loader).

    Args:
        ref: (colour PNG path, aligned-depth PNG path, width, height).
    Returns:
        (H, W, 3) uint8 RGB and (H, W) float32 depth in metres (0 = invalid).
    """
    color_path, depth_path, width, height = ref
    depth = read_depth_png(depth_path, width, height)
    return read_colour_png(color_path, width, height), depth.astype(np.float32) * np.float32(DEPTH_SCALE_M)


class _BagFramesRGB:
    """Bag frame loader that checks the colour image is RGB of the expected size (picklable)."""

    def __init__(self, frames, width: int, height: int):
        self.frames, self.width, self.height = frames, width, height

    def __call__(self, k: int):
        image, depth = self.frames(k)
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
        if image.shape[:2] != (self.height, self.width) or depth.shape != (self.height, self.width):
            raise InputError(self.frames.path, f"frame {k}: colour {image.shape[1]} x {image.shape[0]} / depth "
                                               f"{depth.shape[1]} x {depth.shape[0]}, camera_info says "
                                               f"{self.width} x {self.height}")
        return image, depth


class OpenLorisAdapter(Adapter):
    """OpenLORIS-Scene package folders and ROS1 bags (D435i colour + aligned depth)."""

    name = "openloris"
    default_size = (256, 384)
    help_text = HELP

    def discover(self, src: Path) -> list[SourceSequence]:
        found: dict[str, SourceSequence] = {}

        def add(seq: SourceSequence) -> None:
            if seq.name not in found or (found[seq.name].kind == "bag" and seq.kind == "package"):
                found[seq.name] = seq

        def visit(path: Path, depth: int) -> None:
            if path.is_file() and path.suffix == ".bag":
                add(SourceSequence(path.stem, path, "bag"))
            elif path.is_dir() and (path / "color.txt").is_file():
                add(SourceSequence(path.name, path, "package"))
            elif path.is_dir() and depth < 2:
                own = path / f"{path.name}.bag"  # a sequence folder: other bags beside it are outputs (VIO)
                for child in [own] if own.is_file() else sorted(path.iterdir()):
                    visit(child, depth + 1)

        visit(Path(src), 0)
        return sorted(found.values(), key=lambda s: s.name)

    def open(self, source: SourceSequence, options: PrepareOptions) -> NativeSequence:
        native = self._open_bag(source) if source.kind == "bag" else self._open_package(source)
        settings = settings_using("openloris", source.name)
        if settings:
            native.attrs["split_settings"] = settings
        return native

    # -- shared ---------------------------------------------------------------------------------
    @staticmethod
    def _attach_poses(native: NativeSequence, gt: Trajectory | None, odom: Trajectory | None,
                      gt_what: str, odom_what: str) -> None:
        if gt is not None:
            T, valid = poses_at_times(gt, native.t_ns, native.T_body_cam)
            native.poses["gt"] = PoseSource(T, valid, True, f"{gt_what} (base_link in the map frame), slerp at "
                                                            "image times, x T(base_link -> d400_color_optical_frame)")
        if odom is not None:
            T, valid = poses_at_times(odom, native.t_ns, native.T_body_cam)
            native.poses["odom"] = PoseSource(T, valid, True, f"wheel odometry {odom_what} (base_link in the "
                                                              "odometry frame; metric, drifting), slerp at image "
                                                              "times, x T(base_link -> d400_color_optical_frame)")

    @staticmethod
    def _imu(t_acc, acc, t_gyr, gyr, R_base_imu: np.ndarray) -> ImuData:
        imu = resample_to_gyro_times(t_acc, acc, t_gyr, gyr)
        return ImuData(imu.t_ns, imu.gyro @ R_base_imu.T, imu.accel @ R_base_imu.T)

    # -- package folders ----------------------------------------------------------------------
    def _open_package(self, source: SourceSequence) -> NativeSequence:
        folder = source.path
        camera, raw, model = _camera_from_sensors_yaml(folder / "sensors.yaml")
        tm_path = folder / "trans_matrix.yaml"
        transforms = _read_trans_matrix(tm_path)
        T_body_cam = _transform_between(transforms, FRAME_BASE, FRAME_COLOR, tm_path)
        t_color, color_files = _read_image_list(folder / "color.txt", folder)
        if len(t_color) == 0:
            raise InputError(folder / "color.txt", "empty sequence: no colour frames listed")
        t_depth, depth_files = _read_image_list(folder / "aligned_depth.txt", folder)
        match = pair_nearest(t_color, t_depth, PAIR_TOLERANCE_NS)
        keep = match >= 0
        refs = [(color_files[k], depth_files[int(match[k])], camera.width, camera.height)
                for k in np.flatnonzero(keep)]
        native = NativeSequence(
            name=source.name, t_ns=t_color[keep], refs=refs, load_frame=load_openloris_frame, camera=camera,
            T_body_cam=T_body_cam, channels=3, raw_model=model, raw_params=raw,
            source=f"depthbench prepare openloris (package folder {folder.name})",
            frames_in_threads=True,  # PNG files by path: see NativeSequence
        )
        self._note_pairing(native, keep, len(t_depth))
        gt = _read_pose_table(folder / "groundtruth.txt", "t px py pz qx qy qz qw")
        odom_path = folder / "odom.txt"
        odom = None
        if odom_path.exists():
            odom = _read_pose_table(odom_path, "t px py pz qx qy qz qw [twist]")
        else:
            native.notes.append("no odom.txt: no odom pose source")
        self._attach_poses(native, gt, odom, "groundtruth.txt", "odom.txt")
        acc_path, gyr_path = folder / "d400_accelerometer.txt", folder / "d400_gyroscope.txt"
        if acc_path.exists() and gyr_path.exists():
            _, t_a, acc = read_numeric_table(acc_path, 4, "t ax ay az")
            _, t_g, gyr = read_numeric_table(gyr_path, 4, "t gx gy gz")
            if len(t_a) and len(t_g):
                R = self._imu_rotation(transforms, tm_path, native)
                native.imu = self._imu(t_a, acc, t_g, gyr, R)
                native.notes.append(f"IMU: {len(t_g)} gyroscope and {len(t_a)} accelerometer samples; accelerometer "
                                    "interpolated at the gyroscope times, rotated into base_link")
        else:
            native.notes.append("no d400_accelerometer.txt / d400_gyroscope.txt: no IMU stored")
        return native

    @staticmethod
    def _note_pairing(native: NativeSequence, keep: np.ndarray, n_depth: int) -> None:
        unmatched = int((~keep).sum())
        if unmatched:
            native.dropped[f"without aligned depth within {PAIR_TOLERANCE_NS / 1e6:g} ms"] += unmatched
        spare = n_depth - int(keep.sum())
        if spare > 0:
            native.notes.append(f"{spare} aligned-depth frames had no colour frame and were ignored")

    @staticmethod
    def _imu_rotation(transforms, path, native: NativeSequence) -> np.ndarray:
        try:
            return _transform_between(transforms, FRAME_BASE, FRAME_IMU, path)[:3, :3]
        except InputError:
            native.notes.append(f"no {FRAME_IMU} transform: IMU axes taken as those of {FRAME_COLOR}")
            return native.T_body_cam[:3, :3]

    # -- ROS1 bags --------------------------------------------------------------------------------
    def _open_bag(self, source: SourceSequence) -> NativeSequence:
        from depthbench.datasets.rosbag import BagFrames, read_bag_topics

        path = source.path
        topics = read_bag_topics(path, [TOPIC_COLOR, TOPIC_DEPTH, TOPIC_INFO, TOPIC_ACCEL, TOPIC_GYRO,
                                        TOPIC_ODOM, TOPIC_GT, TOPIC_TF_STATIC],
                                 required=[TOPIC_COLOR, TOPIC_DEPTH, TOPIC_INFO, TOPIC_GT, TOPIC_TF_STATIC])
        info = topics[TOPIC_INFO][0]
        K = np.asarray(info["K"], dtype=np.float64)
        if K.shape != (9,) or not np.isfinite(K).all() or K[0] <= 0 or K[4] <= 0:
            raise InputError(path, f"{TOPIC_INFO}: K must be 9 finite numbers (row-major 3x3), got {info['K']}")
        dist = np.asarray(info["D"], dtype=np.float64)
        model = info["distortion_model"] or "plumb_bob"
        width, height = check_image_size(info["width"], info["height"], path, f"{TOPIC_INFO} width/height")
        camera = _camera(model, width, height, (K[0], K[4], K[2], K[5]), dist, path)
        raw = {"source": TOPIC_INFO, "width": width, "height": height, "K": K.tolist(),
               "distortion_model": model, "D": dist.tolist()}
        static = [(tr["frame"].lstrip("/"), tr["child"].lstrip("/"),
                   pose_from_translation_quat_wxyz(np.array(tr["t"]), np.array(tr["q_wxyz"])))
                  for msg in topics[TOPIC_TF_STATIC] for tr in msg["transforms"]]
        T_body_cam = _transform_between(static, FRAME_BASE, FRAME_COLOR, path)
        t_color = self._stamps(topics[TOPIC_COLOR], path, TOPIC_COLOR)
        if len(t_color) == 0:
            raise InputError(path, f"empty sequence: no {TOPIC_COLOR} messages")
        t_depth = self._stamps(topics[TOPIC_DEPTH], path, TOPIC_DEPTH)
        match = pair_nearest(t_color, t_depth, PAIR_TOLERANCE_NS)
        keep = match >= 0
        t_kept = t_color[keep]
        frames = BagFrames(path, TOPIC_COLOR, t_kept, depth_topic=TOPIC_DEPTH, depth_scale=DEPTH_SCALE_M,
                           depth_t_ns=t_depth[match[keep]])
        native = NativeSequence(
            name=source.name, t_ns=t_kept, refs=list(range(len(t_kept))),
            load_frame=_BagFramesRGB(frames, camera.width, camera.height), camera=camera, T_body_cam=T_body_cam,
            channels=3, raw_model=model, raw_params=raw,
            source=f"depthbench prepare openloris (ROS1 bag {path.name})",
        )
        self._note_pairing(native, keep, len(t_depth))
        gt = self._bag_trajectory(topics[TOPIC_GT], path, TOPIC_GT, tf=True)
        odom = None
        if topics[TOPIC_ODOM]:
            odom = self._bag_trajectory(topics[TOPIC_ODOM], path, TOPIC_ODOM, tf=False)
        else:
            native.notes.append(f"bag has no {TOPIC_ODOM}: no odom pose source")
        self._attach_poses(native, gt, odom, f"the {TOPIC_GT} topic", f"({TOPIC_ODOM})")
        acc, gyr = topics[TOPIC_ACCEL], topics[TOPIC_GYRO]
        if acc and gyr:
            t_a = self._stamps(acc, path, TOPIC_ACCEL)
            t_g = self._stamps(gyr, path, TOPIC_GYRO)
            R = self._imu_rotation(static, path, native)
            native.imu = self._imu(t_a, np.array([m["accel"] for m in acc]), t_g, np.array([m["gyro"] for m in gyr]),
                                   R)
            native.notes.append(f"IMU: {len(t_g)} gyroscope and {len(t_a)} accelerometer samples; accelerometer "
                                "interpolated at the gyroscope times, rotated into base_link")
        else:
            native.notes.append(f"bag lacks {TOPIC_ACCEL} or {TOPIC_GYRO}: no IMU stored")
        return native

    @staticmethod
    def _stamps(msgs: list[dict], path: Path, topic: str) -> np.ndarray:
        t = np.array([m["t_ns"] for m in msgs], dtype=np.int64)
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            raise InputError(path, f"{topic}: duplicate header stamp {int(t[bad[0] + 1])} ns at message "
                                   f"{int(bad[0]) + 1} (stamps must be strictly increasing)")
        return t

    @staticmethod
    def _bag_trajectory(msgs: list[dict], path: Path, topic: str, *, tf: bool) -> Trajectory:
        if tf:
            rows = []
            for k, msg in enumerate(msgs):
                hits = [tr for tr in msg["transforms"] if tr["child"].lstrip("/") == FRAME_BASE]
                if not hits:
                    raise InputError(path, f"{topic}: message {k} has no transform with child {FRAME_BASE}")
                rows.append(hits[0])
            msgs = rows
        if not msgs:
            raise InputError(path, f"{topic}: no poses")
        t = np.array([m["t_ns"] for m in msgs], dtype=np.int64)
        keep = keep_later_of_repeats(t, path, what=f"{topic} message")
        msgs = [m for m, k in zip(msgs, keep) if k]
        t = t[keep]
        xyz = np.array([m["t"] for m in msgs], dtype=np.float64)
        q = np.array([m["q_wxyz"] for m in msgs], dtype=np.float64)
        bad = np.flatnonzero(~(np.isfinite(xyz).all(1) & np.isfinite(q).all(1)))
        if bad.size:
            raise InputError(path, f"{topic}: non-finite pose at message {int(bad[0])}")
        unit = check_unit_quaternions(q, tol=UNIT_QUAT_TOL)
        if not unit.all():
            k = int(np.flatnonzero(~unit)[0])
            raise InputError(path, f"{topic}: quaternion norm {np.linalg.norm(q[k]):.6f} is not 1 at message {k}")
        return Trajectory(t, pose_from_translation_quat_wxyz(xyz, q), "openloris-bag", path)

