"""The SyntheticSequence API: specs and names, determinism, free space, VIO, odometry, sparse points."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.core.errors import ConfigError
from depthbench.synthetic import SyntheticSequence, SynthSequenceSpec, pretraining_specs, sequence_specs
from depthbench.synthetic.families import build_world
from depthbench.synthetic.params import FAMILY_NAMES, VioParams
from depthbench.synthetic.rigs import RIGS

OPENLORIS_NAMES = (
    ["cafe1-1", "cafe1-2"]
    + [f"market1-{i}" for i in range(1, 4)]
    + [f"corridor1-{i}" for i in range(1, 6)]
    + [f"home1-{i}" for i in range(1, 6)]
    + [f"office1-{i}" for i in range(1, 8)]
)


def test_sequence_names_and_presets():
    full = [s.name for s in sequence_specs("euroc", "full")]
    assert {"V1_01_easy", "V1_02_medium", "V2_01_easy", "MH_05_difficult"} <= set(full) and len(full) == 11
    assert [s.name for s in sequence_specs("openloris", "full")] == OPENLORIS_NAMES
    assert [s.name for s in sequence_specs("advio", "full")] == [f"advio-{i:02d}" for i in range(1, 24)]
    assert sequence_specs("scannet", "full")[0].name == "scene0000_00"
    assert [s.name for s in sequence_specs("euroc", "demo")] == ["V1_01_easy", "V1_02_medium", "V2_01_easy"]
    assert all(s.num_frames == 8 for s in sequence_specs("openloris", "tiny"))
    assert all(s.num_frames == 300 for s in sequence_specs("euroc", "demo"))
    v101, v102 = sequence_specs("euroc", "full")[5:7]
    assert v101.seed == v102.seed and v101.trajectory_seed != v102.trajectory_seed  # one room, two flights
    assert sequence_specs("euroc", "full")[0].duration_s > 100


def test_bad_specs_raise_config_errors():
    with pytest.raises(ConfigError, match="unknown family 'moon'"):
        SynthSequenceSpec(name="x", family="moon", seed=0, rig="mav", camera_rate_hz=20, duration_s=1)
    with pytest.raises(ConfigError, match="rig"):
        SynthSequenceSpec(name="x", family="euroc-vicon", seed=0, rig="boat", camera_rate_hz=20, duration_s=1)
    with pytest.raises(ConfigError, match="preset"):
        sequence_specs("euroc", "huge")
    with pytest.raises(ConfigError, match="scale_error"):
        VioParams(scale_error=0.9)


def test_timestamps_and_poses(mav_seq):
    t = mav_seq.t_ns
    assert t.dtype == np.int64 and t[0] == mav_seq.spec.t0_ns and np.all(np.diff(t) == 50_000_000)
    T = mav_seq.T_world_body
    assert T.shape == (61, 4, 4)
    np.testing.assert_allclose(
        T[:, :3, :3] @ T[:, :3, :3].transpose(0, 2, 1), np.broadcast_to(np.eye(3), (61, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(mav_seq.T_world_body_at(t[10:12]), T[10:12])
    # velocity is the derivative of position
    h = 1_000_000
    p = mav_seq.T_world_body_at(np.array([t[30] - h, t[30] + h]))[:, :3, 3]
    np.testing.assert_allclose(mav_seq.velocity_world_at(t[30:31])[0], (p[1] - p[0]) / 2e-3, atol=1e-4)
    assert mav_seq.imu.t_ns[0] < t[0] and mav_seq.imu.t_ns[-1] > t[-1]


def test_rendering_is_deterministic_in_any_order(wheeled_seq):
    rig = RIGS["openloris"]
    K = rig.K_at(106, 60)
    a3 = wheeled_seq.render(3, K, 106, 60, rig.T_body_cam)
    wheeled_seq.render(1, K, 106, 60, rig.T_body_cam)
    b3 = wheeled_seq.render(3, K, 106, 60, rig.T_body_cam)
    np.testing.assert_array_equal(a3.image, b3.image)
    clean = wheeled_seq.render(3, K, 106, 60, rig.T_body_cam, noise=False)
    noise = a3.image.astype(float) - clean.image
    assert 0.3 < noise.std() < 8.0  # sensor noise present, in 8-bit levels
    np.testing.assert_array_equal(a3.depth_m, clean.depth_m)
    assert (a3.depth_m > 0).mean() > 0.99 and 0.3 < np.median(a3.depth_m) < 15


@pytest.mark.parametrize(
    "fixture,dataset,z_range",
    [
        ("mav_seq", "euroc", (0.7, 2.6)),
        ("wheeled_seq", "openloris", (0.9, 0.93)),
        ("handheld_seq", "advio", (1.1, 1.75)),
    ],
)
def test_camera_stays_in_free_space_at_rig_height(request, fixture, dataset, z_range):
    seq = request.getfixturevalue(fixture)
    T = seq.T_world_body_at(np.linspace(seq.t_ns[0], seq.t_ns[-1], 200).astype(np.int64)) @ RIGS[dataset].T_body_cam
    assert seq.world.clearance_at(T[:, :2, 3]).min() > 0.3
    assert z_range[0] <= T[:, 2, 3].min() and T[:, 2, 3].max() <= z_range[1]
    assert seq.wheel_odometry is None or dataset == "openloris"


def test_wheeled_rig_is_planar_and_odometry_drifts(wheeled_seq):
    T = wheeled_seq.T_world_body
    np.testing.assert_allclose(T[:, 2, 3], 0.0, atol=1e-9)
    np.testing.assert_allclose(T[:, 2, 2], 1.0, atol=1e-9)  # no roll or pitch
    odo = wheeled_seq.wheel_odometry
    err = np.linalg.norm(odo[:, :3, 3] - T[:, :3, 3], axis=1)
    travelled = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1).sum()
    assert err[0] < 1e-3 and 1e-4 < err[-1] < 0.1 * travelled + 0.01
    pose, v, w = wheeled_seq.wheel_odometry_at(wheeled_seq.t_ns[:5])
    assert pose.shape == (5, 4, 4) and v.shape == (5, 3) and w.shape == (5, 3)


def test_vio_has_about_one_percent_scale_error(mav_seq):
    s = mav_seq.vio_scale
    assert 0.005 <= abs(s - 1.0) <= 0.015
    gt, vio = mav_seq.T_world_body[:, :3, 3], mav_seq.T_world_body_vio[:, :3, 3]
    ratio = np.linalg.norm(vio[-1] - vio[0]) / np.linalg.norm(gt[-1] - gt[0])
    assert ratio == pytest.approx(s, abs=0.01)
    assert 1e-4 < np.abs(vio - gt).max() < 0.05
    fixed = mav_seq.with_spec(
        vio=VioParams(
            scale_error=0.03,
            drift_velocity_std=0.0,
            translation_jitter_m=0.0,
            yaw_rate_std_deg_s=0.0,
            rotation_jitter_deg=0.0,
        )
    )
    v2 = fixed.T_world_body_vio[:, :3, 3]
    np.testing.assert_allclose(v2 - v2[0], 1.03 * (gt - gt[0]), atol=1e-9)


def test_sparse_points(mav_seq):
    rig = RIGS["euroc"]
    K = rig.K_at(376, 240)
    r = mav_seq.render(40, K, 376, 240, rig.T_body_cam)
    uv, d = mav_seq.sparse_points(40, r, K)
    assert uv.dtype == np.float32 and d.dtype == np.float32 and uv.shape == (len(d), 2)
    assert 50 <= len(d) <= 200
    true = r.depth_m[np.round(uv[:, 1]).astype(int), np.round(uv[:, 0]).astype(int)]
    rel = np.abs(d / true - 1)
    assert np.median(rel) < 0.05  # 3 % noise plus the ~1 % VIO scale
    assert 0.0 < (rel > 0.3).mean() < 0.2  # a few outliers


def test_surface_points_lie_on_surfaces(mav_seq):
    pts = mav_seq.surface_points(500, np.random.default_rng(0))
    assert pts.shape == (500, 3)
    w = mav_seq.world
    lo = w.grid_origin
    hi = lo + np.array(w.free.shape[::-1]) * w.grid_res
    assert np.all(pts[:, :2] >= lo - 25) and np.all(pts[:, :2] <= hi + 25)  # window backdrops lie outside
    assert (np.abs(pts[:, 2]) < 1e-9).mean() > 0.05  # some on the floor


def test_worlds_are_distinct():
    keys = set()
    for fam in FAMILY_NAMES[:4]:
        for seed in (500, 501):
            w = build_world(fam, seed)
            keys.add((tuple(w.texture_keys), w.num_primitives, round(float(w.clearance_m.sum()), 3)))
    assert len(keys) == 8
    specs = pretraining_specs(12)
    assert len({s.seed for s in specs}) == 12 and min(s.seed for s in specs) >= 10_000
    assert {s.family for s in specs} == set(FAMILY_NAMES)


def test_moving_objects_show_in_the_mask():
    spec = SynthSequenceSpec(
        name="advio-02",
        family="advio-mall",
        seed=31,
        rig="handheld",
        camera_rate_hz=10.0,
        duration_s=6.0,
        trajectory_seed=2,
        t0_ns=2_000_000_000,
    )
    seq = SyntheticSequence(spec)
    assert len(seq._moving) == seq.world.moving_default > 0
    obj = seq._moving[0]
    xy0, _ = obj.state(0.0)
    xy1, _ = obj.state(1.0)
    assert np.linalg.norm(xy1 - xy0) > 0.05  # it moves
    # look straight at it from 2.5 m away, from a direction with nothing in between
    tau0 = seq._tau(seq.t_ns[:1])[0]
    xy, _ = obj.state(tau0)
    for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        d = np.array([np.cos(ang), np.sin(ang)])
        line = xy[None] + np.linspace(0.4, 2.5, 30)[:, None] * d[None]
        if (seq.world.clearance_at(line) > 0.3).all():
            break
    cam = xy + 2.5 * d
    fwd = np.array([-d[0], -d[1], 0.0])
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([right, [0.0, 0.0, -1.0], fwd], 1)
    T[:3, 3] = [cam[0], cam[1], 0.4]  # below the top of every moving object
    K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
    r = seq.render_pose(T, K, 64, 48, int(seq.t_ns[0]), noise=False)
    assert r.moving_mask[23, 31]
    assert 2.5 - 0.55 < r.depth_m[23, 31] < 2.5 - 0.15  # its near side: radius or half size away
