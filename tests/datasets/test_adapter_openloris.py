"""OpenLORIS-Scene adapter: package folder and ROS1 bag end to end on the synthetic native fixture.

Bounds used below (measured on the tiny fixture, then given margin):

- poses: the stored ``gt`` equals the ground-truth samples of ``groundtruth.txt`` (100 Hz, 3 ms
  after the first image) slerp-interpolated at the image times and composed with
  base_link -> d400_color_optical_frame, to 1e-6; against the continuous true trajectory the
  interpolation error is 5.6e-6 m, checked to 2e-5. ``odom`` (sampled at the image times) equals
  the simulated wheel odometry to 1e-6.
- GT depth: against the renderer's true depth at 848 x 480 resized with nearest neighbour (the
  adapter's resize), where both are valid: |error| <= 0.5 mm (quantisation) + 6 sigma of the
  sensor's noise sigma = 0.0025 z^2 (largest seen: 4.8 sigma).
- image: PSNR >= 28 dB against a noise-free pinhole render at the stored K (seen: 31.6 dB; the
  file's images carry sensor noise).
- IMU (base_link frame): mean |gyro - truth| < 0.01 rad/s (seen 0.0047, white noise), mean
  |accel - truth| < 0.1 m/s^2 (seen 0.051; noise plus the unremoved lever arm). A wrong rotation
  would put gravity (9.8 m/s^2) on the wrong axis.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import sys

import cv2
import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from depthbench.cli.main import main
from depthbench.core.errors import InputError
from depthbench.datasets.adapter import PrepareOptions, convert
from depthbench.datasets.format import Sequence
from depthbench.datasets.openloris import OpenLorisAdapter, pair_nearest, resample_to_gyro_times
from depthbench.datasets.validate import validate_file
from depthbench.synthetic import rigs
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

from .conftest import assert_same_frame_chunks

SEQ = "office1-1"
FRAMES = 4
SIZE = (256, 384)


def synth(fmt: str, out) -> None:
    rc = main(["synth", fmt, "--out", str(out), "--preset", "tiny", "--frames", str(FRAMES), "--sequences", SEQ,
               "--quiet"])
    assert rc == 0


def prepare(src, out) -> int:
    return main(["prepare", "openloris", "--src", str(src), "--out", str(out), "--no-progress"])


@pytest.fixture(scope="session")
def world():
    spec = {s.name: s for s in sequence_specs("openloris", "tiny")}[SEQ]
    return SyntheticSequence(dataclasses.replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


@pytest.fixture(scope="session")
def package(tmp_path_factory):
    root = tmp_path_factory.mktemp("openloris-package")
    synth("openloris-package", root)
    return root / SEQ


@pytest.fixture(scope="session")
def bag(tmp_path_factory):
    root = tmp_path_factory.mktemp("openloris-bag")
    synth("openloris-bag", root)
    return root / SEQ / f"{SEQ}.bag"


@pytest.fixture(scope="session")
def converted(package, bag, tmp_path_factory):
    out = {}
    for kind, src in (("package", package), ("bag", bag)):
        root = tmp_path_factory.mktemp(f"out-{kind}")
        assert prepare(src, root) == 0
        out[kind] = root / "openloris" / f"{SEQ}.h5"
    return out


def read(path) -> dict:
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in ("frames/t_ns", "frames/image", "frames/depth", "camera/K", "camera/T_body_cam",
                                     "poses/gt", "poses/odom", "imu/t_ns", "imu/gyro", "imu/accel")}
        out["attrs"] = dict(f.attrs)
    return out


def frame_index(world, t_ns: np.ndarray) -> np.ndarray:
    # image names keep microseconds ("%.6f"), so stored times are the true ones truncated to 1 us
    return np.array([int(np.flatnonzero(world.t_ns // 1000 == t // 1000)[0]) for t in t_ns])


def slerp_truth(world, t_ns: np.ndarray) -> np.ndarray:
    """The true base_link poses sampled at the 100 Hz GT times and interpolated independently (scipy)."""
    t0 = int(world.t_ns[0])
    t_gt = t0 + 3_000_000 + np.arange(0, int(world.t_ns[-1]) - t0, 10_000_000)
    T_gt = world.T_world_body_at(t_gt)
    x = (t_gt - t0).astype(float)
    q = (t_ns - t0).astype(float)
    R = Slerp(x, Rotation.from_matrix(T_gt[:, :3, :3]))(q).as_matrix()
    out = np.tile(np.eye(4), (len(t_ns), 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = np.stack([np.interp(q, x, T_gt[:, :3, 3][:, j]) for j in range(3)], 1)
    return out


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0**2 / mse))


# -- end to end -------------------------------------------------------------------------------------
def test_package_validates_and_drops_frames_outside_gt(converted, world):
    assert validate_file(converted["package"]) == []
    d = read(converted["package"])
    # GT starts 3 ms after the first image and ends before the last: frames 1 and 2 remain
    np.testing.assert_array_equal(frame_index(world, d["frames/t_ns"]), [1, 2])
    assert d["frames/image"].shape == (2, *SIZE, 3)
    assert d["attrs"]["split_settings"] == "OL-Office/train"


def test_package_intrinsics_reordered_from_fx_cx_fy_cy(converted):
    K = read(converted["package"])["camera/K"]
    np.testing.assert_allclose(K, rigs.rig_for("openloris").K_at(SIZE[1], SIZE[0]), atol=1e-9)


@pytest.mark.parametrize("kind", ["package", "bag"])
def test_poses_match_ground_truth(converted, world, kind):
    d = read(converted[kind])
    T_base_cam = rigs.OPENLORIS_T_BASE_COLOR
    np.testing.assert_allclose(d["camera/T_body_cam"], T_base_cam, atol=1e-12)
    t = d["frames/t_ns"]
    np.testing.assert_allclose(d["poses/gt"], slerp_truth(world, t) @ T_base_cam, atol=1e-6)
    continuous = world.T_world_body_at(t) @ T_base_cam
    assert np.abs(d["poses/gt"] - continuous).max() < 2e-5
    T_odom, _, _ = world.wheel_odometry_at(world.t_ns[frame_index(world, t)])
    np.testing.assert_allclose(d["poses/odom"], T_odom @ T_base_cam, atol=1e-6)
    assert np.abs(d["poses/odom"] - d["poses/gt"]).max() > 1e-4  # a distinct, drifting source


@pytest.mark.parametrize("kind", ["package", "bag"])
def test_depth_and_image_match_renderer(converted, world, kind):
    d = read(converted[kind])
    rig = rigs.rig_for("openloris")
    for j, i in enumerate(frame_index(world, d["frames/t_ns"])):
        r = world.render(int(i), rig.K, rig.width, rig.height, rig.T_body_cam, noise=False)
        true = cv2.resize(r.depth_m, (SIZE[1], SIZE[0]), interpolation=cv2.INTER_NEAREST)
        stored = d["frames/depth"][j]
        valid = (stored > 0) & (true > 0)
        assert valid.mean() > 0.9
        err = np.abs(stored[valid] - true[valid])
        assert np.all(err <= 0.0005 + 6 * 0.0025 * true[valid] ** 2)
        view = world.render(int(i), d["camera/K"], SIZE[1], SIZE[0], rig.T_body_cam, noise=False)
        assert psnr(d["frames/image"][j], view.image) >= 28.0


@pytest.mark.parametrize("kind", ["package", "bag"])
def test_imu_on_gyro_times_in_base_link(converted, world, kind):
    d = read(converted[kind])
    exact = world.imu_at_rate(400.0, noise=False)
    t_acc = world.imu_at_rate(250.0, noise=False).t_ns
    expected_t = exact.t_ns[(exact.t_ns >= t_acc[0]) & (exact.t_ns <= t_acc[-1])]
    # the package prints 8 decimals (10 ns); the bag keeps the stamps
    np.testing.assert_allclose(d["imu/t_ns"], expected_t, rtol=0, atol=10)
    sel = np.searchsorted(exact.t_ns, expected_t)
    assert np.abs(d["imu/gyro"] - exact.gyro[sel]).mean() < 0.01
    assert np.abs(d["imu/accel"] - exact.accel[sel]).mean() < 0.1
    assert abs(np.median(d["imu/accel"][:, 2]) - 9.81) < 0.3  # gravity along base_link z (up)


def test_bag_equals_package(converted):
    p, b = read(converted["package"]), read(converted["bag"])
    assert validate_file(converted["bag"]) == []
    # package image times are the bag's stamps truncated to microseconds (the "%.6f" file names)
    np.testing.assert_array_equal(p["frames/t_ns"], b["frames/t_ns"] // 1000 * 1000)
    np.testing.assert_array_equal(p["frames/image"], b["frames/image"])
    np.testing.assert_array_equal(p["frames/depth"], b["frames/depth"])
    np.testing.assert_allclose(p["poses/gt"], b["poses/gt"], atol=1e-6)


# -- pairing, resampling ------------------------------------------------------------------------------
def test_workers_in_threads_store_the_same_chunks(package, converted, tmp_path):
    # a package's frames are worked in threads with --workers (PNG files by path): every stored
    # array and chunk is the one a single process stores
    assert main(["prepare", "openloris", "--src", str(package), "--out", str(tmp_path), "--no-progress",
                 "--workers", "2"]) == 0
    with h5py.File(converted["package"]) as a, h5py.File(tmp_path / "openloris" / f"{SEQ}.h5") as b:
        for name in ("frames/image", "frames/depth", "frames/t_ns", "poses/gt", "imu/gyro"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        assert_same_frame_chunks(a, b)


def test_workers_in_threads_keep_pythons_stderr_and_capture_the_decoders(package, tmp_path, capfd, monkeypatch):
    # while frame threads hold descriptor 2 redirected, what Python writes to sys.stderr (the bar,
    # a warning) still reaches the terminal; what the decoders print natively stays captured
    from depthbench.datasets import images

    monkeypatch.setattr(sys, "stderr", open(2, "w", closefd=False))  # the terminal's descriptor 2
    real, calls = cv2.imdecode, []

    def noisy_imdecode(buf, flags):
        calls.append(1)
        os.write(2, b"native decoder noise\n")
        print("python note", file=sys.stderr, flush=True)
        return real(buf, flags)

    monkeypatch.setattr(images.cv2, "imdecode", noisy_imdecode)
    assert main(["prepare", "openloris", "--src", str(package), "--out", str(tmp_path), "--no-progress",
                 "--workers", "2"]) == 0
    err = capfd.readouterr().err
    assert err.count("python note") == len(calls) > 0 and "native decoder noise" not in err


def test_pair_nearest_within_tolerance_one_to_one():
    t = np.array([0, 33_000_000, 66_000_000, 100_000_000])
    other = np.array([4_000_000, 36_000_000, 38_000_000, 120_000_000])
    np.testing.assert_array_equal(pair_nearest(t, other, 10_000_000), [0, 1, -1, -1])
    # two frames claiming one depth: the nearer keeps it
    np.testing.assert_array_equal(pair_nearest(np.array([0, 8_000_000]), np.array([6_000_000]), 10_000_000),
                                  [-1, 0])


def test_resample_accel_at_gyro_times():
    t_a = np.array([0, 4_000_000, 8_000_000])
    acc = np.array([[0.0, 0, 9.8], [4.0, 0, 9.8], [8.0, 0, 9.8]])
    t_g = np.array([-1_000_000, 1_000_000, 3_500_000, 8_000_000, 9_000_000])
    gyr = np.arange(15, dtype=float).reshape(5, 3)
    imu = resample_to_gyro_times(t_a, acc, t_g, gyr)
    np.testing.assert_array_equal(imu.t_ns, [1_000_000, 3_500_000, 8_000_000])
    np.testing.assert_allclose(imu.accel[:, 0], [1.0, 3.5, 8.0])
    np.testing.assert_array_equal(imu.gyro, gyr[1:4])


def copy_package(package, tmp_path):
    dst = tmp_path / "src" / SEQ
    shutil.copytree(package, dst, ignore=shutil.ignore_patterns("fisheye*", "depth", "t265*", "vins*", "vio*"))
    return dst


def test_unpaired_colour_frames_dropped_and_counted(package, tmp_path):
    src = copy_package(package, tmp_path)
    lines = (src / "aligned_depth.txt").read_text().splitlines()
    (src / "aligned_depth.txt").write_text("\n".join(lines[:1] + lines[2:]) + "\n")  # no depth for frame 1
    adapter = OpenLorisAdapter()
    report = convert(adapter, adapter.discover(src)[0], tmp_path / "out", PrepareOptions(), progress=False)
    assert report.kept == 1
    assert report.dropped["without aligned depth within 10 ms"] == 1
    assert report.dropped["outside the gt poses' time range"] == 2


# -- bad input ------------------------------------------------------------------------------------
def edit(path, line: int, fn) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = fn(lines[line - 1])
    path.write_text("\n".join(lines) + "\n")


def swap_lines(path, a: int, b: int) -> None:
    lines = path.read_text().splitlines()
    lines[a - 1], lines[b - 1] = lines[b - 1], lines[a - 1]
    path.write_text("\n".join(lines) + "\n")


def repeat_time(path, line: int) -> None:
    """Give row ``line`` the timestamp of the row above it."""
    previous = path.read_text().splitlines()[line - 2].split()[0]
    edit(path, line, lambda x: " ".join([previous] + x.split()[1:]))


def set_field(k: int, value: str):
    def fn(line: str) -> str:
        parts = line.split()
        parts[k] = value
        return " ".join(parts)
    return fn


def truncate(path, fraction: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def second_listed(src, listing: str):
    return src / src.joinpath(listing).read_text().splitlines()[1].split()[1]


CASES = {
    "missing file": (lambda s: (s / "groundtruth.txt").unlink(), "groundtruth.txt: no such file"),
    "missing column": (lambda s: edit(s / "groundtruth.txt", 3, lambda x: " ".join(x.split()[:7])),
                       "groundtruth.txt:3: expected 8 values"),
    "unexpected header": (lambda s: edit(s / "odom.txt", 1, lambda x: x.lstrip("#")),
                          "odom.txt:1: unexpected header"),
    "decreasing timestamps": (lambda s: swap_lines(s / "color.txt", 2, 3), "color.txt:3: decreasing timestamp"),
    "duplicate timestamps": (lambda s: repeat_time(s / "d400_gyroscope.txt", 6),
                             "d400_gyroscope.txt:6: duplicate timestamp"),
    "nan quaternion": (lambda s: edit(s / "odom.txt", 3, set_field(4, "nan")), "odom.txt:3: non-finite"),
    "non-unit quaternion": (lambda s: edit(s / "groundtruth.txt", 4, set_field(7, "1.5")),
                            "groundtruth.txt:4: quaternion norm"),
    "truncated png": (lambda s: truncate(second_listed(s, "aligned_depth.txt")),
                      r"aligned_depth/\d+\.\d{6}\.png: cannot decode the depth image \(.*libpng error"),
    "empty sequence": (lambda s: (s / "color.txt").write_text(""), "color.txt: empty sequence"),
    "non-rigid transform": (lambda s: replace_text(s / "trans_matrix.yaml", "data: [ 0.0, 0.0, 1.0, 0.2265, -1.0, 0.0, "
                                                   "0.0, -0.0511, 0.0, -1.0, 0.0, 0.916,",
                                                   "data: [ 0.0, 0.0, 2.0, 0.2265, -2.0, 0.0, 0.0, -0.0511, 0.0, "
                                                   "-2.0, 0.0, 0.916,"),
                            r"trans_matrix\.yaml: transform base_link -> d400_color_optical_frame is not a rigid "
                            r"transform: \|R\^T R - I\| = 3, det R = 8"),
    "binary yaml": (lambda s: (s / "sensors.yaml").write_bytes(b"%YAML:1.0\n---\n\xff\xd8\xff\xe0"),
                    r"sensors\.yaml:3: not a text file \(byte 0xff is not UTF-8\)"),
    "nan intrinsics": (lambda s: replace_text(s / "sensors.yaml", "data: [ 611.4509887695312,", "data: [ .nan,"),
                       r"sensors\.yaml:3: d400_color_optical_frame\.intrinsics: non-finite value"),
}


def replace_text(path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_repeated_ground_truth_times_keep_the_later_pose(package, tmp_path, capsys):
    """groundtruth.txt printing one time twice: converted, one pose per time, one warning line."""
    src = copy_package(package, tmp_path)
    repeat_time(src / "groundtruth.txt", 6)
    assert prepare(src, tmp_path / "out") == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"depthbench prepare: warning: {src / 'groundtruth.txt'}: 1 repeated timestamp(s), the first "
                   "at line 6: kept the later pose of each"]
    assert validate_file(tmp_path / "out" / "openloris" / f"{SEQ}.h5") == []


@pytest.mark.parametrize("case", list(CASES))
def test_bad_package_input(package, tmp_path, capsys, case):
    src = copy_package(package, tmp_path)
    damage, expected = CASES[case]
    damage(src)
    capsys.readouterr()
    out = tmp_path / "out"
    assert prepare(src, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert re.search(expected, err), err
    assert not list(out.rglob("*.h5*"))


def test_truncated_bag(bag, tmp_path, capsys):
    src = tmp_path / f"{SEQ}.bag"
    shutil.copy(bag, src)
    truncate(src, 0.6)
    capsys.readouterr()
    out = tmp_path / "out"
    assert prepare(src, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{SEQ}.bag: cannot read ROS1 bag" in err
    assert not list(out.rglob("*.h5*"))


def test_missing_static_transform(package, tmp_path):
    src = copy_package(package, tmp_path)
    text = (src / "trans_matrix.yaml").read_text().replace("child_frame: d400_color_optical_frame",
                                                          "child_frame: d400_colour")
    (src / "trans_matrix.yaml").write_text(text)
    adapter = OpenLorisAdapter()
    with pytest.raises(InputError, match=r"trans_matrix.yaml: no static transform chain base_link -> "
                                         r"d400_color_optical_frame"):
        adapter.open(adapter.discover(src)[0], PrepareOptions())


def test_vio_points_from_the_package_folder_and_the_bag_folder(package, bag, converted, run_cli, tmp_path):
    """Both layouts carry the simulated VIO's VINS bag; with the VINS csv trajectory its keyframe
    points import onto every frame, the same from either layout."""
    sources = {}
    for kind, folder in (("package", package), ("bag", bag.parent)):
        assert (folder / "vins_estimator.bag").is_file() and (folder / "vins_result_no_loop.csv").is_file()
        rc, out, err = run_cli("prepare", "openloris", "--src", folder, "--out", tmp_path / kind, "--no-progress",
                               "--poses", f"{folder}/vins_result_no_loop.csv:vins",
                               "--sparse", f"{folder}/vins_estimator.bag@/vins_estimator/keyframe_point:vins")
        assert rc == 0, err
        seq = Sequence(tmp_path / kind / "openloris" / f"{SEQ}.h5")
        counts = np.diff(seq.sparse_offsets("vins"))
        assert (counts > 20).all() and seq.sparse_info("vins")["gt_derived"] is False
        sources[kind] = seq.sparse_source("vins")
    np.testing.assert_array_equal(sources["package"].offsets, sources["bag"].offsets)
    np.testing.assert_allclose(sources["package"].depth_m, sources["bag"].depth_m, rtol=1e-5)
