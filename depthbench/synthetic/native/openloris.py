"""OpenLORIS-Scene in its native layouts: the ``-package`` folder and the ROS1 bag.

Package folder, per sequence (``<scene>/``), named as the dataset's tools write them:

- ``color/<t>.png`` 848 x 480 RGB at 30 Hz (``"%.6f" % t_s`` names; the D435i colour camera has no
  distortion) and ``color.txt`` (``<t> color/<t>.png`` lines, no header).
- ``aligned_depth/<t>.png``: 16-bit depth in millimetres registered to the colour camera, 0 =
  invalid, with RealSense-like stereo shadows, edge dropouts and ``c z^2`` noise
  (:mod:`depthbench.synthetic.native.depthsensor`); ``depth/<t>.png``: the same from the depth
  camera's own viewpoint and intrinsics (``d400_depth_optical_frame``; rendered at half size and
  enlarged, so its edges are in 2 x 2 steps).
- ``fisheye1/``, ``fisheye2/``: the T265's 848 x 800 mono8 fisheye pair through a Kannala-Brandt
  (KB4) lens; pixels beyond 70 degrees off-axis are black (a pinhole render cannot reach them), and
  the wide render behind them has 0.35 of the fisheye's centre resolution (a softer image).
- ``d400_accelerometer.txt`` (250 Hz, ``#Time Ax Ay Az``), ``d400_gyroscope.txt`` (400 Hz,
  ``#Time Gx Gy Gz``), ``t265_accelerometer.txt`` (62.5 Hz), ``t265_gyroscope.txt`` (200 Hz): in
  each sensor's own frame (``trans_matrix.yaml``), lever-arm terms included, ``%.8f`` seconds.
- ``odom.txt``: wheel odometry (pose x, y, z, qx, qy, qz, qw, then the body-frame twist).
- ``groundtruth.txt``: ``#Time px py pz qx qy qz qw``, the pose of ``base_link`` in the map frame.
- ``sensors.yaml``: OpenCV FileStorage (``%YAML:1.0``), intrinsics ``[fx, cx, fy, cy]`` (the
  dataset's order); ``trans_matrix.yaml``: the static transforms ``T_parent_child``.

The laser scan (``/scan``) is not simulated and is not written.

The bag carries the ``/d400/...`` and ``/t265/...`` image, camera_info and IMU topics, ``/odom``
(``nav_msgs/Odometry``), ``/tf_static`` and ``/gt`` (``tf2_msgs/TFMessage``: ``transforms[0]``,
frame ``gt_map``, child ``base_link``); LZ4-compressed chunks, as the published bags are compressed.
Depth images use the RealSense driver's ``16UC1`` encoding (the dataset's tools relabel it
``mono16`` before decoding; both mean little-endian uint16).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from depthbench.geometry.cameras import KannalaBrandtCamera, PinholeCamera
from depthbench.geometry.rotations import matrix_to_quat_xyzw
from depthbench.synthetic import rigs
from depthbench.synthetic.native.common import (
    body_twist,
    frames_from_rate,
    imu_in_sensor_frame,
    progress,
    sec_str,
    write_table,
)
from depthbench.synthetic.native.depthsensor import sensor_depth_mm
from depthbench.synthetic.native.lens import render_through_lens

__all__ = [
    "write_openloris_package",
    "write_openloris_bag",
    "IMU_RATES_HZ",
    "GROUNDTRUTH_HEADER",
    "ODOM_HEADER",
]

GROUNDTRUTH_HEADER = "#Time px py pz qx qy qz qw"
ODOM_HEADER = "#Time pose.position.x y z pose.orientation.x y z w twist.linear.x y z twist.angular.x y z"
ACCEL_HEADER = "#Time Ax Ay Az"
GYRO_HEADER = "#Time Gx Gy Gz"
IMU_RATES_HZ = {
    "d400_accelerometer": 250.0,
    "d400_gyroscope": 400.0,
    "t265_accelerometer": 62.5,
    "t265_gyroscope": 200.0,
}
GROUNDTRUTH_RATE_HZ = 100.0


def _T(R, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = t
    return T


# Sensor constants of the package beyond the main colour camera (rigs.py). The D435i depth camera
# and IMU sit on the stereo module next to the colour imager; the T265 is mounted below the D435i,
# looking forward. The T265 and depth numbers are typical values, not the dataset's (unpublished).
DEPTH_INTRINSICS = (421.7, 421.7, 424.5, 239.8)  # fx, fy, cx, cy at 848 x 480
T_COLOR_DEPTH = _T(np.eye(3), [-0.0148, -0.0001, -0.0002])
T_COLOR_ACCEL = _T(np.eye(3), [-0.0203, 0.0051, 0.0112])
T_BASE_FISHEYE1 = _T(rigs.OPENLORIS_T_BASE_COLOR[:3, :3], [0.2185, 0.0320, 0.8420])
T_FISHEYE1_FISHEYE2 = _T(np.eye(3), [0.0640, 0.0003, -0.0002])
T_FISHEYE1_ACCEL = _T(np.diag([1.0, -1.0, -1.0]), [0.0107, 0.0, 0.0])
FISHEYE_SIZE = (848, 800)
FISHEYE_INTRINSICS = {
    "fisheye1": (285.72, 286.01, 418.51, 401.04),
    "fisheye2": (285.53, 285.81, 421.28, 399.12),
}
FISHEYE_KB4 = {
    "fisheye1": (-0.00654, 0.04197, -0.04012, 0.00768),
    "fisheye2": (-0.00581, 0.04025, -0.03837, 0.00709),
}
FISHEYE_MAX_HALF_ANGLE_DEG = 70.0
FISHEYE_FOCAL_SCALE = 0.35  # pinhole render focal / fisheye focal: keeps the 144-degree render affordable
IMU_NOISE = {"d400": (0.0023, 0.000199, 0.0236, 0.000148), "t265": (0.0019, 0.0001, 0.0151, 0.0004)}


def color_camera() -> PinholeCamera:
    rig = rigs.rig_for("openloris")
    fx, fy, cx, cy = rig.intrinsics
    return PinholeCamera(rig.width, rig.height, fx, fy, cx, cy)


def depth_camera() -> PinholeCamera:
    rig = rigs.rig_for("openloris")
    return PinholeCamera(rig.width, rig.height, *DEPTH_INTRINSICS)


def fisheye_camera(which: str) -> KannalaBrandtCamera:
    fx, fy, cx, cy = FISHEYE_INTRINSICS[which]
    k1, k2, k3, k4 = FISHEYE_KB4[which]
    return KannalaBrandtCamera(*FISHEYE_SIZE, fx, fy, cx, cy, k1=k1, k2=k2, k3=k3, k4=k4)


def static_transforms() -> list[tuple[str, str, np.ndarray]]:
    """``(parent, child, T_parent_child)`` of trans_matrix.yaml, in the dataset's order."""
    T_base_color = rigs.OPENLORIS_T_BASE_COLOR
    return [
        ("base_link", "d400_color_optical_frame", T_base_color),
        ("d400_color_optical_frame", "d400_accelerometer", T_COLOR_ACCEL),
        ("base_link", "t265_fisheye1_optical_frame", T_BASE_FISHEYE1),
        ("t265_fisheye1_optical_frame", "t265_fisheye2_optical_frame", T_FISHEYE1_FISHEYE2),
        ("t265_fisheye1_optical_frame", "t265_accelerometer", T_FISHEYE1_ACCEL),
        ("base_link", "d400_depth_optical_frame", T_base_color @ T_COLOR_DEPTH),
    ]


def _body_from(frame: str) -> np.ndarray:
    """T_base_frame for a frame of :func:`static_transforms` (gyroscopes share the accelerometer frame)."""
    frame = frame.replace("gyroscope", "accelerometer")
    chain = {child: (parent, T) for parent, child, T in static_transforms()}
    T = np.eye(4)
    while frame != "base_link":
        parent, T_pc = chain[frame]
        T = T_pc @ T
        frame = parent
    return T


# ----- OpenCV FileStorage text ------------------------------------------------------------------
def _cv_num(v: float) -> str:
    return repr(float(v))


def _cv_matrix(key: str, values, rows: int, cols: int, indent: int) -> str:
    pad = " " * indent
    data = ", ".join(_cv_num(v) for v in np.asarray(values, dtype=np.float64).ravel())
    return (
        f"{pad}{key}: !!opencv-matrix\n{pad}   rows: {rows}\n{pad}   cols: {cols}\n{pad}   dt: d\n"
        f"{pad}   data: [ {data} ]\n"
    )


def sensors_yaml() -> str:
    """The text of sensors.yaml (OpenCV FileStorage, ``%YAML:1.0``), intrinsics ``[fx, cx, fy, cy]``."""
    out = ["%YAML:1.0", "---"]
    cams = [
        ("d400_color_optical_frame", color_camera(), "radial-tangential", [0.0] * 5, 30),
        ("d400_depth_optical_frame", depth_camera(), "radial-tangential", [0.0] * 5, 30),
        (
            "t265_fisheye1_optical_frame",
            fisheye_camera("fisheye1"),
            "Kannala-Brandt",
            FISHEYE_KB4["fisheye1"],
            30,
        ),
        (
            "t265_fisheye2_optical_frame",
            fisheye_camera("fisheye2"),
            "Kannala-Brandt",
            FISHEYE_KB4["fisheye2"],
            30,
        ),
    ]
    text = "\n".join(out) + "\n"
    for key, cam, model, dist, fps in cams:
        text += (
            f"{key}:\n   sensor_type: camera\n   fps: {fps}\n   width: {cam.width}\n   height: {cam.height}\n"
            + _cv_matrix("intrinsics", [cam.fx, cam.cx, cam.fy, cam.cy], 1, 4, 3)
            + f"   distortion_model: {model}\n"
            + _cv_matrix("distortion_coefficients", dist, 1, len(dist), 3)
        )
    for device in ("d400", "t265"):
        acc_n, acc_w, gyr_n, gyr_w = IMU_NOISE[device]
        for kind, noise, walk in (("accelerometer", acc_n, acc_w), ("gyroscope", gyr_n, gyr_w)):
            key = f"{device}_{kind}"
            text += (
                f"{key}:\n   sensor_type: imu\n   fps: {_cv_num(IMU_RATES_HZ[key])}\n"
                f"   noise_density: {_cv_num(noise)}\n   random_walk: {_cv_num(walk)}\n"
            )
    return text


def trans_matrix_yaml() -> str:
    """The text of trans_matrix.yaml: a ``trans_matrix`` list of ``{parent_frame, child_frame, matrix}``."""
    text = "%YAML:1.0\n---\ntrans_matrix:\n"
    for parent, child, T in static_transforms():
        text += f"   -\n      parent_frame: {parent}\n      child_frame: {child}\n"
        text += _cv_matrix("matrix", T, 4, 4, 6)
    return text


class _OpenlorisStreams:
    """Every stream of one synthetic OpenLORIS sequence; images rendered on demand."""

    def __init__(self, sequence, name: str):
        self.sequence = sequence
        self.name = name
        self.seed = int(sequence.spec.seed) * 1000 + int(sequence.spec.trajectory_seed)
        self.t_ns = np.asarray(sequence.t_ns, dtype=np.int64)
        self.color = color_camera()
        self.depth = depth_camera()
        self.fisheyes = {w: fisheye_camera(w) for w in ("fisheye1", "fisheye2")}
        self.T_base_color = rigs.OPENLORIS_T_BASE_COLOR
        self.T_base_depth = _body_from("d400_depth_optical_frame")
        self.T_base_fisheye = {"fisheye1": T_BASE_FISHEYE1, "fisheye2": T_BASE_FISHEYE1 @ T_FISHEYE1_FISHEYE2}
        t0, t1 = int(self.t_ns[0]), int(self.t_ns[-1])
        self.t_gt_ns = frames_from_rate(t0, t1, GROUNDTRUTH_RATE_HZ, offset_ns=3_000_000)
        self.T_gt = sequence.T_world_body_at(self.t_gt_ns)
        if sequence.wheel_odometry is not None:
            self.T_odom, self.odom_v, self.odom_w = sequence.wheel_odometry_at(self.t_ns)
        else:  # not a wheeled rig: odometry = ground truth, twist by differences
            self.T_odom = np.asarray(sequence.T_world_body, dtype=np.float64)
            self.odom_v, self.odom_w = body_twist(self.t_ns, self.T_odom)
        self.imu = {}
        for key, rate in IMU_RATES_HZ.items():
            data = sequence.imu_at_rate(rate)
            gyro, accel = imu_in_sensor_frame(sequence, data.t_ns, data.gyro, data.accel, _body_from(key))
            values = accel if key.endswith("accelerometer") else gyro
            self.imu[key] = (np.asarray(data.t_ns, dtype=np.int64), values)

    def _rng(self, i: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, i, stream])

    def color_and_depths(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frame ``i``: (480, 848, 3) uint8 RGB, aligned depth and raw depth, (480, 848) uint16 mm.

        The aligned depth is the colour render's z-depth through the sensor model. The raw depth is
        rendered from the depth camera (its own pose and wider field of view) at half resolution
        and enlarged by pixel repetition (a depth-only view at full size would double the cost of
        the frame), then put through the sensor model at full size.
        """
        r = self.sequence.render(i, self.color.K, self.color.width, self.color.height, self.T_base_color, noise=True)
        aligned = sensor_depth_mm(r.depth_m, self.color.fx, self._rng(i, 1))
        half = self.depth.resized(self.depth.width // 2, self.depth.height // 2)
        d = self.sequence.render_depth(i, half.K, half.width, half.height, self.T_base_depth)
        raw_m = cv2.resize(d, (self.depth.width, self.depth.height), interpolation=cv2.INTER_NEAREST)
        return r.image, aligned, sensor_depth_mm(raw_m, self.depth.fx, self._rng(i, 2))

    def fisheye(self, i: int, which: str) -> np.ndarray:
        """(800, 848) uint8 fisheye image."""
        rgb, _ = render_through_lens(
            self.sequence,
            i,
            self.fisheyes[which],
            self.T_base_fisheye[which],
            max_half_angle_deg=FISHEYE_MAX_HALF_ANGLE_DEG,
            focal_scale=FISHEYE_FOCAL_SCALE,
        )
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def _imwrite(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def write_openloris_package(sequence, seq_dir: Path, *, name: str, show_progress: bool = True) -> None:
    """Write one sequence as an OpenLORIS-Scene package folder ``seq_dir/``."""
    s = _OpenlorisStreams(sequence, name)
    seq_dir = Path(seq_dir)
    folders = ("color", "depth", "aligned_depth", "fisheye1", "fisheye2")
    for f in folders:
        (seq_dir / f).mkdir(parents=True)
    stamps = [sec_str(t) for t in s.t_ns]
    with progress(len(s.t_ns), f"{name} package", show_progress) as bar:
        for i, stamp in enumerate(stamps):
            rgb, aligned, raw = s.color_and_depths(i)
            _imwrite(seq_dir / "color" / f"{stamp}.png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            _imwrite(seq_dir / "aligned_depth" / f"{stamp}.png", aligned)
            _imwrite(seq_dir / "depth" / f"{stamp}.png", raw)
            for which in ("fisheye1", "fisheye2"):
                _imwrite(seq_dir / which / f"{stamp}.png", s.fisheye(i, which))
            bar.update()
    for f in folders:
        write_table(seq_dir / f"{f}.txt", [f"{st} {f}/{st}.png" for st in stamps], None)
    for key, (t, values) in s.imu.items():
        header = ACCEL_HEADER if key.endswith("accelerometer") else GYRO_HEADER
        write_table(seq_dir / f"{key}.txt", [sec_str(x, 8) for x in t], values, header=header, sep=" ", fmt="%.12g")
    q_odom = matrix_to_quat_xyzw(s.T_odom[:, :3, :3])
    write_table(
        seq_dir / "odom.txt",
        [sec_str(x, 8) for x in s.t_ns],
        np.concatenate([s.T_odom[:, :3, 3], q_odom, s.odom_v, s.odom_w], 1),
        header=ODOM_HEADER,
        sep=" ",
        fmt="%.12g",
    )
    q_gt = matrix_to_quat_xyzw(s.T_gt[:, :3, :3])
    write_table(
        seq_dir / "groundtruth.txt",
        [sec_str(x, 8) for x in s.t_gt_ns],
        np.concatenate([s.T_gt[:, :3, 3], q_gt], 1),
        header=GROUNDTRUTH_HEADER,
        sep=" ",
        fmt="%.12g",
    )
    (seq_dir / "sensors.yaml").write_text(sensors_yaml())
    (seq_dir / "trans_matrix.yaml").write_text(trans_matrix_yaml())


def write_openloris_bag(sequence, bag_path: Path, *, name: str, show_progress: bool = True) -> dict[str, int]:
    """Write one sequence as an OpenLORIS-Scene ROS1 bag (LZ4 chunks); returns messages per topic."""
    from depthbench.synthetic.native.rosmsg import open_bag

    s = _OpenlorisStreams(sequence, name)
    events = [(int(t), "frame", i) for i, t in enumerate(s.t_ns)]
    events += [(int(t), "gt", i) for i, t in enumerate(s.t_gt_ns)]
    events += [(int(t), "odom", i) for i, t in enumerate(s.t_ns)]
    for key, (t, _) in s.imu.items():
        events += [(int(x), key, i) for i, x in enumerate(t)]
    events.sort()
    infos = {
        "/d400/color": ("d400_color_optical_frame", s.color, [0.0] * 5, "plumb_bob"),
        "/d400/depth": ("d400_depth_optical_frame", s.depth, [0.0] * 5, "plumb_bob"),
        "/d400/aligned_depth_to_color": ("d400_color_optical_frame", s.color, [0.0] * 5, "plumb_bob"),
        "/t265/fisheye1": (
            "t265_fisheye1_optical_frame",
            s.fisheyes["fisheye1"],
            FISHEYE_KB4["fisheye1"],
            "equidistant",
        ),
        "/t265/fisheye2": (
            "t265_fisheye2_optical_frame",
            s.fisheyes["fisheye2"],
            FISHEYE_KB4["fisheye2"],
            "equidistant",
        ),
    }
    imu_topics = {
        "d400_accelerometer": "/d400/accel/sample",
        "d400_gyroscope": "/d400/gyro/sample",
        "t265_accelerometer": "/t265/accel/sample",
        "t265_gyroscope": "/t265/gyro/sample",
    }
    with (
        open_bag(bag_path, compression="lz4") as bag,
        progress(len(s.t_ns), f"{name} bag", show_progress) as bar,
    ):
        m = bag.msgs
        t_first = int(events[0][0])
        static = [
            m.transform_stamped(t_first, parent, child, T, "/tf_static") for parent, child, T in static_transforms()
        ]
        bag.write("/tf_static", t_first, m.tf_message(static), latching=True)
        for t, kind, i in events:
            if kind == "frame":
                rgb, aligned, raw = s.color_and_depths(i)
                images = {
                    "/d400/color": (rgb, "rgb8"),
                    "/d400/depth": (raw, "16UC1"),
                    "/d400/aligned_depth_to_color": (aligned, "16UC1"),
                    "/t265/fisheye1": (s.fisheye(i, "fisheye1"), "mono8"),
                    "/t265/fisheye2": (s.fisheye(i, "fisheye2"), "mono8"),
                }
                for base, (pixels, encoding) in images.items():
                    frame_id, cam, dist, model = infos[base]
                    bag.write(f"{base}/image_raw", t, m.image(t, frame_id, pixels, encoding, f"{base}/image_raw"))
                    bag.write(
                        f"{base}/camera_info",
                        t,
                        m.camera_info(t, frame_id, cam.width, cam.height, cam.K, dist, model, f"{base}/camera_info"),
                    )
                bar.update()
            elif kind == "gt":
                tf = m.transform_stamped(t, "gt_map", "base_link", s.T_gt[i], "/gt")
                bag.write("/gt", t, m.tf_message([tf]))
            elif kind == "odom":
                bag.write(
                    "/odom",
                    t,
                    m.odometry(t, "odom", "base_link", s.T_odom[i], s.odom_v[i], s.odom_w[i], "/odom"),
                )
            else:
                values = s.imu[kind][1][i]
                topic = imu_topics[kind]
                if kind.endswith("accelerometer"):
                    msg = m.imu(t, kind, None, values, topic)
                else:
                    msg = m.imu(t, kind.replace("gyroscope", "accelerometer"), values, None, topic)
                bag.write(topic, t, msg)
        counts = dict(bag.counts)
    return counts
