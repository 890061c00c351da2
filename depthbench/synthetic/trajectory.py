"""Continuous-time rig trajectories through a world's free space.

A path is planned in plan view (waypoints in free space whose connecting segments keep the rig's
clearance, corner-cut smoothing, checked again), walked with a smooth speed profile (the rig is
still at the start, then accelerates smoothly), and the resulting position, yaw, pitch and roll
samples are fitted with least-squares quintic B-splines in time. Those splines *are* the ground
truth: poses, velocities, accelerations and angular rates are their exact derivatives, so the IMU
derived from them is consistent to numerical precision.

Rigs (heading frame x forward, y left, z up; see ``rigs.R_HEADING_BODY`` for the body axes):
- "mav": 6-DoF, height varying in about [0.8, 2.5] m, look-around yaw on top of the path
  direction, roll and pitch that follow the acceleration like a multirotor's thrust tilt.
- "wheeled": planar (z = 0, base_link on the floor), yaw along the path (non-holonomic),
  0.3-0.5 m/s.
- "handheld": walking at hand height (1.2-1.6 m), vertical bob and lateral sway at the step
  frequency, look-around yaw and pitch.

Time ``tau`` is seconds since the first IMU sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_lsq_spline
from scipy.ndimage import gaussian_filter1d

from depthbench.core.errors import ConfigError, ShapeError
from depthbench.synthetic.rigs import R_HEADING_BODY

__all__ = ["Trajectory", "MotionStatistics", "make_trajectory", "motion_statistics", "plan_path", "RIG_DEFAULTS"]

GRID_DT = 0.005
# Defaults of MotionParams.lateral_accel_m_s2 (m / s^2): speed is reduced where the path curves.
LATERAL_ACCEL_M_S2 = {"mav": 1.0, "wheeled": 0.3, "handheld": 0.8}
# Defaults of MotionParams.turn_rate_deg_s, here in rad / s; look-around yaw comes on top.
TURN_RATE_RAD_S = {"mav": 0.7, "wheeled": 0.5, "handheld": 0.9}
# Default of MotionParams.accel_m_s2 (speed-up along the path); braking is BRAKE_FACTOR times faster.
ACCEL_M_S2 = 1.0
BRAKE_FACTOR = 1.5
# Range of the periods of the MAV's attitude wobble (MotionParams.attitude_wobble_deg), seconds.
WOBBLE_PERIOD_S = (0.8, 2.5)


@dataclass(frozen=True)
class _RigDefaults:
    speed_m_s: float
    yaw_amplitude_deg: float
    yaw_period_s: float
    pitch_deg: float
    height_m: tuple[float, float]
    clearance_m: float
    knot_s: float


RIG_DEFAULTS = {
    "mav": _RigDefaults(0.6, 40.0, 10.0, -5.0, (0.8, 2.5), 0.6, 0.1),
    "wheeled": _RigDefaults(0.4, 0.0, 10.0, 0.0, (0.0, 0.0), 0.5, 0.1),
    "handheld": _RigDefaults(1.0, 25.0, 9.0, -10.0, (1.2, 1.6), 0.45, 0.04),
}


class Trajectory:
    """Quintic B-spline trajectory of one rig.

    Position (x, y, z) of the body origin in the world and heading-frame Euler angles
    (yaw, pitch, roll) with ``R_world_heading = Rz(yaw) Ry(pitch) Rx(roll)``;
    ``R_world_body = R_world_heading @ R_heading_body``.
    """

    def __init__(self, pos_spline, ang_spline, R_heading_body: np.ndarray, tau_end: float, path_xy: np.ndarray):
        self._pos = pos_spline
        self._ang = ang_spline
        self.R_heading_body = np.asarray(R_heading_body, np.float64)
        self.tau_end = float(tau_end)
        self.path_xy = path_xy

    def _check(self, tau):
        tau = np.atleast_1d(np.asarray(tau, np.float64))
        if tau.size and (tau.min() < -1e-6 or tau.max() > self.tau_end + 1e-6):
            raise ConfigError(f"trajectory time out of range: [{tau.min():.3f}, {tau.max():.3f}] s not in "
                              f"[0, {self.tau_end:.3f}] s")
        return np.clip(tau, 0.0, self.tau_end)

    def position(self, tau) -> np.ndarray:
        """(M, 3) body position in the world, metres."""
        return self._pos(self._check(tau))

    def velocity_world(self, tau) -> np.ndarray:
        """(M, 3) velocity in the world frame, m / s."""
        return self._pos(self._check(tau), nu=1)

    def acceleration_world(self, tau) -> np.ndarray:
        """(M, 3) acceleration in the world frame, m / s^2 (gravity not included)."""
        return self._pos(self._check(tau), nu=2)

    def angles(self, tau) -> np.ndarray:
        """(M, 3) heading-frame (yaw, pitch, roll), radians."""
        return self._ang(self._check(tau))

    def R_world_body(self, tau) -> np.ndarray:
        """(M, 3, 3) body -> world rotations."""
        a = self.angles(tau)
        return _euler_zyx(a[:, 0], a[:, 1], a[:, 2]) @ self.R_heading_body

    def T_world_body(self, tau) -> np.ndarray:
        """(M, 4, 4) body -> world poses."""
        tau = self._check(tau)
        T = np.zeros((len(tau), 4, 4))
        T[:, :3, :3] = self.R_world_body(tau)
        T[:, :3, 3] = self.position(tau)
        T[:, 3, 3] = 1.0
        return T

    def omega_body(self, tau) -> np.ndarray:
        """(M, 3) angular velocity of the body in body coordinates, rad / s."""
        tau = self._check(tau)
        a = self._ang(tau)
        da = self._ang(tau, nu=1)
        yaw_d, pitch_d, roll_d = da[:, 0], da[:, 1], da[:, 2]
        th, ph = a[:, 1], a[:, 2]
        w_h = np.stack([
            roll_d - yaw_d * np.sin(th),
            pitch_d * np.cos(ph) + yaw_d * np.cos(th) * np.sin(ph),
            -pitch_d * np.sin(ph) + yaw_d * np.cos(th) * np.cos(ph)], axis=1)
        return w_h @ self.R_heading_body  # R_hb^T w_h, row-wise


@dataclass(frozen=True)
class MotionStatistics:
    """How fast a rig moves, over fixed time windows (as measured on the real datasets' ground truth).

    Attributes:
        window_s: the window length the rates were taken over, seconds.
        num_windows: number of windows.
        speed_median_m_s, speed_p90_m_s: median and 90th percentile of the windows' mean speed
            (straight-line displacement over the window / window length), m / s.
        angular_rate_median_deg_s, angular_rate_p90_deg_s: the same for the rotation angle of
            ``R_world_body`` across the window, deg / s.
        extent_m: (x, y, z) peak-to-peak range of the positions, metres.
    """

    window_s: float
    num_windows: int
    speed_median_m_s: float
    speed_p90_m_s: float
    angular_rate_median_deg_s: float
    angular_rate_p90_deg_s: float
    extent_m: tuple[float, float, float]


def motion_statistics(source, t_s, *, window_s: float = 0.1) -> MotionStatistics:
    """Speed and angular-rate statistics over consecutive ``window_s`` windows, and the extent.

    Args:
        source: a :class:`Trajectory` (evaluated at ``t_s``) or (N, 4, 4) float64 ``T_world_body``
            poses at ``t_s`` (metres).
        t_s: (N,) float64 strictly increasing sample times, seconds (``tau`` for a Trajectory).
        window_s: window length, seconds. Windows run from one sample to the first sample at least
            ``window_s`` later (within 1 us) and follow each other without overlap; rates are
            divided by the actual span.
    Returns:
        :class:`MotionStatistics`.
    """
    t = np.asarray(t_s, np.float64)
    if t.ndim != 1 or len(t) < 2:
        raise ShapeError(f"motion_statistics: t_s must have shape (N,) with N >= 2, got {t.shape}")
    if not (np.isfinite(t).all() and (np.diff(t) > 0).all()):
        raise ConfigError("motion_statistics: t_s must be finite and strictly increasing")
    if not (np.isfinite(window_s) and window_s > 0):
        raise ConfigError(f"motion_statistics: window_s must be > 0, got {window_s!r}")
    if isinstance(source, Trajectory):
        T = source.T_world_body(t)
    else:
        T = np.asarray(source, np.float64)
        if T.shape != (len(t), 4, 4):
            raise ShapeError(f"motion_statistics: poses must have shape ({len(t)}, 4, 4), got {T.shape}")
    idx = [0]
    while True:
        j = int(np.searchsorted(t, t[idx[-1]] + window_s - 1e-6, side="left"))
        if j >= len(t):
            break
        idx.append(j)
    if len(idx) < 2:
        raise ConfigError(f"motion_statistics: the samples span {t[-1] - t[0]:.3f} s, less than one "
                          f"{window_s} s window")
    idx = np.asarray(idx)
    dt = np.diff(t[idx])
    p = T[idx, :3, 3]
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    R = T[idx, :3, :3]
    R_rel = np.einsum("nji,njk->nik", R[:-1], R[1:])  # R_a^T R_b
    cos2 = np.trace(R_rel, axis1=1, axis2=2) - 1.0  # 2 cos(angle)
    skew = R_rel - np.transpose(R_rel, (0, 2, 1))
    sin2 = np.linalg.norm(np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], 1), axis=1)  # 2 sin(angle)
    rate = np.rad2deg(np.arctan2(sin2, cos2)) / dt
    ext = np.ptp(T[:, :3, 3], axis=0)
    return MotionStatistics(
        window_s=float(window_s), num_windows=len(dt),
        speed_median_m_s=float(np.median(speed)), speed_p90_m_s=float(np.percentile(speed, 90)),
        angular_rate_median_deg_s=float(np.median(rate)), angular_rate_p90_deg_s=float(np.percentile(rate, 90)),
        extent_m=(float(ext[0]), float(ext[1]), float(ext[2])))


def _euler_zyx(yaw, pitch, roll) -> np.ndarray:
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    R = np.empty((len(yaw), 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


# ----------------------------------------------------------------------------------------------
# plan view path


def plan_path(world, length_m: float, clearance_m: float, rng: np.random.Generator, tries: int = 12) -> np.ndarray:
    """A smooth plan-view path (K, 2) with ~2 cm spacing, at least ``length_m`` long, in free space.

    Lowers the clearance (down to 60 %) when the free space is too tight for the requested one.
    Where the world keeps a flight region (``world.flight_region``), the path stays inside it:
    the clearance is then measured to the region's edge as well (``world.plan_clearance_m``).
    """
    from scipy.ndimage import label

    for attempt in range(tries):
        clear = clearance_m * (1.0 - 0.4 * min(attempt, 8) / 8)
        free = world.plan_clearance_m >= clear
        lab, n = label(free)
        if n == 0:
            continue
        sizes = np.bincount(lab.ravel())[1:]
        comp = lab == (1 + int(np.argmax(sizes)))
        cells = np.argwhere(comp)
        if len(cells) < 20:
            continue
        pts = world.grid_to_world(cells)
        ext = np.ptp(pts, axis=0)
        hop = float(np.clip(0.4 * max(ext.max(), 1.0), 1.0, 6.0))
        path = _waypoints(world, pts, length_m, hop, clear, rng)
        if path is None:
            continue
        for sigma_m in (0.4, 0.25, 0.12, 0.0):
            dense = _resample(_chaikin(path, 4), 0.02)
            if sigma_m > 0:
                dense = _resample(gaussian_filter1d(dense, sigma_m / 0.02, axis=0, mode="nearest"), 0.02)
            if (world.plan_clearance_at(dense) >= 0.75 * clear).all():
                return dense
    raise ConfigError(f"world {world.name}: no free path of {length_m:.1f} m with clearance {clearance_m} m")


def _segment_clear(world, a, b, clear) -> bool:
    n = max(2, int(np.linalg.norm(b - a) / 0.04) + 1)
    seg = a[None] + np.linspace(0, 1, n)[:, None] * (b - a)[None]
    return bool((world.plan_clearance_at(seg) >= clear).all())


def _waypoints(world, pts, length_m, hop, clear, rng):
    weights = world.plan_clearance_at(pts).astype(np.float64)
    start = pts[rng.choice(len(pts), p=weights / weights.sum())]
    way = [start]
    heading = rng.uniform(-np.pi, np.pi)
    total = 0.0
    stuck = 0
    while total < length_m:
        cand = pts[rng.integers(len(pts), size=80)]
        d = np.linalg.norm(cand - way[-1], axis=1)
        ok = (d > 0.3 * hop) & (d < 1.5 * hop)
        cand, d = cand[ok], d[ok]
        if len(cand) == 0:
            stuck += 1
            if stuck > 50:
                return None
            continue
        ang = np.arctan2(cand[:, 1] - way[-1][1], cand[:, 0] - way[-1][0])
        turn = np.cos(ang - heading)
        score = turn + rng.uniform(0, 0.8, len(cand))
        picked = None
        for k in np.argsort(-score):
            if turn[k] < -0.3 and stuck < 10:  # avoid turning back on the spot unless cornered
                continue
            if _segment_clear(world, way[-1], cand[k], clear):
                picked = k
                break
        if picked is None:
            stuck += 1
            if stuck > 50:
                return None
            heading += np.pi / 2
            continue
        stuck = 0
        heading = ang[picked]
        total += d[picked]
        way.append(cand[picked])
    return np.array(way)


def _chaikin(p: np.ndarray, iterations: int) -> np.ndarray:
    for _ in range(iterations):
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        p = np.concatenate([p[:1], np.stack([q, r], 1).reshape(-1, 2), p[-1:]])
    return p


def _resample(p: np.ndarray, step: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(s[-1] / step) + 1)
    si = np.linspace(0, s[-1], n)
    return np.stack([np.interp(si, s, p[:, 0]), np.interp(si, s, p[:, 1])], 1)


# ----------------------------------------------------------------------------------------------


def _walk(v_nom, ps, v_cap, accel_m_s2=ACCEL_M_S2):
    """Arc length s(tau) on the grid: nominal speed, capped where the path curves, rate-limited."""
    s = np.zeros(len(v_nom))
    v_prev = 0.0
    cap_at = np.interp  # local alias
    up, down = accel_m_s2 * GRID_DT, BRAKE_FACTOR * accel_m_s2 * GRID_DT
    for k in range(1, len(v_nom)):
        v = min(v_nom[k], float(cap_at(s[k - 1], ps, v_cap)))
        v = min(v, v_prev + up) if v > v_prev else max(v, v_prev - down)
        s[k] = min(s[k - 1] + v * GRID_DT, ps[-1])
        v_prev = v
    return s


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)


def _sines(rng, tau, periods, count=3):
    """Smooth zero-mean signal of unit-ish amplitude: a few sinusoids with random phases."""
    out = np.zeros_like(tau)
    for _ in range(count):
        P = rng.uniform(*periods)
        out += np.sin(2 * np.pi * tau / P + rng.uniform(0, 2 * np.pi))
    return out / np.sqrt(count / 2)


def _fit(tau, values, knot_s):
    # one second of the still start is mirrored before 0 so the spline's start effects stay outside
    pad = int(round(1.0 / GRID_DT))
    tau = np.concatenate([tau[0] - GRID_DT * np.arange(pad, 0, -1), tau])
    values = np.concatenate([np.repeat(values[:1], pad, axis=0), values])
    t0, t1 = tau[0], tau[-1]
    n_int = max(0, int(np.floor((t1 - t0) / knot_s)) - 1)
    interior = np.linspace(t0, t1, n_int + 2)[1:-1]
    k = 5
    t = np.concatenate([[t0] * (k + 1), interior, [t1] * (k + 1)])
    return make_lsq_spline(tau, values, t, k=k)


def make_trajectory(world, spec, tau_end: float) -> Trajectory:
    """Plan and time the rig's trajectory over [0, tau_end] seconds (deterministic in the spec)."""
    rig = spec.rig
    dflt = RIG_DEFAULTS[rig]
    m = spec.motion
    rng = np.random.default_rng([spec.seed, spec.trajectory_seed, 0x7A1])
    speed = m.speed_m_s if m.speed_m_s is not None else (
        rng.uniform(0.3, 0.5) if rig == "wheeled" else dflt.speed_m_s * rng.uniform(0.85, 1.15))
    clearance = m.clearance_m if m.clearance_m is not None else dflt.clearance_m
    yaw_amp = np.deg2rad(m.yaw_amplitude_deg if m.yaw_amplitude_deg is not None else dflt.yaw_amplitude_deg)
    yaw_period = m.yaw_period_s if m.yaw_period_s is not None else dflt.yaw_period_s
    pitch0 = np.deg2rad(m.pitch_deg if m.pitch_deg is not None else dflt.pitch_deg)
    h_lo, h_hi = m.height_m if m.height_m is not None else dflt.height_m
    if rig == "mav":
        h_hi = min(h_hi, world.ceiling_m - 0.6)
        h_lo = min(h_lo, h_hi)
    still = m.still_s
    ramp_s = 1.0

    # the splines are fitted one second beyond tau_end so that their end effects stay outside
    tau_fit = tau_end + 1.0
    n = int(np.ceil(tau_fit / GRID_DT)) + 1
    tau = np.linspace(0.0, tau_fit, n)
    # smoothing below reaches ~0.6 s back in time: start moving that long after the still period
    ramp = _smoothstep((tau - still - 0.6) / ramp_s)
    variation = m.speed_variation if m.speed_variation is not None else (0.1 if rig == "wheeled" else 0.2)
    mod = 1.0 + variation * np.clip(_sines(rng, tau, (5.0, 15.0), 2), -1.5, 1.5)
    v_nom = speed * ramp * mod
    length = float(np.sum(v_nom) * GRID_DT)
    path = plan_path(world, 1.3 * length + 3.0, clearance, rng)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    ps = np.concatenate([[0.0], np.cumsum(seg)])
    tangent = np.unwrap(np.arctan2(np.gradient(path[:, 1]), np.gradient(path[:, 0])))
    curvature = gaussian_filter1d(np.abs(np.gradient(tangent, ps)), 5.0)
    kappa = np.maximum(curvature, 1e-6)
    lateral = m.lateral_accel_m_s2 if m.lateral_accel_m_s2 is not None else LATERAL_ACCEL_M_S2[rig]
    turn_rate = np.deg2rad(m.turn_rate_deg_s) if m.turn_rate_deg_s is not None else TURN_RATE_RAD_S[rig]
    v_cap = np.minimum(np.sqrt(lateral / kappa), turn_rate / kappa)
    s = _walk(v_nom, ps, v_cap, m.accel_m_s2 if m.accel_m_s2 is not None else ACCEL_M_S2)
    # smooth the rate-limited speed (its acceleration is piecewise constant) before fitting splines
    v_walk = gaussian_filter1d(np.gradient(s, GRID_DT), 0.15 / GRID_DT, mode="nearest")
    s = np.minimum(np.concatenate([[0.0], np.cumsum(0.5 * (v_walk[1:] + v_walk[:-1]) * GRID_DT)]), ps[-1])
    x = np.interp(s, ps, path[:, 0])
    y = np.interp(s, ps, path[:, 1])
    # a real rig turns smoothly: low-pass the path direction along the path (0.3 m Gaussian)
    heading = np.interp(s, ps, gaussian_filter1d(tangent, 0.3 / 0.02, mode="nearest"))
    if m.yaw_lowpass_s is not None:
        # the filter looks ahead in time: hold the start heading while the rig is still
        lp = gaussian_filter1d(heading, m.yaw_lowpass_s / GRID_DT, mode="nearest")
        heading = heading[0] + (lp - heading[0]) * _smoothstep((tau - still) / ramp_s)

    if rig == "mav":
        mid, amp = 0.5 * (h_lo + h_hi), 0.5 * (h_hi - h_lo)
        z = mid + amp * np.tanh(0.8 * _sines(rng, tau, (6.0, 16.0), 2)) * 0.9
        z = z[0] + (z - z[0]) * _smoothstep((tau - still) / 3.0)
        yaw = heading + yaw_amp * ramp * np.tanh(_sines(rng, tau, (0.6 * yaw_period, 1.4 * yaw_period), 2))
        pitch = np.zeros_like(tau)
        roll = np.zeros_like(tau)
    elif rig == "wheeled":
        z = np.zeros_like(tau)
        yaw = heading
        pitch = np.zeros_like(tau)
        roll = np.zeros_like(tau)
    else:
        h0 = rng.uniform(h_lo, h_hi)
        f_step = 1.9 * np.sqrt(max(speed, 0.2) / 1.2)
        phase = 2 * np.pi * f_step * tau
        walk = ramp * np.clip(np.gradient(s, GRID_DT) / max(speed, 1e-6), 0, 1.5)
        bob = rng.uniform(0.01, 0.025)
        sway = rng.uniform(0.01, 0.025)
        z = h0 + bob * walk * np.sin(phase)
        lat = sway * walk * np.sin(0.5 * phase)
        x = x - np.sin(heading) * lat
        y = y + np.cos(heading) * lat
        yaw = heading + yaw_amp * ramp * np.tanh(_sines(rng, tau, (0.6 * yaw_period, 1.4 * yaw_period), 3))
        pitch = -pitch0 + ramp * (np.deg2rad(8.0) * _sines(rng, tau, (4.0, 12.0), 2)
                                  + np.deg2rad(0.6) * walk * np.sin(phase + 0.5))
        roll = ramp * (np.deg2rad(1.5) * walk * np.sin(0.5 * phase + 1.0)
                       + np.deg2rad(2.0) * _sines(rng, tau, (5, 15), 2))
    pos_spline = _fit(tau, np.stack([x, y, z], 1), dflt.knot_s)
    if rig == "mav":
        # the thrust tilt follows the (low-passed) acceleration
        acc = gaussian_filter1d(pos_spline(tau, nu=2), 0.2 / GRID_DT, axis=0, mode="nearest")
        g = spec.imu.gravity_m_s2
        fwd = acc[:, 0] * np.cos(yaw) + acc[:, 1] * np.sin(yaw)
        left = -acc[:, 0] * np.sin(yaw) + acc[:, 1] * np.cos(yaw)
        pitch = np.arctan2(fwd, g + acc[:, 2]) - pitch0
        roll = -np.arctan2(left, g + acc[:, 2])
        if m.attitude_wobble_deg > 0:
            # the attitude controller's small corrections, on a stream of their own
            rng_w = np.random.default_rng([spec.seed, spec.trajectory_seed, 0x3B1])
            wobble = np.deg2rad(m.attitude_wobble_deg) * ramp
            yaw = yaw + wobble * _sines(rng_w, tau, WOBBLE_PERIOD_S, 3)
            pitch = pitch + wobble * _sines(rng_w, tau, WOBBLE_PERIOD_S, 3)
            roll = roll + wobble * _sines(rng_w, tau, WOBBLE_PERIOD_S, 3)
    ang_spline = _fit(tau, np.stack([yaw, pitch, roll], 1), dflt.knot_s)
    return Trajectory(pos_spline, ang_spline, R_HEADING_BODY[rig], tau_end, path)
