"""Trajectory files users import as pose sources: TUM, EuRoC ASL CSV, VINS-Mono CSV, ADVIO CSV.

The format is detected from the content, never from the file name:

=========  ===============================================  ============  ==========  =========
format     row                                              separator     time        quaternion
=========  ===============================================  ============  ==========  =========
tum        ``t tx ty tz qx qy qz qw`` (exactly 8 columns)   spaces        float s     x,y,z,w
euroc      ``#timestamp...`` header, then ``t_ns, p, q...`` commas        int ns      w,x,y,z
vins       ``t_ns,px,py,pz,qw,qx,qy,qz[,vx,vy,vz],``        commas        ns (float)  w,x,y,z
advio      ``t, px, py, pz, qw, qx, qy, qz`` (no header)    commas        float s     w,x,y,z
=========  ===============================================  ============  ==========  =========

Each gives the pose of the tracked body in its world frame, ``T_world_body``. Times are parsed
from the text exactly (no float rounding of nanoseconds); a TUM file whose times are nanoseconds
(at least :data:`SECONDS_LIKE_MAX`) is read as such. Real VIO outputs print the same time twice
with two poses: one pose per time is kept (the later one) and one warning line says how many were
dropped (:func:`keep_later_of_repeats`); only times that go backwards are refused. Any problem
raises :class:`~depthbench.core.errors.InputError` naming the file and line.

A trajectory recorded in a ROS bag is read from one topic (``FILE.bag@TOPIC``, ROS1 or ROS2, as
evo's ``bag`` mode): ``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped``,
``TransformStamped``, ``nav_msgs/Odometry`` (one pose per message, at its header stamp) or
``nav_msgs/Path`` (the poses of the topic's last message, each at its own stamp). Messages are
ordered by stamp; a repeated stamp keeps its later pose, with the same warning line.

A source argument ``FILE[@TOPIC][:NAME]`` (``--poses``, ``--sparse``) is split by
:func:`parse_source_arg`, which checks NAME with :func:`check_source_name`.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from depthbench.core.errors import InputError, InputWarning
from depthbench.core.io import read_text_file
from depthbench.geometry.rotations import (
    check_unit_quaternions,
    compose_poses_np,
    interpolate_poses,
    pose_from_translation_quat_wxyz,
)

__all__ = ["Trajectory", "read_trajectory", "poses_at_times", "parse_time_ns", "keep_later_of_repeats",
           "UNIT_QUAT_TOL", "END_TOLERANCE_NS", "SECONDS_LIKE_MAX", "parse_source_arg", "check_source_name",
           "BAG_POSE_TYPES"]

#: How far a quaternion's norm may be from 1 before the row is rejected (files print 6–9 digits).
UNIT_QUAT_TOL = 1e-3
#: A first time at or above this is nanoseconds, below it seconds: seconds since 1970 are about
#: 1.7e9, nanoseconds since 1970 about 1.7e18 (the gap leaves no doubt).
SECONDS_LIKE_MAX = 1e13

_NS_PER_S = Decimal(1_000_000_000)
_INT64_LIMIT = Decimal(2**63 - 1)


@dataclass
class Trajectory:
    """A pose trajectory read from a file.

    Attributes:
        t_ns: (M,) int64 nanoseconds, strictly increasing.
        T_world_body: (M, 4, 4) float64 body-to-world poses.
        format: detected format name ("tum", "euroc", "vins", "advio").
        path: the file it came from.
        time_unit: the unit of the file's times ("s" or "ns"; "" when not read from text).
    """

    t_ns: np.ndarray
    T_world_body: np.ndarray
    format: str
    path: Path
    time_unit: str = ""

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


def parse_time_ns(text: str, unit: str, path, line: int) -> int:
    """Parse a timestamp string in ``unit`` ("s" or "ns") to integer nanoseconds, exactly."""
    try:
        value = Decimal(text.strip())
    except InvalidOperation:
        raise InputError(path, f"timestamp {text.strip()!r} is not a number", line=line) from None
    if not value.is_finite():
        raise InputError(path, f"timestamp {text.strip()!r} is not finite", line=line)
    if unit == "s":
        if value.adjusted() > 10 or abs(value) > _INT64_LIMIT / _NS_PER_S:  # adjusted(): the decimal exponent
            raise InputError(path, f"timestamp {text.strip()[:40]!r} is out of range: seconds expected (as many "
                                   "as since 1970 at most, ~1.7e9)", line=line)
        value = value * _NS_PER_S
    elif value.adjusted() > 19 or abs(value) > _INT64_LIMIT:
        raise InputError(path, f"timestamp {text.strip()[:40]!r} is out of range for int64 nanoseconds", line=line)
    return int(value.to_integral_value())


def keep_later_of_repeats(t_ns: np.ndarray, path, *, lines: Sequence[int] | None = None,
                          what: str = "row") -> np.ndarray:
    """Which rows of a trajectory to keep when times repeat: one pose per time, the later row.

    Args:
        t_ns: (M,) int64 times in file order.
        path: the file, named in the messages.
        lines: the text line of each row (text files), else rows are named ``what`` k (1-based),
            e.g. ``what="/gt message"`` for a bag topic.
    Returns:
        (M,) bool mask. Times that go backwards raise InputError; dropped rows are counted in one
        :class:`~depthbench.core.errors.InputWarning` line.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    step = np.diff(t)
    back = np.flatnonzero(step < 0)
    if back.size:
        k = int(back[0]) + 1
        if lines is not None:
            raise InputError(path, "decreasing timestamp (times must not go backwards)", line=lines[k])
        raise InputError(path, f"decreasing timestamp at {what} {k + 1} (times must not go backwards)")
    repeat = np.flatnonzero(step == 0)
    keep = np.ones(t.shape[0], dtype=bool)
    if repeat.size:
        keep[repeat] = False
        first = int(repeat[0]) + 1
        at = f"line {lines[first]}" if lines is not None else f"{what} {first + 1}"
        warnings.warn(f"{path}: {repeat.size} repeated timestamp(s), the first at {at}: kept the later pose of "
                      "each", InputWarning, stacklevel=2)
    return keep


def _detect(path: Path, lines: list[tuple[int, str]]) -> str:
    header = [text for _, text in lines if text.startswith("#")]
    data = [text for _, text in lines if not text.startswith("#")]
    if not data:
        raise InputError(path, "no trajectory rows (the file is empty or only comments)")
    first = data[0]
    if "," not in first:
        return "tum"
    if any("timestamp" in h.lower() for h in header):
        return "euroc"
    t0 = first.split(",")[0].strip()
    try:
        seconds_like = abs(float(t0)) < SECONDS_LIKE_MAX
    except ValueError:
        raise InputError(path, f"first column {t0!r} is not a timestamp", line=lines[len(header)][0]) from None
    return "advio" if seconds_like else "vins"


_SOURCE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}$")


def check_source_name(name: str, arg: str) -> str:
    """A pose or sparse source name from the command line: 1-64 letters, digits, ``_ . + -``, not
    starting with a dot (it becomes an HDF5 dataset name)."""
    if not _SOURCE_NAME.match(name):
        raise InputError(None, f"{arg!r}: source name {name!r} must be 1 to 64 letters, digits, '_', '.', '+' or "
                               "'-', starting with a letter or digit")
    return name


def parse_source_arg(arg: str, default_name: str) -> tuple[Path, str | None, str]:
    """Split ``FILE[@TOPIC][:NAME]`` into (file, topic or None, name).

    ``:NAME`` is recognised only when what follows the last colon contains no ``/`` and no ``@``
    (so ``C:/x`` and topic names are never taken for a name); ``@TOPIC`` is what follows the last
    ``@`` (ROS topics start with ``/``). The name is checked by :func:`check_source_name`.
    """
    rest, sep, name = arg.rpartition(":")
    if not sep or not name or not rest or "/" in name or "@" in name:
        rest, name = arg, default_name
    check_source_name(name, arg)
    path, at, topic = rest.rpartition("@")
    if not at or not path or not topic:
        return Path(rest), None, name
    return Path(path), topic, name


#: Message types of the pose topics a bag trajectory can be read from.
BAG_POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": "PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped": "TransformStamped",
    "nav_msgs/msg/Odometry": "Odometry",
    "nav_msgs/msg/Path": "Path",
}


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _read_bag_trajectory(path: Path, topic: str) -> Trajectory:
    from depthbench.datasets.rosbag import read_topic_messages

    msgtype, msgs = read_topic_messages(path, topic, accept=BAG_POSE_TYPES, what="pose")
    rows: list[tuple[int, tuple, tuple]] = []

    def add(header, pose) -> None:
        p, q = pose.position, pose.orientation
        rows.append((_stamp_ns(header), (p.x, p.y, p.z), (q.w, q.x, q.y, q.z)))

    kind = BAG_POSE_TYPES[msgtype]
    for msg in msgs if kind != "Path" else msgs[-1:]:
        if kind == "PoseStamped":
            add(msg.header, msg.pose)
        elif kind in ("PoseWithCovarianceStamped", "Odometry"):
            add(msg.header, msg.pose.pose)
        elif kind == "TransformStamped":
            t, q = msg.transform.translation, msg.transform.rotation
            rows.append((_stamp_ns(msg.header), (t.x, t.y, t.z), (q.w, q.x, q.y, q.z)))
        else:
            for ps in msg.poses:
                add(ps.header, ps.pose)
    if not rows:
        raise InputError(path, f"topic {topic} has no poses")
    order = np.argsort(np.array([r[0] for r in rows], dtype=np.int64), kind="stable")
    t_ns = np.array([rows[k][0] for k in order], dtype=np.int64)
    keep = keep_later_of_repeats(t_ns, path, what=f"{topic} pose")  # in stamp order: a repeat keeps its later pose
    t_xyz = np.array([rows[k][1] for k in order], dtype=np.float64)[keep]
    q_wxyz = np.array([rows[k][2] for k in order], dtype=np.float64)[keep]
    if not (np.isfinite(t_xyz).all() and np.isfinite(q_wxyz).all()):
        raise InputError(path, f"topic {topic}: non-finite (NaN or inf) pose values")
    unit = check_unit_quaternions(q_wxyz, tol=UNIT_QUAT_TOL)
    if not unit.all():
        k = int(np.flatnonzero(~unit)[0])
        raise InputError(path, f"topic {topic}: quaternion norm {np.linalg.norm(q_wxyz[k]):.6f} is not 1 "
                               f"(pose {k})")
    return Trajectory(t_ns[keep], pose_from_translation_quat_wxyz(t_xyz, q_wxyz), f"bag:{kind}", path)


def read_trajectory(path: str | os.PathLike, topic: str | None = None) -> Trajectory:
    """Read a trajectory file, detecting TUM / EuRoC / VINS-Mono / ADVIO from its content, or the
    pose topic ``topic`` of a ROS1 / ROS2 bag."""
    path = Path(path)
    if topic is not None:
        return _read_bag_trajectory(path, topic)
    from depthbench.datasets.rosbag import is_bag

    if is_bag(path):
        raise InputError(path, "a bag holds several topics: name the pose topic as FILE@TOPIC "
                               "(e.g. run.bag@/vins_estimator/odometry)")
    raw = read_text_file(path, what="trajectory file")
    lines = [(k + 1, text.strip()) for k, text in enumerate(raw.splitlines()) if text.strip()]
    fmt = _detect(path, lines)
    unit = "s" if fmt in ("tum", "advio") else "ns"
    if fmt == "tum":
        first = next(text for _, text in lines if not text.startswith("#")).split()[0]
        try:
            unit = "ns" if abs(float(first)) >= SECONDS_LIKE_MAX else "s"  # TUM files written in nanoseconds
        except ValueError:
            pass  # the row's own parse names the line
    rows_t: list[int] = []
    rows_v: list[list[float]] = []
    for number, text in lines:
        if text.startswith("#"):
            continue
        if fmt == "tum":
            parts = text.split()
            if len(parts) != 8:
                raise InputError(path, f"TUM trajectory rows need 8 values 't tx ty tz qx qy qz qw', "
                                       f"got {len(parts)}", line=number)
        else:
            parts = [p.strip() for p in text.split(",")]
            if fmt == "vins" and parts and parts[-1] == "":
                parts = parts[:-1]  # VINS-Mono writes a trailing comma
            expected = {"euroc": (8, 17), "vins": (8, 11), "advio": (8, 8)}[fmt]
            if not (expected[0] <= len(parts) <= expected[1]):
                names = {"euroc": "EuRoC CSV rows need 't_ns, px, py, pz, qw, qx, qy, qz[, ...]'",
                         "vins": "VINS-Mono rows need 't_ns,px,py,pz,qw,qx,qy,qz[,vx,vy,vz],'",
                         "advio": "ADVIO pose rows need 't, px, py, pz, qw, qx, qy, qz'"}[fmt]
                raise InputError(path, f"{names}, got {len(parts)} values", line=number)
        rows_t.append(parse_time_ns(parts[0], unit, path, number))
        try:
            values = [float(p) for p in parts[1:8]]
        except ValueError:
            raise InputError(path, "pose values are not numbers", line=number) from None
        rows_v.append(values)
    numbers = [n for n, text in lines if not text.startswith("#")]
    t_ns = np.array(rows_t, dtype=np.int64)
    v = np.array(rows_v, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        raise InputError(path, "non-finite (NaN or inf) pose values", line=numbers[bad[0]])
    q = v[:, 3:7]
    q_wxyz = np.concatenate([q[:, 3:4], q[:, 0:3]], axis=1) if fmt == "tum" else q
    unit_q = check_unit_quaternions(q_wxyz, tol=UNIT_QUAT_TOL)
    if not unit_q.all():
        k = int(np.flatnonzero(~unit_q)[0])
        raise InputError(path, f"quaternion norm {np.linalg.norm(q_wxyz[k]):.6f} is not 1", line=numbers[k])
    keep = keep_later_of_repeats(t_ns, path, lines=numbers)
    t_ns, v, q_wxyz = t_ns[keep], v[keep], q_wxyz[keep]
    t_xyz = v[:, 0:3]
    return Trajectory(t_ns, pose_from_translation_quat_wxyz(t_xyz, q_wxyz), fmt, path, unit)


#: Image times this close outside a trajectory's first / last sample take that sample's pose:
#: VINS-Mono prints nanoseconds through a double (about 256 ns of rounding), so an exact range
#: test would drop the end frames for nothing; 1 ms of motion is millimetres.
END_TOLERANCE_NS = 1_000_000


def poses_at_times(traj: Trajectory, t_ns: np.ndarray, T_body_cam: np.ndarray | None = None, *,
                   end_tolerance_ns: int = END_TOLERANCE_NS) -> tuple[np.ndarray, np.ndarray]:
    """Camera poses at image times from a body trajectory.

    ``T_world_cam(t) = T_world_body(t) · T_body_cam``, with ``T_world_body`` slerp-interpolated;
    times within ``end_tolerance_ns`` outside the trajectory take its end pose.

    Args:
        traj: the trajectory.
        t_ns: (N,) int64 image timestamps.
        T_body_cam: (4, 4) camera-to-body extrinsic (identity if None: the trajectory already
            tracks the camera).
    Returns:
        (N, 4, 4) float64 T_world_cam and (N,) bool valid (inside the trajectory's time range).
    """
    t = np.asarray(t_ns, dtype=np.int64)
    first, last = traj.t_ns[0], traj.t_ns[-1]
    t = np.where((t < first) & (t >= first - end_tolerance_ns), first, t)
    t = np.where((t > last) & (t <= last + end_tolerance_ns), last, t)
    T_wb, valid = interpolate_poses(traj.t_ns, traj.T_world_body, t)
    if T_body_cam is not None:
        T_wb = compose_poses_np(T_wb, np.asarray(T_body_cam, dtype=np.float64)[None])
    return T_wb, valid
