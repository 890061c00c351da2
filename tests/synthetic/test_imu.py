"""IMU derived from the trajectory: integration reproduces it; noise follows the stated densities."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.synthetic.imu import integrate_imu

# Stated tolerances (docs/synthetic.md): over 3 s of flight, integrating the exact IMU from the true
# initial state stays within 5 mm; with ADIS16448 white noise (true biases removed) within 5 cm.
EXACT_TOL_M = 0.005
NOISY_TOL_M = 0.05
SPAN_S = 3.0


def _integrate(seq, imu):
    t = imu.t_ns
    t0 = int(seq.t_ns[0])
    sel = (t >= t0) & (t <= t0 + int(SPAN_S * 1e9))
    t = t[sel]
    gyro, accel = imu.gyro[sel], imu.accel[sel]
    if imu.bias_gyro is not None:
        gyro = gyro - imu.bias_gyro[sel]
        accel = accel - imu.bias_accel[sel]
    T0 = seq.T_world_body_at(t[:1])[0]
    v0 = seq.velocity_world_at(t[:1])[0]
    R, p, v = integrate_imu(t, gyro, accel, T0[:3, :3], T0[:3, 3], v0, gravity=seq.spec.imu.gravity_m_s2)
    T_true = seq.T_world_body_at(t)
    pos_err = np.linalg.norm(p - T_true[:, :3, 3], axis=1)
    rot_err = np.array(
        [np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)) for a, b in zip(R, T_true[:, :3, :3], strict=True)]
    )
    return pos_err, rot_err


def test_exact_imu_integrates_to_the_trajectory(mav_seq):
    imu = mav_seq.imu_at_rate(200.0, noise=False)
    pos_err, rot_err = _integrate(mav_seq, imu)
    travelled = np.linalg.norm(np.diff(mav_seq.T_world_body[:, :3, 3], axis=0), axis=1).sum()
    assert travelled > 0.5  # the test means something only if the rig moves
    assert pos_err.max() < EXACT_TOL_M
    assert np.rad2deg(rot_err.max()) < 0.01


def test_noisy_imu_integrates_within_tolerance(mav_seq):
    pos_err, rot_err = _integrate(mav_seq, mav_seq.imu)
    assert pos_err.max() < NOISY_TOL_M
    assert np.rad2deg(rot_err.max()) < 0.2


def test_noise_and_bias_statistics(mav_seq):
    imu, clean = mav_seq.imu, mav_seq.imu_at_rate(200.0, noise=False)
    np.testing.assert_array_equal(imu.t_ns, clean.t_ns)
    assert np.all(np.diff(imu.t_ns) == 5_000_000)
    p = mav_seq.spec.imu
    white_g = imu.gyro - clean.gyro - imu.bias_gyro
    white_a = imu.accel - clean.accel - imu.bias_accel
    assert white_g.std() == pytest.approx(p.gyro_noise_density * np.sqrt(200.0), rel=0.1)
    assert white_a.std() == pytest.approx(p.accel_noise_density * np.sqrt(200.0), rel=0.1)
    # bias random walk: increments have std random_walk * sqrt(dt)
    assert np.diff(imu.bias_accel, axis=0).std() == pytest.approx(p.accel_random_walk * np.sqrt(0.005), rel=0.1)


def test_at_rest_the_accelerometer_reads_gravity_along_body_up(mav_seq):
    clean = mav_seq.imu_at_rate(200.0, noise=False)
    still = clean.t_ns < clean.t_ns[0] + int(0.4e9)
    f = clean.accel[still]
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 9.81, atol=2e-3)
    np.testing.assert_allclose(clean.gyro[still], 0.0, atol=2e-3)
    # EuRoC body: x up, so the reading is about (+g, 0, 0) up to the hover pitch
    assert f[0, 0] > 9.5


def test_other_rates_and_channels(wheeled_seq):
    gyro = wheeled_seq.imu_at_rate(400.0, accel=False)
    accel = wheeled_seq.imu_at_rate(250.0, gyro=False)
    assert gyro.accel is None and gyro.gyro.shape == (len(gyro.t_ns), 3)
    assert accel.gyro is None and accel.params.rate_hz == pytest.approx(250.0)
    assert gyro.params.rate_hz == pytest.approx(400.0)
    # the same bias process at every rate
    k = np.searchsorted(wheeled_seq.imu.t_ns, gyro.t_ns[100])
    assert gyro.t_ns[100] == wheeled_seq.imu.t_ns[k]
    np.testing.assert_allclose(gyro.bias_gyro[100], wheeled_seq.imu.bias_gyro[k], atol=1e-12)


def _report_drift(mav_seq):  # helper used by the docs' numbers (not a test)
    return _integrate(mav_seq, mav_seq.imu_at_rate(200.0, noise=False))[0].max(), _integrate(mav_seq, mav_seq.imu)[
        0
    ].max()
