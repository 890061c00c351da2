"""Rendered depth against analytic depth, and culling against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.synthetic import scene as scene_mod
from depthbench.synthetic.families import build_world
from depthbench.synthetic.params import ImageParams
from depthbench.synthetic.render import render_view
from depthbench.synthetic.scene import WorldBuilder

K = np.array([[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]])
W, H = 32, 24


def _world(add):
    b = WorldBuilder("test", (-5, -5, 5, 5))
    m = b.material("checker", 3, 0.01)
    add(b, m)
    b.light([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    return b.build()


def _render(world, T=np.eye(4)):
    return render_view(world, T, K, W, H, tau=0.0, params=ImageParams(), rng=None, moving=[], exposure_seed=(0,))


def test_fronto_parallel_wall_at_2m_is_2_everywhere():
    # camera at the world origin looking along world +x (optical axes: x = -y_w, y = -z_w, z = +x_w)
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    world = _world(lambda b, m: b.quad([2.0, 0.0, 0.0], [0, 1, 0], [0, 0, 1], 4.0, 4.0, m))
    r = _render(world, T)
    assert r.depth_m.dtype == np.float32 and r.depth_m.shape == (H, W)
    np.testing.assert_allclose(r.depth_m, 2.0, rtol=0, atol=2e-6)
    assert r.image.shape == (H, W, 3) and r.image.dtype == np.uint8 and r.image.max() > 0


def test_tilted_plane_follows_its_equation():
    # plane z = z0 + a x + b y in camera coordinates; along pixel ray (xb, yb, 1): z = z0 / (1 - a xb - b yb)
    z0, a, b_ = 3.0, 0.4, -0.25
    n = np.array([-a, -b_, 1.0])
    u = np.array([1.0, 0.0, a])
    v = np.cross(n, u)
    world = _world(lambda b, m: b.quad([0.0, 0.0, z0], u, v, 50.0, 50.0, m))
    r = _render(world)
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    xb, yb = (uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1]
    expected = z0 / (1.0 - a * xb - b_ * yb)
    np.testing.assert_allclose(r.depth_m, expected, rtol=2e-6)


def test_box_in_front_of_wall():
    def add(b, m):
        b.quad([0.0, 0.0, 6.0], [1, 0, 0], [0, 1, 0], 50.0, 50.0, m)  # wall at z = 6
        b.box([0.0, 0.0, 3.0], np.eye(3), [0.3, 0.3, 0.5], m)  # front face at z = 2.5

    r = _render(_world(add))
    assert r.depth_m[11, 15] == pytest.approx(2.5, abs=1e-5)  # box front face
    assert r.depth_m[0, 0] == pytest.approx(6.0, abs=1e-5)  # wall behind, beside the box
    # the box spans |x| <= 0.3 at z = 2.5: u within cx +- 40 * 0.3 / 2.5 = +-4.8 px
    row = r.depth_m[11]
    on_box = np.abs(np.arange(W) - K[0, 2]) < 4.7
    np.testing.assert_allclose(row[on_box], 2.5, atol=1e-5)
    np.testing.assert_allclose(row[np.abs(np.arange(W) - K[0, 2]) > 4.9], 6.0, atol=1e-5)


def test_vertical_cylinder_nearest_point():
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    world = _world(lambda b, m: b.cylinder(3.0, 0.0, -1.0, 1.0, 0.5, m))
    r = _render(world, T)
    assert r.depth_m[11, 15] == pytest.approx(2.5 + 0.5 - np.sqrt(0.25 - (0.5 / 40) ** 2), abs=2e-3)
    assert r.depth_m[0, 0] == 0.0  # no surface -> 0
    # side hit: depth of pixel column u follows the circle: z = 3 - sqrt(r^2 - x^2) with x = z (u-cx)/f
    row = r.depth_m[11]
    hit = row > 0
    x = row[hit] * (np.arange(W)[hit] - K[0, 2]) / K[0, 0]
    np.testing.assert_allclose((row[hit] - 3.0) ** 2 + x**2, 0.25, atol=1e-4)


def test_screen_space_culling_matches_brute_force(monkeypatch):
    world = build_world("openloris-office", 15)
    cells = np.argwhere(world.clearance_m > 0.6)
    xy = world.grid_to_world(cells[len(cells) // 2][None])[0]
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]) @ np.diag([1, 1, 1])
    T[:3, 3] = [xy[0], xy[1], 1.2]
    fast = world.raycast(T, K, W, H)

    def full(corners, R, o, K_, W_, H_):
        return np.tile(np.array([0, W_, 0, H_]), (len(corners), 1))

    monkeypatch.setattr(scene_mod, "_screen_rects", full)
    slow = world.raycast(T, K, W, H)
    np.testing.assert_array_equal(fast.depth_m, slow.depth_m)
    np.testing.assert_array_equal(fast.material, slow.material)
    assert np.isfinite(fast.depth_m).mean() > 0.99


def test_depth_only_render_is_the_full_renders_depth():
    # ScanNet's depth stream and OpenLORIS's raw depth are rendered without shading: same depth
    from dataclasses import replace

    from depthbench.synthetic.rigs import rig_for
    from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

    spec = sequence_specs("scannet", "tiny")[0]
    seq = SyntheticSequence(replace(spec, duration_s=3 / spec.camera_rate_hz))
    rig = rig_for("scannet")
    K = rig.K_at(64, 48)
    for i in range(seq.num_frames):
        depth = seq.render_depth(i, K, 64, 48, rig.T_body_cam)
        full = seq.render(i, K, 64, 48, rig.T_body_cam, noise=False).depth_m
        assert depth.dtype == np.float32 and np.array_equal(depth, full) and (depth > 0).mean() > 0.5


@pytest.mark.parametrize("chunk", [7, 1 << 15])
def test_shade_in_chunks_equals_the_whole_image_form_bit_for_bit(mav_seq, monkeypatch, chunk):
    # the synthetic data (and every number of the demo) depend on these bits: the chunked,
    # per-component form must not move one
    from depthbench.synthetic import render
    from depthbench.synthetic.reference import shade_rows

    monkeypatch.setattr(render, "SHADE_CHUNK", chunk)
    from depthbench.synthetic.rigs import rig_for

    K_view = np.array([[60.0, 0.0, 39.5], [0.0, 60.0, 29.5], [0.0, 0.0, 1.0]])
    for i in (0, 20, 40):
        T = mav_seq.T_world_body[i] @ rig_for("euroc").T_body_cam
        buf = mav_seq.world.raycast(T, K_view, 80, 60, moving=mav_seq._moving, tau=0.0)
        assert np.isfinite(buf.depth_m).sum() > 0
        got = render.shade(mav_seq.world, buf, K_view, mav_seq.spec.image)
        want = shade_rows(mav_seq.world, buf, K_view, mav_seq.spec.image)
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))


@pytest.mark.parametrize("dataset", ["euroc", "openloris", "advio"])
def test_ray_cast_and_render_equal_the_reference_forms_bit_for_bit(dataset, monkeypatch):
    # masked copies in the z-test and the per-axis slab test must write the buffers (and the
    # images) that the gathering, row-reduced forms wrote, boxes and (ADVIO's) moving objects included
    from dataclasses import replace

    from depthbench.synthetic import scene
    from depthbench.synthetic.reference import reference_forms
    from depthbench.synthetic.rigs import rig_for
    from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

    box_pixels = []
    hit_box = scene._hit_box

    def counted(buf, sl, *args):  # how many pixels the fast slab test wrote
        before = buf.depth_m[sl].copy()
        hit_box(buf, sl, *args)
        box_pixels.append(int((buf.depth_m[sl] != before).sum()))

    monkeypatch.setattr(scene, "_hit_box", counted)
    spec = sequence_specs(dataset, "tiny")[0]
    seq = SyntheticSequence(replace(spec, duration_s=30 / spec.camera_rate_hz))
    rig = rig_for(dataset)
    K = rig.K_at(80, 60)
    moving_pixels = 0
    for i in (0, 14, 29):
        T = seq.T_world_body[i] @ rig.T_body_cam
        tau = float(seq._tau(seq.t_ns[i : i + 1])[0])  # the frame's time: moving objects where rendered
        fast = seq.world.raycast(T, K, 80, 60, moving=seq._moving, tau=tau)
        fast_image = seq.render(i, K, 80, 60, rig.T_body_cam).image
        with reference_forms():
            slow = seq.world.raycast(T, K, 80, 60, moving=seq._moving, tau=tau)
            slow_image = seq.render(i, K, 80, 60, rig.T_body_cam).image
        moving_pixels += int(fast.moving.sum())
        for name in ("depth_m", "material", "uv_m", "normal", "moving"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
        np.testing.assert_array_equal(fast_image, slow_image)
    assert sum(box_pixels) > 100  # the slab test was exercised
    assert (moving_pixels > 0) == (dataset == "advio")  # ADVIO's people and carts are in view
