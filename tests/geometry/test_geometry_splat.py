"""The splatted z-buffer: erosions give the square-by-square drawing's bits; a hand-computed case."""

from __future__ import annotations

import numpy as np
import pytest

from depthbench.geometry.splat import splat_depth, zbuffer_squares, zbuffer_squares_loop


def test_two_squares_by_hand():
    # a radius-1 square at depth 2 around (row 1, col 1) and a radius-0 point at depth 1 inside it;
    # a radius-2 square at depth 3 centred just outside the image (col -1) reaches cols 0 and 1
    u = np.array([1, 2, -1])
    v = np.array([1, 2, 4])
    z = np.array([2.0, 1.0, 3.0])
    r = np.array([1, 0, 2])
    want = np.full((5, 4), np.inf)
    want[0:3, 0:3] = 2.0
    want[2, 2] = 1.0
    want[2:5, 0:2] = np.minimum(want[2:5, 0:2], 3.0)
    got = zbuffer_squares(u, v, z, r, 5, 4)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(zbuffer_squares_loop(u, v, z, r, 5, 4), want)


def test_no_point_leaves_every_pixel_empty():
    empty = np.zeros(0, np.int64)
    got = zbuffer_squares(empty, empty, np.zeros(0), empty, 3, 4)
    assert got.shape == (3, 4) and np.isinf(got).all()


@pytest.mark.parametrize("seed", range(6))
def test_erosions_give_the_bits_of_drawing_every_square(seed):
    rng = np.random.default_rng(seed)
    h, w, n = 23, 31, 400
    r = rng.integers(0, 9, n) if seed % 2 else rng.choice([0, 1, 2, 8], n)  # gaps between the radii
    # centres anywhere their square still meets the image, some on the same pixel
    u = rng.integers(-r, w + r)
    v = rng.integers(-r, h + r)
    u[:20], v[:20] = 5, 7
    z = rng.uniform(0.1, 10.0, n)
    fast, loop = zbuffer_squares(u, v, z, r, h, w), zbuffer_squares_loop(u, v, z, r, h, w)
    assert fast.dtype == loop.dtype == np.float64
    np.testing.assert_array_equal(fast.view(np.uint64), loop.view(np.uint64))
    assert np.isfinite(fast).mean() > 0.5 and np.isinf(fast).any() == np.isinf(loop).any()


def test_splat_depth_of_a_wall():
    # a wall of points 2 m in front of the camera, 5 cm apart: the squares close the gaps, and
    # the depth is the wall's everywhere but at the far edges it does not reach
    xs, ys = np.meshgrid(np.arange(-2.0, 2.0, 0.05), np.arange(-1.5, 1.5, 0.05))
    points = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 2.0)], 1)
    K = np.array([[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]])
    depth = splat_depth(points, np.eye(4), K, 48, 64, spacing_m=0.05)
    assert depth.dtype == np.float32 and depth.shape == (48, 64)
    assert (depth == 2.0).all()
