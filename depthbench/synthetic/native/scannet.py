"""ScanNet v2 in its native layouts: the ``.sens`` stream and the python reader's exported folder.

``scannet-sens`` writes, under the output folder, the layout of the ScanNet download:

- ``scans/<scene>/<scene>.sens``: version 4, little-endian, no padding (the struct of the
  dataset's ``SensorData``): header with the 4 x 4 colour/depth intrinsics and extrinsics, JPEG
  colour 1296 x 968 (rendered at half size and upsampled, as soft as the real iPad images), zlib
  uint16 depth 640 x 480 in millimetres (``depth_shift`` 1000, 0 = invalid, structured-light
  shadows and noise), then per frame ``camera_to_world`` and microsecond timestamps. One frame in
  the middle has a lost-tracking pose (every entry ``-inf``). The IMU trailer follows the frames:
  ``num_imu`` records of rotationRate (rad/s), acceleration (the user acceleration, i.e. the
  body's kinematic acceleration, in g), magneticField (zero: not simulated), attitude (roll,
  pitch, yaw of the body in the world, rad, ``xyz`` Euler angles) and gravity (in g, body frame),
  each 3 float64, and a uint64 microsecond timestamp. Frames are streamed to the file.
- ``scans/<scene>/<scene>.txt``: the ``key = value`` info file.
- ``Tasks/Benchmark/scannetv2_{train,val,test}.txt``: the split lists (a scene goes where the real
  scene of that name is: ``scene0707_00`` and later are test, a short list of known validation
  scenes is val, the rest train).

``scannet-export`` writes ``<scene>/color/<i>.jpg``, ``depth/<i>.png`` (16-bit mm),
``pose/<i>.txt`` (4 x 4 camera-to-world, ``-inf`` for the lost frame) and
``intrinsic/{intrinsic,extrinsic}_{color,depth}.txt``, ``<i>`` 0-based and not padded.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from depthbench.core.io import write_text_atomic
from depthbench.geometry.cameras import PinholeCamera
from depthbench.synthetic import rigs
from depthbench.synthetic.native.common import progress
from depthbench.synthetic.native.depthsensor import sensor_depth_mm

__all__ = ["write_scannet_sens", "write_scannet_export", "write_split_lists", "split_of", "lost_frame_index"]

SENS_VERSION = 4
COLOR_COMPRESSION_JPEG = 2
DEPTH_COMPRESSION_ZLIB = 1
DEPTH_SHIFT = 1000.0
DEPTH_SIZE = (640, 480)
JPEG_QUALITY = 90
IMU_RATE_HZ = 60.0
SENSOR_NAME = "StructureSensor"
# Validation scenes among the first hundred scene ids of the official scannetv2_val.txt.
_VAL_SCENES = {11, 15, 19, 25, 30, 46, 50, 63, 64, 77, 81, 84, 86, 88, 95}


def split_of(name: str) -> str:
    """'train', 'val' or 'test' for a ``sceneXXXX_YY`` name, as the real scene of that id."""
    scene = int(name[5:9])
    if scene >= 707:
        return "test"
    return "val" if scene in _VAL_SCENES else "train"


def lost_frame_index(num_frames: int) -> int:
    """Index of the frame written with a ``-inf`` (lost tracking) pose: the middle one."""
    return num_frames // 2


def color_camera() -> PinholeCamera:
    rig = rigs.rig_for("scannet")
    return PinholeCamera(rig.width, rig.height, *rig.intrinsics)


def depth_camera() -> PinholeCamera:
    return PinholeCamera(*DEPTH_SIZE, *rigs.SCANNET_DEPTH_INTRINSICS)


def _intrinsic4(cam: PinholeCamera) -> np.ndarray:
    M = np.eye(4)
    M[0, 0], M[1, 1], M[0, 2], M[1, 2] = cam.fx, cam.fy, cam.cx, cam.cy
    return M


class _ScannetStreams:
    def __init__(self, sequence):
        self.sequence = sequence
        self.rig = rigs.rig_for("scannet")
        self.color = color_camera()
        self.color_half = self.color.resized(self.color.width // 2, self.color.height // 2)
        self.depth = depth_camera()
        self.t_ns = np.asarray(sequence.t_ns, dtype=np.int64)
        self.lost = lost_frame_index(len(self.t_ns))
        self.seed = int(sequence.spec.seed) * 1000 + int(sequence.spec.trajectory_seed)

    def camera_to_world(self, i: int) -> np.ndarray:
        if i == self.lost:
            return np.full((4, 4), -np.inf)
        return self.sequence.T_world_body[i] @ self.rig.T_body_cam

    def color_jpeg(self, i: int) -> bytes:
        r = self.sequence.render(
            i,
            self.color_half.K,
            self.color_half.width,
            self.color_half.height,
            self.rig.T_body_cam,
            noise=True,
        )
        full = cv2.resize(r.image, (self.color.width, self.color.height), interpolation=cv2.INTER_LINEAR)
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(full, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise OSError("JPEG encoding failed")
        return buf.tobytes()

    def depth_mm(self, i: int) -> np.ndarray:
        depth_m = self.sequence.render_depth(i, self.depth.K, self.depth.width, self.depth.height, self.rig.T_body_cam)
        rng = np.random.default_rng([self.seed, i, 3])
        return sensor_depth_mm(
            depth_m, self.depth.fx, rng, baseline_m=0.065, noise_c_per_m=0.0028, min_m=0.4, max_m=8.0
        )

    def imu_records(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, 15) float64 records and (K,) uint64 µs timestamps, over the camera span."""
        imu = self.sequence.imu_at_rate(IMU_RATE_HZ)
        keep = (imu.t_ns >= self.t_ns[0]) & (imu.t_ns <= self.t_ns[-1])
        t_ns = np.asarray(imu.t_ns)[keep]
        g = self.sequence.spec.imu.gravity_m_s2
        R_wb = self.sequence.T_world_body_at(t_ns)[:, :3, :3]
        gravity_b = np.einsum("nji,j->ni", R_wb, np.array([0.0, 0.0, -g]))
        user_g = (np.asarray(imu.accel)[keep] + gravity_b) / g
        attitude = Rotation.from_matrix(R_wb).as_euler("xyz")
        rec = np.concatenate([np.asarray(imu.gyro)[keep], user_g, np.zeros_like(user_g), attitude, gravity_b / g], 1)
        return rec, (t_ns // 1000).astype(np.uint64)


def _sens_header(s: _ScannetStreams, num_frames: int) -> bytes:
    name = SENSOR_NAME.encode("ascii")
    parts = [struct.pack("<I", SENS_VERSION), struct.pack("<Q", len(name)), name]
    for M in (_intrinsic4(s.color), np.eye(4), _intrinsic4(s.depth), np.eye(4)):
        parts.append(np.asarray(M, dtype="<f4").tobytes())
    parts.append(struct.pack("<ii", COLOR_COMPRESSION_JPEG, DEPTH_COMPRESSION_ZLIB))
    parts.append(struct.pack("<IIII", s.color.width, s.color.height, s.depth.width, s.depth.height))
    parts.append(struct.pack("<f", DEPTH_SHIFT))
    parts.append(struct.pack("<Q", num_frames))
    return b"".join(parts)


def info_text(s: _ScannetStreams, num_frames: int, num_imu: int, scene_type: str = "Apartment") -> str:
    """The ``<scene>.txt`` info file (``key = value`` lines)."""
    eye = " ".join(["1", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1"])
    lines = {
        "axisAlignment": eye,
        "colorHeight": s.color.height,
        "colorToDepthExtrinsics": eye,
        "colorWidth": s.color.width,
        "depthHeight": s.depth.height,
        "depthWidth": s.depth.width,
        "fx_color": f"{s.color.fx:.6f}",
        "fx_depth": f"{s.depth.fx:.6f}",
        "fy_color": f"{s.color.fy:.6f}",
        "fy_depth": f"{s.depth.fy:.6f}",
        "mx_color": f"{s.color.cx:.6f}",
        "mx_depth": f"{s.depth.cx:.6f}",
        "my_color": f"{s.color.cy:.6f}",
        "my_depth": f"{s.depth.cy:.6f}",
        "numColorFrames": num_frames,
        "numDepthFrames": num_frames,
        "numIMUMeasurements": num_imu,
        "sceneType": scene_type,
    }
    return "".join(f"{k} = {v}\n" for k, v in lines.items())


def write_scannet_sens(sequence, scene_dir: Path, *, name: str, show_progress: bool = True) -> None:
    """Write ``scene_dir/<name>.sens`` and ``scene_dir/<name>.txt`` for one sequence (frames streamed)."""
    s = _ScannetStreams(sequence)
    n = len(s.t_ns)
    imu_rec, imu_t_us = s.imu_records()
    scene_dir = Path(scene_dir)
    with open(scene_dir / f"{name}.sens", "wb") as f, progress(n, f"{name} sens", show_progress) as bar:
        f.write(_sens_header(s, n))
        for i in range(n):
            color = s.color_jpeg(i)
            depth = zlib.compress(np.ascontiguousarray(s.depth_mm(i), dtype="<u2").tobytes())
            t_us = int(s.t_ns[i]) // 1000
            f.write(np.asarray(s.camera_to_world(i), dtype="<f4").tobytes())
            f.write(struct.pack("<QQQQ", t_us, t_us, len(color), len(depth)))
            f.write(color)
            f.write(depth)
            bar.update()
        f.write(struct.pack("<Q", len(imu_rec)))
        for rec, t_us in zip(imu_rec, imu_t_us, strict=True):
            f.write(np.asarray(rec, dtype="<f8").tobytes())
            f.write(struct.pack("<Q", int(t_us)))
    (scene_dir / f"{name}.txt").write_text(info_text(s, n, len(imu_rec)))


def _write_matrix_txt(path: Path, M: np.ndarray) -> None:
    path.write_text("".join(" ".join(f"{v:f}" for v in row) + "\n" for row in np.asarray(M, dtype=np.float64)))


def write_scannet_export(sequence, out_dir: Path, *, name: str, show_progress: bool = True) -> None:
    """Write the exported folder of one scene (``color/``, ``depth/``, ``pose/``, ``intrinsic/``)."""
    s = _ScannetStreams(sequence)
    out_dir = Path(out_dir)
    for sub in ("color", "depth", "pose", "intrinsic"):
        (out_dir / sub).mkdir(parents=True)
    with progress(len(s.t_ns), f"{name} export", show_progress) as bar:
        for i in range(len(s.t_ns)):
            (out_dir / "color" / f"{i}.jpg").write_bytes(s.color_jpeg(i))
            if not cv2.imwrite(str(out_dir / "depth" / f"{i}.png"), s.depth_mm(i)):
                raise OSError(f"could not write {out_dir / 'depth' / f'{i}.png'}")
            _write_matrix_txt(out_dir / "pose" / f"{i}.txt", s.camera_to_world(i))
            bar.update()
    _write_matrix_txt(out_dir / "intrinsic" / "intrinsic_color.txt", _intrinsic4(s.color))
    _write_matrix_txt(out_dir / "intrinsic" / "extrinsic_color.txt", np.eye(4))
    _write_matrix_txt(out_dir / "intrinsic" / "intrinsic_depth.txt", _intrinsic4(s.depth))
    _write_matrix_txt(out_dir / "intrinsic" / "extrinsic_depth.txt", np.eye(4))


def write_split_lists(root: Path, names: list[str]) -> None:
    """Write ``root/Tasks/Benchmark/scannetv2_{train,val,test}.txt`` listing ``names`` by split.

    Names already listed there (from an earlier run) are kept, so writing a subset adds to the lists;
    concurrent writers are serialised by a lock on the folder.
    """
    folder = Path(root) / "Tasks" / "Benchmark"
    folder.mkdir(parents=True, exist_ok=True)
    # several writers of one root (the demo synthesises each scene in its own process) take turns,
    # holding a lock on the folder itself (no lock file is left among the lists)
    try:
        import fcntl
    except ImportError:  # no fcntl (Windows): one writer at a time is the caller's business
        fcntl = None
    fd = os.open(folder, os.O_RDONLY) if fcntl is not None else None
    try:
        if fd is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
        for split in ("train", "val", "test"):
            path = folder / f"scannetv2_{split}.txt"
            listed = set(path.read_text().split()) if path.exists() else set()
            listed |= {n for n in names if split_of(n) == split}
            write_text_atomic(path, "".join(f"{n}\n" for n in sorted(listed)))
    finally:
        if fd is not None:
            os.close(fd)
