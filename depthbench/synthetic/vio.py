"""Simulated VIO poses and SLAM points (the ``vio-sim`` sources) and wheel odometry.

See :class:`~depthbench.synthetic.params.VioParams`, :class:`SparseParams` and
:class:`OdometryParams` for the models and their defaults.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["simulate_vio_poses", "sparse_points", "WheelOdometry", "draw_signed"]


def draw_signed(rng: np.random.Generator, value, lo: float, hi: float) -> float:
    """``value`` if given, else a magnitude uniform in [lo, hi] with a random sign."""
    if value is not None:
        return float(value)
    return float(rng.uniform(lo, hi) * rng.choice([-1.0, 1.0]))


def _ou(rng, n, dt, std, tau_c):
    """Ornstein-Uhlenbeck samples (n,) with stationary std ``std`` and correlation time ``tau_c``."""
    out = np.zeros(n)
    if n == 0 or std == 0:
        return out
    a = np.exp(-dt / tau_c)
    b = std * np.sqrt(1 - a * a)
    out[0] = rng.normal(0, std)
    noise = rng.normal(0, 1, n)
    for k in range(1, n):
        out[k] = a * out[k - 1] + b * noise[k]
    return out


def _rz(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(yaw), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def simulate_vio_poses(T_world_body: np.ndarray, t_ns: np.ndarray, params, *, seed):
    """Drifting VIO poses (N, 4, 4) at the camera frames and the scale factor ``1 + scale_error``.

    The first frame is exact (apart from jitter); drift accumulates from there.
    """
    rng = np.random.default_rng([*seed, 0x0710])
    scale = 1.0 + draw_signed(rng, params.scale_error, 0.005, 0.015)
    N = len(t_ns)
    t = (np.asarray(t_ns, np.int64) - int(t_ns[0])).astype(np.float64) * 1e-9
    dt = float(np.median(np.diff(t))) if N > 1 else 0.05
    vel = np.stack([_ou(rng, N, dt, params.drift_velocity_std * f, params.drift_correlation_s)
                    for f in (1.0, 1.0, 0.5)], 1)
    drift = np.concatenate([np.zeros((1, 3)), np.cumsum(vel[1:] * np.diff(t)[:, None], axis=0)])
    yaw_rate = np.deg2rad(_ou(rng, N, dt, params.yaw_rate_std_deg_s, params.yaw_correlation_s))
    yaw = np.concatenate([[0.0], np.cumsum(yaw_rate[1:] * np.diff(t))])
    Rz = _rz(yaw)
    p = T_world_body[:, :3, 3]
    p0 = p[0]
    p_vio = p0 + np.einsum("nij,nj->ni", Rz, scale * (p - p0)) + drift
    p_vio += rng.normal(0, params.translation_jitter_m, (N, 3))
    jitter = Rotation.from_rotvec(rng.normal(0, np.deg2rad(params.rotation_jitter_deg), (N, 3))).as_matrix()
    out = np.zeros_like(T_world_body)
    out[:, :3, :3] = Rz @ T_world_body[:, :3, :3] @ jitter
    out[:, :3, 3] = p_vio
    out[:, 3, 3] = 1.0
    return out, scale


def sparse_points(render, K, params, scale: float, rng: np.random.Generator):
    """Corners of the rendered image with noisy VIO-scale depths.

    Returns:
        uv (M, 2) float32 pixel coordinates (x, y), depth_m (M,) float32 metres (VIO scale).
    """
    gray = cv2.cvtColor(render.image, cv2.COLOR_RGB2GRAY)
    depth = render.depth_m
    H, W = depth.shape
    mask = ((depth > 0) & (depth < params.max_depth_m)).astype(np.uint8)
    quality, min_dist = params.quality_level, max(2.0, params.min_distance_frac * W)
    corners = None
    for _ in range(4):
        corners = cv2.goodFeaturesToTrack(gray, maxCorners=params.max_points, qualityLevel=quality,
                                          minDistance=min_dist, mask=mask)
        if corners is not None and len(corners) >= params.min_points:
            break
        quality *= 0.3
        min_dist = max(2.0, min_dist * 0.6)
    if corners is None:
        return np.zeros((0, 2), np.float32), np.zeros((0,), np.float32)
    uv = corners.reshape(-1, 2).astype(np.float32)
    iu = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
    iv = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
    z = depth[iv, iu].astype(np.float64)
    keep = (z > 0) & (z < params.max_depth_m)
    uv, z = uv[keep], z[keep]
    noisy = scale * z * (1.0 + params.depth_noise_rel * rng.standard_normal(len(z)))
    out = rng.uniform(size=len(z)) < params.outlier_fraction
    lo, hi = params.outlier_factor_range
    noisy[out] *= np.exp(rng.uniform(np.log(lo), np.log(hi), int(out.sum())))
    noisy = np.maximum(noisy, 0.05)
    return uv.astype(np.float32), noisy.astype(np.float32)


class WheelOdometry:
    """Planar dead reckoning of the wheeled rig from noisy forward speed and yaw rate.

    The odometry frame equals the world frame at the first sample of ``t_ns``.
    """

    def __init__(self, traj, t_ns, t_ref_ns, params, *, seed):
        rng = np.random.default_rng([*seed, 0x0D0])
        self.t_ns = np.asarray(t_ns, np.int64)
        tau = (self.t_ns - int(t_ref_ns)).astype(np.float64) * 1e-9
        vel = traj.velocity_world(tau)
        ang = traj.angles(tau)
        yaw = ang[:, 0]
        w_true = traj.omega_body(tau) @ traj.R_heading_body.T  # heading-frame rates
        v_fwd = vel[:, 0] * np.cos(yaw) + vel[:, 1] * np.sin(yaw)
        e_v = draw_signed(rng, params.speed_scale_error, 0.01, 0.03)
        e_w = draw_signed(rng, params.yaw_rate_scale_error, 0.01, 0.04)
        n = len(tau)
        self.v = v_fwd * (1 + e_v) + rng.normal(0, params.speed_noise, n)
        self.w = (w_true[:, 2] * (1 + e_w) + np.deg2rad(params.yaw_rate_bias_deg_s)
                  + rng.normal(0, np.deg2rad(params.yaw_rate_noise_deg_s), n))
        dt = np.diff(tau)
        psi = yaw[0] + np.concatenate([[0.0], np.cumsum(0.5 * (self.w[1:] + self.w[:-1]) * dt)])
        vx, vy = self.v * np.cos(psi), self.v * np.sin(psi)
        p0 = traj.position(tau[:1])[0]
        self.x = p0[0] + np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)])
        self.y = p0[1] + np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)])
        self.z = float(p0[2])
        self.psi = psi
        self.speed_scale_error, self.yaw_rate_scale_error = e_v, e_w

    def at(self, t_ns):
        """(T_odom_base (M, 4, 4), v_base (M, 3) m/s, w_base (M, 3) rad/s) at ``t_ns`` (M,)."""
        tq = np.asarray(t_ns, np.int64).astype(np.float64)
        tg = self.t_ns.astype(np.float64)
        x, y = np.interp(tq, tg, self.x), np.interp(tq, tg, self.y)
        psi = np.interp(tq, tg, self.psi)
        T = np.zeros((len(tq), 4, 4))
        T[:, :3, :3] = _rz(psi)
        T[:, 0, 3], T[:, 1, 3], T[:, 2, 3] = x, y, self.z
        T[:, 3, 3] = 1.0
        v = np.zeros((len(tq), 3))
        v[:, 0] = np.interp(tq, tg, self.v)
        w = np.zeros((len(tq), 3))
        w[:, 2] = np.interp(tq, tg, self.w)
        return T, v, w
