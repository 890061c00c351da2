"""The renderer's earlier, plainer forms, kept as references.

They exist to check that the faster forms in :mod:`depthbench.synthetic.render` and
:mod:`depthbench.synthetic.scene` give the same bits (the synthetic data, and so every number of
the demo, depend on them) and as the baseline of ``benchmarks/bench_render.py``. Nothing else
should call them: rendering goes through :func:`~depthbench.synthetic.render.shade` and
:meth:`~depthbench.synthetic.scene.World.raycast`.

- :func:`shade_rows`: the whole-image shading with (P, 3) vector rows and ``einsum`` dot products;
- :func:`write_gather`: the z-test with boolean gathers and scatters;
- :func:`hit_box_rows`: the box's slab test with reductions over a trailing axis of 3.

Each has the signature and the outputs of the function it stands for; :func:`reference_forms`
puts all three in place of their faster forms for the duration of a ``with`` block.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from depthbench.synthetic import render, scene
from depthbench.synthetic.scene import NEAR_M, HitBuffers

__all__ = ["shade_rows", "write_gather", "hit_box_rows", "reference_forms"]


@contextmanager
def reference_forms() -> Iterator[None]:
    """Render with the reference forms inside the block (the renderer's module attributes are
    swapped and restored: for one thread, in a benchmark or a test)."""
    saved = render.shade, scene._write, scene._hit_box
    render.shade, scene._write, scene._hit_box = shade_rows, write_gather, hit_box_rows
    try:
        yield
    finally:
        render.shade, scene._write, scene._hit_box = saved


def shade_rows(world, buf: HitBuffers, K: np.ndarray, params) -> np.ndarray:
    """(H, W, 3) float32 linear radiance, as :func:`depthbench.synthetic.render.shade`."""
    H, W = buf.depth_m.shape
    hit = np.isfinite(buf.depth_m).ravel()
    out = np.zeros((H * W, 3), np.float32)
    if not hit.any():
        return out.reshape(H, W, 3)
    z = buf.depth_m.ravel()[hit]
    D, n = buf.dirs_world.reshape(-1, 3)[hit], buf.normal.reshape(-1, 3)[hit]
    mat, uv = buf.material.ravel()[hit], buf.uv_m.reshape(-1, 2)[hit]
    dn2 = np.einsum("ij,ij->i", D, D)
    p = D * z[:, None] + buf.origin[None].astype(np.float32)
    cos_view = np.abs(np.einsum("ij,ij->i", n, D)) / np.sqrt(dn2)
    focal = np.float32(0.5 * (K[0, 0] + K[1, 1]))
    footprint = z * dn2 / (focal * np.maximum(cos_view, np.float32(0.2)))
    scale = world.mat_scale[mat]
    level = np.log2(np.maximum(footprint / scale, np.float32(1e-6))) + np.float32(params.lod_bias)
    albedo = world.atlas.sample(world.mat_tex[mat], uv[:, 0] / scale + world.mat_offset[mat, 0],
                                world.mat_offset[mat, 1] - uv[:, 1] / scale, level) * world.mat_tint[mat]
    irr = np.full((len(z), 3), params.ambient, np.float32)
    inv_falloff2 = np.float32(1.0 / world.light_falloff_m ** 2)
    for lp, lc in zip(world.lights_pos, world.lights_rgb, strict=True):
        L = lp[None].astype(np.float32) - p
        d2 = np.einsum("ij,ij->i", L, L)
        ndl = np.maximum(np.einsum("ij,ij->i", n, L), 0.0)
        w = ndl / (np.sqrt(d2) * (1.0 + d2 * inv_falloff2))
        irr += w[:, None] * (lc * world.light_norm).astype(np.float32)[None]
    out[hit] = albedo * irr * np.float32(world.brightness)
    return out.reshape(H, W, 3)


def write_gather(buf: HitBuffers, sl, t, mask, mat, uv_a, uv_b, normal, moving: bool) -> None:
    """The z-test of ``scene._write``, through boolean indexing."""
    zb = buf.depth_m[sl]
    closer = mask & (t < zb)
    if not closer.any():
        return
    zb[closer] = t[closer]
    buf.material[sl][closer] = mat[closer] if isinstance(mat, np.ndarray) else mat
    uvb = buf.uv_m[sl]
    uvb[closer, 0] = uv_a[closer]
    uvb[closer, 1] = uv_b[closer]
    buf.normal[sl][closer] = normal[closer] if normal.ndim == 3 else normal
    buf.moving[sl][closer] = moving


def hit_box_rows(buf: HitBuffers, sl, o, c, R, half, mats, moving) -> None:
    """``scene._hit_box`` with (h, w, 3) slab arrays reduced over their last axis."""
    D = buf.dirs_world[sl]
    Dl = D @ R.astype(np.float32)  # (h, w, 3) local directions
    ol = (R.T @ (o - c)).astype(np.float32)
    h = half.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / Dl
        t1 = (-h - ol) * inv
        t2 = (h - ol) * inv
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    tmin = np.where(np.isnan(tmin), -np.inf, tmin)
    tmax = np.where(np.isnan(tmax), np.inf, tmax)
    tnear, tfar = tmin.max(-1), tmax.min(-1)
    mask = (tnear <= tfar) & (tnear > NEAR_M)
    if not mask.any():
        return
    axis = tmin.argmax(-1)
    pl = ol + tnear[..., None] * Dl
    dsel = np.take_along_axis(Dl, axis[..., None], -1)[..., 0]
    sgn = np.where(dsel > 0, -1.0, 1.0).astype(np.float32)
    normal = (R.astype(np.float32).T[axis]) * sgn[..., None]
    mat = np.where((axis == 2) & (sgn > 0), mats[1], mats[0]).astype(np.int32)
    x, y, z = pl[..., 0], pl[..., 1], pl[..., 2] + h[2]
    write_gather(buf, sl, tnear, mask, mat, np.where(axis == 0, y + 1.7, x), np.where(axis == 2, y + 3.1, z),
                 normal, moving)
