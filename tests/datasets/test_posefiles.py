"""Trajectory import: format detection, exact times, quaternion orders, and one error per bad input."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.core.errors import InputError, InputWarning
from depthbench.datasets.posefiles import poses_at_times, read_trajectory

# A 90 degree yaw about z: w = cos(45°), z = sin(45°).
C = np.sqrt(0.5)
R_YAW90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def check_two_poses(traj, t0_ns):
    np.testing.assert_array_equal(traj.t_ns, [t0_ns, t0_ns + 100_000_000])
    np.testing.assert_allclose(traj.T_world_body[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(traj.T_world_body[1, :3, :3], R_YAW90, atol=1e-6)
    np.testing.assert_allclose(traj.T_world_body[1, :3, 3], [1.0, 2.0, 3.0])


def test_tum(tmp_path):
    path = write(tmp_path, "traj.txt", "# timestamp tx ty tz qx qy qz qw\n"
                 f"1403636579.763555584 0 0 0 0 0 0 1\n1403636579.863555584 1 2 3 0 0 {C:.9f} {C:.9f}\n")
    traj = read_trajectory(path)
    assert traj.format == "tum"
    check_two_poses(traj, 1403636579763555584)


def test_euroc_csv(tmp_path):
    header = ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
              "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], "
              "b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n")
    rows = ("1403636579763555584, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0\n"
            f"1403636579863555584, 1, 2, 3, {C:.9f}, 0, 0, {C:.9f}, 0, 0, 0, 0, 0, 0, 0, 0, 0\n")
    traj = read_trajectory(write(tmp_path, "data.csv", header + rows))
    assert traj.format == "euroc"
    check_two_poses(traj, 1403636579763555584)


def test_vins_trailing_comma(tmp_path):
    text = ("1403636579763555584,0,0,0,1,0,0,0,0,0,0,\n"
            f"1403636579863555584,1,2,3,{C:.9f},0,0,{C:.9f},0.1,0,0,\n")
    traj = read_trajectory(write(tmp_path, "vins_result_no_loop.csv", text))
    assert traj.format == "vins"
    check_two_poses(traj, 1403636579763555584)


def test_advio_seconds_wxyz(tmp_path):
    text = f"0.5,0,0,0,1,0,0,0\n0.6,1,2,3,{C:.9f},0,0,{C:.9f}\n"
    traj = read_trajectory(write(tmp_path, "pose.csv", text))
    assert traj.format == "advio"
    check_two_poses(traj, 500_000_000)


def test_poses_at_times_applies_extrinsic_and_reports_outside(tmp_path):
    path = write(tmp_path, "t.txt", "0.0 0 0 0 0 0 0 1\n1.0 2 0 0 0 0 0 1\n")
    T_body_cam = np.eye(4)
    T_body_cam[:3, 3] = [0.0, 0.5, 0.0]
    T, valid = poses_at_times(read_trajectory(path), np.array([250_000_000, 1_000_000_000, 1_000_500_000,
                                                               1_001_000_001, -1]), T_body_cam)
    # within END_TOLERANCE_NS (1 ms) past the end: the end pose; beyond it: invalid
    np.testing.assert_array_equal(valid, [True, True, True, False, True])
    np.testing.assert_allclose(T[0, :3, 3], [0.5, 0.5, 0.0])
    np.testing.assert_allclose(T[1, :3, 3], [2.0, 0.5, 0.0])
    np.testing.assert_allclose(T[2, :3, 3], [2.0, 0.5, 0.0])
    np.testing.assert_allclose(T[4, :3, 3], [0.0, 0.5, 0.0])


@pytest.mark.parametrize("name,text,message", [
    ("missing", None, "no such trajectory file"),
    ("empty.txt", "# only a comment\n", "no trajectory rows"),
    ("cols.txt", "0.0 0 0 0 0 0 1\n", ":1: TUM trajectory rows need 8 values"),
    ("dec.txt", "# c\n1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", ":3: decreasing timestamp"),
    ("dec-after-repeat.txt", "1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", ":3: decreasing timestamp"),
    ("huge.txt", "1e30 0 0 0 0 0 0 1\n", ":1: timestamp '1e30' is out of range for int64 nanoseconds"),
    ("huge-s.csv", "1e12,0,0,0,1,0,0,0\n", ":1: timestamp '1e12' is out of range: seconds expected"),
    ("exp.txt", "1e999999999 0 0 0 0 0 0 1\n", ":1: timestamp '1e999999999' is out of range"),
    ("binary.txt", b"0.0 0 0 0 0 0 0 1\n\xff\xfe\n", ":2: not a text trajectory file (byte 0xff is not UTF-8)"),
    ("nan.txt", "0.0 0 0 0 0 0 0 1\n1.0 nan 0 0 0 0 0 1\n", ":2: non-finite (NaN or inf) pose values"),
    ("norm.txt", "0.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 2\n", ":2: quaternion norm 2.000000 is not 1"),
    ("word.txt", "0.0 0 0 0 0 0 0 1\nabc 0 0 0 0 0 0 1\n", ":2: timestamp 'abc' is not a number"),
    ("vins.csv", "1403636579763555584,0,0,0,1,0,0,\n", ":1: VINS-Mono rows need"),
    ("euroc.csv", "#timestamp [ns],x\n1403636579763555584,0,0\n", ":2: EuRoC CSV rows need"),
])
def test_bad_input(tmp_path, name, text, message):
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    elif text is not None:
        path.write_text(text)
    with pytest.raises(InputError) as info:
        read_trajectory(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)


def test_repeated_times_keep_the_later_pose_and_warn_once(tmp_path):
    """VIO outputs print a time twice with two poses: the later one is kept, one warning counts them."""
    path = write(tmp_path, "vio.txt", "0.0 0 0 0 0 0 0 1\n0.0 5 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n"
                                      "0.2 2 0 0 0 0 0 1\n0.2 7 0 0 0 0 0 1\n0.2 8 0 0 0 0 0 1\n")
    with pytest.warns(InputWarning) as record:
        traj = read_trajectory(path)
    assert [str(w.message) for w in record] == [
        f"{path}: 3 repeated timestamp(s), the first at line 2: kept the later pose of each"]
    np.testing.assert_array_equal(traj.t_ns, [0, 100_000_000, 200_000_000])
    np.testing.assert_array_equal(traj.T_world_body[:, 0, 3], [5.0, 1.0, 8.0])


def test_repeated_times_warning_is_one_line_on_the_command_line(tmp_path, capsys):
    from depthbench.cli.main import main

    vio = write(tmp_path, "vio.csv", "1,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n")
    assert main(["prepare", "synthetic", "--out", str(tmp_path / "data"), "--preset", "tiny", "--size", "32x48",
                 "--sequences", "V1_01_easy", "--poses", f"{vio}:vio", "--no-progress"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (f"depthbench prepare: warning: {vio}: 1 repeated timestamp(s), the first at line 2: "
                      "kept the later pose of each")
    assert len(err) == 2 and err[1].startswith("depthbench prepare: error: ")


def test_tum_file_with_nanosecond_times(tmp_path):
    path = write(tmp_path, "ns.txt", "1403636579763555584 0 0 0 0 0 0 1\n"
                                     f"1403636579863555584 1 2 3 0 0 {C:.9f} {C:.9f}\n")
    traj = read_trajectory(path)
    assert traj.format == "tum" and traj.time_unit == "ns"
    check_two_poses(traj, 1403636579763555584)


# -- trajectories recorded in ROS bags ---------------------------------------------------------


def _bag_with_every_pose_type(path, t0):
    """Two poses (identity, then yaw 90° at (1, 2, 3)) on one topic per message type; the Path topic's
    first message holds a stale pose and its last message the two."""
    from depthbench.synthetic.native.rosmsg import open_bag

    T1 = np.eye(4)
    T1[:3, :3], T1[:3, 3] = R_YAW90, [1.0, 2.0, 3.0]
    with open_bag(path) as bag:
        m = bag.msgs
        t = m.t

        def pose(T):
            return t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                orientation=m.quaternion_from_matrix(T[:3, :3]))

        stamped = []
        for k, T in enumerate((np.eye(4), T1)):
            s = t0 + k * 100_000_000
            ps = t["geometry_msgs/msg/PoseStamped"](header=m.header(s, "world", "ps"), pose=pose(T))
            stamped.append(ps)
            bag.write("/pose", s, ps)
            cov = t["geometry_msgs/msg/PoseWithCovariance"](pose=pose(T), covariance=np.zeros(36))
            bag.write("/pose_cov", s, t["geometry_msgs/msg/PoseWithCovarianceStamped"](
                header=m.header(s, "world", "pc"), pose=cov))
            bag.write("/odom", s, m.odometry(s, "world", "body", T, (0, 0, 0), (0, 0, 0), "/odom"))
            bag.write("/tf_pose", s, m.transform_stamped(s, "world", "body", T, "/tf_pose"))
        stale = t["geometry_msgs/msg/PoseStamped"](header=m.header(t0 - 10**9, "world", "ps"), pose=pose(T1))
        bag.write("/path", t0, t["nav_msgs/msg/Path"](header=m.header(t0, "world", "p"), poses=[stale]))
        bag.write("/path", t0 + 100_000_000, t["nav_msgs/msg/Path"](header=m.header(t0, "world", "p"),
                                                                    poses=stamped))
        bag.write("/image", t0, m.image(t0, "cam", np.zeros((2, 2), np.uint8), "mono8", "/image"))
    return path


@pytest.mark.parametrize("topic, kind", [("/pose", "PoseStamped"), ("/pose_cov", "PoseWithCovarianceStamped"),
                                         ("/odom", "Odometry"), ("/tf_pose", "TransformStamped"),
                                         ("/path", "Path")])
def test_bag_pose_topics(tmp_path, topic, kind):
    bag = _bag_with_every_pose_type(tmp_path / "run.bag", 1_400_000_000_000_000_000)
    traj = read_trajectory(bag, topic)
    assert traj.format == f"bag:{kind}"
    check_two_poses(traj, 1_400_000_000_000_000_000)


def test_bag_poses_stamped_alike_keep_the_later_pose_with_one_warning(tmp_path):
    from depthbench.synthetic.native.rosmsg import open_bag

    bag_path, t0 = tmp_path / "odom.bag", 1_400_000_000_000_000_000
    with open_bag(bag_path) as bag:
        for k, (s, x) in enumerate([(t0, 0.0), (t0 + 10**8, 1.0), (t0 + 10**8, 2.0), (t0 + 2 * 10**8, 3.0)]):
            T = np.eye(4)
            T[0, 3] = x
            bag.write("/odom", t0 + k, bag.msgs.odometry(s, "world", "body", T, (0, 0, 0), (0, 0, 0), "/odom"))
    with pytest.warns(InputWarning) as record:
        traj = read_trajectory(bag_path, "/odom")
    assert [str(w.message) for w in record] == [
        f"{bag_path}: 1 repeated timestamp(s), the first at /odom pose 3: kept the later pose of each"]
    np.testing.assert_array_equal(traj.t_ns, [t0, t0 + 10**8, t0 + 2 * 10**8])
    np.testing.assert_array_equal(traj.T_world_body[:, 0, 3], [0.0, 2.0, 3.0])


def test_bag_topic_errors_list_the_pose_topics(tmp_path):
    bag = _bag_with_every_pose_type(tmp_path / "run.bag", 1_400_000_000_000_000_000)
    topics = ("/odom (nav_msgs/msg/Odometry), /path (nav_msgs/msg/Path), /pose (geometry_msgs/msg/PoseStamped), "
              "/pose_cov (geometry_msgs/msg/PoseWithCovarianceStamped), /tf_pose "
              "(geometry_msgs/msg/TransformStamped)")
    with pytest.raises(InputError) as err:
        read_trajectory(bag, "/vins_estimator/odometry")
    assert str(err.value) == f"{bag}: bag has no topic /vins_estimator/odometry; pose topics: {topics}"
    with pytest.raises(InputError, match="topic /image is sensor_msgs/msg/Image, not one of"):
        read_trajectory(bag, "/image")
    with pytest.raises(InputError, match="name the pose topic as FILE@TOPIC"):
        read_trajectory(bag)


def test_parse_source_arg():
    from pathlib import Path

    from depthbench.datasets.posefiles import parse_source_arg

    assert parse_source_arg("a.bag@/vins_estimator/odometry:vins", "imported") == \
        (Path("a.bag"), "/vins_estimator/odometry", "vins")
    assert parse_source_arg("a.bag@/odom", "imported") == (Path("a.bag"), "/odom", "imported")
    assert parse_source_arg("vins_result_no_loop.csv:vins", "imported") == \
        (Path("vins_result_no_loop.csv"), None, "vins")
    assert parse_source_arg("C:/x/traj.txt", "imported") == (Path("C:/x/traj.txt"), None, "imported")


@pytest.mark.parametrize(("text", "unit", "t_ns"), [
    ("0", "ns", 0),
    ("1403636579763555584", "ns", 1403636579763555584),  # EuRoC: beyond float64's 2^53, exact
    ("9223372036854775807", "ns", 2**63 - 1),
    (" 1403636579763555584 ", "ns", 1403636579763555584),
    ("+12", "ns", 12),
    ("-12", "ns", -12),
    ("1e3", "ns", 1000),
    ("12.0", "ns", 12),
    ("1403636579.763555584", "s", 1403636579763555584),  # seconds with nine decimals, exact
    ("1403636579.7635555", "s", 1403636579763555500),
])
def test_timestamps_parse_to_exact_integer_nanoseconds(text, unit, t_ns):
    from depthbench.datasets.posefiles import parse_time_ns

    assert parse_time_ns(text, unit, "f.csv", 1) == t_ns


@pytest.mark.parametrize("text", ["9223372036854775808", "12345678901234567890", "", "12a"])
def test_timestamps_out_of_range_or_not_numbers_are_refused_with_file_and_line(text):
    from depthbench.datasets.posefiles import parse_time_ns

    with pytest.raises(InputError, match=r"^f\.csv:3: timestamp .*(out of range|not a number)"):
        parse_time_ns(text, "ns", "f.csv", 3)
