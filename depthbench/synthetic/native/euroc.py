"""EuRoC MAV in its native layouts: the ASL folder (``mav0/``) and the ROS1 bag.

ASL folder, per sequence (``<SEQ>/mav0/``):

- ``cam0/data/<t_ns>.png``: 752 x 480 8-bit grayscale at 20 Hz, seen through cam0's real
  radial-tangential lens (a wide pinhole render resampled into the distorted camera);
  ``cam0/data.csv`` (``#timestamp [ns],filename``) and the real ``cam0/sensor.yaml``.
- ``imu0/``: 200 Hz gyro (rad/s) then specific force (m/s^2) in the body (= IMU) frame, with the
  ADIS16448 noise model of ``imu0/sensor.yaml``.
- ``vicon0/`` (Vicon-room sequences ``V*``) at 100 Hz: the pose of the Vicon marker frame, i.e.
  ``T_world_body @ T_BS(vicon0)``; ``leica0/`` (Machine Hall ``MH_*``) at 20 Hz: the prism position.
- ``state_groundtruth_estimate0/``: 17 columns at the IMU times: body pose (w, x, y, z), world
  velocity and the IMU biases.
- ``body.yaml`` and, for Vicon rooms, ``pointcloud0/data.ply``: points on the scene's surfaces in
  the ground-truth world frame (binary little-endian float x y z).

cam1 is not written (depthbench uses cam0 only; rendering it would double the cost).

The bag holds ``/cam0/image_raw`` (``sensor_msgs/Image`` mono8), ``/imu0`` (``sensor_msgs/Imu``) and
``/vicon/firefly_sbx/firefly_sbx`` (``geometry_msgs/TransformStamped``) or ``/leica/position``
(``geometry_msgs/PointStamped``). As in the published bags (as far as is known), the
ground-truth estimate is not in the bag.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from depthbench.geometry.cameras import camera_from_calibration
from depthbench.geometry.pointcloud import write_ply
from depthbench.geometry.rotations import matrix_to_quat_wxyz
from depthbench.synthetic import rigs
from depthbench.synthetic.native.common import frames_from_rate, progress, write_table
from depthbench.synthetic.native.lens import render_through_lens

__all__ = ["write_euroc_asl", "write_euroc_bag", "CAM0_HEADER", "IMU0_HEADER", "GT_HEADER", "VICON_HEADER"]

CAM0_HEADER = "#timestamp [ns],filename"
IMU0_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
GT_HEADER = (
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
    "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], "
    "b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
)
VICON_HEADER = "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []"
LEICA_HEADER = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m]"

VICON_RATE_HZ = 100.0
LEICA_RATE_HZ = 20.0
# ADIS16448 noise model as the dataset's imu0/sensor.yaml states it.
IMU_NOISE = {
    "gyroscope_noise_density": "1.6968e-04",
    "gyroscope_random_walk": "1.9393e-05",
    "accelerometer_noise_density": "2.0000e-3",
    "accelerometer_random_walk": "3.0000e-3",
}
#: Points sampled on the scene surfaces for pointcloud0/data.ply, per preset.
POINTCLOUD_POINTS = {"tiny": 40_000, "demo": 200_000, "full": 1_000_000}


def cam0_camera():
    """cam0 as a :class:`~depthbench.geometry.cameras.RadTanCamera` (752 x 480)."""
    rig = rigs.rig_for("euroc")
    return camera_from_calibration(rig.distortion_model, rig.width, rig.height, rig.intrinsics, rig.distortion)


def nearest_rigid(T: np.ndarray) -> np.ndarray:
    """``T`` with its rotation block replaced by the nearest rotation matrix (SVD projection).

    The published Vicon-marker extrinsics are rounded to 5 digits and so slightly non-orthonormal;
    poses written as quaternions must use an exact rotation.
    """
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


VICON_T_BS = nearest_rigid(rigs.EUROC_T_BS_VICON)


def is_vicon_room(name: str) -> bool:
    """Vicon-room sequences (V1_*, V2_*) have vicon0 and a point cloud; Machine Hall (MH_*) has leica0."""
    return not name.startswith("MH")


def _fmt_list(values, fmt="{!r}") -> str:
    return "[" + ", ".join(fmt.format(float(v)) for v in values) + "]"


def _T_BS_yaml(T: np.ndarray) -> str:
    rows = [", ".join(repr(float(v)) for v in T[r]) for r in range(4)]
    data = ",\n         ".join(rows)
    return f"T_BS:\n  cols: 4\n  rows: 4\n  data: [{data}]\n"


def cam0_sensor_yaml() -> str:
    """The text of ``cam0/sensor.yaml``, laid out as the dataset's file."""
    rig = rigs.rig_for("euroc")
    return (
        "# General sensor definitions.\n"
        "sensor_type: camera\n"
        "comment: VI-Sensor cam0 (MT9M034)\n\n"
        "# Sensor extrinsics wrt. the body-frame.\n" + _T_BS_yaml(rig.T_body_cam) + "\n# Camera specific definitions.\n"
        f"rate_hz: {int(rig.rate_hz)}\n"
        f"resolution: [{rig.width}, {rig.height}]\n"
        "camera_model: pinhole\n"
        f"intrinsics: {_fmt_list(rig.intrinsics)} #fu, fv, cu, cv\n"
        f"distortion_model: {rig.distortion_model}\n"
        f"distortion_coefficients: {_fmt_list(rig.distortion)}\n"
    )


def imu0_sensor_yaml(imu_params=None) -> str:
    """The text of ``imu0/sensor.yaml`` (ADIS16448 noise densities, identity T_BS).

    ``imu_params`` (the sequence's :class:`~depthbench.synthetic.params.ImuParams`) overrides the
    densities, so the file states the noise that was simulated.
    """
    noise = dict(IMU_NOISE)
    if imu_params is not None:
        noise = {
            "gyroscope_noise_density": f"{imu_params.gyro_noise_density:.4e}",
            "gyroscope_random_walk": f"{imu_params.gyro_random_walk:.4e}",
            "accelerometer_noise_density": f"{imu_params.accel_noise_density:.4e}",
            "accelerometer_random_walk": f"{imu_params.accel_random_walk:.4e}",
        }
    return (
        "#Default imu sensor yaml file\n"
        "sensor_type: imu\n"
        "comment: VI-Sensor IMU (ADIS16448)\n\n"
        "# Sensor extrinsics wrt. the body-frame.\n"
        + _T_BS_yaml(np.eye(4))
        + f"rate_hz: {int(round(imu_params.rate_hz)) if imu_params is not None else 200}\n\n"
        "# inertial sensor noise model parameters (static)\n"
        f"gyroscope_noise_density: {noise['gyroscope_noise_density']}     # [ rad / s / sqrt(Hz) ]   "
        '( gyro "white noise" )\n'
        f"gyroscope_random_walk: {noise['gyroscope_random_walk']}       # [ rad / s^2 / sqrt(Hz) ] "
        "( gyro bias diffusion )\n"
        f"accelerometer_noise_density: {noise['accelerometer_noise_density']}  # [ m / s^2 / sqrt(Hz) ]   "
        '( accel "white noise" )\n'
        f"accelerometer_random_walk: {noise['accelerometer_random_walk']}    # [ m / s^3 / sqrt(Hz) ].  "
        "( accel bias diffusion )\n"
    )


def _pose_sensor_yaml(sensor_type: str, comment: str, T: np.ndarray) -> str:
    return (
        "# General sensor definitions.\n"
        f"sensor_type: {sensor_type}\n"
        f"comment: {comment}\n\n"
        "# Sensor extrinsics wrt. the body-frame.\n" + _T_BS_yaml(T)
    )


BODY_YAML = "# Body frame definition.\ncomment: the body frame is the IMU frame (imu0, ADIS16448).\n"


class _EurocStreams:
    """Every EuRoC stream of one synthetic sequence, computed once (images rendered on demand)."""

    def __init__(self, sequence, name: str):
        self.sequence = sequence
        self.name = name
        self.rig = rigs.rig_for("euroc")
        self.camera = cam0_camera()
        self.t_cam_ns = np.asarray(sequence.t_ns, dtype=np.int64)
        imu = sequence.imu
        self.t_imu_ns = np.asarray(imu.t_ns, dtype=np.int64)
        self.gyro = np.asarray(imu.gyro, dtype=np.float64)
        self.accel = np.asarray(imu.accel, dtype=np.float64)
        self.bias_gyro = np.broadcast_to(np.asarray(imu.bias_gyro, dtype=np.float64), self.gyro.shape)
        self.bias_accel = np.broadcast_to(np.asarray(imu.bias_accel, dtype=np.float64), self.accel.shape)
        self.vicon = is_vicon_room(name)
        t0, t1 = int(self.t_imu_ns[0]), int(self.t_imu_ns[-1])
        if self.vicon:
            self.t_pose_ns = frames_from_rate(t0, t1, VICON_RATE_HZ)
            self.T_pose = sequence.T_world_body_at(self.t_pose_ns) @ VICON_T_BS
        else:
            self.t_pose_ns = frames_from_rate(t0, t1, LEICA_RATE_HZ)
            self.T_pose = sequence.T_world_body_at(self.t_pose_ns) @ rigs.EUROC_LEICA_T_BS

    def image(self, i: int) -> np.ndarray:
        """(480, 752) uint8 grayscale cam0 image of frame ``i``."""
        rgb, _ = render_through_lens(self.sequence, i, self.camera, self.rig.T_body_cam)
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)

    def groundtruth_rows(self) -> np.ndarray:
        """(K, 16) p, q (w, x, y, z), v, b_w, b_a at the IMU times."""
        T = self.sequence.T_world_body_at(self.t_imu_ns)
        v = self.sequence.velocity_world_at(self.t_imu_ns)
        q = matrix_to_quat_wxyz(T[:, :3, :3])
        return np.concatenate([T[:, :3, 3], q, v, self.bias_gyro, self.bias_accel], axis=1)


def write_euroc_asl(sequence, seq_dir: Path, *, name: str, preset: str = "tiny", show_progress: bool = True) -> None:
    """Write one sequence as an EuRoC ASL folder ``seq_dir/mav0/``.

    Args:
        sequence: the synthetic sequence (a :class:`SyntheticSequence`).
        seq_dir: the (temporary) sequence folder; ``mav0/`` is created inside.
        name: the sequence name (``V1_01_easy`` ...), which decides Vicon room vs Machine Hall.
        preset: sizes the point cloud.
        show_progress: draw a progress bar over the frames.
    """
    s = _EurocStreams(sequence, name)
    mav = Path(seq_dir) / "mav0"
    cam = mav / "cam0"
    (cam / "data").mkdir(parents=True)
    with progress(len(s.t_cam_ns), f"{name} cam0", show_progress) as bar:
        for i, t in enumerate(s.t_cam_ns):
            if not cv2.imwrite(str(cam / "data" / f"{int(t)}.png"), s.image(i)):
                raise OSError(f"could not write {cam / 'data' / f'{int(t)}.png'}")
            bar.update()
    write_table(cam / "data.csv", [f"{int(t)},{int(t)}.png" for t in s.t_cam_ns], None, header=CAM0_HEADER)
    (cam / "sensor.yaml").write_text(cam0_sensor_yaml())

    imu_dir = mav / "imu0"
    imu_dir.mkdir()
    write_table(
        imu_dir / "data.csv",
        [str(int(t)) for t in s.t_imu_ns],
        np.concatenate([s.gyro, s.accel], 1),
        header=IMU0_HEADER,
        fmt="%.17g",
    )
    (imu_dir / "sensor.yaml").write_text(imu0_sensor_yaml(sequence.spec.imu))

    if s.vicon:
        pose_dir = mav / "vicon0"
        pose_dir.mkdir()
        q = matrix_to_quat_wxyz(s.T_pose[:, :3, :3])
        write_table(
            pose_dir / "data.csv",
            [str(int(t)) for t in s.t_pose_ns],
            np.concatenate([s.T_pose[:, :3, 3], q], 1),
            header=VICON_HEADER,
            fmt="%.17g",
        )
        (pose_dir / "sensor.yaml").write_text(
            _pose_sensor_yaml("visual-inertial", "Vicon motion capture (markers on the MAV)", VICON_T_BS)
        )
    else:
        pose_dir = mav / "leica0"
        pose_dir.mkdir()
        write_table(
            pose_dir / "data.csv",
            [str(int(t)) for t in s.t_pose_ns],
            s.T_pose[:, :3, 3],
            header=LEICA_HEADER,
            fmt="%.17g",
        )
        (pose_dir / "sensor.yaml").write_text(
            _pose_sensor_yaml("position", "Leica Nova MS50 (prism)", rigs.EUROC_LEICA_T_BS)
        )

    gt_dir = mav / "state_groundtruth_estimate0"
    gt_dir.mkdir()
    write_table(
        gt_dir / "data.csv",
        [str(int(t)) for t in s.t_imu_ns],
        s.groundtruth_rows(),
        header=GT_HEADER,
        fmt="%.17g",
    )
    (gt_dir / "sensor.yaml").write_text(
        _pose_sensor_yaml("visual-inertial", "Ground truth: body pose, velocity and IMU biases", np.eye(4))
    )
    (mav / "body.yaml").write_text(BODY_YAML)

    if s.vicon:
        cloud = mav / "pointcloud0"
        cloud.mkdir()
        rng = np.random.default_rng([int(sequence.spec.seed), int(sequence.spec.trajectory_seed), 7])
        points = sequence.surface_points(POINTCLOUD_POINTS.get(preset, POINTCLOUD_POINTS["tiny"]), rng)
        write_ply(cloud / "data.ply", points, comment="scene surface samples, ground-truth world frame")


VICON_TOPIC = "/vicon/firefly_sbx/firefly_sbx"


def write_euroc_bag(sequence, bag_path: Path, *, name: str, show_progress: bool = True) -> dict[str, int]:
    """Write one sequence as a EuRoC ROS1 bag at ``bag_path`` (uncompressed, as the dataset's).

    Returns the number of messages per topic.
    """
    from depthbench.synthetic.native.rosmsg import open_bag

    s = _EurocStreams(sequence, name)
    events = [(int(t), 0, i) for i, t in enumerate(s.t_cam_ns)]
    events += [(int(t), 1, i) for i, t in enumerate(s.t_imu_ns)]
    events += [(int(t), 2, i) for i, t in enumerate(s.t_pose_ns)]
    events.sort()
    with open_bag(bag_path) as bag, progress(len(s.t_cam_ns), f"{name} bag", show_progress) as bar:
        m = bag.msgs
        for t, kind, i in events:
            if kind == 0:
                bag.write("/cam0/image_raw", t, m.image(t, "cam0", s.image(i), "mono8", "/cam0/image_raw"))
                bar.update()
            elif kind == 1:
                bag.write("/imu0", t, m.imu(t, "imu0", s.gyro[i], s.accel[i], "/imu0"))
            elif s.vicon:
                bag.write(
                    VICON_TOPIC,
                    t,
                    m.transform_stamped(t, "world", "vicon/firefly_sbx/firefly_sbx", s.T_pose[i], VICON_TOPIC),
                )
            else:
                point = m.t["geometry_msgs/msg/Point"](
                    x=float(s.T_pose[i, 0, 3]), y=float(s.T_pose[i, 1, 3]), z=float(s.T_pose[i, 2, 3])
                )
                bag.write(
                    "/leica/position",
                    t,
                    m.t["geometry_msgs/msg/PointStamped"](header=m.header(t, "leica", "/leica/position"), point=point),
                )
        counts = dict(bag.counts)
    return counts
