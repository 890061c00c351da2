"""The EuRoC-like MAV flies like the real one: speed and angular-rate medians, and room to see.

Real figures: medians over 0.1 s windows of the public EuRoC ``state_groundtruth_estimate0``.
Trajectories are built without rendering (world + path only).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from depthbench.core.errors import ConfigError, ShapeError
from depthbench.synthetic import families
from depthbench.synthetic.rigs import RIGS
from depthbench.synthetic.sequence import sequence_specs
from depthbench.synthetic.trajectory import make_trajectory, motion_statistics

# (speed m/s, angular rate deg/s) medians of the real sequences
REAL = {"V1_01_easy": (0.395, 11.7), "V1_02_medium": (0.926, 29.3), "V2_01_easy": (0.309, 10.7)}
DEMO_COMMAND_FRAMES = 120  # what ``depthbench demo`` renders of each demo-preset sequence


def _circle_poses(radius_m, speed_m_s, duration_s, rate_hz):
    """A body flying a horizontal circle at constant speed, its x axis along the tangent."""
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    th = speed_m_s / radius_m * t
    T = np.tile(np.eye(4), (len(t), 1, 1))
    T[:, 0, 3] = radius_m * np.cos(th)
    T[:, 1, 3] = radius_m * np.sin(th)
    T[:, 2, 3] = 1.5
    yaw = th + np.pi / 2
    T[:, 0, 0], T[:, 0, 1] = np.cos(yaw), -np.sin(yaw)
    T[:, 1, 0], T[:, 1, 1] = np.sin(yaw), np.cos(yaw)
    return T, t


def test_motion_statistics_of_a_constant_speed_circle():
    T, t = _circle_poses(2.0, 1.0, 8.0, 200.0)
    st = motion_statistics(T, t)
    assert st.num_windows == 80 and st.window_s == 0.1
    chord_speed = 2 * 2.0 * np.sin(0.5 * 0.5 * 0.1) / 0.1  # chord of 0.05 rad over 0.1 s
    assert st.speed_median_m_s == pytest.approx(chord_speed, abs=1e-9)
    assert chord_speed == pytest.approx(0.999896, abs=1e-6)
    assert st.speed_p90_m_s == pytest.approx(chord_speed, abs=1e-9)
    assert st.angular_rate_median_deg_s == pytest.approx(np.rad2deg(0.5), abs=1e-6)  # 28.6479 deg/s
    assert st.angular_rate_p90_deg_s == pytest.approx(28.647890, abs=1e-5)
    # 4 rad of arc from angle 0: x spans the diameter, y from 2 sin(4) = -1.514 to 2 (to the 5 ms samples)
    np.testing.assert_allclose(st.extent_m, (4.0, 2.0 - 2.0 * np.sin(4.0), 0.0), atol=1e-5)


def test_motion_statistics_windows_follow_the_sample_times():
    T, t = _circle_poses(2.0, 1.0, 10.0, 200.0)
    # every other sample: the same 0.1 s windows, the same numbers
    a, b = motion_statistics(T, t), motion_statistics(T[::2], t[::2])
    assert (a.num_windows, a.speed_median_m_s) == (b.num_windows, pytest.approx(b.speed_median_m_s, abs=1e-12))
    # 0.5 s windows: the chord of 0.25 rad
    c = motion_statistics(T, t, window_s=0.5)
    assert c.num_windows == 20
    assert c.speed_median_m_s == pytest.approx(2 * 2.0 * np.sin(0.125) / 0.5, abs=1e-9)
    assert c.angular_rate_median_deg_s == pytest.approx(np.rad2deg(0.5), abs=1e-6)


def test_motion_statistics_rejects_bad_input():
    T, t = _circle_poses(2.0, 1.0, 1.0, 100.0)
    with pytest.raises(ShapeError, match=r"poses must have shape \(101, 4, 4\)"):
        motion_statistics(T[:-1], t)
    with pytest.raises(ConfigError, match="strictly increasing"):
        motion_statistics(T, t[::-1])
    with pytest.raises(ConfigError, match="less than one 2.0 s window"):
        motion_statistics(T, t, window_s=2.0)


def _demo_trajectory(name, frames, preset="demo"):
    spec = next(s for s in sequence_specs("euroc", preset) if s.name == name)
    if frames is not None:
        spec = dataclasses.replace(spec, duration_s=(frames - 1) / spec.camera_rate_hz)
    world = families.build_world(spec.family, spec.seed)
    lead = spec.imu.lead_s
    traj = make_trajectory(world, spec, lead + spec.duration_s + spec.imu.tail_s)
    tau_frames = lead + np.arange(spec.num_frames) / spec.camera_rate_hz
    return spec, world, traj, tau_frames


@pytest.mark.parametrize("preset,frames", [("demo", None), ("demo", DEMO_COMMAND_FRAMES), ("full", None)],
                         ids=["demo-preset", "demo-command", "full-preset"])
@pytest.mark.parametrize("name", list(REAL))
def test_euroc_flights_match_the_real_speed_and_angular_rate(name, preset, frames):
    spec, _, traj, tau = _demo_trajectory(name, frames, preset)
    st = motion_statistics(traj, np.arange(tau[0], tau[-1] + 1e-9, 0.005))
    speed, rate = REAL[name]
    assert 0.75 * speed <= st.speed_median_m_s <= 1.25 * speed
    assert 0.75 * rate <= st.angular_rate_median_deg_s <= 1.25 * rate
    assert st.speed_p90_m_s > st.speed_median_m_s


@pytest.mark.parametrize("name", ["V1_02_medium", "V2_01_easy"])
def test_demo_flights_keep_away_from_walls(name):
    _, world, traj, tau = _demo_trajectory(name, DEMO_COMMAND_FRAMES)
    rig = RIGS["euroc"]
    xy = traj.position(tau)[:, :2]
    assert world.flight_region is not None and world.plan_clearance_at(xy).min() > 0.3
    assert world.clearance_at(xy).min() > 0.9  # the clutter keeps out of the flight volume
    # median z-depth of every 4th frame, coarse ray casts at a 16th of cam0's resolution
    K = rig.K_at(94, 60)
    medians = []
    for T in traj.T_world_body(tau[::4]):
        depth = world.raycast(T @ rig.T_body_cam, K, 94, 60).depth_m
        medians.append(np.median(depth[np.isfinite(depth)]))
    assert np.mean(np.asarray(medians) < 1.0) < 0.10 and np.median(medians) > 2.0
