"""Writers of the trajectory files users import: VINS-Mono ``vins_result_no_loop.csv`` and TUM.

- VINS-Mono (``vins_estimator``'s odometry output): no header, one line per pose,
  ``t_ns,px,py,pz,qw,qx,qy,qz,vx,vy,vz,`` with a trailing comma; the timestamp is printed from a
  double (seconds * 1e9 with no decimals), so its last digits are not the exact nanoseconds, as
  in the real files. Pose of the IMU/body frame in the estimator's world frame.
- TUM: ``timestamp tx ty tz qx qy qz qw``, space separated, float seconds (exact to the
  nanosecond here), ``#`` comment lines allowed; 8 columns.
"""

from __future__ import annotations

import os

import numpy as np

from depthbench.core.errors import ShapeError
from depthbench.geometry.rotations import matrix_to_quat_wxyz

__all__ = ["write_vins_result", "write_tum", "TUM_HEADER"]

TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"


def _check(t_ns, T):
    t_ns = np.asarray(t_ns)
    T = np.asarray(T, np.float64)
    if t_ns.ndim != 1 or not np.issubdtype(t_ns.dtype, np.integer):
        raise ShapeError(f"t_ns: expected (N,) integer nanoseconds, got shape {t_ns.shape} dtype {t_ns.dtype}")
    if T.shape != (len(t_ns), 4, 4):
        raise ShapeError(f"T: expected shape ({len(t_ns)}, 4, 4), got {T.shape}")
    return t_ns.astype(np.int64), T


def write_vins_result(path: str | os.PathLike, t_ns, T_world_body, v_world=None, *, decimals: int = 6) -> None:
    """Write a VINS-Mono ``vins_result_no_loop.csv``.

    Args:
        t_ns: (N,) int64 nanoseconds.
        T_world_body: (N, 4, 4) body -> estimator world.
        v_world: (N, 3) m/s velocities in the world frame; zeros if None.
        decimals: digits after the point for positions, quaternions and velocities.
    """
    t_ns, T = _check(t_ns, T_world_body)
    v = np.zeros((len(t_ns), 3)) if v_world is None else np.asarray(v_world, np.float64)
    if v.shape != (len(t_ns), 3):
        raise ShapeError(f"v_world: expected shape ({len(t_ns)}, 3), got {v.shape}")
    q = matrix_to_quat_wxyz(T[:, :3, :3]) if len(t_ns) else np.zeros((0, 4))
    p = T[:, :3, 3]
    f = f"{{:.{decimals}f}}"
    with open(path, "w", newline="\n") as fh:
        for k in range(len(t_ns)):
            stamp = "%.0f" % ((float(t_ns[k]) / 1e9) * 1e9)
            vals = [*p[k], *q[k], *v[k]]
            fh.write(stamp + "," + ",".join(f.format(x) for x in vals) + ",\n")


def write_tum(path: str | os.PathLike, t_ns, T_world_x, *, comment: str | None = None, decimals: int = 6) -> None:
    """Write a TUM trajectory file (``timestamp tx ty tz qx qy qz qw``, seconds, quaternion x,y,z,w).

    Args:
        t_ns: (N,) int64 nanoseconds (written as exact decimal seconds).
        T_world_x: (N, 4, 4) poses of the tracked frame.
        comment: optional extra ``#`` line written after the column header.
    """
    t_ns, T = _check(t_ns, T_world_x)
    q = matrix_to_quat_wxyz(T[:, :3, :3]) if len(t_ns) else np.zeros((0, 4))
    p = T[:, :3, 3]
    f = f"{{:.{decimals}f}}"
    with open(path, "w", newline="\n") as fh:
        fh.write(TUM_HEADER + "\n")
        if comment:
            for line in str(comment).splitlines():
                fh.write("# " + line + "\n")
        for k in range(len(t_ns)):
            sec, frac = divmod(int(t_ns[k]), 10**9)
            vals = [*p[k], q[k, 1], q[k, 2], q[k, 3], q[k, 0]]
            fh.write(f"{sec}.{frac:09d} " + " ".join(f.format(x) for x in vals) + "\n")
