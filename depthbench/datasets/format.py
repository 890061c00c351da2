"""The depthbench HDF5 sequence format, version 1: writer, reader and typed samples.

One file holds one sequence; ``docs/format.md`` documents every group, dataset, shape, dtype,
unit and frame convention. In short::

    /                 attrs format, format_version, dataset, sequence, created_with, source
    /camera           attrs model="pinhole", width, height, raw_model, raw_params (JSON)
    /camera/K         (3,3) float64 pixels          /camera/T_body_cam (4,4) float64
    /frames/t_ns      (N,) int64 strictly increasing
    /frames/image     (N,H,W,C) uint8               /frames/depth (N,H,W) float32 m, 0 = invalid
    /poses/<source>   (N,4,4) float64 T_world_cam   attrs metric, description
    /sparse/<source>/{uv (M,2) float32, depth_m (M,) float32, offsets (N+1,) int64}
                      attrs gt_derived, description
    /imu/{t_ns (K,) int64, gyro (K,3) rad/s, accel (K,3) m/s^2}   body frame
    /splits/<name>    (n,) int64 frame indices

:class:`SequenceWriter` appends frames incrementally into ``<file>.partial`` and renames it to
``<file>`` only when :meth:`SequenceWriter.close` succeeds; a write the disk refuses (full, I/O
error) removes the partial file and raises one :class:`~depthbench.core.errors.OutputError`.
:class:`Sequence` reads lazily and reopens its file once per process, so it can be handed to
DataLoader workers; it never trusts the file: on opening it checks the file's structure
(:func:`depthbench.datasets.validate.structure_problems`) before reading anything per frame.
:func:`add_sources` rewrites a finished file with more pose or sparse sources, atomically.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
from collections.abc import Iterable, Iterator
from collections.abc import Sequence as TypingSequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from depthbench import __version__
from depthbench.core.errors import DepthbenchError, FormatError, ShapeError, check_shape
from depthbench.core.io import OUTPUT_ERRNOS, make_dirs, output_error, partial_name

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "DEFAULT_COMPRESSION",
    "SequenceWriter",
    "Sequence",
    "Frame",
    "Snippet",
    "ImuData",
    "sequence_path",
    "compression_options",
    "ChunkEncoder",
    "chunk_encoder",
    "GT_POSE_SOURCE",
    "add_pose_source",
    "SparseSource",
    "add_sources",
    "RAW_CAMERA_ATTR",
    "camera_to_json",
    "camera_from_json",
    "MAX_IMAGE_SIDE_PX",
    "MAX_RAW_SIDE_PX",
]

FORMAT_NAME = "depthbench.sequence"
FORMAT_VERSION = 1

#: Compression of the per-frame image and depth chunks, chosen by measurement
#: (``benchmarks/bench_format.py``; numbers in docs/format.md): gzip level 1, with the byte
#: shuffle filter for float32 depth (13x smaller at the read speed of lzf).
DEFAULT_COMPRESSION = "gzip"
_COMPRESSIONS = ("gzip", "lzf", "none")

GZIP_LEVEL = 1

#: Level of ISA-L's deflate for the chunks that depthbench encodes itself (:class:`ChunkEncoder`).
#: It writes the same format as zlib (the stored chunks inflate to the same bytes and any HDF5
#: reader reads them) about 5x faster than zlib at level 1; images come out 4-10 % larger, float32
#: depth 1-7 % (``benchmarks/bench_format.py``; docs/format.md). Without the ``isal`` package zlib at
#: :data:`GZIP_LEVEL` encodes them.
ISAL_LEVEL = 2


@functools.cache
def _deflate():
    """``compress(data) -> bytes`` of a zlib stream: ISA-L's at :data:`ISAL_LEVEL`, else zlib's."""
    try:
        from isal import isal_zlib
    except ImportError:  # a platform without an isal wheel: the same format, written by zlib
        import zlib

        return functools.partial(zlib.compress, level=GZIP_LEVEL)
    return functools.partial(isal_zlib.compress, level=ISAL_LEVEL)

#: Largest stored image side, pixels (a chunk holds one frame; 8192 x 8192 x 3 is 192 MiB). Larger
#: sizes are refused by the writer, ``validate`` and ``prepare --size``.
MAX_IMAGE_SIDE_PX = 8192
#: Largest native image side a calibration (or the stored raw camera) may declare, pixels
#: (undistortion maps are built at that size; 16384 x 16384 is 268 megapixels).
MAX_RAW_SIDE_PX = 16384

#: h5py and HDF5 raise these when an object or chunk of a damaged file cannot be read.
_READ_ERRORS = (OSError, KeyError, ValueError, RuntimeError, TypeError, IndexError)


def _write_errno(exc: BaseException) -> int | None:
    """The errno of a failed HDF5 write (h5py puts it in the message when not in ``errno``)."""
    code = getattr(exc, "errno", None)
    if code:
        return int(code)
    m = re.search(r"errno = (\d+)", str(exc))
    return int(m.group(1)) if m else None


#: The pose source name reserved for a dataset's ground truth ("the pose source is GT" means this name).
GT_POSE_SOURCE = "gt"

#: ``/camera`` attribute holding the raw (native, possibly distorted) camera as JSON
#: ``{"model", "width", "height", "params"}`` (the geometry module's model name and parameters,
#: pixel centres at integer coordinates), so that points measured in the native images can be
#: mapped into the stored ones later. Optional: files written before it lack it.
RAW_CAMERA_ATTR = "raw_camera"


def camera_to_json(camera) -> str:
    """The :data:`RAW_CAMERA_ATTR` text of a camera model of :mod:`depthbench.geometry.cameras`."""
    return json.dumps({"model": camera.model, "width": int(camera.width), "height": int(camera.height),
                       "params": [float(v) for v in camera.params]})


def camera_from_json(text: str, path):
    """The camera model of a :data:`RAW_CAMERA_ATTR` text (a FormatError naming ``path`` if it is none)."""
    try:
        return _camera_of_json(text)
    except _CAMERA_JSON_ERRORS as exc:
        raise FormatError(path, f"/camera attribute {RAW_CAMERA_ATTR} is not a camera ({exc})") from None


def _camera_of_json(text: str):
    from depthbench.geometry.cameras import camera_from_colmap

    data = json.loads(text)
    params = [float(v) for v in data["params"]]
    params[2] += 0.5  # stored in depthbench's pixel convention; camera_from_colmap expects COLMAP's
    params[3] += 0.5
    return camera_from_colmap(str(data["model"]), int(data["width"]), int(data["height"]), params)


#: What a text that is not a camera raises in :func:`_camera_of_json`.
_CAMERA_JSON_ERRORS = (ValueError, KeyError, TypeError, IndexError, DepthbenchError)


def default_gt_derived(name: str) -> bool:
    """Whether a sparse source without a ``gt_derived`` attribute is GT-derived (older files)."""
    return name.startswith("gt-sample")


@dataclass
class SparseSource:
    """A whole sparse depth source of a sequence.

    Attributes:
        uv: (M, 2) float32 pixel coordinates in the stored image.
        depth_m: (M,) float32 z-depth in metres, > 0.
        offsets: (N + 1,) int64; frame ``i`` owns rows ``offsets[i]:offsets[i + 1]``.
        gt_derived: True when the points were sampled from ground-truth depth.
        description: where the points came from (stored as the group's attribute).
    """

    uv: np.ndarray
    depth_m: np.ndarray
    offsets: np.ndarray
    gt_derived: bool = False
    description: str = ""

    @classmethod
    def from_frames(cls, frames: list[tuple[np.ndarray, np.ndarray]], *, gt_derived: bool = False,
                    description: str = "") -> SparseSource:
        """Concatenate per-frame ``(uv (m, 2), depth_m (m,))`` pairs, one per frame."""
        counts = [len(d) for _, d in frames]
        offsets = np.zeros(len(frames) + 1, dtype=np.int64)
        offsets[1:] = np.cumsum(counts)
        uv = np.concatenate([np.asarray(u, np.float32).reshape(-1, 2) for u, _ in frames]) if frames \
            else np.zeros((0, 2), np.float32)
        depth = np.concatenate([np.asarray(d, np.float32).reshape(-1) for _, d in frames]) if frames \
            else np.zeros(0, np.float32)
        return cls(uv, depth, offsets, gt_derived, description)

    @property
    def num_frames(self) -> int:
        return int(len(self.offsets) - 1)

    def check(self, name: str) -> None:
        """Shapes and dtypes (values are checked by ``validate`` when the file is closed)."""
        m = check_shape(f"sparse[{name!r}].uv", np.asarray(self.uv), ["M", 2])["M"]
        check_shape(f"sparse[{name!r}].depth_m", np.asarray(self.depth_m), [m])
        off = np.asarray(self.offsets)
        check_shape(f"sparse[{name!r}].offsets", off, ["N1"])
        if off.size == 0 or off[0] != 0 or off[-1] != m or np.any(np.diff(off) < 0):
            raise ShapeError(f"sparse[{name!r}].offsets: must start at 0, never decrease and end at {m}")


def sequence_path(root: str | os.PathLike, dataset: str, sequence: str) -> Path:
    """Where a sequence lives under a data root: ``<root>/<dataset>/<sequence>.h5``."""
    return Path(root) / dataset / f"{sequence}.h5"


@dataclass
class ImuData:
    """Inertial samples in the body frame.

    Attributes:
        t_ns: (K,) int64 nanoseconds, strictly increasing, same clock as the frames.
        gyro: (K, 3) float64 angular velocity, rad/s.
        accel: (K, 3) float64 specific force (gravity included), m/s^2.
    """

    t_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


@dataclass
class Frame:
    """One frame of a sequence.

    Attributes:
        index: frame index in the file.
        t_ns: timestamp, int nanoseconds.
        image: (H, W, C) uint8, C = 1 (grey) or 3 (RGB).
        depth_m: (H, W) float32 metres, z-depth, 0 = invalid; None if the file has no GT depth.
        K: (3, 3) float64 pinhole intrinsics in pixels for this H x W.
        T_world_cam: pose source name -> (4, 4) float64 camera-to-world transform.
    """

    index: int
    t_ns: int
    image: np.ndarray
    depth_m: np.ndarray | None
    K: np.ndarray
    T_world_cam: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class Snippet:
    """A temporal snippet around a target frame, e.g. frames (t-1, t, t+1).

    Attributes:
        index: the target (centre) frame index.
        offsets: (S,) int64 frame offsets relative to ``index``; offsets[ref] == 0.
        ref: position of the target frame in the snippet (where offsets == 0).
        t_ns: (S,) int64 timestamps.
        images: (S, H, W, C) uint8 (None where not asked for).
        K: (3, 3) float64 intrinsics in pixels.
        T_world_cam: (S, 4, 4) float64 poses of the chosen source, or None if none was asked.
        pose_source: the name of that source.
        depth_m: (H, W) float32 GT depth of the target frame, 0 = invalid; None if absent or not asked.
        sparse_uv: (M, 2) float32 pixel coordinates of the target frame's sparse points, or None.
        sparse_depth_m: (M,) float32 metres, or None.
    """

    index: int
    offsets: np.ndarray
    ref: int
    t_ns: np.ndarray
    images: np.ndarray | None
    K: np.ndarray
    T_world_cam: np.ndarray | None
    pose_source: str | None
    depth_m: np.ndarray | None = None
    sparse_uv: np.ndarray | None = None
    sparse_depth_m: np.ndarray | None = None


# ----------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------


def compression_options(compression: str, dtype) -> dict:
    """h5py dataset keywords for ``compression`` ("gzip", "lzf" or "none") of a ``dtype`` array.

    Multi-byte types (float32 depth) get the shuffle filter, which groups the bytes of equal
    significance and is what makes them compress; it is a no-op for uint8 images.
    """
    if compression == "none":
        return {}
    shuffle = np.dtype(dtype).itemsize > 1
    if compression == "gzip":
        return {"compression": "gzip", "compression_opts": GZIP_LEVEL, "shuffle": shuffle}
    return {"compression": "lzf", "shuffle": shuffle}


class ChunkEncoder:
    """The stored bytes of one frame's chunk, encoded as the writer's datasets declare it.

    A frame is one chunk (``chunks=(1, ...)``), so the writer stores its bytes with a direct chunk
    write; encoding them here (the byte shuffle for multi-byte types, then deflate, the filters
    the dataset declares) lets ``prepare``'s workers (threads or processes) compress while the
    writing process only stores. The deflate is ISA-L's (:data:`ISAL_LEVEL`; zlib's where ``isal`` is missing):
    the stored chunks inflate to the very bytes HDF5's own filter pipeline deflates (tested), so
    every reader reads the same arrays. Picklable; only for ``"gzip"`` and ``"none"``
    (:func:`chunk_encoder`).
    """

    def __init__(self, compression: str):
        if compression not in ("gzip", "none"):
            raise ShapeError(f"no chunk encoder for compression {compression!r}")
        self.compression = compression

    def encode(self, array: np.ndarray) -> bytes:
        """The chunk bytes of one frame: ``array`` (H, W[, C]) uint8 image or (H, W) float32 depth,
        in the dtype and shape of its dataset."""
        a = np.ascontiguousarray(array)
        if self.compression == "none":
            return a.tobytes()
        size = a.dtype.itemsize
        raw = a.tobytes() if size == 1 else np.ascontiguousarray(a.view(np.uint8).reshape(-1, size).T).tobytes()
        return _deflate()(raw)


def chunk_encoder(compression: str) -> ChunkEncoder | None:
    """The :class:`ChunkEncoder` of a compression, or None where chunks go through HDF5's filters (lzf)."""
    return ChunkEncoder(compression) if compression in ("gzip", "none") else None


def _store_chunk(ds: h5py.Dataset, index: int, data: bytes) -> None:
    """Grow ``ds`` to ``index + 1`` frames and store frame ``index``'s encoded chunk."""
    ds.id.set_extent((index + 1, *ds.shape[1:]))
    ds.id.write_direct_chunk((index,) + (0,) * (ds.ndim - 1), data)


def _plain(value):
    """numpy scalars and arrays as plain Python values (for messages)."""
    if isinstance(value, np.generic):
        return value.item()
    return value.tolist() if isinstance(value, np.ndarray) else value


def _writes(method):
    """Run a :class:`SequenceWriter` method so that a refused write becomes one OutputError."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._writing():
            return method(self, *args, **kwargs)

    return wrapper


def _check_pose(name: str, T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    check_shape(name, T, [4, 4])
    if not np.all(np.isfinite(T)):
        raise ShapeError(f"{name}: pose is not finite")
    return T


class SequenceWriter:
    """Write one sequence file incrementally; rename ``<path>.partial`` to ``<path>`` on success.

    Use as a context manager; an exception inside the block deletes the partial file::

        with SequenceWriter(path, dataset="euroc", sequence="V1_01_easy", K=K, width=384,
                            height=256, channels=1, source="depthbench prepare euroc") as w:
            w.declare_pose_source("gt", metric=True, description="Vicon, slerp at image times")
            for t_ns, img, T in frames:
                w.add_frame(t_ns, img, poses={"gt": T})
            w.add_imu(imu_t_ns, gyro, accel)
            w.add_split("test", np.arange(0, n, 5))

    Args:
        path: final file path (``<root>/<dataset>/<sequence>.h5``); its folder is created.
        dataset, sequence: names stored as root attributes.
        K: (3, 3) pinhole intrinsics in pixels for the stored images.
        width, height: stored image size in pixels.
        channels: 1 (grey) or 3 (RGB).
        T_body_cam: (4, 4) camera-to-body extrinsic (identity if the body is the camera).
        raw_model: the original camera model name (e.g. "radial-tangential").
        raw_params: the original calibration as a JSON-serialisable dict.
        raw_camera: the raw camera model (stored as :data:`RAW_CAMERA_ATTR`), or None.
        source: how the file was made (the command or a description).
        compression: "gzip" (default, level 1, by measurement), "lzf" or "none".
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        dataset: str,
        sequence: str,
        K: np.ndarray,
        width: int,
        height: int,
        channels: int,
        T_body_cam: np.ndarray | None = None,
        raw_model: str = "pinhole",
        raw_params: dict | None = None,
        source: str = "",
        compression: str = DEFAULT_COMPRESSION,
        raw_camera=None,
    ):
        if channels not in (1, 3):
            raise ShapeError(f"channels must be 1 or 3, got {channels}")
        if not (1 <= int(width) <= MAX_IMAGE_SIDE_PX and 1 <= int(height) <= MAX_IMAGE_SIDE_PX):
            raise ShapeError(f"image size {width} x {height}: each side must be 1 to {MAX_IMAGE_SIDE_PX} pixels")
        if compression not in _COMPRESSIONS:
            raise ShapeError(f"compression must be one of {_COMPRESSIONS}, got {compression!r}")
        K = np.asarray(K, dtype=np.float64)
        check_shape("K", K, [3, 3])
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise ShapeError(f"K: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
        T_bc = np.eye(4) if T_body_cam is None else _check_pose("T_body_cam", T_body_cam)
        self.path = Path(path)
        self.partial = partial_name(self.path)
        self.width, self.height, self.channels = int(width), int(height), int(channels)
        self.compression = compression
        make_dirs(self.path.parent)
        try:
            if self.partial.exists():
                self.partial.unlink()
            # No chunk cache: each frame's chunk is written (and a full disk reported) by add_frame
            # itself, not later by a cache flush that HDF5 cannot recover from.
            self._f = h5py.File(self.partial, "w", rdcc_nbytes=0)
        except OSError as exc:
            raise output_error(self.path, exc) from None
        self._closed = False
        self._n = 0
        self._last_t: int | None = None
        self._has_depth: bool | None = None
        self._frame_pose_names: tuple[str, ...] | None = None
        self._pose_attrs: dict[str, dict] = {}
        self._bulk_poses: dict[str, np.ndarray] = {}
        self._sparse_counts: dict[str, list[int]] = {}
        self._sparse_names_per_frame: tuple[str, ...] | None = None
        self._sparse_attrs: dict[str, dict] = {}
        self._bulk_sparse: dict[str, SparseSource] = {}
        self._imu_last_t: int | None = None
        self._splits: dict[str, np.ndarray] = {}
        # Timestamps and per-frame poses are kept here and written once by close(): each small
        # HDF5 write through h5py costs a tenth of a millisecond or more, per frame and dataset.
        self._t_ns: list[int] = []
        self._frame_poses: dict[str, list[np.ndarray]] = {}
        self.encoder = chunk_encoder(compression)

        f = self._f
        f.attrs["format"] = FORMAT_NAME
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["dataset"] = dataset
        f.attrs["sequence"] = sequence
        f.attrs["created_with"] = f"depthbench {__version__}"
        f.attrs["source"] = source
        cam = f.create_group("camera")
        cam.attrs["model"] = "pinhole"
        cam.attrs["width"] = self.width
        cam.attrs["height"] = self.height
        cam.attrs["raw_model"] = raw_model
        cam.attrs["raw_params"] = json.dumps(raw_params or {}, sort_keys=True)
        if raw_camera is not None:
            cam.attrs[RAW_CAMERA_ATTR] = camera_to_json(raw_camera)
        cam.create_dataset("K", data=K)
        cam.create_dataset("T_body_cam", data=T_bc)
        frames = f.create_group("frames")
        frames.create_dataset("t_ns", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(4096,))
        shape = (self.height, self.width, self.channels)
        self._image_ds = frames.create_dataset(
            "image", shape=(0, *shape), maxshape=(None, *shape), dtype=np.uint8, chunks=(1, *shape),
            **compression_options(compression, np.uint8),
        )
        self._depth_ds: h5py.Dataset | None = None
        f.create_group("poses")
        f.create_group("sparse")
        f.create_group("splits")

    # -- frames -----------------------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return self._n

    def declare_pose_source(self, name: str, *, metric: bool, description: str = "") -> None:
        """Set the attributes of a pose source (``metric``: poses in metres, not up to scale)."""
        self._pose_attrs[name] = {"metric": bool(metric), "description": description}

    def declare_sparse_source(self, name: str, *, gt_derived: bool, description: str = "") -> None:
        """Set the attributes of a sparse source (``gt_derived``: points sampled from GT depth)."""
        self._sparse_attrs[name] = {"gt_derived": bool(gt_derived), "description": description}

    @_writes
    def add_frame(
        self,
        t_ns: int,
        image: np.ndarray,
        *,
        depth_m: np.ndarray | None = None,
        poses: dict[str, np.ndarray] | None = None,
        sparse: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
        image_chunk: bytes | None = None,
        depth_chunk: bytes | None = None,
    ) -> int:
        """Append a frame and return its index.

        Args:
            t_ns: timestamp in nanoseconds; must be greater than the previous frame's.
            image: (H, W, C) or, for C = 1, (H, W) uint8.
            depth_m: (H, W) float32 metres z-depth, 0 = invalid; give it for every frame or none.
            poses: source name -> (4, 4) T_world_cam; the same names for every frame.
            sparse: source name -> (uv (M, 2) px, depth_m (M,) metres) for this frame.
            image_chunk, depth_chunk: ``self.encoder.encode(image)`` (``(depth_m)``) if already
                computed (by a worker process); stored as the frame's chunk instead of encoding
                the array again.
        """
        self._check_open()
        t_ns = int(t_ns)
        if self._last_t is not None and t_ns <= self._last_t:
            raise ShapeError(f"frame {self._n}: t_ns {t_ns} is not greater than the previous {self._last_t}")
        image = np.asarray(image)
        if image.ndim == 2:
            image = image[..., None]
        check_shape("image", image, [self.height, self.width, self.channels])
        if image.dtype != np.uint8:
            raise ShapeError(f"image: expected uint8, got {image.dtype}")
        has_depth = depth_m is not None
        if self._has_depth is None:
            self._has_depth = has_depth
            if has_depth:
                shape = (self.height, self.width)
                self._depth_ds = self._f["frames"].create_dataset(
                    "depth", shape=(0, *shape), maxshape=(None, *shape), dtype=np.float32,
                    chunks=(1, *shape), **compression_options(self.compression, np.float32),
                )
        elif self._has_depth != has_depth:
            raise ShapeError(f"frame {self._n}: depth given for some frames but not others")
        names = tuple(sorted(poses or {}))
        if self._frame_pose_names is None:
            if any(name in self._bulk_poses for name in names):
                raise ShapeError(f"frame {self._n}: pose sources {names}: one is already stored by set_poses")
            self._frame_pose_names = names
            self._frame_poses = {name: [] for name in names}
        elif names != self._frame_pose_names:
            raise ShapeError(f"frame {self._n}: pose sources {names} differ from the first frame's "
                             f"{self._frame_pose_names}")
        checked = {name: _check_pose(f"poses[{name!r}]", poses[name]) for name in names}
        if has_depth:
            depth_m = np.asarray(depth_m, dtype=np.float32)
            check_shape("depth_m", depth_m, [self.height, self.width])
        i = self._n
        self._store(self._image_ds, i, image, image_chunk)
        if has_depth:
            self._store(self._depth_ds, i, depth_m, depth_chunk)
        self._add_sparse(i, sparse or {})
        for name in names:
            self._frame_poses[name].append(checked[name])
        self._t_ns.append(t_ns)
        self._n = i + 1
        self._last_t = t_ns
        return i

    def _store(self, ds: h5py.Dataset, i: int, array: np.ndarray, chunk: bytes | None) -> None:
        """Write frame ``i`` of a per-frame dataset (one chunk per frame)."""
        if self.encoder is None:  # lzf: through HDF5's filter pipeline
            ds.resize((i + 1, *ds.shape[1:]))
            ds[i] = array
            return
        _store_chunk(ds, i, self.encoder.encode(array) if chunk is None else chunk)

    def _add_sparse(self, i: int, sparse: dict) -> None:
        names = tuple(sorted(sparse))
        if self._sparse_names_per_frame is None:
            self._sparse_names_per_frame = names
            for name in names:
                if name in self._bulk_sparse:
                    raise ShapeError(f"sparse source {name!r} is already stored")
                g = self._f["sparse"].create_group(name)
                g.create_dataset("uv", shape=(0, 2), maxshape=(None, 2), dtype=np.float32, chunks=(4096, 2))
                g.create_dataset("depth_m", shape=(0,), maxshape=(None,), dtype=np.float32, chunks=(4096,))
                self._sparse_counts[name] = []
        elif names != self._sparse_names_per_frame:
            raise ShapeError(f"frame {i}: sparse sources {names} differ from the first frame's "
                             f"{self._sparse_names_per_frame}")
        for name in names:
            uv, depth = sparse[name]
            uv = np.asarray(uv, dtype=np.float32).reshape(-1, 2) if len(uv) == 0 else np.asarray(uv, np.float32)
            depth = np.asarray(depth, dtype=np.float32).reshape(-1)
            m = check_shape(f"sparse[{name!r}].uv", uv, ["M", 2])["M"]
            if depth.shape[0] != m:
                raise ShapeError(f"sparse[{name!r}]: {m} uv rows but {depth.shape[0]} depths")
            g = self._f["sparse"][name]
            start = g["uv"].shape[0]
            g["uv"].resize((start + m, 2))
            g["uv"][start:] = uv
            g["depth_m"].resize((start + m,))
            g["depth_m"][start:] = depth
            self._sparse_counts[name].append(m)

    # -- whole-sequence data ----------------------------------------------------------------
    def set_poses(self, name: str, T_world_cam: np.ndarray, *, metric: bool, description: str = "") -> None:
        """Store a whole pose source at once, (N, 4, 4) T_world_cam for the N frames written.

        Checked against the frame count when the file is closed.
        """
        self._check_open()
        T = np.asarray(T_world_cam, dtype=np.float64)
        check_shape(f"poses[{name!r}]", T, ["N", 4, 4])
        if name in self._bulk_poses or name in (self._frame_pose_names or ()):
            raise ShapeError(f"pose source {name!r} is already stored")
        self._bulk_poses[name] = T
        self.declare_pose_source(name, metric=metric, description=description)

    def set_sparse(self, name: str, source: SparseSource) -> None:
        """Store a whole sparse source at once (its offsets cover the N frames written).

        Checked against the frame count when the file is closed.
        """
        self._check_open()
        source.check(name)
        if name in self._bulk_sparse or name in self._sparse_counts:
            raise ShapeError(f"sparse source {name!r} is already stored (choose another name)")
        self._bulk_sparse[name] = source
        self.declare_sparse_source(name, gt_derived=source.gt_derived, description=source.description)

    @_writes
    def add_imu(self, t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> None:
        """Append IMU samples: t_ns (K,) int64 ns, gyro (K, 3) rad/s, accel (K, 3) m/s^2, body frame."""
        self._check_open()
        t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        k = t_ns.shape[0]
        gyro = np.asarray(gyro, dtype=np.float64)
        accel = np.asarray(accel, dtype=np.float64)
        check_shape("gyro", gyro, [k, 3])
        check_shape("accel", accel, [k, 3])
        if k == 0:
            return
        if np.any(np.diff(t_ns) <= 0) or (self._imu_last_t is not None and t_ns[0] <= self._imu_last_t):
            raise ShapeError("imu t_ns must be strictly increasing")
        if "imu" not in self._f:
            g = self._f.create_group("imu")
            g.create_dataset("t_ns", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(8192,))
            for name in ("gyro", "accel"):
                g.create_dataset(name, shape=(0, 3), maxshape=(None, 3), dtype=np.float64, chunks=(8192, 3))
        g = self._f["imu"]
        start = g["t_ns"].shape[0]
        for name, data in (("t_ns", t_ns), ("gyro", gyro), ("accel", accel)):
            g[name].resize((start + k, *data.shape[1:]))
            g[name][start:] = data
        self._imu_last_t = int(t_ns[-1])

    def add_split(self, name: str, indices: Iterable[int]) -> None:
        """Store a named list of frame indices (e.g. the evaluation frames); checked on close."""
        self._check_open()
        self._splits[name] = np.asarray(list(indices), dtype=np.int64)

    @_writes
    def set_attr(self, key: str, value: Any) -> None:
        """Add an extra root attribute (documented per adapter)."""
        self._check_open()
        self._f.attrs[key] = value

    # -- finishing ---------------------------------------------------------------------------
    def close(self) -> Path:
        """Finish the file, check it, and rename ``.partial`` to the final name."""
        self._check_open()
        try:
            with self._writing():
                self._finish()
                self._f.flush()  # a full disk shows here, while the file can still be closed cleanly
            self._closed = True  # never close twice: HDF5 may crash closing a file whose close failed
            with self._writing():
                self._f.close()
            from depthbench.datasets.validate import validate_file

            problems = validate_file(self.partial, read_images=False)  # every image was just written
            if problems:
                raise FormatError(self.path, "written file is invalid: " + "; ".join(problems[:5]))
            try:
                os.replace(self.partial, self.path)
            except OSError as exc:
                raise output_error(self.path, exc) from None
        except BaseException:
            self.abort()
            raise
        return self.path

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        """Turn a refused HDF5 write (disk full, I/O error) into one OutputError naming the output."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            code = _write_errno(exc)
            if isinstance(exc, RuntimeError) and code is None:
                raise
            self._fail()
            raise output_error(self.path, OSError(code, os.strerror(code)) if code else exc) from None

    def _fail(self) -> None:
        """After a failed write: free the partial file's disk space, close it once, delete it.

        Truncating first gives HDF5 room to write its last metadata, so that the close succeeds
        instead of failing again (a second failed close can crash the process).
        """
        if not self._closed:
            self._closed = True
            with contextlib.suppress(OSError):
                os.truncate(self.partial, 0)
            with contextlib.suppress(Exception):
                self._f.close()
        with contextlib.suppress(OSError):
            self.partial.unlink()

    def _finish(self) -> None:
        n = self._n
        if n == 0:
            raise FormatError(self.path, "no frames were written (empty sequence)")
        t_ds = self._f["frames"]["t_ns"]
        t_ds.resize((n,))
        t_ds[:] = np.asarray(self._t_ns, dtype=np.int64)
        for name, rows in self._frame_poses.items():
            self._f["poses"].create_dataset(name, data=np.stack(rows), maxshape=(None, 4, 4), chunks=(1024, 4, 4))
        for name, T in self._bulk_poses.items():
            if T.shape[0] != n:
                raise ShapeError(f"poses[{name!r}]: {T.shape[0]} poses for {n} frames")
            self._f["poses"].create_dataset(name, data=T, chunks=(min(n, 1024), 4, 4))
        for name in self._f["poses"]:
            attrs = self._pose_attrs.get(name, {"metric": name == "gt", "description": ""})
            self._f["poses"][name].attrs["metric"] = attrs["metric"]
            self._f["poses"][name].attrs["description"] = attrs["description"]
        for name, counts in self._sparse_counts.items():
            offsets = np.zeros(n + 1, dtype=np.int64)
            offsets[1:] = np.cumsum(counts)
            self._f["sparse"][name].create_dataset("offsets", data=offsets)
        for name, src in self._bulk_sparse.items():
            if src.num_frames != n:
                raise ShapeError(f"sparse[{name!r}]: offsets cover {src.num_frames} frames, the file has {n}")
            _write_sparse_group(self._f["sparse"], name, src)
        for name in self._f["sparse"]:
            attrs = self._sparse_attrs.get(name, {"gt_derived": default_gt_derived(name), "description": ""})
            self._f["sparse"][name].attrs["gt_derived"] = attrs["gt_derived"]
            self._f["sparse"][name].attrs["description"] = attrs["description"]
        for name, idx in self._splits.items():
            if idx.size and (idx.min() < 0 or idx.max() >= n):
                raise ShapeError(f"split {name!r}: indices outside [0, {n})")
            self._f["splits"].create_dataset(name, data=idx)

    def abort(self) -> None:
        """Close and delete the partial file (called automatically on an exception)."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):
                self._f.close()
        with contextlib.suppress(OSError):
            self.partial.unlink()

    def _check_open(self) -> None:
        if self._closed:
            raise FormatError(self.path, "writer is already closed")

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def add_pose_source(path: str | os.PathLike, name: str, T_world_cam: np.ndarray, *, metric: bool,
                    description: str, replace: bool = False) -> Path:
    """Add ``/poses/<name>`` to an existing sequence file without reconverting it (a pose-only
    :func:`add_sources`: copied, changed, validated, renamed).

    Args:
        T_world_cam: (N, 4, 4) float64 camera-to-world poses, one per frame, finite.
        replace: replace an existing source of that name (else it is an error); ``gt`` is never
            replaced.
    """
    path = Path(path)
    if name == GT_POSE_SOURCE:
        raise FormatError(path, f"pose source {GT_POSE_SOURCE!r} is reserved for the dataset's ground truth")
    seq = Sequence(path)
    exists = name in seq.pose_sources
    seq.close()
    if exists and not replace:
        raise FormatError(path, f"already has a pose source {name!r} (--force replaces it)")
    return add_sources(path, poses={name: (T_world_cam, metric, description)}, replace=replace)


class Sequence:
    """Lazy reader of one sequence file.

    Metadata (attributes, K, timestamps, names) is read once when the object is made; frame data
    is read on demand. The HDF5 handle is opened on first use in each process, so a
    ``Sequence`` may be passed to DataLoader workers (it pickles without its handle).

    Raises :class:`~depthbench.core.errors.FormatError` if the file is not a depthbench sequence
    of a supported version.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._h5: h5py.File | None = None
        self._pid: int | None = None
        self._pose_cache: dict[str, np.ndarray] = {}
        self._offset_cache: dict[str, np.ndarray] = {}
        from depthbench.datasets.validate import attr_text, structure_problems

        f = self._file
        attrs = f.attrs
        problems = self._guard("the file", lambda: structure_problems(f, self.path.stat().st_size))
        if problems:
            fmt = attr_text(attrs, "format")
            if fmt != FORMAT_NAME:
                shown = fmt if fmt is not None else _plain(attrs.get("format"))
                raise FormatError(self.path, f"not a depthbench sequence (root attribute format is {shown!r}, "
                                             f"expected {FORMAT_NAME!r})")
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise FormatError(self.path, f"{problems[0]}{more}; 'depthbench validate' lists every problem")

        def metadata():
            cam = f["camera"]
            self.dataset: str = attr_text(attrs, "dataset", "")
            self.sequence: str = attr_text(attrs, "sequence", "")
            self.source: str = attr_text(attrs, "source", "")
            self.K: np.ndarray = f["camera/K"][()]
            self.T_body_cam: np.ndarray = f["camera/T_body_cam"][()]
            self.raw_model: str = attr_text(cam.attrs, "raw_model", "pinhole")
            self.raw_params: dict = json.loads(attr_text(cam.attrs, "raw_params", "") or "{}")
            self.t_ns: np.ndarray = f["frames/t_ns"][()]
            n, h, w, c = f["frames/image"].shape
            self.num_frames, self.height, self.width, self.channels = int(n), int(h), int(w), int(c)
            self.has_depth: bool = "frames/depth" in f
            self.pose_sources: list[str] = sorted(f["poses"]) if "poses" in f else []
            self.sparse_sources: list[str] = sorted(f["sparse"]) if "sparse" in f else []
            self.splits: list[str] = sorted(f["splits"]) if "splits" in f else []
            self.imu_samples: int = int(f["imu/t_ns"].shape[0]) if "imu/t_ns" in f else 0

        self._guard("metadata", metadata)

    def _guard(self, what: str, read):
        """``read()``, with a damaged object or chunk turned into one FormatError naming the file."""
        try:
            return read()
        except FormatError:
            raise
        except _READ_ERRORS as exc:
            detail = " ".join(str(exc).split())[:120]
            raise FormatError(self.path, f"{what} cannot be read ({type(exc).__name__}: {detail}); "
                                         "'depthbench validate' checks the whole file") from None

    # -- handle management --------------------------------------------------------------------
    @property
    def _file(self) -> h5py.File:
        pid = os.getpid()
        if self._h5 is None or self._pid != pid:
            try:
                self._h5 = h5py.File(self.path, "r")
            except FileNotFoundError:
                raise FormatError(self.path, "no such file") from None
            except OSError as exc:
                raise FormatError(self.path, f"cannot open as HDF5 ({exc})") from None
            self._pid = pid
        return self._h5

    def close(self) -> None:
        """Close the file handle (it is reopened on the next read)."""
        if self._h5 is not None and self._pid == os.getpid():
            self._h5.close()
        self._h5 = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_h5"] = None
        state["_pid"] = None
        return state

    def __enter__(self) -> Sequence:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __len__(self) -> int:
        return self.num_frames

    def __repr__(self) -> str:
        return (f"Sequence({str(self.path)!r}, {self.dataset}/{self.sequence}, {self.num_frames} frames "
                f"{self.height}x{self.width}x{self.channels})")

    # -- frame data ---------------------------------------------------------------------------
    def _indices(self, indices: int | TypingSequence[int] | np.ndarray) -> np.ndarray:
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_frames):
            raise FormatError(self.path, f"frame index out of range [0, {self.num_frames}): {idx.tolist()}")
        return idx

    def _read_rows(self, name: str, indices) -> np.ndarray:
        ds = self._file[name]
        idx = self._indices(indices)
        out = np.empty((idx.size, *ds.shape[1:]), dtype=ds.dtype)
        for k, i in enumerate(idx):
            self._guard(f"/{name} frame {int(i)}", lambda i=i, k=k: ds.read_direct(out, np.s_[i], np.s_[k]))
        return out

    def read_images(self, indices) -> np.ndarray:
        """Images of the given frames: (n, H, W, C) uint8."""
        return self._read_rows("frames/image", indices)

    def read_depth(self, indices) -> np.ndarray:
        """GT depth of the given frames: (n, H, W) float32 metres, 0 = invalid."""
        if not self.has_depth:
            raise FormatError(self.path, "has no GT depth (/frames/depth)")
        return self._read_rows("frames/depth", indices)

    def image(self, i: int) -> np.ndarray:
        """(H, W, C) uint8 image of frame ``i``."""
        return self.read_images([i])[0]

    def depth_m(self, i: int) -> np.ndarray:
        """(H, W) float32 GT depth of frame ``i`` in metres, 0 = invalid."""
        return self.read_depth([i])[0]

    def poses(self, name: str) -> np.ndarray:
        """(N, 4, 4) float64 T_world_cam of pose source ``name`` (cached)."""
        if name not in self.pose_sources:
            known = ", ".join(self.pose_sources) or "none"
            raise FormatError(self.path, f"no pose source {name!r}; available: {known}")
        if name not in self._pose_cache:
            self._pose_cache[name] = self._guard(f"/poses/{name}", lambda: self._file["poses"][name][()])
        return self._pose_cache[name]

    def pose_info(self, name: str) -> dict:
        """Attributes of a pose source: ``{"metric": bool, "description": str}``."""
        self.poses(name)
        attrs = self._file["poses"][name].attrs
        return {"metric": bool(attrs.get("metric", False)), "description": str(attrs.get("description", ""))}

    def _check_sparse(self, name: str) -> None:
        if name not in self.sparse_sources:
            known = ", ".join(self.sparse_sources) or "none"
            raise FormatError(self.path, f"no sparse source {name!r}; available: {known}")

    def sparse_info(self, name: str) -> dict:
        """Attributes of a sparse source: ``{"gt_derived": bool, "description": str}``.

        Files written before these attributes existed get ``gt_derived`` from the name (``gt-sample*``)
        and an empty description.
        """
        from depthbench.datasets.validate import attr_text

        self._check_sparse(name)
        attrs = self._file["sparse"][name].attrs
        gt = attrs.get("gt_derived")
        return {"gt_derived": default_gt_derived(name) if gt is None else bool(gt),
                "description": attr_text(attrs, "description", "")}

    def sparse_offsets(self, name: str) -> np.ndarray:
        """(N + 1,) int64 row offsets of a sparse source (frame ``i`` owns ``offsets[i]:offsets[i+1]``)."""
        self._check_sparse(name)
        if name not in self._offset_cache:
            self._offset_cache[name] = self._guard(f"/sparse/{name}/offsets",
                                                   lambda: self._file["sparse"][name]["offsets"][()])
        return self._offset_cache[name]

    def sparse_source(self, name: str) -> SparseSource:
        """A whole sparse source (every frame's points, offsets and attributes)."""
        offsets = self.sparse_offsets(name)
        g = self._file["sparse"][name]
        info = self.sparse_info(name)
        uv, depth = self._guard(f"/sparse/{name}", lambda: (g["uv"][()], g["depth_m"][()]))
        return SparseSource(uv, depth, offsets, info["gt_derived"], info["description"])

    def raw_camera(self):
        """The raw (native) camera model the stored images were made from, or None if the file
        does not record it (written before :data:`RAW_CAMERA_ATTR` existed)."""
        from depthbench.datasets.validate import attr_text

        attrs = self._file["camera"].attrs
        if RAW_CAMERA_ATTR not in attrs:
            return None
        return camera_from_json(attr_text(attrs, RAW_CAMERA_ATTR, ""), self.path)

    def sparse(self, name: str, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Sparse points of frame ``i``: uv (M, 2) float32 pixels, depth_m (M,) float32 metres."""
        self._check_sparse(name)
        self._indices([i])
        g = self._file["sparse"][name]
        a, b = (int(v) for v in self.sparse_offsets(name)[i : i + 2])
        if not 0 <= a <= b <= g["depth_m"].shape[0]:
            raise FormatError(self.path, f"/sparse/{name}/offsets: rows {a}..{b} of frame {i} are out of order or "
                                         f"outside the {g['depth_m'].shape[0]} points")
        return self._guard(f"/sparse/{name} frame {i}", lambda: (g["uv"][a:b], g["depth_m"][a:b]))

    def imu(self) -> ImuData:
        """All IMU samples (body frame)."""
        if "imu" not in self._file:
            raise FormatError(self.path, "has no IMU data (/imu)")
        g = self._file["imu"]
        return self._guard("/imu", lambda: ImuData(g["t_ns"][()], g["gyro"][()], g["accel"][()]))

    def split(self, name: str) -> np.ndarray:
        """(n,) int64 frame indices of the named split."""
        if name not in self.splits:
            raise FormatError(self.path, f"no split {name!r}; available: {', '.join(self.splits) or 'none'}")
        return self._guard(f"/splits/{name}", lambda: self._file["splits"][name][()])

    def frame(self, i: int, *, pose_sources: TypingSequence[str] | None = None, with_depth: bool = True) -> Frame:
        """Frame ``i`` with its poses (all sources unless ``pose_sources`` is given)."""
        names = self.pose_sources if pose_sources is None else list(pose_sources)
        return Frame(
            index=int(i),
            t_ns=int(self.t_ns[i]),
            image=self.image(i),
            depth_m=self.depth_m(i) if (with_depth and self.has_depth) else None,
            K=self.K.copy(),
            T_world_cam={name: self.poses(name)[i] for name in names},
        )

    def snippet_centres(self, offsets: TypingSequence[int] = (-1, 0, 1),
                        candidates: np.ndarray | None = None) -> np.ndarray:
        """Frame indices ``i`` (from ``candidates``, default all) for which every i + offset exists."""
        idx = np.arange(self.num_frames) if candidates is None else np.asarray(candidates, dtype=np.int64)
        lo, hi = min(offsets), max(offsets)
        return idx[(idx + lo >= 0) & (idx + hi < self.num_frames)]

    def snippet(
        self,
        i: int,
        offsets: TypingSequence[int] = (-1, 0, 1),
        *,
        pose_source: str | None = None,
        sparse_source: str | None = None,
        with_depth: bool = False,
        with_images: bool = True,
    ) -> Snippet:
        """The frames ``i + offsets`` with poses of ``pose_source`` and the target's extras
        (``with_images=False``: without reading the images, for a reader that keeps them)."""
        offsets_arr = np.asarray(offsets, dtype=np.int64)
        if 0 not in offsets_arr:
            raise ShapeError(f"snippet offsets must contain 0, got {list(offsets)}")
        idx = self._indices(int(i) + offsets_arr)
        uv = depth_sparse = None
        if sparse_source is not None:
            uv, depth_sparse = self.sparse(sparse_source, int(i))
        return Snippet(
            index=int(i),
            offsets=offsets_arr,
            ref=int(np.flatnonzero(offsets_arr == 0)[0]),
            t_ns=self.t_ns[idx],
            images=self.read_images(idx) if with_images else None,
            K=self.K.copy(),
            T_world_cam=None if pose_source is None else self.poses(pose_source)[idx],
            pose_source=pose_source,
            depth_m=self.depth_m(int(i)) if (with_depth and self.has_depth) else None,
            sparse_uv=uv,
            sparse_depth_m=depth_sparse,
        )

    def info(self) -> dict:
        """The summary printed by ``depthbench inspect`` (JSON-serialisable)."""
        return {
            "dataset": self.dataset,
            "sequence": self.sequence,
            "num_frames": self.num_frames,
            "height": self.height,
            "width": self.width,
            "channels": self.channels,
            "K": self.K.tolist(),
            "has_depth": self.has_depth,
            "pose_sources": self.pose_sources,
            "sparse_sources": self.sparse_sources,
            "imu_samples": self.imu_samples,
            "splits": self.splits,
        }



# ----------------------------------------------------------------------------------------------
# Adding sources to a finished file
# ----------------------------------------------------------------------------------------------


def _write_sparse_group(parent: h5py.Group, name: str, src: SparseSource) -> None:
    g = parent.create_group(name)
    m = int(len(src.depth_m))
    rows = {"chunks": True} if m else {}
    g.create_dataset("uv", data=np.asarray(src.uv, np.float32).reshape(m, 2), **rows)
    g.create_dataset("depth_m", data=np.asarray(src.depth_m, np.float32).reshape(m), **rows)
    g.create_dataset("offsets", data=np.asarray(src.offsets, np.int64))
    g.attrs["gt_derived"] = bool(src.gt_derived)
    g.attrs["description"] = src.description


def add_sources(path: str | os.PathLike, *, poses: dict[str, tuple[np.ndarray, bool, str]] | None = None,
                sparse: dict[str, SparseSource] | None = None, replace: bool = False, note: str = "",
                allow_gt: bool = False) -> Path:
    """Rewrite a sequence file with more pose and / or sparse sources, atomically.

    The file is copied to ``<path>.partial``, the sources are written into the copy, the copy is
    checked with ``validate_file`` and only then renamed over ``path``; on any error the original
    is untouched and the partial copy deleted.

    Args:
        path: an existing, valid sequence file.
        poses: name -> ``(T_world_cam (N, 4, 4) float64, metric, description)`` covering every frame.
        sparse: name -> :class:`SparseSource` whose offsets cover every frame.
        replace: replace sources of the same name (otherwise an existing name is an error).
        note: appended to the root ``source`` attribute (how the sources were made).
        allow_gt: allow a pose source named ``gt`` (reserved for ground truth).
    Returns:
        ``path``.
    Raises:
        FormatError / ShapeError: the file is not a valid sequence, a name exists (without
            ``replace``) or is reserved, or a source does not cover the file's frames.
    """
    import shutil

    from depthbench.datasets.validate import validate_file

    path = Path(path)
    seq = Sequence(path)  # refuses non-sequences and unknown versions
    n = seq.num_frames
    seq.close()
    poses, sparse = dict(poses or {}), dict(sparse or {})
    for name in poses:
        if name == GT_POSE_SOURCE and not allow_gt:
            raise FormatError(path, "pose source name 'gt' is reserved for ground truth; choose another name")
        if name in seq.pose_sources and not replace:
            raise FormatError(path, f"already has a pose source {name!r} (replace it explicitly, or choose "
                                    "another name)")
    for name in sparse:
        if name in seq.sparse_sources and not replace:
            raise FormatError(path, f"already has a sparse source {name!r} (replace it explicitly, or choose "
                                    "another name)")
    for name, (T, _, _) in poses.items():
        T = np.asarray(T, dtype=np.float64)
        check_shape(f"poses[{name!r}]", T, [n, 4, 4])
        if not np.isfinite(T).all():
            raise ShapeError(f"poses[{name!r}]: not finite")
    for name, src in sparse.items():
        src.check(name)
        if src.num_frames != n:
            raise ShapeError(f"sparse[{name!r}]: offsets cover {src.num_frames} frames, the file has {n}")
    partial = partial_name(path)
    try:
        shutil.copyfile(path, partial)
        with h5py.File(partial, "r+") as f:
            for name, (T, metric, description) in poses.items():
                g = f.require_group("poses")
                if name in g:
                    del g[name]
                ds = g.create_dataset(name, data=np.asarray(T, np.float64), chunks=(min(n, 1024), 4, 4))
                ds.attrs["metric"] = bool(metric)
                ds.attrs["description"] = description
            for name, src in sparse.items():
                g = f.require_group("sparse")
                if name in g:
                    del g[name]
                _write_sparse_group(g, name, src)
            if note:
                f.attrs["source"] = f"{f.attrs.get('source', '')}; {note}".lstrip("; ")
        problems = validate_file(partial)
        if problems:
            raise FormatError(path, "the rewritten file would be invalid: " + "; ".join(problems[:5]))
        os.replace(partial, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            partial.unlink()
        code = _write_errno(exc) if isinstance(exc, (OSError, RuntimeError)) else None
        if code in OUTPUT_ERRNOS:  # a full disk or a read-only folder: one line naming the file
            raise output_error(path, OSError(code, os.strerror(code))) from None
        raise
    return path
