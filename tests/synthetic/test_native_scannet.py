"""ScanNet writers (.sens and the exported folder), read with a .sens reader written from the struct."""

from __future__ import annotations

import struct
import zlib
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from depthbench.synthetic.native import synthesize
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

FRAMES = 3  # camera frames per sequence: enough for every check, fast to render
SEQ = "scene0000_00"


@pytest.fixture(scope="module")
def sequence():
    spec = next(s for s in sequence_specs("scannet", "tiny") if s.name == SEQ)
    return SyntheticSequence(replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


@pytest.fixture(scope="module")
def sens_root(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scannet_sens")
    synthesize("scannet-sens", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scannet_export")
    synthesize("scannet-export", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out / SEQ


class SensFile:
    """A reader of the .sens layout (version 4, little-endian, unpadded), independent of the writer."""

    def __init__(self, path: Path):
        self.data = memoryview(path.read_bytes())
        self.pos = 0
        (self.version,) = self.take("<I")
        (n,) = self.take("<Q")
        self.sensor_name = bytes(self.data[self.pos : self.pos + n]).decode()
        self.pos += n
        self.intrinsic_color = self.mat()
        self.extrinsic_color = self.mat()
        self.intrinsic_depth = self.mat()
        self.extrinsic_depth = self.mat()
        self.color_compression, self.depth_compression = self.take("<ii")
        self.color_width, self.color_height, self.depth_width, self.depth_height = self.take("<IIII")
        (self.depth_shift,) = self.take("<f")
        (self.num_frames,) = self.take("<Q")
        self.frames = []
        for _ in range(self.num_frames):
            pose = self.mat()
            t_color, t_depth, n_color, n_depth = self.take("<QQQQ")
            color = bytes(self.data[self.pos : self.pos + n_color])
            self.pos += n_color
            depth = bytes(self.data[self.pos : self.pos + n_depth])
            self.pos += n_depth
            self.frames.append((pose, t_color, t_depth, color, depth))
        (self.num_imu,) = self.take("<Q")
        self.imu = [(np.array(self.take("<15d")).reshape(5, 3), self.take("<Q")[0]) for _ in range(self.num_imu)]

    def take(self, fmt: str):
        size = struct.calcsize(fmt)
        out = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return out

    def mat(self) -> np.ndarray:
        return np.array(self.take("<16f"), dtype=np.float64).reshape(4, 4)


@pytest.fixture(scope="module")
def sens(sens_root) -> SensFile:
    return SensFile(sens_root / "scans" / SEQ / f"{SEQ}.sens")


def test_sens_header(sens):
    assert sens.version == 4
    assert sens.sensor_name
    assert (sens.color_compression, sens.depth_compression) == (2, 1)  # jpeg, zlib_ushort
    assert (sens.color_width, sens.color_height, sens.depth_width, sens.depth_height) == (1296, 968, 640, 480)
    assert sens.depth_shift == 1000.0
    K = sens.intrinsic_color
    assert K[0, 0] == pytest.approx(1169.621094, abs=1e-3) and K[1, 2] == pytest.approx(489.927032, abs=1e-3)
    assert K[2, 2] == 1 and K[3, 3] == 1 and K[0, 1] == 0
    assert sens.intrinsic_depth[0, 0] == pytest.approx(577.590698, abs=1e-3)
    np.testing.assert_array_equal(sens.extrinsic_color, np.eye(4))


def test_sens_frames_decode(sens, sequence):
    assert sens.num_frames == len(sequence.t_ns) == len(sens.frames)
    pose, t_color, t_depth, color, depth = sens.frames[0]
    img = cv2.imdecode(np.frombuffer(color, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape == (968, 1296, 3)
    mm = np.frombuffer(zlib.decompress(depth), "<u2").reshape(480, 640)
    assert 0.3 < np.median(mm[mm > 0]) / 1000.0 < 10.0 and np.any(mm == 0)
    assert t_color == t_depth == int(sequence.t_ns[0]) // 1000  # microseconds
    assert np.all(np.diff([f[1] for f in sens.frames]) > 0)


def test_sens_poses_and_the_lost_frame(sens, sequence):
    from depthbench.synthetic import rigs

    lost = [i for i, f in enumerate(sens.frames) if not np.isfinite(f[0]).all()]
    assert len(lost) == 1 and np.all(sens.frames[lost[0]][0] == -np.inf)
    T_body_cam = rigs.rig_for("scannet").T_body_cam
    for i, (pose, *_rest) in enumerate(sens.frames):
        if i != lost[0]:
            np.testing.assert_allclose(pose, sequence.T_world_body[i] @ T_body_cam, atol=1e-5)


def test_sens_imu_trailer_and_file_end(sens, sens_root):
    assert sens.num_imu > 0
    assert sens.pos == len(sens.data)  # nothing after the trailer, nothing missing
    rates = np.array([rec[0] for rec, _ in sens.imu])
    assert np.all(np.abs(rates) < 20)
    gravity = np.array([rec[4] for rec, _ in sens.imu])
    np.testing.assert_allclose(np.linalg.norm(gravity, axis=1), 1.0, atol=1e-9)  # in g
    t = [ts for _, ts in sens.imu]
    assert t == sorted(t)
    info = dict(line.split(" = ", 1) for line in (sens_root / "scans" / SEQ / f"{SEQ}.txt").read_text().splitlines())
    assert int(info["numIMUMeasurements"]) == sens.num_imu
    assert int(info["numColorFrames"]) == sens.num_frames
    assert (int(info["colorWidth"]), int(info["depthHeight"])) == (1296, 480)
    assert float(info["fx_depth"]) == pytest.approx(sens.intrinsic_depth[0, 0], abs=1e-4)


def test_split_lists(sens_root):
    bench = sens_root / "Tasks" / "Benchmark"
    assert (bench / "scannetv2_train.txt").read_text().split() == [SEQ]
    assert (bench / "scannetv2_val.txt").read_text().split() == []
    assert (bench / "scannetv2_test.txt").exists()


def test_export_layout_matches_sens(export, sens):
    n = sens.num_frames
    assert sorted(p.name for p in (export / "color").iterdir()) == sorted(f"{i}.jpg" for i in range(n))
    assert sorted(p.name for p in (export / "depth").iterdir()) == sorted(f"{i}.png" for i in range(n))
    for i in (0, n - 1):
        depth = cv2.imread(str(export / "depth" / f"{i}.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (480, 640)
        np.testing.assert_array_equal(depth, np.frombuffer(zlib.decompress(sens.frames[i][4]), "<u2").reshape(480, 640))
        color = cv2.imread(str(export / "color" / f"{i}.jpg"))
        assert color.shape == (968, 1296, 3)
        pose = np.loadtxt(export / "pose" / f"{i}.txt")
        np.testing.assert_allclose(pose, sens.frames[i][0], atol=1e-5)
    lost = np.loadtxt(export / "pose" / f"{n // 2}.txt")
    assert lost.shape == (4, 4) and np.all(np.isneginf(lost))
    K = np.loadtxt(export / "intrinsic" / "intrinsic_color.txt")
    np.testing.assert_allclose(K, sens.intrinsic_color, atol=1e-4)
    for name in ("extrinsic_color", "intrinsic_depth", "extrinsic_depth"):
        assert np.loadtxt(export / "intrinsic" / f"{name}.txt").shape == (4, 4)
