"""Check every invariant of the sequence format (docs/format.md) and report each violation.

:func:`validate_file` never raises on a bad file: it returns one message per violation, each
starting with the HDF5 path it concerns, so that ``depthbench validate`` can print them all.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from depthbench.datasets.format import FORMAT_NAME, FORMAT_VERSION

__all__ = ["validate_file", "ROTATION_TOL"]

#: Tolerance on |R^T R - I| and |det R - 1| for a pose to count as a rigid transform.
ROTATION_TOL = 1e-6

_FRAME_BLOCK = 64  # frames read at a time when scanning per-frame data


def validate_file(path: str | os.PathLike) -> list[str]:
    """Return the list of violations of the format in ``path`` (empty if the file is valid)."""
    path = Path(path)
    if not path.exists():
        return [f"{path}: no such file"]
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        return [f"{path}: not an HDF5 file ({exc})"]
    with f:
        return _Checker(f).run()


class _Checker:
    def __init__(self, f: h5py.File):
        self.f = f
        self.problems: list[str] = []
        self.n: int | None = None
        self.hw: tuple[int, int] | None = None

    def bad(self, where: str, message: str) -> None:
        self.problems.append(f"{where}: {message}")

    def dataset(self, name: str, *, dtype, ndim: int, required: bool = True) -> h5py.Dataset | None:
        if name not in self.f:
            if required:
                self.bad(f"/{name}", "missing")
            return None
        ds = self.f[name]
        if not isinstance(ds, h5py.Dataset):
            self.bad(f"/{name}", "expected a dataset, found a group")
            return None
        if ds.dtype != np.dtype(dtype):
            self.bad(f"/{name}", f"dtype {ds.dtype}, expected {np.dtype(dtype)}")
        if ds.ndim != ndim:
            self.bad(f"/{name}", f"{ds.ndim} dimensions {ds.shape}, expected {ndim}")
            return None
        return ds

    def run(self) -> list[str]:
        self.root()
        self.frames()
        self.camera()
        self.poses()
        self.sparse()
        self.imu()
        self.splits()
        return self.problems

    def root(self) -> None:
        attrs = self.f.attrs
        if attrs.get("format") != FORMAT_NAME:
            self.bad("/", f"attribute format is {attrs.get('format')!r}, expected {FORMAT_NAME!r}")
        if "format_version" not in attrs:
            self.bad("/", "attribute format_version missing")
        elif int(attrs["format_version"]) != FORMAT_VERSION:
            self.bad("/", f"format_version {attrs['format_version']}, expected {FORMAT_VERSION}")
        for key in ("dataset", "sequence", "created_with", "source"):
            if key not in attrs:
                self.bad("/", f"attribute {key} missing")

    def frames(self) -> None:
        t = self.dataset("frames/t_ns", dtype=np.int64, ndim=1)
        img = self.f.get("frames/image")
        if img is None:
            self.bad("/frames/image", "missing")
        elif img.dtype != np.uint8 or img.ndim != 4 or img.shape[3] not in (1, 3):
            self.bad("/frames/image", f"shape {img.shape} dtype {img.dtype}, expected (N,H,W,C) uint8 with C = 1 or 3")
        else:
            self.n = img.shape[0]
            self.hw = (img.shape[1], img.shape[2])
            if img.chunks is not None and img.chunks[0] != 1:
                self.bad("/frames/image", f"chunks {img.chunks}, expected one frame per chunk")
        if t is not None:
            values = t[()]
            if self.n is not None and values.shape[0] != self.n:
                self.bad("/frames/t_ns", f"{values.shape[0]} timestamps for {self.n} images")
            if values.shape[0] == 0:
                self.bad("/frames/t_ns", "empty sequence (no frames)")
            bad = np.flatnonzero(np.diff(values) <= 0)
            if bad.size:
                self.bad("/frames/t_ns", f"not strictly increasing at frame {int(bad[0]) + 1} "
                                         f"({int(values[bad[0]])} then {int(values[bad[0] + 1])})")
        depth = self.dataset("frames/depth", dtype=np.float32, ndim=3, required=False)
        if depth is not None and self.n is not None:
            if depth.shape != (self.n, *self.hw):
                self.bad("/frames/depth", f"shape {depth.shape}, expected {(self.n, *self.hw)}")
            else:
                for start in range(0, self.n, _FRAME_BLOCK):
                    block = depth[start : start + _FRAME_BLOCK]
                    finite = np.isfinite(block)
                    bad = ~finite | (block < 0)
                    if bad.any():
                        i = start + int(np.flatnonzero(bad.reshape(block.shape[0], -1).any(axis=1))[0])
                        what = "non-finite" if (~finite).any() else "negative"
                        self.bad("/frames/depth", f"{what} depth at frame {i} (expected >= 0 metres, 0 = invalid)")
                        break

    def camera(self) -> None:
        cam = self.f.get("camera")
        if cam is None:
            self.bad("/camera", "missing")
            return
        if cam.attrs.get("model") != "pinhole":
            self.bad("/camera", f"attribute model is {cam.attrs.get('model')!r}, expected 'pinhole'")
        for key in ("width", "height", "raw_model", "raw_params"):
            if key not in cam.attrs:
                self.bad("/camera", f"attribute {key} missing")
        if self.hw is not None and "width" in cam.attrs and "height" in cam.attrs:
            if (int(cam.attrs["height"]), int(cam.attrs["width"])) != self.hw:
                self.bad("/camera", f"width x height {cam.attrs['width']} x {cam.attrs['height']} differ from "
                                    f"the images' {self.hw[1]} x {self.hw[0]}")
        K = self.dataset("camera/K", dtype=np.float64, ndim=2)
        if K is not None:
            K = K[()]
            if K.shape != (3, 3):
                self.bad("/camera/K", f"shape {K.shape}, expected (3, 3)")
            elif not np.all(np.isfinite(K)):
                self.bad("/camera/K", "not finite")
            else:
                if not (K[0, 0] > 0 and K[1, 1] > 0):
                    self.bad("/camera/K", f"focal lengths must be positive (fx={K[0, 0]}, fy={K[1, 1]})")
                if not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
                    self.bad("/camera/K", "expected an upper-triangular pinhole matrix with last row (0, 0, 1), "
                                          f"got {K.tolist()}")
        T = self.dataset("camera/T_body_cam", dtype=np.float64, ndim=2)
        if T is not None:
            T = T[()]
            if T.shape != (4, 4):
                self.bad("/camera/T_body_cam", f"shape {T.shape}, expected (4, 4)")
            else:
                self._check_rigid("/camera/T_body_cam", T[None])

    def _check_rigid(self, where: str, T: np.ndarray) -> None:
        finite = np.isfinite(T).all(axis=(1, 2))
        if not finite.all():
            self.bad(where, f"non-finite pose at frame {int(np.flatnonzero(~finite)[0])}")
            return
        R = T[:, :3, :3]
        ortho = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(R)
        bad = (ortho > ROTATION_TOL) | (np.abs(det - 1) > ROTATION_TOL)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            self.bad(where, f"rotation at frame {i} is not orthonormal "
                            f"(|R^T R - I| = {ortho[i]:.2e}, det = {det[i]:.6f})")
        last = np.abs(T[:, 3] - np.array([0, 0, 0, 1.0])).max(axis=1)
        if (last > 0).any():
            self.bad(where, f"last row at frame {int(np.flatnonzero(last > 0)[0])} is not (0, 0, 0, 1)")

    def poses(self) -> None:
        g = self.f.get("poses")
        if g is None:
            return
        for name in g:
            ds = self.dataset(f"poses/{name}", dtype=np.float64, ndim=3)
            if ds is None:
                continue
            if self.n is not None and ds.shape != (self.n, 4, 4):
                self.bad(f"/poses/{name}", f"shape {ds.shape}, expected {(self.n, 4, 4)}")
                continue
            if "metric" not in ds.attrs:
                self.bad(f"/poses/{name}", "attribute metric missing")
            self._check_rigid(f"/poses/{name}", ds[()])

    def sparse(self) -> None:
        g = self.f.get("sparse")
        if g is None:
            return
        for name in g:
            where = f"/sparse/{name}"
            uv = self.dataset(f"sparse/{name}/uv", dtype=np.float32, ndim=2)
            depth = self.dataset(f"sparse/{name}/depth_m", dtype=np.float32, ndim=1)
            off = self.dataset(f"sparse/{name}/offsets", dtype=np.int64, ndim=1)
            if uv is None or depth is None or off is None:
                continue
            m = depth.shape[0]
            if uv.shape != (m, 2):
                self.bad(f"{where}/uv", f"shape {uv.shape}, expected ({m}, 2) to match depth_m")
                continue
            off = off[()]
            if self.n is not None and off.shape[0] != self.n + 1:
                self.bad(f"{where}/offsets", f"{off.shape[0]} entries, expected N + 1 = {self.n + 1}")
                continue
            if off.size and (off[0] != 0 or off[-1] != m):
                self.bad(f"{where}/offsets", f"must start at 0 and end at the row count {m}, got {off[0]} .. {off[-1]}")
            dec = np.flatnonzero(np.diff(off) < 0)
            if dec.size:
                self.bad(f"{where}/offsets", f"decreasing at frame {int(dec[0])}")
            d = depth[()]
            bad = ~np.isfinite(d) | (d <= 0)
            if bad.any():
                self.bad(f"{where}/depth_m", f"row {int(np.flatnonzero(bad)[0])} is not a positive finite depth")
            pts = uv[()]
            if self.hw is not None and m:
                h, w = self.hw
                outside = ~np.isfinite(pts).all(axis=1) | (pts[:, 0] < -0.5) | (pts[:, 0] > w - 0.5) \
                    | (pts[:, 1] < -0.5) | (pts[:, 1] > h - 0.5)
                if outside.any():
                    self.bad(f"{where}/uv", f"row {int(np.flatnonzero(outside)[0])} lies outside the {w} x {h} image")

    def imu(self) -> None:
        g = self.f.get("imu")
        if g is None:
            return
        t = self.dataset("imu/t_ns", dtype=np.int64, ndim=1)
        gyro = self.dataset("imu/gyro", dtype=np.float64, ndim=2)
        accel = self.dataset("imu/accel", dtype=np.float64, ndim=2)
        if t is None:
            return
        k = t.shape[0]
        for name, ds in (("gyro", gyro), ("accel", accel)):
            if ds is not None:
                if ds.shape != (k, 3):
                    self.bad(f"/imu/{name}", f"shape {ds.shape}, expected ({k}, 3)")
                elif not np.isfinite(ds[()]).all():
                    self.bad(f"/imu/{name}", "not finite")
        bad = np.flatnonzero(np.diff(t[()]) <= 0)
        if bad.size:
            self.bad("/imu/t_ns", f"not strictly increasing at sample {int(bad[0]) + 1}")

    def splits(self) -> None:
        g = self.f.get("splits")
        if g is None:
            return
        for name in g:
            ds = self.dataset(f"splits/{name}", dtype=np.int64, ndim=1)
            if ds is None or self.n is None:
                continue
            idx = ds[()]
            if idx.size and (idx.min() < 0 or idx.max() >= self.n):
                self.bad(f"/splits/{name}", f"indices outside [0, {self.n})")
            if np.unique(idx).size != idx.size:
                self.bad(f"/splits/{name}", "repeated frame indices")
