"""OpenLORIS-Scene writers (package folder and ROS1 bag) read back with independent readers."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from depthbench.synthetic.native import synthesize
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

FRAMES = 3  # camera frames per sequence: enough for every check, fast to render
SEQ = "office1-1"
LISTS = ("color", "depth", "aligned_depth", "fisheye1", "fisheye2")
D435I_COLOR = (611.4509887695312, 611.4857177734375, 433.2039794921875, 249.4730224609375)  # fx fy cx cy
T_BASE_COLOR_TRANSLATION = (0.2265, -0.0511, 0.916)


@pytest.fixture(scope="module")
def sequence():
    spec = next(s for s in sequence_specs("openloris", "tiny") if s.name == SEQ)
    return SyntheticSequence(replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


@pytest.fixture(scope="module")
def package(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("openloris_package")
    synthesize("openloris-package", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out / SEQ


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("openloris_bag")
    synthesize("openloris-bag", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out / SEQ / f"{SEQ}.bag"


def sec_to_ns(text: str) -> int:
    whole, _, frac = text.partition(".")
    return int(whole) * 10**9 + int((frac + "000000000")[:9])


def read_table(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """(comment lines, time strings, values) of a space-separated OpenLORIS text file."""
    lines = path.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    rows = [ln.split() for ln in lines if ln.strip() and not ln.startswith("#")]
    return comments, [r[0] for r in rows], np.array([[float(x) for x in r[1:]] for r in rows])


def test_image_lists_and_images(package, sequence):
    for name in LISTS:
        lines = (package / f"{name}.txt").read_text().splitlines()
        assert len(lines) == len(sequence.t_ns) and not lines[0].startswith("#")
        stamp, rel = lines[0].split(" ")
        assert re.fullmatch(r"\d+\.\d{6}", stamp) and rel == f"{name}/{stamp}.png"
        assert (package / rel).is_file()
        assert abs(sec_to_ns(stamp) - int(sequence.t_ns[0])) < 1000
    stamp = (package / "color.txt").read_text().split()[0]
    color = cv2.imread(str(package / "color" / f"{stamp}.png"), cv2.IMREAD_UNCHANGED)
    assert color.shape == (480, 848, 3) and color.dtype == np.uint8
    fish = cv2.imread(str(package / "fisheye1" / f"{stamp}.png"), cv2.IMREAD_UNCHANGED)
    assert fish.shape == (800, 848) and fish.dtype == np.uint8
    assert fish[0, 0] == 0 and fish[-1, -1] == 0  # beyond the fisheye image circle
    assert fish[380:420, 400:440].std() > 0  # scene in the middle


def test_aligned_depth_is_millimetres_with_holes(package, sequence):
    stamp = (package / "aligned_depth.txt").read_text().split()[0]
    mm = cv2.imread(str(package / "aligned_depth" / f"{stamp}.png"), cv2.IMREAD_UNCHANGED)
    assert mm.shape == (480, 848) and mm.dtype == np.uint16
    fx, fy, cx, cy = D435I_COLOR
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    from depthbench.synthetic import rigs

    truth = sequence.render(0, K, 848, 480, rigs.OPENLORIS_T_BASE_COLOR, noise=False).depth_m
    valid = (mm > 0) & (truth > 0)
    holes = np.mean(mm == 0)
    assert 0.002 < holes < 0.5  # sensor-like missing data, not an empty map
    rel = np.abs(mm[valid] / 1000.0 - truth[valid]) / truth[valid]
    assert np.median(rel) < 0.01  # mm units, noise of a stereo sensor (median 0.1-0.5 %)
    raw = cv2.imread(str(package / "depth" / f"{stamp}.png"), cv2.IMREAD_UNCHANGED)
    assert raw.shape == (480, 848) and raw.dtype == np.uint16 and raw.max() > 0


def test_imu_files_headers_rates_and_format(package):
    expect = {
        "d400_accelerometer": ("#Time Ax Ay Az", 250.0),
        "d400_gyroscope": ("#Time Gx Gy Gz", 400.0),
        "t265_accelerometer": ("#Time Ax Ay Az", 62.5),
        "t265_gyroscope": ("#Time Gx Gy Gz", 200.0),
    }
    for name, (header, rate) in expect.items():
        comments, t, v = read_table(package / f"{name}.txt")
        assert comments == [header]
        assert all(re.fullmatch(r"\d+\.\d{8}", x) for x in t[:20])
        t_ns = np.array([sec_to_ns(x) for x in t])
        assert np.median(np.diff(t_ns)) == pytest.approx(1e9 / rate, abs=10)
        assert v.shape[1] == 3
    _, _, acc = read_table(package / "d400_accelerometer.txt")
    assert np.linalg.norm(acc[:50].mean(0)) == pytest.approx(9.81, abs=0.3)  # still at the start: gravity


def test_groundtruth_xyzw_matches_world(package, sequence):
    comments, t, v = read_table(package / "groundtruth.txt")
    assert comments == ["#Time px py pz qx qy qz qw"]
    t_ns = np.array([sec_to_ns(x) for x in t])
    T = sequence.T_world_body_at(t_ns)
    np.testing.assert_allclose(v[:, :3], T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(Rotation.from_quat(v[:, 3:7]).as_matrix(), T[:, :3, :3], atol=1e-6)
    comments, t, v = read_table(package / "odom.txt")
    assert comments == ["#Time pose.position.x y z pose.orientation.x y z w twist.linear.x y z twist.angular.x y z"]
    assert v.shape == (len(sequence.t_ns), 13)
    np.testing.assert_allclose(v[:, :3], sequence.wheel_odometry[:, :3, 3], atol=1e-6)


def test_sensors_yaml_opencv_filestorage(package):
    text = (package / "sensors.yaml").read_text()
    assert text.startswith("%YAML:1.0")
    fs = cv2.FileStorage(str(package / "sensors.yaml"), cv2.FILE_STORAGE_READ)
    color = fs.getNode("d400_color_optical_frame")
    fx, fy, cx, cy = D435I_COLOR
    np.testing.assert_allclose(color.getNode("intrinsics").mat().ravel(), [fx, cx, fy, cy])  # the trap
    assert color.getNode("width").real() == 848 and color.getNode("height").real() == 480
    fish = fs.getNode("t265_fisheye1_optical_frame")
    assert fish.getNode("distortion_model").string() == "Kannala-Brandt"
    assert fish.getNode("distortion_coefficients").mat().size == 4
    for key in (
        "d400_depth_optical_frame",
        "t265_fisheye2_optical_frame",
        "d400_accelerometer",
        "d400_gyroscope",
        "t265_accelerometer",
        "t265_gyroscope",
    ):
        assert not fs.getNode(key).empty(), key
    fs.release()
    tm = cv2.FileStorage(str(package / "trans_matrix.yaml"), cv2.FILE_STORAGE_READ)
    seq = tm.getNode("trans_matrix")
    pairs = {}
    for k in range(seq.size()):
        e = seq.at(k)
        pairs[(e.getNode("parent_frame").string(), e.getNode("child_frame").string())] = e.getNode("matrix").mat()
    tm.release()
    assert set(pairs) == {
        ("base_link", "d400_color_optical_frame"),
        ("d400_color_optical_frame", "d400_accelerometer"),
        ("base_link", "t265_fisheye1_optical_frame"),
        ("t265_fisheye1_optical_frame", "t265_fisheye2_optical_frame"),
        ("t265_fisheye1_optical_frame", "t265_accelerometer"),
        ("base_link", "d400_depth_optical_frame"),
    }
    np.testing.assert_allclose(pairs[("base_link", "d400_color_optical_frame")][:3, 3], T_BASE_COLOR_TRANSLATION)


def test_bag_topics_and_gt(bag, package, sequence):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        gt, color, depth, odom, static = [], None, None, None, None
        for conn, t, raw in reader.messages():
            if conn.topic == "/gt":
                gt.append((t, reader.deserialize(raw, conn.msgtype)))
            elif conn.topic == "/d400/color/image_raw" and color is None:
                color = reader.deserialize(raw, conn.msgtype)
            elif conn.topic == "/d400/aligned_depth_to_color/image_raw" and depth is None:
                depth = reader.deserialize(raw, conn.msgtype)
            elif conn.topic == "/odom" and odom is None:
                odom = reader.deserialize(raw, conn.msgtype)
            elif conn.topic == "/tf_static":
                static = reader.deserialize(raw, conn.msgtype)
    assert types["/gt"] == "tf2_msgs/msg/TFMessage" and types["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert types["/odom"] == "nav_msgs/msg/Odometry"
    for topic in (
        "/d400/color/image_raw",
        "/d400/depth/image_raw",
        "/d400/aligned_depth_to_color/image_raw",
        "/t265/fisheye1/image_raw",
        "/t265/fisheye2/image_raw",
    ):
        assert types[topic] == "sensor_msgs/msg/Image" and counts[topic] == len(sequence.t_ns)
        assert types[topic.replace("image_raw", "camera_info")] == "sensor_msgs/msg/CameraInfo"
    for topic in ("/d400/accel/sample", "/d400/gyro/sample", "/t265/accel/sample", "/t265/gyro/sample"):
        assert types[topic] == "sensor_msgs/msg/Imu"
    assert (color.width, color.height, color.encoding) == (848, 480, "rgb8")
    assert (depth.width, depth.height, depth.step) == (848, 480, 848 * 2)
    assert depth.encoding in ("16UC1", "mono16")
    pixels = np.frombuffer(bytes(depth.data), "<u2").reshape(480, 848)
    first = (package / "aligned_depth.txt").read_text().split()[1]
    np.testing.assert_array_equal(pixels, cv2.imread(str(package / first), cv2.IMREAD_UNCHANGED))
    assert len(static.transforms) == 6
    t, msg = gt[5]
    tf = msg.transforms[0]
    assert tf.header.frame_id == "gt_map" and tf.child_frame_id == "base_link"
    q, p = tf.transform.rotation, tf.transform.translation
    T = sequence.T_world_body_at(np.array([t]))[0]
    np.testing.assert_allclose(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), T[:3, :3], atol=1e-6)
    np.testing.assert_allclose([p.x, p.y, p.z], T[:3, 3], atol=1e-9)
    assert odom.child_frame_id == "base_link"
