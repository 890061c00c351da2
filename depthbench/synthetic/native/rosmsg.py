"""ROS1 message building and bag writing for the native-format writers.

Messages are built as the dataclasses of a ``rosbags`` ROS1 (Noetic) type store and serialised
with it, so that a bag written here reads back with any ROS1 reader (``rosbag``, ``rosbags``'
``AnyReader``). The Noetic store lacks ``tf2_msgs/TFMessage``; it is registered from its message
definition, which gives the same MD5 sum as the real ROS package (94810edda583a504dfda3829e70d7eec).

Timestamps are integer nanoseconds (``t_ns``) everywhere; a message's header stamp and its bag
record time are the same.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from depthbench.core.io import atomic_path
from depthbench.geometry.rotations import matrix_to_quat_xyzw

__all__ = ["RosMessages", "BagWriter", "open_bag"]

_TF_MESSAGE_DEFINITION = "geometry_msgs/TransformStamped[] transforms\n"


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(_TF_MESSAGE_DEFINITION, "tf2_msgs/msg/TFMessage"))
    return store


class RosMessages:
    """Builders for the few message types the dataset bags carry (ROS1 names, e.g. ``sensor_msgs/Image``)."""

    def __init__(self):
        self.store = _typestore()
        self.t = self.store.types
        self._seq: dict[str, int] = {}

    # -- primitives -------------------------------------------------------------------------
    def time(self, t_ns: int):
        t_ns = int(t_ns)
        return self.t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)

    def header(self, t_ns: int, frame_id: str, counter: str | None = None):
        """A ``std_msgs/Header``; ``seq`` counts up per ``counter`` (default: the frame id)."""
        key = counter or frame_id
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        return self.t["std_msgs/msg/Header"](seq=seq, stamp=self.time(t_ns), frame_id=frame_id)

    def vector3(self, v):
        return self.t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quaternion_from_matrix(self, R):
        x, y, z, w = matrix_to_quat_xyzw(np.asarray(R, dtype=np.float64))
        return self.t["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))

    def transform(self, T):
        T = np.asarray(T, dtype=np.float64)
        return self.t["geometry_msgs/msg/Transform"](
            translation=self.vector3(T[:3, 3]), rotation=self.quaternion_from_matrix(T[:3, :3])
        )

    # -- messages ---------------------------------------------------------------------------
    def image(self, t_ns: int, frame_id: str, pixels: np.ndarray, encoding: str, topic: str):
        """A ``sensor_msgs/Image``: ``mono8`` / ``rgb8`` (uint8) or ``mono16`` / ``16UC1`` (uint16, LE)."""
        pixels = np.ascontiguousarray(pixels)
        height, width = pixels.shape[:2]
        if pixels.dtype == np.uint16:
            pixels = pixels.astype("<u2", copy=False)
        step = pixels.strides[0]
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(t_ns, frame_id, topic),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=pixels.reshape(-1).view(np.uint8),
        )

    def camera_info(self, t_ns: int, frame_id: str, width: int, height: int, K, D, distortion_model: str, topic: str):
        """A ``sensor_msgs/CameraInfo`` with ``P = [K | 0]`` and ``R = I``."""
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        P = np.zeros((3, 4))
        P[:, :3] = K
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(t_ns, frame_id, topic),
            height=int(height),
            width=int(width),
            distortion_model=distortion_model,
            D=np.asarray(D, dtype=np.float64),
            K=K.reshape(-1),
            R=np.eye(3).reshape(-1),
            P=P.reshape(-1),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def imu(self, t_ns: int, frame_id: str, gyro_rad_s, accel_m_s2, topic: str):
        """A ``sensor_msgs/Imu`` without orientation (``orientation_covariance[0] = -1``, as REP 145 says).

        ``gyro_rad_s`` or ``accel_m_s2`` may be None (RealSense publishes them on separate topics);
        the missing one is zero with covariance[0] = -1.
        """
        cov_unknown = np.zeros(9)
        cov_unknown[0] = -1.0
        zero = np.zeros(3)
        return self.t["sensor_msgs/msg/Imu"](
            header=self.header(t_ns, frame_id, topic),
            orientation=self.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=cov_unknown.copy(),
            angular_velocity=self.vector3(zero if gyro_rad_s is None else gyro_rad_s),
            angular_velocity_covariance=cov_unknown.copy() if gyro_rad_s is None else np.zeros(9),
            linear_acceleration=self.vector3(zero if accel_m_s2 is None else accel_m_s2),
            linear_acceleration_covariance=cov_unknown.copy() if accel_m_s2 is None else np.zeros(9),
        )

    def transform_stamped(self, t_ns: int, frame_id: str, child_frame_id: str, T_parent_child, topic: str):
        """A ``geometry_msgs/TransformStamped``: the pose of ``child_frame_id`` in ``frame_id``."""
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(t_ns, frame_id, topic),
            child_frame_id=child_frame_id,
            transform=self.transform(T_parent_child),
        )

    def tf_message(self, transforms: list):
        """A ``tf2_msgs/TFMessage`` holding ``transforms`` (TransformStamped messages)."""
        return self.t["tf2_msgs/msg/TFMessage"](transforms=list(transforms))

    def odometry(
        self, t_ns: int, frame_id: str, child_frame_id: str, T_odom_base, v_base_m_s, w_base_rad_s, topic: str
    ):
        """A ``nav_msgs/Odometry``: pose in ``frame_id``, twist in ``child_frame_id`` (as ROS defines it)."""
        T = np.asarray(T_odom_base, dtype=np.float64)
        pose = self.t["geometry_msgs/msg/Pose"](
            position=self.t["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            orientation=self.quaternion_from_matrix(T[:3, :3]),
        )
        twist = self.t["geometry_msgs/msg/Twist"](linear=self.vector3(v_base_m_s), angular=self.vector3(w_base_rad_s))
        return self.t["nav_msgs/msg/Odometry"](
            header=self.header(t_ns, frame_id, topic),
            child_frame_id=child_frame_id,
            pose=self.t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=self.t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )


@dataclass
class BagWriter:
    """A ROS1 bag being written: topics are added on first use, messages serialised on write."""

    writer: object
    msgs: RosMessages
    connections: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def write(self, topic: str, t_ns: int, message, *, latching: bool = False) -> None:
        """Serialise ``message`` and append it to ``topic`` at bag time ``t_ns``."""
        msgtype = message.__msgtype__
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.writer.add_connection(
                topic, msgtype, typestore=self.msgs.store, latching=1 if latching else None
            )
            self.connections[topic] = conn
        self.writer.write(conn, int(t_ns), self.msgs.store.serialize_ros1(message, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1


@contextlib.contextmanager
def open_bag(path: str | os.PathLike, *, compression: str | None = None) -> Iterator[BagWriter]:
    """Write a ROS1 bag atomically at ``path``; ``compression`` is None, ``"lz4"`` or ``"bz2"``."""
    from rosbags.rosbag1 import Writer

    with atomic_path(Path(path)) as tmp:
        writer = Writer(tmp)
        if compression is not None:
            writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
        writer.open()
        try:
            yield BagWriter(writer=writer, msgs=RosMessages())
        finally:
            writer.close()
