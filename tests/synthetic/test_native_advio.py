"""ADVIO writer read back with OpenCV's VideoCapture, plain CSV parsing and PyYAML."""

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
SEQ = "advio-01"
IPHONE_02 = (1077.2, 1079.3, 362.145, 636.3873, 0.0478, 0.0339, -0.00033, -0.00091)


@pytest.fixture(scope="module")
def sequence():
    spec = next(s for s in sequence_specs("advio", "tiny") if s.name == SEQ)
    return SyntheticSequence(replace(spec, duration_s=(FRAMES - 1) / spec.camera_rate_hz))


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("advio")
    synthesize("advio", out, preset="tiny", sequences=[SEQ], frames=FRAMES, show_progress=False)
    return out


def read_csv(path: Path) -> np.ndarray:
    rows = [ln.split(",") for ln in path.read_text().splitlines() if ln.strip()]
    return np.array([[float(x) for x in r] for r in rows])


def s_to_ns(values) -> np.ndarray:
    return np.round(np.asarray(values) * 1e6).astype(np.int64) * 1000


def decode_video(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def test_layout_and_csvs(root, sequence):
    seq = root / SEQ
    for rel in (
        "iphone/frames.mov",
        "iphone/frames.csv",
        "iphone/accelerometer.csv",
        "iphone/gyro.csv",
        "iphone/arkit.csv",
        "ground-truth/pose.csv",
    ):
        assert (seq / rel).is_file(), rel
    frames = read_csv(seq / "iphone/frames.csv")
    assert frames.shape == (len(sequence.t_ns), 2)
    np.testing.assert_array_equal(frames[:, 1], np.arange(len(sequence.t_ns)))
    for name in ("accelerometer", "gyro"):
        data = read_csv(seq / f"iphone/{name}.csv")
        assert data.shape[1] == 4
        assert np.median(np.diff(data[:, 0])) == pytest.approx(0.01, abs=1e-6)  # 100 Hz
    acc = read_csv(seq / "iphone/accelerometer.csv")
    assert np.linalg.norm(acc[:20, 1:].mean(0)) == pytest.approx(9.81, abs=0.3)  # m/s^2 (at rest)
    assert read_csv(seq / "iphone/arkit.csv").shape == (len(sequence.t_ns), 8)


def test_ground_truth_wxyz_matches_world(root, sequence):
    gt = read_csv(root / SEQ / "ground-truth/pose.csv")
    assert gt.shape[1] == 8
    t_ns = s_to_ns(gt[:, 0])
    T = sequence.T_world_body_at(t_ns)
    np.testing.assert_allclose(gt[:, 1:4], T[:, :3, 3], atol=1e-6)
    R = Rotation.from_quat(gt[:, [5, 6, 7, 4]]).as_matrix()  # file order w, x, y, z
    np.testing.assert_allclose(R, T[:, :3, :3], atol=1e-6)


def test_calibration_yaml(root):
    path = root / "calibration" / "iphone-02.yaml"
    cam = yaml.safe_load(path.read_text())["cameras"][0]["camera"]
    assert (cam["image_width"], cam["image_height"], cam["type"]) == (720, 1280, "pinhole")
    np.testing.assert_allclose(cam["intrinsics"]["data"], IPHONE_02[:4])
    assert cam["distortion"]["type"] == "radial-tangential"
    np.testing.assert_allclose(cam["distortion"]["parameters"]["data"], IPHONE_02[4:])
    T = np.array(cam["T_cam_imu"]["data"]).reshape(4, 4)
    assert T[0, 0] == pytest.approx(0.99998) and T[1, 3] == pytest.approx(0.07557)


def psnr(a, b, mask) -> float:
    err = (a.astype(np.float64) - b.astype(np.float64))[mask]
    return 10 * np.log10(255.0**2 / np.mean(err**2))


def test_video_is_landscape_and_rotates_back_to_the_portrait_view(root, sequence):
    frames = decode_video(root / SEQ / "iphone/frames.mov")
    assert len(frames) == len(sequence.t_ns)
    assert frames[0].shape == (720, 1280, 3)
    fx, fy, cx, cy, *D = IPHONE_02
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    T_cam_imu = np.array(
        yaml.safe_load((root / "calibration/iphone-02.yaml").read_text())["cameras"][0]["camera"]["T_cam_imu"]["data"]
    ).reshape(4, 4)
    ref = sequence.render(0, K, 720, 1280, np.linalg.inv(T_cam_imu), noise=False).image
    ref = cv2.cvtColor(ref, cv2.COLOR_RGB2GRAY)
    gray = cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY)
    portrait = cv2.flip(cv2.transpose(gray), 1)  # what the dataset's scripts do
    assert portrait.shape == (1280, 720)
    undistorted = cv2.undistort(portrait, K, np.array(D), None, K)
    mask = np.zeros(ref.shape, bool)
    mask[60:-60, 40:-40] = True
    good = psnr(undistorted, ref, mask)
    kept_distorted = psnr(portrait, ref, mask)
    wrong_way = psnr(cv2.undistort(cv2.flip(cv2.transpose(gray), 0), K, np.array(D), None, K), ref, mask)
    assert good > 34.0  # measured 38.6 dB on this frame, after mp4v compression
    assert good > kept_distorted + 6.0  # measured 28.1 dB without undistortion
    assert good > wrong_way + 20.0  # measured 10.7 dB rotated the other way
