"""EuRoC writers (ASL folder and ROS1 bag) read back with independent readers.

The readers here are written from the dataset's documented layout (CSV headers, sensor.yaml keys,
a tolerant PLY parser, rosbags' AnyReader), not from the writers' code.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from depthbench.synthetic.native import synthesize
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

FRAMES = 3  # camera frames per sequence: enough for every check, fast to render
SEQ = "V1_01_easy"

# Headers exactly as the dataset ships them.
CAM_HEADER = "#timestamp [ns],filename"
IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
GT_HEADER = (
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
    "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], "
    "b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
)
CAM0_T_BS = [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
             0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
             -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
             0.0, 0.0, 0.0, 1.0]  # fmt: skip
VICON_T_BS = np.array([[0.33638, -0.01749, 0.94156, 0.06901], [-0.02078, -0.99972, -0.01114, -0.02781],
                       [0.94150, -0.01582, -0.33665, -0.12395], [0, 0, 0, 1]])  # fmt: skip


@pytest.fixture(scope="module")
def sequence():
    spec = next(s for s in sequence_specs("euroc", "tiny") if s.name == SEQ)
    return SyntheticSequence(replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


@pytest.fixture(scope="module")
def asl(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("euroc_asl")
    synthesize("euroc-asl", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out / SEQ / "mav0"


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("euroc_bag")
    synthesize("euroc-bag", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out / SEQ / f"{SEQ}.bag"


def read_asl_csv(path: Path) -> tuple[str, np.ndarray, np.ndarray]:
    """(header line, int64 timestamps, float values) of an ASL CSV; tolerant of spaces."""
    lines = path.read_text().splitlines()
    header, rows = lines[0], [ln for ln in lines[1:] if ln.strip() and not ln.startswith("#")]
    cells = [[c.strip() for c in r.split(",")] for r in rows]
    t = np.array([int(c[0]) for c in cells], dtype=np.int64)
    values = np.array([[float(x) for x in c[1:]] for c in cells])
    return header, t, values


def quat_wxyz_to_R(q):
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]]).as_matrix()


def test_layout_and_headers(asl):
    for rel in (
        "body.yaml",
        "cam0/sensor.yaml",
        "imu0/sensor.yaml",
        "vicon0/sensor.yaml",
        "state_groundtruth_estimate0/sensor.yaml",
        "pointcloud0/data.ply",
    ):
        assert (asl / rel).is_file(), rel
    assert (asl / "cam0/data.csv").read_text().splitlines()[0] == CAM_HEADER
    assert (asl / "imu0/data.csv").read_text().splitlines()[0] == IMU_HEADER
    assert (asl / "state_groundtruth_estimate0/data.csv").read_text().splitlines()[0] == GT_HEADER
    assert not list(asl.parent.parent.glob("*.partial"))


def test_cam0_images_and_list(asl, sequence):
    rows = (asl / "cam0/data.csv").read_text().splitlines()[1:]
    t = [int(r.split(",")[0]) for r in rows]
    names = [r.split(",")[1] for r in rows]
    assert t == [int(x) for x in sequence.t_ns]
    assert names == [f"{x}.png" for x in t]
    assert sorted(p.name for p in (asl / "cam0/data").iterdir()) == sorted(names)
    img = cv2.imread(str(asl / "cam0/data" / names[0]), cv2.IMREAD_UNCHANGED)
    assert img.shape == (480, 752) and img.dtype == np.uint8
    assert 20 < img.mean() < 235 and img.std() > 5


def test_cam0_sensor_yaml(asl):
    y = yaml.safe_load((asl / "cam0/sensor.yaml").read_text())
    assert y["sensor_type"] == "camera"
    assert y["T_BS"]["rows"] == 4 and y["T_BS"]["cols"] == 4
    np.testing.assert_allclose(y["T_BS"]["data"], CAM0_T_BS, atol=1e-12)
    assert y["rate_hz"] == 20 and y["resolution"] == [752, 480]
    assert y["camera_model"] == "pinhole" and y["distortion_model"] == "radial-tangential"
    np.testing.assert_allclose(y["intrinsics"], [458.654, 457.296, 367.215, 248.375])
    D = [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
    np.testing.assert_allclose(y["distortion_coefficients"], D)
    imu = yaml.safe_load((asl / "imu0/sensor.yaml").read_text())
    assert imu["rate_hz"] == 200
    assert imu["gyroscope_noise_density"] == pytest.approx(1.6968e-04)
    assert imu["accelerometer_random_walk"] == pytest.approx(3.0e-3)
    np.testing.assert_allclose(imu["T_BS"]["data"], np.eye(4).ravel())


def test_groundtruth_wxyz_matches_world(asl, sequence):
    _, t, v = read_asl_csv(asl / "state_groundtruth_estimate0/data.csv")
    assert v.shape[1] == 16
    T = sequence.T_world_body_at(t)
    np.testing.assert_allclose(v[:, 0:3], T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(quat_wxyz_to_R(v[:, 3:7]), T[:, :3, :3], atol=1e-6)
    np.testing.assert_allclose(v[:, 7:10], sequence.velocity_world_at(t), atol=1e-6)
    np.testing.assert_allclose(v[:, 10:13], sequence.imu.bias_gyro, atol=1e-9)
    np.testing.assert_allclose(v[:, 13:16], sequence.imu.bias_accel, atol=1e-9)


def test_imu_and_vicon(asl, sequence):
    _, t, v = read_asl_csv(asl / "imu0/data.csv")
    np.testing.assert_array_equal(t, sequence.imu.t_ns)
    np.testing.assert_allclose(v[:, :3], sequence.imu.gyro, atol=1e-12)
    np.testing.assert_allclose(v[:, 3:], sequence.imu.accel, atol=1e-12)
    header, t, v = read_asl_csv(asl / "vicon0/data.csv")
    assert header.startswith("#timestamp")
    assert np.all(np.diff(t) == 10_000_000)  # 100 Hz
    T_BS = np.array(yaml.safe_load((asl / "vicon0/sensor.yaml").read_text())["T_BS"]["data"]).reshape(4, 4)
    np.testing.assert_allclose(T_BS, VICON_T_BS, atol=2e-5)  # the published matrix is rounded to 5 digits
    T = sequence.T_world_body_at(t) @ T_BS
    np.testing.assert_allclose(v[:, :3], T[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(quat_wxyz_to_R(v[:, 3:7]), T[:, :3, :3], atol=1e-6)


def read_ply(path: Path) -> np.ndarray:
    """A tolerant PLY reader: ascii or binary little-endian, float/double x y z first."""
    data = path.read_bytes()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply"
    fmt = next(h.split()[1] for h in header if h.startswith("format"))
    count = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = [h.split() for h in header if h.startswith("property")]
    names = [p[2] for p in props]
    types = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8", "uchar": "u1"}
    if fmt == "ascii":
        rows = np.loadtxt(data[end:].decode("ascii").splitlines(), ndmin=2)
        return rows[:count, [names.index(k) for k in "xyz"]]
    dtype = np.dtype([(p[2], types[p[1]]) for p in props])
    rec = np.frombuffer(data[end : end + count * dtype.itemsize], dtype=dtype)
    return np.stack([rec["x"], rec["y"], rec["z"]], 1).astype(np.float64)


def test_pointcloud_ply(asl, sequence):
    pts = read_ply(asl / "pointcloud0/data.ply")
    assert pts.shape == (40_000, 3) and np.isfinite(pts).all()
    extent = pts.max(0) - pts.min(0)
    assert np.all(extent > 2.0) and np.all(extent < 40.0)  # a room, metres
    # the trajectory flies inside the scanned room
    p = sequence.T_world_body[:, :3, 3]
    assert np.all(p >= pts.min(0)) and np.all(p <= pts.max(0))


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    err = (a.astype(np.float64) - b.astype(np.float64))[mask]
    return 10 * np.log10(255.0**2 / np.mean(err**2))


def test_cam0_undistorts_to_the_pinhole_view(asl, sequence):
    """cv2.undistort with the written calibration recovers the pinhole render of the same view."""
    y = yaml.safe_load((asl / "cam0/sensor.yaml").read_text())
    fx, fy, cx, cy = y["intrinsics"]
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    D = np.array(y["distortion_coefficients"])
    T_BS = np.array(y["T_BS"]["data"]).reshape(4, 4)
    name = (asl / "cam0/data.csv").read_text().splitlines()[1].split(",")[1]
    distorted = cv2.imread(str(asl / "cam0/data" / name), cv2.IMREAD_UNCHANGED)
    ref = sequence.render(0, K, 752, 480, T_BS, noise=False).image
    ref = cv2.cvtColor(ref, cv2.COLOR_RGB2GRAY)
    undistorted = cv2.undistort(distorted, K, D, None, K)
    mask = np.zeros(ref.shape, bool)
    mask[40:-40, 60:-60] = True  # the undistorted view's border samples outside the distorted image
    good = psnr(undistorted, ref, mask)
    ignored = psnr(distorted, ref, mask)  # distortion not removed
    # measured on this frame 39.8 dB (35.5-40.1 dB over the 9 frames of the three tiny sequences);
    # what is left is resampling and the render's blur at the wide view's size
    assert good > 33.0
    assert good > ignored + 12.0  # measured 19.7 dB without undistortion


def test_bag_topics_messages(bag, asl, sequence):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {
            "/cam0/image_raw": "sensor_msgs/msg/Image",
            "/imu0": "sensor_msgs/msg/Imu",
            "/vicon/firefly_sbx/firefly_sbx": "geometry_msgs/msg/TransformStamped",
        }
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/cam0/image_raw"] == len(sequence.t_ns)
        assert counts["/imu0"] == len(sequence.imu.t_ns)
        images, vicon, imu, stamps = [], [], [], []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(t)
            if conn.topic == "/cam0/image_raw":
                images.append((t, msg))
            elif conn.topic == "/imu0":
                imu.append(msg)
            else:
                vicon.append((t, msg))
    assert stamps == sorted(stamps)
    t0, img = images[0]
    assert (img.width, img.height, img.encoding, img.step) == (752, 480, "mono8", 752)
    assert img.header.stamp.sec * 10**9 + img.header.stamp.nanosec == t0 == int(sequence.t_ns[0])
    pixels = np.frombuffer(bytes(img.data), np.uint8).reshape(480, 752)
    same = cv2.imread(str(asl / "cam0/data" / f"{t0}.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(pixels, same)  # the bag carries the ASL folder's images
    g = imu[0].angular_velocity
    np.testing.assert_allclose([g.x, g.y, g.z], sequence.imu.gyro[0], atol=1e-12)
    t, tf = vicon[3]
    q = tf.transform.rotation
    T = sequence.T_world_body_at(np.array([t]))[0] @ VICON_T_BS
    # against the rounded published extrinsics, hence 2e-5
    np.testing.assert_allclose(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), T[:3, :3], atol=2e-5)
    p = tf.transform.translation
    np.testing.assert_allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-4)
