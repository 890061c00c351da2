"""The adapter contract and the one conversion driver every adapter shares.

An adapter knows a dataset's native layout and nothing else::

    class MyAdapter(Adapter):
        name = "mydata"
        def discover(self, src) -> list[SourceSequence]: ...     # what sequences are under src
        def open(self, source, options) -> NativeSequence: ...   # timestamps, poses, camera, loaders

The driver (:func:`convert`) does the rest identically for every dataset: ``--stride``,
``--poses`` imports, dropping and counting frames that a pose source does not cover, the image
pipeline (undistort to pinhole, resize to ``--size`` with K updated), ``--sparse`` imports of
SLAM points matched to the kept frames, the per-frame work in parallel with ``--workers``
(decoding, GT depth, sparse points, compression), the progress bar, atomic writing and the
one-line summary.

It also holds what every adapter's readers share: :func:`rigid_transform` (one tolerance,
:data:`RIGID_TOL`, for every calibration extrinsic), :func:`load_yaml` (YAML mappings that
remember the line of each key, for messages naming file and line), and the checks that run on a
native sequence before any frame is decoded (IMU finite and increasing).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext, redirect_stderr
from dataclasses import dataclass, field, replace
from functools import partial
from itertools import islice
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from depthbench.core.errors import InputError, ShapeError
from depthbench.datasets.format import (
    DEFAULT_COMPRESSION,
    GT_POSE_SOURCE,
    MAX_IMAGE_SIDE_PX,
    MAX_RAW_SIDE_PX,
    ImuData,
    SequenceWriter,
    sequence_path,
)
from depthbench.datasets.posefiles import check_source_name, parse_source_arg, poses_at_times, read_trajectory
from depthbench.datasets.sparsefiles import DEFAULT_TOLERANCE_NS, import_sparse
from depthbench.geometry.cameras import PinholeCamera, resize_intrinsics
from depthbench.geometry.undistort import UndistortMap, pinhole_target

__all__ = [
    "Adapter",
    "PrepareOptions",
    "SourceSequence",
    "PoseSource",
    "NativeSequence",
    "ImagePipeline",
    "ConversionReport",
    "convert",
    "find_sequences",
    "parse_size",
    "parse_pose_arg",
    "import_pose_source",
    "refuse_existing",
    "RIGID_TOL",
    "MAX_RAW_SIDE_PX",
    "check_image_size",
    "rigid_transform",
    "orthonormalise",
    "load_yaml",
    "YamlMapping",
    "check_imu",
    "check_source_name",
]

#: How far a calibration's rotation block may be from a rotation (max |RᵀR − I| and |det R − 1|),
#: and its last row from (0, 0, 0, 1), before the file is refused. Calibrations print 5 to 9
#: digits (their error is about 1e-5), so every real file passes, while a scale (2·I), a shear or
#: a reflection does not. Accepted matrices are re-orthonormalised (:func:`orthonormalise`).
RIGID_TOL = 1e-3


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"HxW"`` (e.g. ``"256x384"``) into (height, width), each 1 to MAX_IMAGE_SIDE_PX."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(None, f"--size must be HxW, e.g. 256x384, got {text!r}") from None
    if h <= 0 or w <= 0:
        raise InputError(None, f"--size must be positive, got {text!r}")
    if h > MAX_IMAGE_SIDE_PX or w > MAX_IMAGE_SIDE_PX:
        raise InputError(None, f"--size {h}x{w}: each side must be at most {MAX_IMAGE_SIDE_PX} pixels "
                               f"(a {h}x{w} RGB frame alone is {h * w * 3 / 2**30:.1f} GiB)")
    return h, w


def check_image_size(width, height, path, field: str, *, line: int | None = None) -> tuple[int, int]:
    """A native image size from a calibration file as (width, height): integers 1 to MAX_RAW_SIDE_PX."""
    try:
        w, h = int(width), int(height)
        exact = w == width and h == height
    except (TypeError, ValueError, OverflowError):
        exact = False
    if not exact or not (1 <= w <= MAX_RAW_SIDE_PX and 1 <= h <= MAX_RAW_SIDE_PX):
        raise InputError(path, f"{field}: expected an image size of 1 to {MAX_RAW_SIDE_PX} pixels per side, got "
                               f"{width!r} x {height!r}", line=line)
    return w, h


def orthonormalise(T: np.ndarray) -> np.ndarray:
    """The nearest rigid transform (SVD projection of the rotation block) of a printed 4 x 4."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = T[:3, 3]
    return out


def rigid_transform(T, path, field: str, *, line: int | None = None) -> np.ndarray:
    """A calibration extrinsic read from a file: checked against :data:`RIGID_TOL`, re-orthonormalised.

    Args:
        T: 16 numbers or a (4, 4) array (``T_a_b``).
        path, field, line: where it was read (named in the error).
    Raises:
        InputError: not 16 finite numbers, or not a rigid transform within the tolerance.
    """
    try:
        M = np.asarray(T, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise InputError(path, f"{field}: expected a 4x4 matrix (16 numbers)", line=line) from None
    if not np.isfinite(M).all():
        raise InputError(path, f"{field}: non-finite value in the 4x4 matrix", line=line)
    R = M[:3, :3]
    with np.errstate(over="ignore", invalid="ignore"):  # huge entries give inf: not a rotation
        ortho = float(np.abs(R.T @ R - np.eye(3)).max())
        det = float(np.linalg.det(R))
    if ortho > RIGID_TOL or abs(det - 1.0) > RIGID_TOL:
        raise InputError(path, f"{field} is not a rigid transform: |R^T R - I| = {ortho:.3g}, det R = {det:.4g} "
                               f"(a rotation needs both within {RIGID_TOL:g} of 0 and 1)", line=line)
    if np.abs(M[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOL:
        raise InputError(path, f"{field}: the last row must be 0 0 0 1, got {M[3].tolist()}", line=line)
    return orthonormalise(M)


class YamlMapping(dict):
    """A YAML mapping read by :func:`load_yaml`; :meth:`line` gives the line of a top-level key."""

    def __init__(self, data: dict, lines: dict[str, int]):
        super().__init__(data)
        self.lines = lines

    def line(self, key: str) -> int | None:
        return self.lines.get(key)


def load_yaml(text: str, path, *, loader=yaml.SafeLoader, what: str = "YAML") -> YamlMapping:
    """Parse a YAML mapping (safely: ``loader`` must be a SafeLoader), keeping each key's line.

    Every failure is an InputError naming the file and, where known, the line: invalid YAML,
    values PyYAML cannot construct (e.g. the date 2001-02-30), nesting too deep, a non-mapping.
    """
    parser = None
    try:
        parser = loader(text)  # the reader refuses control characters here already
        node = parser.get_single_node()
        data = parser.construct_document(node) if node is not None else None
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow: named with its line
        line = text[: exc.position].count("\n") + 1 if isinstance(exc.position, int) else None
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        raise InputError(path, f"not valid {what} (character {char!r} is not allowed)", line=line) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())[:100]
        raise InputError(path, f"not valid {what} ({problem})", line=None if mark is None else mark.line + 1) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise InputError(path, f"not valid {what} (a value cannot be read: {' '.join(str(exc).split())[:80]})") \
            from None
    finally:
        if parser is not None:
            parser.dispose()
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise InputError(path, f"expected a mapping of keys at the top level, got {got}")
    lines = {}
    for key_node, _ in node.value:
        if isinstance(key_node, yaml.ScalarNode):
            lines.setdefault(str(key_node.value), key_node.start_mark.line + 1)
    return YamlMapping(data, lines)


@dataclass(frozen=True)
class PrepareOptions:
    """Options of ``depthbench prepare`` common to every adapter.

    Attributes:
        size: (height, width) of the stored images; None keeps the undistorted native size
            (adapters may set their own default, e.g. EuRoC 256x384 as the paper).
        stride: keep every ``stride``-th frame.
        poses: ``FILE[:NAME]`` trajectory imports (TUM / EuRoC / VINS-Mono / ADVIO CSV), each
            stored as ``/poses/NAME`` (default name ``imported``), metric; ``{sequence}`` in FILE
            is replaced by each sequence's name (one file per sequence).
        workers: workers decoding and undistorting frames (1 = in this process): threads of this
            process where the adapter's frame work allows (``NativeSequence.frames_in_threads``),
            else processes.
        sequences: names to convert (None: every sequence found).
        scale: metric scale factor for up-to-scale sources (COLMAP models, also as sparse sources).
        compression: chunk compression of the written file.
        force: overwrite an existing sequence file (else converting onto one is refused).
        sparse: ``SOURCE[:NAME]`` sparse-point imports (:mod:`depthbench.datasets.sparsefiles`),
            stored as ``/sparse/NAME`` (default ``imported``); ``{sequence}`` as in ``poses``.
        sparse_poses: the pose source world points are projected with (None: the only non-``gt``
            source, or ``gt`` if it is the only one).
        sparse_tolerance_ns: largest time difference between a point's observation and its frame.
        intrinsics: a camera file for adapters whose data carry no calibration (``folder``,
            ``tum-rgbd``); see :mod:`depthbench.datasets.calibration`.
    """

    size: tuple[int, int] | None = None
    stride: int = 1
    poses: tuple[str, ...] = ()
    workers: int = 1
    sequences: tuple[str, ...] | None = None
    scale: float | None = None
    compression: str = DEFAULT_COMPRESSION
    force: bool = False
    sparse: tuple[str, ...] = ()
    sparse_poses: str | None = None
    sparse_tolerance_ns: int = DEFAULT_TOLERANCE_NS
    intrinsics: str | None = None

    def __post_init__(self):
        if self.stride < 1:
            raise InputError(None, f"--stride must be >= 1, got {self.stride}")
        if self.workers < 1:
            raise InputError(None, f"--workers must be >= 1, got {self.workers}")
        if self.sparse_tolerance_ns < 0:
            raise InputError(None, f"--sparse-tolerance-ms must be >= 0, got {self.sparse_tolerance_ns / 1e6:g}")


@dataclass
class SourceSequence:
    """A sequence found under ``--src``: its name, where it is and in which native form."""

    name: str
    path: Path
    kind: str = ""
    info: dict = field(default_factory=dict)


@dataclass
class PoseSource:
    """A whole pose source for the frames of a :class:`NativeSequence`.

    Attributes:
        T_world_cam: (N, 4, 4) float64.
        valid: (N,) bool, False for frames the source does not cover (they are dropped).
        metric: True if the poses are in metres.
        description: stored in the file.
    """

    T_world_cam: np.ndarray
    valid: np.ndarray
    metric: bool
    description: str


@dataclass
class NativeSequence:
    """What an adapter reads from a native sequence before any frame data.

    Attributes:
        name: sequence name (file name of the output).
        t_ns: (N,) int64 frame timestamps (native order; must be strictly increasing after the
            adapter's own drops).
        refs: N picklable frame references handed to ``load_frame`` (e.g. file paths).
        load_frame: ``load_frame(ref) -> (image, depth_m or None)`` with the raw image (H, W[, C])
            uint8 of ``camera`` and, where the dataset has it, raw depth in metres (0 = invalid).
            Must be a picklable top-level function (it runs in worker processes).
        camera: the raw (possibly distorted) camera model.
        T_body_cam: (4, 4) camera-to-body extrinsic.
        channels: 1 or 3 channels stored.
        poses: name -> PoseSource (``gt`` first where the dataset has ground truth).
        imu: IMU samples or None.
        dropped: frames the adapter already dropped, by reason.
        notes: lines printed after the summary (fallbacks, conventions chosen).
        depth_renderer: optional ``f(T_world_cam (4,4), K (3,3), height, width) -> (H, W)``
            float32 GT depth for datasets whose GT comes from a point cloud (EuRoC), from the
            ``gt`` poses; run where the frame is processed (in a worker with ``--workers``), so
            it must be picklable.
        sparse: optional ``f(ref, image, depth_m) -> {name: (uv, depth_m)}`` per stored frame
            (``ref`` from ``refs``; image and depth as stored, after resizing), e.g. ScanNet's
            ``gt-sample-100``; like ``depth_renderer``, run where the frame is processed.
        sparse_info: name -> ``(gt_derived, description)`` of the sources ``sparse`` makes.
        raw_camera: the camera of the dataset's native images when ``camera`` is not it (ScanNet
            hands the pipeline colour already resized); stored so that pixel observations in the
            native images can be mapped later. None: ``camera``.
        splits: optional ``f(kept_t_ns) -> {name: indices}`` computed on the kept frames.
        attrs: extra root attributes.
        raw_params: the original calibration, stored as JSON.
        raw_model: the original camera model name.
        source: how the sequence was read (stored in the file's ``source`` attribute).
        frames_in_threads: ``load_frame``, ``depth_renderer`` and ``sparse`` may run in several
            threads at once (they keep no state between calls and read their files by path) and
            spend their time in code that releases the GIL (OpenCV, numpy on whole arrays): with
            ``--workers N`` the frames are then worked in N threads of the writing process
            instead of N worker processes, which saves the processes' start and every frame's
            copy between processes. False (the default): worker processes.
    """

    name: str
    t_ns: np.ndarray
    refs: list
    load_frame: Callable[[Any], tuple[np.ndarray, np.ndarray | None]]
    camera: PinholeCamera
    T_body_cam: np.ndarray
    channels: int
    poses: dict[str, PoseSource] = field(default_factory=dict)
    imu: ImuData | None = None
    dropped: Counter = field(default_factory=Counter)
    notes: list[str] = field(default_factory=list)
    depth_renderer: Callable | None = None
    sparse: Callable | None = None
    sparse_info: dict = field(default_factory=dict)
    raw_camera: PinholeCamera | None = None
    splits: Callable | None = None
    attrs: dict = field(default_factory=dict)
    raw_params: dict = field(default_factory=dict)
    raw_model: str = "pinhole"
    source: str = ""
    frames_in_threads: bool = False


class Adapter:
    """Base class of dataset adapters (see the module docstring)."""

    #: registry name, e.g. "euroc"
    name: str = ""
    #: default stored size (height, width), or None for the undistorted native size
    default_size: tuple[int, int] | None = None
    #: printed by ``depthbench prepare NAME`` without ``--src``: where to get the data, its layout
    help_text: str = ""

    def discover(self, src: Path) -> list[SourceSequence]:
        raise NotImplementedError

    def open(self, source: SourceSequence, options: PrepareOptions) -> NativeSequence:
        raise NotImplementedError


class ImagePipeline:
    """Undistort a raw camera's images to a pinhole view, then resize to the stored size.

    The pinhole target has square pixels (fx = fy), k times the stored size (k the integer nearest
    raw width / stored width), and
    ``alpha = 0`` (every pixel sees the scene, no black border; the undistorted view is cropped
    along one axis to the stored aspect ratio); the resize to the stored size uses area averaging
    for images and nearest neighbour for depth, and K follows it (pixel-centre convention). An
    undistorted raw camera is only resized.

    Args:
        camera: raw camera model (pinhole, radial-tangential or Kannala-Brandt).
        size: (height, width) to store, or None for the raw size.
    """

    def __init__(self, camera: PinholeCamera, size: tuple[int, int] | None):
        self.raw = camera
        self.height, self.width = size if size is not None else (camera.height, camera.width)
        if type(camera) is PinholeCamera:
            self.undistort = None
            pinhole = camera
        else:
            # an integer multiple of the stored size near the raw width: the resize is isotropic
            k = max(1, int(round(camera.width / self.width)))
            pinhole = pinhole_target(camera, k * self.width, k * self.height, alpha=0.0, square_pixels=True)
            self.undistort = UndistortMap(camera, pinhole)
        self.pinhole = pinhole
        self.K = resize_intrinsics(pinhole.K, (pinhole.height, pinhole.width), (self.height, self.width))

    def _resize(self, image: np.ndarray, interpolation: int) -> np.ndarray:
        if image.shape[:2] == (self.height, self.width):
            return image
        out = cv2.resize(image, (self.width, self.height), interpolation=interpolation)
        return out[..., None] if image.ndim == 3 and out.ndim == 2 else out

    def image(self, image: np.ndarray) -> np.ndarray:
        """(H_raw, W_raw[, C]) uint8 raw image -> (H, W[, C]) uint8 stored image."""
        if image.shape[:2] != (self.raw.height, self.raw.width):
            raise ShapeError(f"image of {image.shape[1]} x {image.shape[0]} pixels, but the calibration says "
                             f"{self.raw.width} x {self.raw.height}")
        if self.undistort is not None:
            image = self.undistort.apply(image)
        shrink = self.height < image.shape[0] or self.width < image.shape[1]
        return self._resize(image, cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)

    def depth(self, depth_m: np.ndarray) -> np.ndarray:
        """(H_raw, W_raw) float32 raw depth (0 = invalid) -> (H, W) float32, nearest neighbour."""
        if self.undistort is not None:
            depth_m = self.undistort.apply_nearest(depth_m)
        return self._resize(depth_m.astype(np.float32, copy=False), cv2.INTER_NEAREST)


@dataclass
class ConversionReport:
    """What one converted sequence produced."""

    sequence: str
    path: Path
    kept: int
    dropped: Counter
    notes: list[str]

    def summary_line(self) -> str:
        total = sum(self.dropped.values())
        reasons = ", ".join(f"{n} {why}" for why, n in sorted(self.dropped.items(), key=lambda kv: -kv[1]))
        dropped = f"{total} dropped ({reasons})" if total else "0 dropped"
        return f"{self.sequence}: {self.kept} frames kept, {dropped} -> {self.path}"


# -- per-frame work (in worker processes with --workers > 1) -------------------------------------
@dataclass(frozen=True)
class _FrameWork:
    """Everything one frame's conversion needs beyond its index and reference.

    With ``--workers N`` each worker (a process holding its own copy, given once at its start, or
    a thread sharing the writing process's) does the whole per-frame work: decoding,
    undistortion, the GT-depth render, the sparse points and the compression of the stored
    chunks; the writing process only stores what they return.
    """

    load_frame: Callable
    pipeline: ImagePipeline
    source: Path | None = None
    encoder: Any = None  # a format.ChunkEncoder, or None: add_frame encodes (or HDF5's filters do)
    depth_renderer: Callable | None = None
    T_world_cam_gt: np.ndarray | None = None  # (N, 4, 4) the poses depth_renderer renders from
    sparse: Callable | None = None


_WORKER: dict = {}


def _worker_init(work: _FrameWork, one_blas_thread: bool = False) -> None:
    """Hold ``work`` for :func:`_process` in a worker process (``one_blas_thread``: see
    :func:`_processed_frames`)."""
    _WORKER["work"] = work
    if one_blas_thread:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")


#: Frames a thread worker may run ahead of the writer, per thread: enough to keep every thread
#: busy while the writer stores, few enough that a slow writer holds a handful of frames only.
THREAD_WINDOW_PER_WORKER = 4


@contextmanager
def _processed_frames(items: list, work: _FrameWork, workers: int, encoder, *,
                      threads: bool = False) -> Iterator[Iterator[tuple]]:
    """The frames of ``items`` (``(i, ref)``) through :func:`_process_frame`, in order: in this process,
    or in ``workers`` threads of it (``threads``) or worker processes, which also compress the
    chunks with ``encoder``.

    numpy's BLAS runs at one thread while several workers work: OpenBLAS threads spin while they
    wait, and two workers with two BLAS threads each (the GT-depth render's point transform) took
    longer than one worker. The limit is set once here, before the workers start, and lifted
    after they end: forked workers inherit it (spawned ones set it again when they start).
    Setting it in each forked worker, or lifting it in this process while they worked, cost 0.05
    to 0.1 s of a 0.6 s conversion.
    """
    if workers <= 1:
        # the frame work (its loaders, a room scan's renderer) goes with the conversion's iterator
        yield map(partial(_process_frame, work), items)
        return
    from threadpoolctl import threadpool_limits

    work = replace(work, encoder=encoder)
    with threadpool_limits(1, user_api="blas"):
        if threads:  # the threads share this conversion's work, no state of the module
            yield _threaded_map(partial(_process_frame, work), items, workers)
            return
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        pool = ctx.Pool(workers, initializer=_worker_init, initargs=(work, ctx.get_start_method() != "fork"))
        try:
            yield pool.imap(_process, items, chunksize=4)
        finally:
            pool.terminate()


def _threaded_map(fn: Callable, items: Iterable, workers: int) -> Iterator:
    """``map(fn, items)`` worked by ``workers`` threads: the results in the order of ``items``,
    at most :data:`THREAD_WINDOW_PER_WORKER` x ``workers`` items submitted and not yet returned.

    An exception of ``fn`` is raised where its item's result would be returned. When the caller
    stops early (an exception, or closing the iterator), the items not yet started are cancelled
    and the running ones waited for: no thread outlives the iteration.
    """
    todo = iter(items)
    with ThreadPoolExecutor(workers, thread_name_prefix="depthbench-frame") as pool:
        pending = deque(pool.submit(fn, item) for item in islice(todo, THREAD_WINDOW_PER_WORKER * workers))
        try:
            while pending:
                result = pending.popleft().result()
                for item in todo:  # at most one: keeps the window full
                    pending.append(pool.submit(fn, item))
                    break
                yield result
        finally:
            for future in pending:
                future.cancel()


def _ref_where(ref, source) -> str:
    """The file a frame reference points at (for messages), else the native source and the reference."""
    if isinstance(ref, (str, Path)):
        return str(ref)
    if isinstance(ref, tuple):
        for item in ref:
            if isinstance(item, (str, Path)):
                return str(item)
    return f"{source} (frame {ref})"


def _process(item: tuple[int, Any]) -> tuple:
    """:func:`_process_frame` with the work a worker process holds (:func:`_worker_init`)."""
    return _process_frame(_WORKER["work"], item)


def _process_frame(work: _FrameWork, item: tuple[int, Any]) -> tuple:
    """Frame ``i`` (``item = (i, ref)``) as stored: ``(image, depth or None, sparse or None,
    image chunk or None, depth chunk or None)``; the chunks are encoded only with an encoder."""
    i, ref = item
    image, depth = work.load_frame(ref)
    try:
        image = work.pipeline.image(image)
        depth = None if depth is None else work.pipeline.depth(depth)
    except ShapeError as exc:  # a frame whose size contradicts the calibration
        raise InputError(_ref_where(ref, work.source), str(exc)) from None
    if work.depth_renderer is not None:
        pipe = work.pipeline
        depth = work.depth_renderer(work.T_world_cam_gt[i], pipe.K, pipe.height, pipe.width)
    sparse = work.sparse(ref, image, depth) if work.sparse is not None else None
    encode = work.encoder.encode if work.encoder is not None else None
    return (image, depth, sparse, None if encode is None else encode(image),
            None if encode is None or depth is None else encode(depth))


def parse_pose_arg(arg: str) -> tuple[Path, str | None, str]:
    """``FILE[@TOPIC][:NAME]`` -> (file, bag topic or None, name); NAME defaults to ``imported`` and
    may not be ``gt`` (the dataset's ground truth keeps that name)."""
    path, topic, name = parse_source_arg(arg, "imported")
    if name == GT_POSE_SOURCE:
        raise InputError(None, f"pose source name {GT_POSE_SOURCE!r} is reserved for the dataset's ground truth: "
                               f"name the imported trajectory otherwise, e.g. {path}:vins")
    return path, topic, name


def import_pose_source(arg: str, t_ns: np.ndarray, T_body_cam: np.ndarray, sequence: str) -> tuple[str, PoseSource]:
    """Read the trajectory of ``FILE[@TOPIC][:NAME]`` (``{sequence}`` in FILE replaced) and
    interpolate it at the image times: (name, metric :class:`PoseSource` with the frames it covers)."""
    path, topic, name = parse_pose_arg(arg.replace("{sequence}", sequence))
    traj = read_trajectory(path, topic)
    T, valid = poses_at_times(traj, t_ns, T_body_cam)
    where = f"{path.name}@{topic}" if topic else path.name
    return name, PoseSource(T, valid, True, f"imported from {where} ({traj.format} format), "
                                            "body poses composed with T_body_cam, slerp at image times")


def _keep(native: NativeSequence, mask: np.ndarray, reason: str) -> None:
    mask = np.asarray(mask, dtype=bool)
    n_drop = int((~mask).sum())
    if n_drop:
        native.dropped[reason] += n_drop
    native.t_ns = native.t_ns[mask]
    native.refs = [r for r, k in zip(native.refs, mask) if k]
    for src in native.poses.values():
        src.T_world_cam = src.T_world_cam[mask]
        src.valid = src.valid[mask]


def check_imu(imu: ImuData, where) -> None:
    """An adapter's IMU before any frame is converted: finite samples, strictly increasing times."""
    for name, values in (("gyro", imu.gyro), ("accel", imu.accel)):
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(imu), 3):
            raise InputError(where, f"IMU {name}: shape {values.shape} for {len(imu)} samples, expected "
                                    f"({len(imu)}, 3)")
        bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
        if bad.size:
            raise InputError(where, f"IMU {name}: non-finite value at sample {int(bad[0])} (time "
                                    f"{int(imu.t_ns[bad[0]])} ns)")
    step = np.flatnonzero(np.diff(np.asarray(imu.t_ns, dtype=np.int64)) <= 0)
    if step.size:
        k = int(step[0]) + 1
        raise InputError(where, f"IMU times not strictly increasing at sample {k} ({int(imu.t_ns[k - 1])} then "
                                f"{int(imu.t_ns[k])} ns)")


def convert(adapter: Adapter, source: SourceSequence, out_root: Path, options: PrepareOptions,
            *, progress: bool = True) -> ConversionReport:
    """Convert one native sequence into ``<out_root>/<adapter.name>/<sequence>.h5``.

    Every input is checked before the first frame is decoded. Nothing is left under the final
    name unless the whole sequence was written and validated.
    """
    from tqdm import tqdm

    native = adapter.open(source, options)
    if native.imu is not None and len(native.imu):
        check_imu(native.imu, source.path)
    if options.stride > 1:
        keep = np.zeros(len(native.t_ns), dtype=bool)
        keep[:: options.stride] = True
        _keep(native, keep, f"skipped by --stride {options.stride}")
    out_path = sequence_path(out_root, adapter.name, native.name)
    refuse_existing(out_path, options.force)
    for arg in options.poses:
        name, pose_source = import_pose_source(arg, native.t_ns, native.T_body_cam, native.name)
        native.poses[name] = pose_source
    for name, src in native.poses.items():
        _keep(native, src.valid, f"outside the {name} poses' time range")
    if len(native.t_ns) == 0:
        reasons = ", ".join(f"{n} {w}" for w, n in native.dropped.items()) or "no frames found"
        raise InputError(source.path, f"empty sequence: no frame left to convert ({reasons})")
    size = options.size or adapter.default_size
    pipeline = ImagePipeline(native.camera, size)
    writer = SequenceWriter(
        out_path, dataset=adapter.name, sequence=native.name, K=pipeline.K, width=pipeline.width,
        height=pipeline.height, channels=native.channels, T_body_cam=native.T_body_cam,
        raw_model=native.raw_model, raw_params=native.raw_params,
        source=native.source or f"depthbench prepare {adapter.name} from {source.path}",
        compression=options.compression, raw_camera=native.raw_camera or native.camera,
    )
    try:
        for name, src in native.poses.items():
            writer.declare_pose_source(name, metric=src.metric, description=src.description)
        for name, (gt_derived, description) in native.sparse_info.items():
            writer.declare_sparse_source(name, gt_derived=gt_derived, description=description)
        poses = {name: src.T_world_cam for name, src in native.poses.items()}
        pose_meta = {name: src.metric for name, src in native.poses.items()}
        for arg in options.sparse:
            name, match = import_sparse(arg.replace("{sequence}", native.name), native.t_ns, pipeline.K,
                                        pipeline.width, pipeline.height, poses=poses, pose_metric=pose_meta,
                                        raw_camera=native.raw_camera or native.camera, scale=options.scale,
                                        pose_source=options.sparse_poses,
                                        tolerance_ns=options.sparse_tolerance_ns)
            if name in native.sparse_info:
                raise InputError(None, f"--sparse: the {adapter.name} adapter already stores a sparse source "
                                       f"{name!r}; choose another :NAME")
            writer.set_sparse(name, match.source)
            native.notes.append(match.summary(name))
            native.notes.extend(match.notes)
        gt = native.poses.get("gt")
        work = _FrameWork(native.load_frame, pipeline, source.path, sparse=native.sparse,
                          depth_renderer=native.depth_renderer if gt is not None else None,
                          T_world_cam_gt=gt.T_world_cam if gt is not None else None)
        threads = native.frames_in_threads and options.workers > 1
        # frame threads redirect descriptor 2 while they decode: this process's own messages (the
        # bar, Python's warnings) go to a copy of it, made before they start
        err = _stderr_copy() if threads else None
        bar = tqdm(total=len(native.refs), desc=native.name, unit="frame", disable=not progress, leave=False,
                   file=err)
        try:
            with (redirect_stderr(err) if err is not None else nullcontext(),
                  _processed_frames(list(enumerate(native.refs)), work, options.workers, writer.encoder,
                                    threads=threads) as frames):
                for i, (image, depth, sparse, image_chunk, depth_chunk) in enumerate(frames):
                    poses = {name: src.T_world_cam[i] for name, src in native.poses.items()}
                    writer.add_frame(int(native.t_ns[i]), image, depth_m=depth, poses=poses, sparse=sparse,
                                     image_chunk=image_chunk, depth_chunk=depth_chunk)
                    bar.update()
        finally:
            bar.close()
            if err is not None:
                err.close()
        if native.imu is not None and len(native.imu):
            writer.add_imu(native.imu.t_ns, native.imu.gyro, native.imu.accel)
        if native.splits is not None:
            for name, idx in native.splits(native.t_ns).items():
                writer.add_split(name, idx)
        for key, value in native.attrs.items():
            writer.set_attr(key, value)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return ConversionReport(native.name, out_path, len(native.t_ns), native.dropped, native.notes)


def _stderr_copy():
    """A text stream on a copy of descriptor 2 when ``sys.stderr`` writes there, else None.

    Threads decoding frames redirect descriptor 2 while they decode (what libpng and OpenCV print
    is captured, :func:`~depthbench.core.io.capture_native_stderr`); the progress bar and
    ``sys.stderr`` write to this copy, made before they start, so that they are shown rather
    than captured.
    """
    try:
        if sys.stderr.fileno() != 2:
            return None
        return os.fdopen(os.dup(2), "w", buffering=1, encoding=sys.stderr.encoding or "utf-8", errors="replace")
    except (AttributeError, OSError, ValueError):  # no descriptor behind sys.stderr (a test's capture)
        return None


def refuse_existing(path: Path, force: bool) -> None:
    """Refuse to overwrite a converted sequence unless ``force`` (an existing file may hold pose
    sources that a reconversion without the same ``--poses`` would drop)."""
    if path.exists() and not force:
        from depthbench.datasets.format import Sequence

        try:
            extra = [n for n in Sequence(path).pose_sources if n != GT_POSE_SOURCE]
        except InputError:
            extra = []
        held = f" (it holds pose sources {', '.join(extra)})" if extra else ""
        raise InputError(path, f"exists{held}: prepare never overwrites a sequence; --force reconverts it, "
                               "'depthbench poses add FILE.h5 TRAJ:NAME' adds a pose source without reconverting")


def find_sequences(adapter: Adapter, src: Path, names: tuple[str, ...] | None) -> list[SourceSequence]:
    """``adapter.discover(src)`` filtered to ``names``; unknown names and empty results raise."""
    if src is not None and not Path(src).exists():
        raise InputError(src, f"no such folder (expected the {adapter.name} dataset here)")
    found = adapter.discover(None if src is None else Path(src))
    if names:
        known = {s.name: s for s in found}
        missing = [n for n in names if n not in known]
        if missing:
            raise InputError(src, f"sequence(s) {', '.join(missing)} not found; found: "
                                  f"{', '.join(known) or 'none'}")
        found = [known[n] for n in names]
    if not found:
        hint = "" if src is None else _one_level_off(adapter, Path(src))
        raise InputError(src, f"no {adapter.name} sequence found" + (hint or f" (run 'depthbench prepare "
                              f"{adapter.name}' without --src for the expected layout)"))
    return found


#: Folders probed below --src for the hint of :func:`_one_level_off` (a cap for huge folders).
_PROBE_CHILDREN = 64


def _one_level_off(adapter: Adapter, src: Path) -> str:
    """A hint when the sequences are one folder above or below ``src``: ``"; one level up, PARENT
    holds A, B: use --src PARENT"`` (empty if neither has any)."""
    from depthbench.core.errors import DepthbenchError

    def names(folder: Path) -> list[str]:
        try:
            return [s.name for s in adapter.discover(folder)]
        except (DepthbenchError, OSError):
            return []

    if not src.is_dir():
        return ""
    parent = src.resolve().parent
    if parent != src.resolve():
        up = names(parent)
        if up:
            return f"; one level up, {parent} holds {_listing(up)}: use --src {parent}"
    below = {}
    for child in sorted(p for p in src.iterdir() if p.is_dir())[:_PROBE_CHILDREN]:
        found = names(child)
        if found:
            below[child] = found
    if below:
        where = ", ".join(f"{c} ({_listing(n)})" for c, n in list(below.items())[:3])
        pick = next(iter(below)) if len(below) == 1 else "one of them"
        return f"; one level down, {where}: use --src {pick}"
    return ""


def _listing(names: list[str], n: int = 4) -> str:
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")

