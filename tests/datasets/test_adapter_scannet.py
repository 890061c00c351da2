"""End-to-end tests of the ScanNet adapter on the synthetic .sens and exported fixtures."""

from __future__ import annotations

import dataclasses
import shutil
import struct

import cv2
import h5py
import numpy as np
import pytest

from depthbench.cli.main import main
from depthbench.core.errors import InputError
from depthbench.datasets.format import Sequence
from depthbench.datasets.scannet import GT_SAMPLE_COUNT, ScanNetAdapter, index_sens, read_sens_header
from depthbench.datasets.splits import load_split
from depthbench.datasets.validate import validate_file
from depthbench.geometry.cameras import resize_intrinsics
from depthbench.synthetic import rigs
from depthbench.synthetic.native import synthesize
from depthbench.synthetic.native.scannet import color_camera, lost_frame_index
from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

from .conftest import assert_same_frame_chunks

SCENE = "scene0000_00"
FRAMES = 6
LOST = lost_frame_index(FRAMES)  # frame 3
KEPT = [i for i in range(FRAMES) if i != LOST]


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    """The synthetic scene written as .sens and as an exported folder, and its ground truth."""
    root = tmp_path_factory.mktemp("scannet")
    synthesize("scannet-sens", root / "sens", preset="tiny", sequences=[SCENE], frames=FRAMES, show_progress=False)
    synthesize("scannet-export", root / "export", preset="tiny", sequences=[SCENE], frames=FRAMES,
               show_progress=False)
    spec = sequence_specs("scannet", "tiny")[0]
    spec = dataclasses.replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz)
    seq = SyntheticSequence(spec)
    T_true = seq.T_world_body @ rigs.rig_for("scannet").T_body_cam
    depth_mm = [cv2.imread(str(root / "export" / SCENE / "depth" / f"{i}.png"), cv2.IMREAD_UNCHANGED)
                for i in range(FRAMES)]
    return {"root": root, "sens": root / "sens" / "scans" / SCENE / f"{SCENE}.sens", "export": root / "export",
            "T": T_true, "t_ns": seq.t_ns, "depth_mm": depth_mm}


def _prepare(src, out, *extra) -> int:
    return main(["prepare", "scannet", "--src", str(src), "--out", str(out), "--no-progress", *extra])


@pytest.fixture(scope="module")
def converted(native, tmp_path_factory):
    """The .sens and export conversions (default options) and their printed summaries."""
    out = tmp_path_factory.mktemp("scannet-out")
    paths, printed = {}, {}
    for kind, src in (("sens", native["root"] / "sens"), ("export", native["export"])):
        import contextlib
        import io

        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert _prepare(src, out / kind) == 0
        paths[kind] = out / kind / "scannet" / f"{SCENE}.h5"
        printed[kind] = buf.getvalue()
    return paths, printed


def test_sens_end_to_end(native, converted):
    paths, printed = converted
    path = paths["sens"]
    assert validate_file(path) == []
    assert f"{SCENE}: 5 frames kept, 1 dropped (1 non-finite pose (lost tracking))" in printed["sens"]
    seq = Sequence(path)
    assert len(seq) == len(KEPT)
    assert seq.width == 640 and seq.height == 480
    # timestamps: the written microseconds x 1000
    np.testing.assert_array_equal(seq.t_ns, (native["t_ns"][KEPT] // 1000) * 1000)
    # poses: the written camera_to_world (float32) against the float64 truth
    assert np.abs(seq.poses("gt") - native["T"][KEPT]).max() < 1e-6
    # GT depth: the written uint16 / 1000 at the depth resolution
    for k, i in enumerate(KEPT):
        np.testing.assert_array_equal(seq.depth_m(k), native["depth_mm"][i].astype(np.float32) / np.float32(1000))
    # K: the colour intrinsics resized from 1296 x 968 to 640 x 480 (pixel-centre convention)
    cam = color_camera()
    K_expected = resize_intrinsics(cam.K, (cam.height, cam.width), (480, 640))
    np.testing.assert_allclose(seq.K, K_expected, rtol=0, atol=1e-4)
    with h5py.File(path) as f:
        assert f.attrs["split_settings"] == "demo/train,official/train"
        assert f["poses/gt"].attrs["metric"]


def test_gt_sample_100(converted):
    seq = Sequence(converted[0]["sens"])
    for k in range(len(seq)):
        uv, depth = seq.sparse("gt-sample-100", k)
        gt = seq.depth_m(k)
        assert len(uv) == min(GT_SAMPLE_COUNT, int((gt > 0).sum())) == 100
        u, v = uv[:, 0].astype(int), uv[:, 1].astype(int)
        np.testing.assert_array_equal(uv, np.stack([u, v], 1).astype(np.float32))  # pixel centres
        np.testing.assert_array_equal(depth, gt[v, u])
        assert (depth > 0).all()
        assert len(np.unique(v * seq.width + u)) == 100  # no pixel twice
    # different frames draw different pixels
    assert not np.array_equal(seq.sparse("gt-sample-100", 0)[0], seq.sparse("gt-sample-100", 1)[0])


def test_sens_and_export_store_the_same_frames(converted):
    paths, printed = converted
    assert "5 frames kept, 1 dropped (1 non-finite pose (lost tracking))" in printed["export"]
    assert "timestamps: an exported folder has none; using frame_index / 30 Hz" in printed["export"]
    assert validate_file(paths["export"]) == []
    with h5py.File(paths["sens"]) as a, h5py.File(paths["export"]) as b:
        for name in ("frames/image", "frames/depth", "sparse/gt-sample-100/uv", "sparse/gt-sample-100/depth_m",
                     "sparse/gt-sample-100/offsets"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        # the export prints poses and intrinsics with 6 decimals; the .sens stores float32
        assert np.abs(a["poses/gt"][()] - b["poses/gt"][()]).max() < 1e-6
        np.testing.assert_allclose(a["camera/K"][()], b["camera/K"][()], rtol=1e-6, atol=0)
        expected_t = np.round(np.array(KEPT) * 1e9 / 30).astype(np.int64)
        np.testing.assert_array_equal(b["frames/t_ns"][()], expected_t)


def test_workers_give_the_same_sample(native, converted, tmp_path):
    assert _prepare(native["sens"], tmp_path, "--workers", "2") == 0
    with h5py.File(converted[0]["sens"]) as a, h5py.File(tmp_path / "scannet" / f"{SCENE}.h5") as b:
        for name in ("frames/image", "frames/depth", "sparse/gt-sample-100/uv", "sparse/gt-sample-100/depth_m"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        # the workers compress the images and depths: every stored chunk is the one the writing
        # process makes
        assert_same_frame_chunks(a, b)


def test_sample_is_seeded_by_the_frame_not_its_position(native, converted, tmp_path):
    assert _prepare(native["sens"], tmp_path, "--stride", "2") == 0
    full, strided = Sequence(converted[0]["sens"]), Sequence(tmp_path / "scannet" / f"{SCENE}.h5")
    for k_strided, frame in enumerate(KEPT[::2]):  # frames 0, 2, 5
        a = full.sparse("gt-sample-100", KEPT.index(frame))
        b = strided.sparse("gt-sample-100", k_strided)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_stride_and_size(native, tmp_path, capsys):
    assert _prepare(native["sens"], tmp_path, "--stride", "2", "--size", "240x320") == 0
    assert "3 frames kept, 3 dropped (2 skipped by --stride 2, 1 non-finite pose (lost tracking))" \
        in capsys.readouterr().out
    path = tmp_path / "scannet" / f"{SCENE}.h5"
    assert validate_file(path) == []
    seq = Sequence(path)
    frames = KEPT[::2]  # --stride counts the frames left after the lost one is dropped
    assert np.abs(seq.poses("gt") - native["T"][frames]).max() < 1e-6
    for k, i in enumerate(frames):  # nearest neighbour halving samples every other pixel
        np.testing.assert_array_equal(seq.depth_m(k), native["depth_mm"][i][::2, ::2].astype(np.float32) / 1000)
        uv, depth = seq.sparse("gt-sample-100", k)
        assert len(uv) == 100
        np.testing.assert_array_equal(depth, seq.depth_m(k)[uv[:, 1].astype(int), uv[:, 0].astype(int)])
    cam = color_camera()
    np.testing.assert_allclose(seq.K, resize_intrinsics(cam.K, (cam.height, cam.width), (240, 320)), atol=1e-4)
    assert seq.image(0).shape == (240, 320, 3)


def test_cpp_exporter_layout(native, converted, tmp_path):
    """frame-%06d.{color.jpg, depth.pgm, pose.txt} + _info.txt, made from the python export."""
    src = native["export"] / SCENE
    scene = tmp_path / "cpp" / SCENE
    scene.mkdir(parents=True)
    for i in range(FRAMES):
        shutil.copy(src / "color" / f"{i}.jpg", scene / f"frame-{i:06d}.color.jpg")
        shutil.copy(src / "pose" / f"{i}.txt", scene / f"frame-{i:06d}.pose.txt")
        depth = native["depth_mm"][i]
        header = f"P5\n# data values are 16-bit each; depth shift is 1000\n{depth.shape[1]} {depth.shape[0]}\n65535\n"
        (scene / f"frame-{i:06d}.depth.pgm").write_bytes(header.encode() + depth.astype(">u2").tobytes())
    mats = {n: " ".join(open(src / "intrinsic" / f"{n}.txt").read().split())
            for n in ("intrinsic_color", "extrinsic_color", "intrinsic_depth", "extrinsic_depth")}
    (scene / "_info.txt").write_text(
        "m_versionNumber = 4\nm_sensorName = StructureSensor\nm_colorWidth = 1296\nm_colorHeight = 968\n"
        "m_depthWidth = 640\nm_depthHeight = 480\nm_depthShift = 1000\n"
        f"m_calibrationColorIntrinsic = {mats['intrinsic_color']} \n"
        f"m_calibrationColorExtrinsic = {mats['extrinsic_color']} \n"
        f"m_calibrationDepthIntrinsic = {mats['intrinsic_depth']} \n"
        f"m_calibrationDepthExtrinsic = {mats['extrinsic_depth']} \nm_frames.size = {FRAMES}\n")
    assert _prepare(tmp_path / "cpp", tmp_path / "out") == 0
    with h5py.File(converted[0]["export"]) as a, h5py.File(tmp_path / "out" / "scannet" / f"{SCENE}.h5") as b:
        for name in ("frames/image", "frames/depth", "frames/t_ns", "poses/gt", "camera/K",
                     "sparse/gt-sample-100/uv"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)


def _patched_sens(native, tmp_path, edit) -> tuple:
    """A copy of the fixture .sens under tmp_path/src/<scene>/, changed by ``edit(bytearray, header, index)``."""
    src = native["sens"]
    header = read_sens_header(src)
    index = index_sens(src, header)
    data = bytearray(src.read_bytes())
    data = edit(data, header, index)
    folder = tmp_path / "src" / SCENE
    folder.mkdir(parents=True)
    path = folder / f"{SCENE}.sens"
    path.write_bytes(bytes(data))
    return tmp_path / "src", path


@pytest.mark.parametrize("case", ["all-zero", "colour-repeats"])
def test_unusable_timestamps(native, tmp_path, capsys, case):
    def edit(data, header, index):
        for i, off in enumerate(index.data_offset):
            record = int(off) - 96
            if case == "all-zero":
                data[record + 64: record + 80] = bytes(16)
            elif i == 2:  # colour time of frame 2 = that of frame 1
                data[record + 64: record + 72] = struct.pack("<Q", int(index.t_color_us[1]))
        return data

    src, _ = _patched_sens(native, tmp_path, edit)
    assert _prepare(src, tmp_path / "out") == 0
    out = capsys.readouterr().out
    seq = Sequence(tmp_path / "out" / "scannet" / f"{SCENE}.h5")
    if case == "all-zero":
        assert "timestamps: colour timestamps all zero; depth timestamps all zero; using frame_index / 30 Hz" in out
        np.testing.assert_array_equal(seq.t_ns, np.round(np.array(KEPT) * 1e9 / 30).astype(np.int64))
    else:
        assert "timestamps: colour timestamps not increasing at frame 2; depth timestamps used" in out
        np.testing.assert_array_equal(seq.t_ns, (native["t_ns"][KEPT] // 1000) * 1000)


def _cut_header(data, header, index):
    return data[:100]


def _cut_frame_2(data, header, index):
    return data[: int(index.data_offset[2]) + int(index.color_bytes[2]) // 2]


def _version_3(data, header, index):
    data[0:4] = struct.pack("<I", 3)
    return data


def _no_frames(data, header, index):
    data[header.frames_offset - 8: header.frames_offset] = struct.pack("<Q", 0)
    return data[: header.frames_offset]


@pytest.mark.parametrize("edit, message", [
    (_cut_header, "truncated .sens header: file ends in the calibration matrices"),
    (_cut_frame_2, "truncated .sens: file ends in the image data of frame 2 (of 6)"),
    (_version_3, "unsupported .sens version 3 (expected 4)"),
    (_no_frames, "empty sequence: no frame left to convert"),
])
def test_bad_sens(native, tmp_path, capsys, edit, message):
    src, path = _patched_sens(native, tmp_path, edit)
    out = tmp_path / "out"
    assert _prepare(src, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert message in err
    assert f"{path}:" in err
    assert not list(out.rglob("*.h5")) and not list(out.rglob("*.partial"))


def _export_copy(native, tmp_path):
    dst = tmp_path / "src" / SCENE
    shutil.copytree(native["export"] / SCENE, dst)
    return tmp_path / "src", dst


@pytest.mark.parametrize("case", ["missing-depth", "missing-intrinsic", "truncated-jpeg", "truncated-png", "empty",
                                  "zero-byte-depth", "zero-byte-depth-first", "pose-scaled", "binary-pose"])
def test_bad_export(native, tmp_path, capsys, case):
    src, scene = _export_copy(native, tmp_path)
    if case == "missing-depth":
        bad, expected = scene / "depth" / "4.png", "no such file (the depth of frame 4)"
        bad.unlink()
    elif case == "missing-intrinsic":
        bad, expected = scene / "intrinsic" / "intrinsic_color.txt", "no such file"
        bad.unlink()
    elif case == "truncated-jpeg":
        bad, expected = scene / "color" / "1.jpg", "frame 1: truncated JPEG"
        bad.write_bytes(bad.read_bytes()[:-4000])
    elif case == "truncated-png":
        bad, expected = scene / "depth" / "2.png", "frame 2: cannot decode the depth image"
        bad.write_bytes(bad.read_bytes()[:-5000])
    elif case.startswith("zero-byte-depth"):  # was cv2.error '!buf.empty()'
        frame = 0 if case.endswith("first") else 4
        bad, expected = scene / "depth" / f"{frame}.png", f"frame {frame}: empty file, expected an encoded depth image"
        bad.write_bytes(b"")
    elif case == "pose-scaled":
        bad, expected = scene, "frame 2: camera_to_world is not a rigid transform (|R^T R - I| = 3"
        pose = scene / "pose" / "2.txt"
        M = np.loadtxt(pose)
        M[:3, :3] *= 2.0
        np.savetxt(pose, M)
    elif case == "binary-pose":
        bad, expected = scene / "pose" / "1.txt", ":1: not a text file (byte 0xff is not UTF-8)"
        bad.write_bytes(b"\xff\xfe\x00\x01")
    else:
        for f in (scene / "color").iterdir():
            f.unlink()
        bad, expected = scene, "empty sequence"
    out = tmp_path / "out"
    assert _prepare(src, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{bad}:" in err and expected in err, err
    assert not list(out.rglob("*.h5")) and not list(out.rglob("*.partial"))


def test_discover_and_missing_file(native):
    adapter = ScanNetAdapter()
    for src in (native["sens"], native["sens"].parent, native["root"] / "sens", native["root"] / "sens" / "scans"):
        assert [(s.name, s.kind, s.path) for s in adapter.discover(src)] == [(SCENE, "sens", native["sens"])]
    assert [(s.name, s.kind) for s in adapter.discover(native["export"])] == [(SCENE, "export")]
    assert adapter.discover(native["export"] / SCENE / "color") == []
    with pytest.raises(InputError, match="no such .sens file"):
        read_sens_header("nowhere/scene0000_00.sens")


def test_official_split_lists():
    split = load_split("scannet", "official")
    assert {k: len(v) for k, v in split.items()} == {"train": 1201, "val": 312, "test": 100}
    train, val, test = (set(split[p]) for p in ("train", "val", "test"))
    assert not (train & val) and not (train & test) and not (val & test)
    assert "scene0000_00" in train and "scene0011_00" in val and "scene0707_00" in test
    assert all(int(n[5:9]) >= 707 for n in test) and all(int(n[5:9]) < 707 for n in train | val)
