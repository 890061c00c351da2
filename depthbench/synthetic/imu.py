"""IMU simulation: exact rates and specific force from the trajectory, plus white noise and biases.

Gyro ``w_meas = w_true + b_g + n_g`` and accelerometer ``f_meas = R_world_sensor^T (a + g_up) + b_a + n_a``
(specific force: +g along the sensor's up axis at rest), both in the sensor frame (the body frame
unless ``T_body_sensor`` is given, in which case the lever arm adds ``alpha x r + w x (w x r)``).
Discrete white noise has std ``density / sqrt(dt)``; biases start at ``N(0, bias_init)`` and walk
with per-sample std ``random_walk * sqrt(dt)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

__all__ = ["simulate_imu", "integrate_imu"]


def _true_signals(traj, tau, gravity, T_body_sensor=None):
    w = traj.omega_body(tau)
    R = traj.R_world_body(tau)
    a = traj.acceleration_world(tau)
    a[:, 2] += gravity
    f = np.einsum("mji,mj->mi", R, a)  # R^T (a + g z)
    if T_body_sensor is None:
        return w, f
    T = np.asarray(T_body_sensor, np.float64)
    Rbs, r = T[:3, :3], T[:3, 3]
    h = 1e-4
    lo = np.clip(tau - h, 0.0, traj.tau_end)
    hi = np.clip(tau + h, 0.0, traj.tau_end)
    alpha = (traj.omega_body(hi) - traj.omega_body(lo)) / (hi - lo)[:, None]
    f = f + np.cross(alpha, r) + np.cross(w, np.cross(w, r))
    return w @ Rbs, f @ Rbs


def simulate_imu(traj, t_ns, t_ref_ns, params, *, seed, gyro=True, accel=True, noise=True, bias_source=None,
                 T_body_sensor=None):
    """IMU samples at ``t_ns`` (K,) int64.

    Args:
        traj: the :class:`~depthbench.synthetic.trajectory.Trajectory`.
        t_ref_ns: clock time of trajectory time 0.
        params: :class:`~depthbench.synthetic.params.ImuParams` (densities; ``rate_hz`` is replaced
            by the actual rate of ``t_ns``).
        seed: tuple of ints for the noise generator.
        noise: False returns exact values and zero biases.
        bias_source: an ImuData whose bias processes are interpolated instead of drawing new ones
            (keeps the biases identical across rates).
        T_body_sensor: optional (4, 4) sensor -> body transform of an IMU mounted elsewhere.
    Returns:
        :class:`~depthbench.synthetic.sequence.ImuData`.
    """
    from depthbench.synthetic.sequence import ImuData

    t_ns = np.asarray(t_ns, np.int64)
    tau = (t_ns - int(t_ref_ns)).astype(np.float64) * 1e-9
    K = len(t_ns)
    rate = 1e9 / float(np.median(np.diff(t_ns))) if K > 1 else params.rate_hz
    dt = 1.0 / rate
    w, f = _true_signals(traj, tau, params.gravity_m_s2, T_body_sensor)
    bg = np.zeros((K, 3))
    ba = np.zeros((K, 3))
    if noise:
        if bias_source is not None and bias_source.bias_gyro is not None and bias_source.bias_accel is not None:
            src_t = bias_source.t_ns.astype(np.float64)
            tt = t_ns.astype(np.float64)
            bg = np.stack([np.interp(tt, src_t, bias_source.bias_gyro[:, i]) for i in range(3)], 1)
            ba = np.stack([np.interp(tt, src_t, bias_source.bias_accel[:, i]) for i in range(3)], 1)
        else:
            rb = np.random.default_rng([*seed, 0xB1A5])
            bg = rb.normal(0, params.gyro_bias_init, 3) + np.cumsum(
                rb.normal(0, params.gyro_random_walk * np.sqrt(dt), (K, 3)), axis=0)
            ba = rb.normal(0, params.accel_bias_init, 3) + np.cumsum(
                rb.normal(0, params.accel_random_walk * np.sqrt(dt), (K, 3)), axis=0)
        rn = np.random.default_rng([*seed, int(round(rate * 1000)), 0x4015E])
        w = w + bg + rn.normal(0, params.gyro_noise_density / np.sqrt(dt), (K, 3))
        f = f + ba + rn.normal(0, params.accel_noise_density / np.sqrt(dt), (K, 3))
    return ImuData(t_ns=t_ns, gyro=w if gyro else None, accel=f if accel else None,
                   bias_gyro=bg if gyro else None, bias_accel=ba if accel else None,
                   params=replace(params, rate_hz=float(rate)))


def integrate_imu(t_ns, gyro, accel, R0, p0, v0, gravity=9.81):
    """Strapdown integration (exponential-map rotation, trapezoidal velocity and position).

    Args:
        t_ns: (K,) int64; gyro, accel: (K, 3) body-frame rad/s and m/s^2 (bias-corrected);
        R0 (3, 3), p0 (3,), v0 (3,): initial body -> world rotation, position, velocity.
    Returns:
        (R (K, 3, 3), p (K, 3), v (K, 3)) in the world frame (z up).
    """
    from scipy.spatial.transform import Rotation

    K = len(t_ns)
    t = (np.asarray(t_ns, np.int64) - int(t_ns[0])).astype(np.float64) * 1e-9
    R = np.empty((K, 3, 3))
    p = np.empty((K, 3))
    v = np.empty((K, 3))
    R[0], p[0], v[0] = R0, p0, v0
    g = np.array([0.0, 0.0, -gravity])
    for k in range(K - 1):
        dt = t[k + 1] - t[k]
        w_mid = 0.5 * (gyro[k] + gyro[k + 1])
        R[k + 1] = R[k] @ Rotation.from_rotvec(w_mid * dt).as_matrix()
        a0 = R[k] @ accel[k] + g
        a1 = R[k + 1] @ accel[k + 1] + g
        v[k + 1] = v[k] + 0.5 * (a0 + a1) * dt
        p[k + 1] = p[k] + v[k] * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt
    return R, p, v
