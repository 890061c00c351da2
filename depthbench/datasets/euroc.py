"""EuRoC MAV: ASL folders and ROS1 bags -> depthbench sequences (cam0, monocular).

What is kept: cam0 images undistorted (radial-tangential) to pinhole and resized (default
256 x 384, the paper's resolution) with K updated; ``/poses/gt`` = T_WB(t) · T_BS(cam0) with the
body trajectory slerp-interpolated at image times from ``state_groundtruth_estimate0`` (falling
back to ``vicon0``, then ``leica0``, and saying so); imu0; and, for Vicon-room sequences with
``pointcloud0/data.ply``, dense GT depth rendered from the room scan with a z-buffer and
splatting (:func:`depthbench.geometry.splat.splat_depth`; parameters in :data:`SPLAT`).

ROS1 bags carry no calibration and no ground-truth estimate: the adapter uses the published cam0
calibration (:data:`CAM0_CALIBRATION`) and the Vicon topic with the published Vicon extrinsic.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np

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
    orthonormalise,
    rigid_transform,
)
from depthbench.datasets.format import ImuData
from depthbench.datasets.images import read_image
from depthbench.datasets.ply import read_ply_points
from depthbench.datasets.posefiles import Trajectory, poses_at_times, read_trajectory
from depthbench.geometry.cameras import camera_from_calibration
from depthbench.geometry.rotations import compose_poses_np, invert_pose_np, pose_from_translation_quat_wxyz
from depthbench.geometry.splat import splat_depth

__all__ = ["EurocAdapter", "read_sensor_yaml", "CAM0_CALIBRATION", "SPLAT", "orthonormalise"]

#: The published cam0 calibration (``mav0/cam0/sensor.yaml``), used for bags.
CAM0_CALIBRATION = {
    "T_BS": [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
             0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
             -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
             0.0, 0.0, 0.0, 1.0],
    "resolution": [752, 480],
    "intrinsics": [458.654, 457.296, 367.215, 248.375],
    "distortion_model": "radial-tangential",
    "distortion_coefficients": [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
}
#: The published Vicon marker -> body extrinsic (5 printed digits; re-orthonormalised on use).
VICON_T_BS = [0.33638, -0.01749, 0.94156, 0.06901, -0.02078, -0.99972, -0.01114, -0.02781,
              0.94150, -0.01582, -0.33665, -0.12395, 0.0, 0.0, 0.0, 1.0]

#: Splatting parameters of the GT depth rendered from ``pointcloud0/data.ply``: each point's splat
#: radius is half of ``splat_scale`` x its own spacing (mean distance to its 3 nearest neighbours)
#: as seen at its depth (at most ``max_radius_px``), and pixels farther than
#: ``occlusion_ratio`` x the nearest depth within ``occlusion_window_px`` are cleared.
SPLAT = {"splat_scale": 2.0, "max_radius_px": 32, "occlusion_ratio": 1.15, "occlusion_window_px": 5}

TOPIC_CAM0 = "/cam0/image_raw"
TOPIC_IMU = "/imu0"
TOPIC_VICON = "/vicon/firefly_sbx/firefly_sbx"

HELP = """\
EuRoC MAV: https://projects.asl.ethz.ch/datasets/doku.php?id=kmavvisualinertialdatasets
Download the 'ASL Dataset Format' zip (or the ROS bag) of each sequence and unpack it:
  SRC/V1_01_easy/mav0/{cam0/data.csv, cam0/data/<t_ns>.png, cam0/sensor.yaml, imu0/data.csv,
                       state_groundtruth_estimate0/data.csv, vicon0/data.csv, pointcloud0/data.ply}
  or SRC/V1_01_easy.bag (topics /cam0/image_raw, /imu0, /vicon/firefly_sbx/firefly_sbx)
SRC may also be one sequence folder. The paper's split: train V1_01_easy + V1_02_medium, test V2_01_easy."""


def read_sensor_yaml(path: Path) -> dict:
    """Read an ASL ``sensor.yaml`` (plain YAML; a leading ``%YAML`` directive is tolerated).

    Returns a :class:`~depthbench.datasets.adapter.YamlMapping` (its ``line(key)`` names lines).
    """
    text = read_text_file(path, what="sensor.yaml")
    text = "\n".join("" if line.startswith("%YAML") else line for line in text.splitlines())
    return load_yaml(text, path)


def _line(data, key: str) -> int | None:
    return data.line(key) if hasattr(data, "line") else None


def _T_BS(data: dict, path: Path) -> np.ndarray:
    """The sensor's ``T_BS`` (sensor to body), checked to be rigid and re-orthonormalised."""
    line = _line(data, "T_BS")
    value = data.get("T_BS")
    if not isinstance(value, dict) or "data" not in value:
        raise InputError(path, "T_BS must be a 4x4 matrix with 'data: [16 numbers]'", line=line)
    return rigid_transform(value["data"], path, "T_BS", line=line)


def _calibration_key(message: str) -> str:
    """Which ``sensor.yaml`` key a camera-model error of :func:`camera_from_calibration` is about."""
    if "unknown camera model" in message:
        return "distortion_model"
    if "distortion" in message:
        return "distortion_coefficients"
    if "width" in message or "height" in message:
        return "resolution"
    return "intrinsics"


def _camera_from_sensor(data: dict, path: Path):
    fields = {"resolution": "[w, h]", "intrinsics": "[fu, fv, cu, cv]"}
    for key, form in fields.items():
        if key not in data:
            raise InputError(path, f"no {key} {form}")
    resolution = data["resolution"]
    if not isinstance(resolution, list) or len(resolution) != 2:
        raise InputError(path, f"resolution must be two integers [w, h], got {resolution!r}",
                         line=_line(data, "resolution"))
    width, height = check_image_size(*resolution, path, "resolution", line=_line(data, "resolution"))
    try:
        intrinsics = [float(v) for v in data["intrinsics"]]
        coeffs = [float(v) for v in data.get("distortion_coefficients", None) or []]
    except (TypeError, ValueError):
        raise InputError(path, "intrinsics [fu, fv, cu, cv] and distortion_coefficients must be lists of numbers",
                         line=_line(data, "intrinsics")) from None
    model = str(data.get("distortion_model", "radial-tangential"))
    if len(intrinsics) != 4 or not np.isfinite(intrinsics).all():
        raise InputError(path, f"intrinsics must be 4 finite numbers [fu, fv, cu, cv], got {intrinsics}",
                         line=_line(data, "intrinsics"))
    if not np.isfinite(coeffs).all():
        raise InputError(path, f"distortion_coefficients must be finite, got {coeffs}",
                         line=_line(data, "distortion_coefficients"))
    try:
        camera = camera_from_calibration(model, width, height, intrinsics, coeffs)
    except DepthbenchError as exc:  # unknown model, wrong coefficient count, non-positive focal length...
        key = _calibration_key(str(exc))
        raise InputError(path, f"{key}: {exc}", line=_line(data, key)) from None
    raw = {"resolution": [width, height], "intrinsics": intrinsics, "distortion_model": model,
           "distortion_coefficients": coeffs}
    return camera, raw, model


def _read_csv_rows(path: Path, header_prefix: str, ncols: int) -> list[tuple[int, list[str]]]:
    """Rows of an ASL CSV (one ``#`` header line), as (line number, fields)."""
    handle = io.StringIO(read_text_file(path), newline="")
    rows = []
    with handle:
        for number, fields in enumerate(csv.reader(handle), start=1):
            if not fields or not "".join(fields).strip():
                continue
            if fields[0].lstrip().startswith("#"):
                if number == 1 and not fields[0].lstrip("# ").lower().startswith(header_prefix):
                    raise InputError(path, f"unexpected header {','.join(fields)[:60]!r} "
                                           f"(expected '#{header_prefix}...')", line=number)
                continue
            if len(fields) != ncols:
                raise InputError(path, f"expected {ncols} comma-separated values, got {len(fields)}", line=number)
            rows.append((number, [f.strip() for f in fields]))
    return rows


def _int_ns(text: str, path: Path, line: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise InputError(path, f"timestamp {text[:40]!r} is not integer nanoseconds", line=line) from None
    if not -(2**63) <= value < 2**63:
        raise InputError(path, f"timestamp {text[:40]!r} is out of range for int64 nanoseconds", line=line)
    return value


def _check_increasing(t_ns: np.ndarray, lines: list[int], path: Path) -> None:
    bad = np.flatnonzero(np.diff(t_ns) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicate" if t_ns[k] == t_ns[k - 1] else "decreasing"
        raise InputError(path, f"{what} timestamp (times must be strictly increasing)", line=lines[k])


def load_grey_png(path: str) -> tuple[np.ndarray, None]:
    """Read an 8-bit grey PNG (a worker-safe frame loader)."""
    image = read_image(path, cv2.IMREAD_UNCHANGED)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.dtype != np.uint8:
        raise InputError(path, f"expected an 8-bit image, got {image.dtype}")
    return image, None


def _read_imu_csv(path: Path) -> ImuData:
    rows = _read_csv_rows(path, "timestamp", 7)
    if not rows:
        raise InputError(path, "no IMU samples")
    t = np.array([_int_ns(r[0], path, n) for n, r in rows], dtype=np.int64)
    _check_increasing(t, [n for n, _ in rows], path)
    v = np.empty((len(rows), 6))
    for k, (number, r) in enumerate(rows):
        try:
            v[k] = [float(x) for x in r[1:]]
        except ValueError:
            raise InputError(path, "IMU values are not numbers", line=number) from None
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        raise InputError(path, "non-finite (NaN or inf) IMU value", line=rows[int(bad[0])][0])
    return ImuData(t, v[:, 0:3], v[:, 3:6])


class _GroundTruth:
    """The body trajectory of a sequence and where it came from."""

    def __init__(self, traj: Trajectory | None, description: str, note: str | None):
        self.traj, self.description, self.note = traj, description, note


def _vicon_trajectory(t_ns: np.ndarray, T_world_marker: np.ndarray, path) -> Trajectory:
    T_body_marker = orthonormalise(np.asarray(VICON_T_BS).reshape(4, 4))
    T_world_body = compose_poses_np(T_world_marker, invert_pose_np(T_body_marker)[None])
    return Trajectory(t_ns, T_world_body, "vicon", Path(path))


def _asl_ground_truth(mav0: Path) -> _GroundTruth:
    est = mav0 / "state_groundtruth_estimate0" / "data.csv"
    if est.exists():
        traj = read_trajectory(est)
        return _GroundTruth(traj, "state_groundtruth_estimate0 (body), slerp at image times, x T_BS(cam0)", None)
    vicon = mav0 / "vicon0" / "data.csv"
    if vicon.exists():
        traj = read_trajectory(vicon)
        T_bs_path = mav0 / "vicon0" / "sensor.yaml"
        if T_bs_path.exists():
            T_body_marker = _T_BS(read_sensor_yaml(T_bs_path), T_bs_path)
            T_wb = compose_poses_np(traj.T_world_body, invert_pose_np(T_body_marker)[None])
            traj = Trajectory(traj.t_ns, T_wb, "vicon", vicon)
        else:
            traj = _vicon_trajectory(traj.t_ns, traj.T_world_body, vicon)
        return _GroundTruth(traj, "vicon0 marker poses x inv(T_BS(vicon0)), slerp at image times, x T_BS(cam0)",
                            "no state_groundtruth_estimate0: ground truth from vicon0")
    if (mav0 / "leica0" / "data.csv").exists():
        return _GroundTruth(None, "", "no state_groundtruth_estimate0 or vicon0: leica0 gives positions only, "
                                      "so no /poses/gt is stored")
    return _GroundTruth(None, "", "no ground truth found (state_groundtruth_estimate0, vicon0, leica0)")


class EurocAdapter(Adapter):
    """EuRoC MAV ASL folders and ROS1 bags (cam0 only)."""

    name = "euroc"
    default_size = (256, 384)
    help_text = HELP

    def discover(self, src: Path) -> list[SourceSequence]:
        found = []
        candidates = [src] + (sorted(p for p in src.iterdir()) if src.is_dir() else [])
        own = src / f"{src.name}.bag"
        if own.is_file():  # src is one sequence folder: other bags beside its own are outputs (VIO)
            candidates = [p for p in candidates if p.suffix != ".bag" or p == own]
        for path in candidates:
            if path.is_dir() and (path / "mav0").is_dir():
                found.append(SourceSequence(path.name, path, "asl"))
            elif path.is_file() and path.suffix == ".bag":
                found.append(SourceSequence(path.stem, path, "bag"))
            elif path.is_dir() and path != src:
                own = path / f"{path.name}.bag"  # a sequence folder: other bags beside it are outputs (VIO)
                bags = [own] if own.is_file() else sorted(path.glob("*.bag"))
                found += [SourceSequence(b.stem, b, "bag") for b in bags]
        return found

    def open(self, source: SourceSequence, options: PrepareOptions) -> NativeSequence:
        if source.kind == "bag":
            return self._open_bag(source)
        return self._open_asl(source)

    # -- ASL folders ----------------------------------------------------------------------
    def _open_asl(self, source: SourceSequence) -> NativeSequence:
        mav0 = source.path / "mav0"
        sensor_path = mav0 / "cam0" / "sensor.yaml"
        sensor = read_sensor_yaml(sensor_path)
        camera, raw, model = _camera_from_sensor(sensor, sensor_path)
        T_body_cam = _T_BS(sensor, sensor_path)
        csv_path = mav0 / "cam0" / "data.csv"
        rows = _read_csv_rows(csv_path, "timestamp", 2)
        t_ns = np.array([_int_ns(r[0], csv_path, n) for n, r in rows], dtype=np.int64)
        _check_increasing(t_ns, [n for n, _ in rows], csv_path)
        refs = [str(mav0 / "cam0" / "data" / r[1]) for _, r in rows]
        native = NativeSequence(
            name=source.name, t_ns=t_ns, refs=refs, load_frame=load_grey_png, camera=camera,
            T_body_cam=T_body_cam, channels=1, raw_model=model, raw_params=raw,
            source=f"depthbench prepare euroc (ASL folder {source.path.name})",
            frames_in_threads=True,  # PNG files by path, the room scan's render: see NativeSequence
        )
        gt = _asl_ground_truth(mav0)
        self._attach_gt(native, gt)
        imu_path = mav0 / "imu0" / "data.csv"
        if imu_path.exists():
            native.imu = _read_imu_csv(imu_path)
        ply = mav0 / "pointcloud0" / "data.ply"
        if ply.exists() and "gt" in native.poses:
            native.depth_renderer = _PointCloudDepth(ply)
            native.notes.append(f"GT depth rendered from {ply.name} "
                                f"({native.depth_renderer.count} points, spacing "
                                f"{native.depth_renderer.spacing_m * 100:.1f} cm)")
        return native

    def _attach_gt(self, native: NativeSequence, gt: _GroundTruth) -> None:
        if gt.note:
            native.notes.append(gt.note)
        if gt.traj is not None:
            T, valid = poses_at_times(gt.traj, native.t_ns, native.T_body_cam)
            native.poses["gt"] = PoseSource(T, valid, True, gt.description)

    # -- ROS1 bags ------------------------------------------------------------------------
    def _open_bag(self, source: SourceSequence) -> NativeSequence:
        from depthbench.datasets.rosbag import BagFrames, read_bag_topics

        cal = CAM0_CALIBRATION
        camera, raw, model = _camera_from_sensor(cal, source.path)
        T_body_cam = orthonormalise(np.asarray(cal["T_BS"]).reshape(4, 4))
        topics = read_bag_topics(source.path, [TOPIC_CAM0, TOPIC_IMU, TOPIC_VICON], required=[TOPIC_CAM0])
        frames = topics[TOPIC_CAM0]
        t_ns = np.array([m["t_ns"] for m in frames], dtype=np.int64)
        _check_increasing(t_ns, list(range(1, len(t_ns) + 1)), source.path)
        native = NativeSequence(
            name=source.name, t_ns=t_ns, refs=list(range(len(t_ns))),
            load_frame=BagFrames(source.path, TOPIC_CAM0, t_ns), camera=camera, T_body_cam=T_body_cam,
            channels=1, raw_model=model, raw_params={**raw, "calibration": "published cam0 sensor.yaml"},
            source=f"depthbench prepare euroc (ROS1 bag {source.path.name})",
        )
        native.notes.append("bag: cam0 calibration taken from the published sensor.yaml (bags carry none)")
        imu = topics.get(TOPIC_IMU) or []
        if imu:
            native.imu = ImuData(np.array([m["t_ns"] for m in imu], dtype=np.int64),
                                 np.array([m["gyro"] for m in imu]), np.array([m["accel"] for m in imu]))
        vicon = topics.get(TOPIC_VICON) or []
        if vicon:
            t = np.array([m["t_ns"] for m in vicon], dtype=np.int64)
            T = pose_from_translation_quat_wxyz(np.array([m["t"] for m in vicon]),
                                                np.array([m["q_wxyz"] for m in vicon]))
            traj = _vicon_trajectory(t, T, source.path)
            self._attach_gt(native, _GroundTruth(
                traj, "Vicon topic x inv(published T_BS(vicon0)), slerp at image times, x T_BS(cam0)",
                "bag: ground truth from the Vicon topic (bags carry no state_groundtruth_estimate0)"))
        else:
            native.notes.append("bag: no Vicon topic, so no /poses/gt is stored")
        return native


class _PointCloudDepth:
    """GT depth of a frame rendered from the room scan (loaded once per sequence)."""

    def __init__(self, ply: Path):
        self.points, _ = read_ply_points(ply)
        self.count = len(self.points)
        self.spacing_per_point = _local_spacing(self.points)
        self.spacing_m = float(np.median(self.spacing_per_point))

    def __call__(self, T_world_cam: np.ndarray, K: np.ndarray, height: int, width: int) -> np.ndarray:
        return splat_depth(self.points, T_world_cam, K, height, width, spacing_m=self.spacing_per_point, **SPLAT)


def _local_spacing(points: np.ndarray, k: int = 4) -> np.ndarray:
    """(M,) each point's mean distance to its ``k - 1`` nearest neighbours, metres (a scan is denser
    on near, small surfaces than on large far walls: one global spacing leaves holes)."""
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(points).query(points, k=k)
    return dist[:, 1:].mean(axis=1)
