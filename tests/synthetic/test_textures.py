"""Texture library: determinism, variety, mirrored addressing and mip levels."""

from __future__ import annotations

import numpy as np

from depthbench.synthetic.textures import KINDS, PHOTO_SOURCES, TILE, TextureAtlas, _photo, make_texture


def test_every_kind_and_photo_source_builds():
    for kind in KINDS:
        t = make_texture(kind, 7)
        assert t.shape == (TILE, TILE, 3) and t.dtype == np.float32 and 0 <= t.min() and t.max() <= 1
        np.testing.assert_array_equal(t, make_texture(kind, 7))
        assert np.abs(t - make_texture(kind, 8)).mean() > 1e-3  # variants differ
    for name in PHOTO_SOURCES:
        assert _photo(name).shape[2] == 3


def test_sampling_mirrors_and_mips():
    tex = make_texture("photo", 3)
    atlas = TextureAtlas([make_texture("checker", 1), tex])
    ids = np.ones(5, np.int64)
    y = np.full(5, 10.5)
    x = np.array([10.5, -10.5 + 1.0, 2 * TILE + 10.5, 2 * TILE - 10.5, TILE + 0.5])
    got = atlas.sample(ids, x, y, np.zeros(5))
    np.testing.assert_allclose(got[0], tex[10, 10], atol=1e-6)  # texel centre
    np.testing.assert_allclose(got[1], tex[10, 9], atol=1e-6)  # x = -9.5 mirrors to texel 9
    np.testing.assert_allclose(got[2], tex[10, 10], atol=1e-6)  # period 2 * TILE
    np.testing.assert_allclose(got[3], tex[10, 10], atol=1e-6)  # mirrored copy
    np.testing.assert_allclose(got[4], tex[10, TILE - 1], atol=1e-6)  # first texel of the mirror
    top = atlas.sample(ids[:1], np.array([5.0]), np.array([5.0]), np.array([8.0]))
    np.testing.assert_allclose(top[0], tex.reshape(-1, 3).mean(0), atol=1e-5)  # 1x1 level = mean
