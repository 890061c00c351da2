"""The EuRoC adapter end to end on synthetic ASL folders and ROS1 bags, and its bad-input errors."""

from __future__ import annotations

import dataclasses
import shutil

import cv2
import numpy as np
import pytest

from depthbench.cli.main import main
from depthbench.datasets.format import Sequence
from depthbench.datasets.validate import validate_file
from depthbench.synthetic.rigs import rig_for
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

from .conftest import assert_same_frame_chunks

FRAMES = 5


def _synth(tmp_path_factory, fmt):
    out = tmp_path_factory.mktemp(fmt)
    assert main(["synth", fmt, "--out", str(out), "--preset", "tiny", "--sequences", "V1_01_easy",
                 "--frames", str(FRAMES), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def asl(tmp_path_factory):
    return _synth(tmp_path_factory, "euroc-asl")


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return _synth(tmp_path_factory, "euroc-bag")


@pytest.fixture(scope="module")
def truth():
    """The world and trajectory ``synth --frames FRAMES`` wrote (its duration follows the frames)."""
    spec = [s for s in sequence_specs("euroc", "tiny") if s.name == "V1_01_easy"][0]
    return SyntheticSequence(dataclasses.replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


def prepare(src, out, *extra):
    return main(["prepare", "euroc", "--src", str(src), "--out", str(out), "--no-progress", *extra])


@pytest.fixture(scope="module")
def asl_h5(asl, tmp_path_factory):
    out = tmp_path_factory.mktemp("prep")
    assert prepare(asl, out) == 0
    return out / "euroc" / "V1_01_easy.h5"


def test_asl_file_validates_and_keeps_what_it_should(asl_h5):
    assert validate_file(asl_h5) == []
    seq = Sequence(asl_h5)
    assert (seq.num_frames, seq.height, seq.width, seq.channels) == (FRAMES, 256, 384, 1)
    assert seq.K[0, 0] == pytest.approx(seq.K[1, 1])  # square pixels after undistortion
    assert seq.has_depth and seq.pose_sources == ["gt"] and seq.imu_samples > 0
    assert seq.raw_model == "radial-tangential" and seq.raw_params["intrinsics"] == [458.654, 457.296, 367.215, 248.375]
    np.testing.assert_allclose(seq.T_body_cam, rig_for("euroc").T_body_cam, atol=1e-9)


def test_asl_gt_poses_match_the_truth(asl_h5, truth):
    seq = Sequence(asl_h5)
    expected = truth.T_world_body_at(seq.t_ns) @ rig_for("euroc").T_body_cam
    # the 200 Hz GT estimate is slerp-interpolated at the 20 Hz image times: on the same clock grid
    np.testing.assert_allclose(seq.poses("gt"), expected, atol=1e-6)
    np.testing.assert_array_equal(seq.t_ns, truth.t_ns[:FRAMES])


def test_asl_images_match_a_pinhole_render(asl_h5, truth):
    seq = Sequence(asl_h5)
    psnr = []
    for i in range(seq.num_frames):
        r = truth.render_pose(seq.poses("gt")[i], seq.K, seq.width, seq.height, int(seq.t_ns[i]), noise=False)
        grey = cv2.cvtColor(r.image, cv2.COLOR_RGB2GRAY).astype(np.float64)
        err = np.mean((seq.image(i)[..., 0].astype(np.float64) - grey) ** 2)
        psnr.append(10 * np.log10(255**2 / err))
    # distorted 752 x 480 sensor image (with noise) -> undistorted -> area-resized, vs a direct render
    assert min(psnr) > 28.0, psnr


def test_asl_gt_depth_from_the_point_cloud_matches_the_true_depth(asl_h5, truth):
    seq = Sequence(asl_h5)
    for i in range(seq.num_frames):
        d = seq.depth_m(i)
        r = truth.render_pose(seq.poses("gt")[i], seq.K, seq.width, seq.height, int(seq.t_ns[i]), noise=False)
        v = (d > 0) & (r.depth_m > 0)
        rel = np.abs(d[v] - r.depth_m[v]) / r.depth_m[v]
        # a 40k-point cloud (tiny preset): the square splats cover the image; their blockiness on
        # slanted surfaces and spill at depth edges cost a few per cent
        assert v.mean() > 0.9 and np.median(rel) < 0.04 and (rel < 0.05).mean() > 0.7 and (rel < 0.15).mean() > 0.9


def test_workers_render_the_same_gt_depth(asl, asl_h5, tmp_path):
    # with --workers the point-cloud depth is rendered and every chunk compressed in the workers
    import h5py

    assert prepare(asl, tmp_path, "--workers", "2") == 0
    with h5py.File(asl_h5) as a, h5py.File(tmp_path / "euroc" / "V1_01_easy.h5") as b:
        assert (a["frames/depth"][()] > 0).mean() > 0.9
        for name in ("frames/image", "frames/depth", "frames/t_ns", "poses/gt"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        assert_same_frame_chunks(a, b)


def test_one_process_conversion_lets_go_of_its_frame_work(asl, tmp_path):
    # the frame work holds the loaders and a room scan's renderer (200k points in the demo): it is
    # dropped when the conversion ends, not kept until the next one
    import gc

    from depthbench.datasets import adapter

    assert prepare(asl, tmp_path) == 0
    gc.collect()
    assert not [o for o in gc.get_objects() if type(o) is adapter._FrameWork]  # type(): no attribute lookups
    assert "work" not in adapter._WORKER
    assert (tmp_path / "euroc" / "V1_01_easy.h5").exists()


def test_asl_imu_is_kept(asl, asl_h5):
    path = asl / "V1_01_easy" / "mav0" / "imu0" / "data.csv"
    rows = [line.split(",") for line in path.read_text().splitlines()[1:]]
    raw = np.array([[float(v) for v in r] for r in rows])
    imu = Sequence(asl_h5).imu()
    np.testing.assert_array_equal(imu.t_ns, [int(r[0]) for r in rows])
    np.testing.assert_allclose(imu.gyro, raw[:, 1:4])
    np.testing.assert_allclose(imu.accel, raw[:, 4:7])


def test_bag_gives_the_same_images_and_vicon_poses(bag, asl_h5, tmp_path, capsys):
    assert prepare(bag, tmp_path) == 0
    out = capsys.readouterr().out
    assert "ground truth from the Vicon topic" in out
    path = tmp_path / "euroc" / "V1_01_easy.h5"
    assert validate_file(path) == []
    a, b = Sequence(asl_h5), Sequence(path)
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.read_images(range(FRAMES)), b.read_images(range(FRAMES)))
    # Vicon marker poses at 100 Hz x the (rounded, re-orthonormalised) published marker extrinsic
    np.testing.assert_allclose(b.poses("gt"), a.poses("gt"), atol=1e-4)
    assert not b.has_depth and b.imu_samples == a.imu_samples


def test_poses_import_and_stride(asl, tmp_path, capsys):
    vins = asl / "V1_01_easy" / "vins_result_no_loop.csv"
    assert prepare(asl, tmp_path, "--poses", f"{vins}:vins", "--stride", "2") == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("V1_01_easy: 3 frames kept, 2 dropped (2 skipped by --stride 2)")
    seq = Sequence(tmp_path / "euroc" / "V1_01_easy.h5")
    assert seq.pose_sources == ["gt", "vins"] and seq.pose_info("vins")["metric"] is True
    # the simulated VIO drifts from the truth by centimetres, not metres
    err = np.linalg.norm(seq.poses("vins")[:, :3, 3] - seq.poses("gt")[:, :3, 3], axis=1)
    assert err.max() < 0.1


def _bad(asl, tmp_path, edit):
    src = tmp_path / "src"
    shutil.copytree(asl, src)
    edit(src / "V1_01_easy" / "mav0")
    return src


def _rewrite(path, fn):
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(fn(lines)))


def _swap_rows(lines):
    lines[2], lines[3] = lines[3], lines[2]
    return lines


def _nan_quaternion(lines):
    parts = lines[5].split(",")
    parts[4] = " nan"
    lines[5] = ",".join(parts)
    return lines


def _scaled_quaternion(lines):
    parts = lines[5].split(",")
    parts[4:8] = [f" {2 * float(v)}" for v in parts[4:8]]
    lines[5] = ",".join(parts)
    return lines


def _sensor_yaml(mav0, old, new):
    path = mav0 / "cam0" / "sensor.yaml"
    text = path.read_text()
    start = text.index(old)
    end = text.index("\n\n", start) if old == "  data:" else text.index("\n", start)
    path.write_text(text[:start] + new + text[end:])


def _T_BS(values):
    return lambda m: _sensor_yaml(m, "  data:", "  data: [" + ", ".join(str(v) for v in values) + "]")


def _set_imu_value(mav0):
    path = mav0 / "imu0" / "data.csv"
    lines = path.read_text().splitlines(keepends=True)
    parts = lines[2].split(",")
    parts[1] = "nan"
    lines[2] = ",".join(parts)
    path.write_text("".join(lines))


def _truncate_png(mav0):
    png = sorted((mav0 / "cam0" / "data").glob("*.png"))[1]
    png.write_bytes(png.read_bytes()[:200])


CASES = [
    ("missing csv", lambda m: (m / "cam0" / "data.csv").unlink(), "cam0/data.csv: no such file"),
    ("header", lambda m: _rewrite(m / "cam0" / "data.csv", lambda ls: ["#time,name\n"] + ls[1:]),
     "cam0/data.csv:1: unexpected header"),
    ("columns", lambda m: _rewrite(m / "cam0" / "data.csv", lambda ls: ls[:2] + ["123\n"] + ls[3:]),
     "cam0/data.csv:3: expected 2 comma-separated values, got 1"),
    ("order", lambda m: _rewrite(m / "cam0" / "data.csv", _swap_rows), "cam0/data.csv:4: decreasing timestamp"),
    ("duplicate", lambda m: _rewrite(m / "cam0" / "data.csv", lambda ls: ls[:3] + [ls[2]] + ls[4:]),
     "cam0/data.csv:4: duplicate timestamp"),
    ("nan quaternion", lambda m: _rewrite(m / "state_groundtruth_estimate0" / "data.csv", _nan_quaternion),
     "state_groundtruth_estimate0/data.csv:6: non-finite (NaN or inf) pose values"),
    ("non-unit quaternion", lambda m: _rewrite(m / "state_groundtruth_estimate0" / "data.csv", _scaled_quaternion),
     "state_groundtruth_estimate0/data.csv:6: quaternion norm 2.000000 is not 1"),
    ("truncated png", _truncate_png, "cannot decode the image (truncated, damaged or not an image"),
    ("empty", lambda m: _rewrite(m / "cam0" / "data.csv", lambda ls: ls[:1]), "empty sequence"),
    ("sensor yaml", lambda m: (m / "cam0" / "sensor.yaml").write_text("intrinsics: [1, 2]\n"),
     "cam0/sensor.yaml: no resolution [w, h]"),
    ("T_BS scale", _T_BS([2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1]),
     "cam0/sensor.yaml:6: T_BS is not a rigid transform: |R^T R - I| = 3, det R = 8"),
    ("T_BS reflection", _T_BS([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]),
     "cam0/sensor.yaml:6: T_BS is not a rigid transform: |R^T R - I| = 0, det R = -1"),
    ("T_BS last row", _T_BS([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1]),
     "cam0/sensor.yaml:6: T_BS: the last row must be 0 0 0 1, got [0.0, 0.0, 1.0, 1.0]"),
    ("fu nan", lambda m: _sensor_yaml(m, "intrinsics:", "intrinsics: [.nan, 457.296, 367.215, 248.375]"),
     "cam0/sensor.yaml:18: intrinsics must be 4 finite numbers [fu, fv, cu, cv], got [nan, 457.296"),
    ("distortion model", lambda m: _sensor_yaml(m, "distortion_model:", "distortion_model: radtan-x"),
     "cam0/sensor.yaml:19: distortion_model: unknown camera model 'radtan-x'"),
    ("coefficients", lambda m: _sensor_yaml(m, "distortion_coefficients:", "distortion_coefficients: [0.1, 0.2]"),
     "cam0/sensor.yaml:20: distortion_coefficients: camera model 'radial-tangential': expected distortion"),
    ("binary yaml", lambda m: (m / "cam0" / "sensor.yaml").write_bytes(b"T_BS: 1\n\x89PNG\r\n\x1a\n"),
     "cam0/sensor.yaml:2: not a text sensor.yaml (byte 0x89 is not UTF-8)"),
    ("resolution mismatch", lambda m: _sensor_yaml(m, "resolution:", "resolution: [640, 480]"),
     ".png: image of 752 x 480 pixels, but the calibration says 640 x 480"),
    ("huge resolution", lambda m: _sensor_yaml(m, "resolution:", "resolution: [752000000, 480]"),
     "cam0/sensor.yaml:16: resolution: expected an image size of 1 to 16384 pixels per side, got 752000000 x 480"),
    ("imu nan", _set_imu_value, "imu0/data.csv:3: non-finite (NaN or inf) IMU value"),
    ("time overflow", lambda m: _rewrite(m / "cam0" / "data.csv", lambda ls: ls[:2] + [
        "99999999999999999999," + ls[2].split(",")[1]] + ls[3:]),
     "cam0/data.csv:3: timestamp '99999999999999999999' is out of range for int64 nanoseconds"),
]


@pytest.mark.parametrize("label,edit,message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_no_file(asl, tmp_path, capsys, label, edit, message):
    src = _bad(asl, tmp_path, edit)
    out = tmp_path / "out"
    assert prepare(src, out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not list(out.rglob("*.h5")) and not list(out.rglob("*.partial"))


def test_truncated_bag(bag, tmp_path, capsys):
    src = tmp_path / "V1_01_easy.bag"
    data = (bag / "V1_01_easy" / "V1_01_easy.bag").read_bytes()
    src.write_bytes(data[: len(data) // 2])
    assert prepare(src, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(src) in err and "bag" in err
    assert not list((tmp_path / "out").rglob("*.h5*"))


def test_vio_points_import_as_the_demo_does(asl, asl_h5, truth, tmp_path):
    """The synthetic ASL folder carries the VIO's VINS bag; its keyframe points, imported through the
    VINS trajectory (as ``prepare --poses ... --sparse ...`` does), land on every frame at the VIO's
    scale of the true depth."""
    from depthbench.datasets.format import add_sources
    from depthbench.datasets.posefiles import poses_at_times, read_trajectory

    seq_dir = asl / "V1_01_easy"
    assert (seq_dir / "vins_estimator.bag").is_file() and (seq_dir / "vio_points.csv").is_file()
    h5 = tmp_path / "V1_01_easy.h5"
    shutil.copy(asl_h5, h5)
    seq = Sequence(h5)
    T, valid = poses_at_times(read_trajectory(seq_dir / "vins_result_no_loop.csv"), seq.t_ns, seq.T_body_cam)
    assert valid.all()
    add_sources(h5, poses={"vins": (T, True, "VINS csv")})
    assert main(["sparse", "add", str(h5), f"{seq_dir}/vins_estimator.bag@/vins_estimator/keyframe_point:vins"]) == 0
    seq = Sequence(h5)
    assert seq.sparse_info("vins")["gt_derived"] is False
    ratios = []
    for i in range(seq.num_frames):
        uv, depth = seq.sparse("vins", i)
        assert len(depth) > 50
        r = truth.render_pose(seq.poses("gt")[i], seq.K, seq.width, seq.height, int(seq.t_ns[i]), noise=False)
        iu = np.round(uv).astype(int)
        gt = r.depth_m[iu[:, 1], iu[:, 0]]
        ratios.append(np.median(depth[gt > 0] / gt[gt > 0]))
    assert np.median(ratios) == pytest.approx(truth.vio_scale, rel=0.01)


def test_prepare_never_imports_torch(asl, tmp_path):
    # converting is numpy and OpenCV work: importing torch (3 s) was most of a short prepare's time
    import subprocess
    import sys

    code = ("import sys; from depthbench.cli.main import main; "
            f"rc = main(['prepare', 'euroc', '--src', {str(asl)!r}, '--out', {str(tmp_path)!r}, '--no-progress']); "
            "print('torch' in sys.modules); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "euroc" / "V1_01_easy.h5").exists()
