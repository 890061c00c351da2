"""Image formation: Lambertian shading, textures at physical scale, exposure, optics, sensor noise.

Per pixel: ``radiance = albedo * brightness * (ambient + sum_l I_l max(0, n.l) / (1 + (d_l / r0)^2))``
(``r0`` per world: 3 m, more where lights are sparse), the light sum normalised so that an
unoccluded surface facing a typical light gets about 1. The camera multiplies by a gain: a
partial auto-exposure that pulls the frame's median linear level towards ``exposure_target``
(strength ``auto_exposure``: 0 = fixed exposure, 1 = full), times a smooth drift
``exp(exposure_log_std * s(t))`` (``s`` a sum of sinusoids of period ~``exposure_period_s``, a
deterministic function of time), times a tiny per-frame jitter; it applies vignetting and a
Gaussian blur, adds shot and read noise, clips, applies the gamma curve and quantises to uint8.
Textures are sampled trilinearly from mip levels chosen by the pixel footprint on the surface
(metres per pixel over metres per texel), which avoids aliasing on far and grazing surfaces.
No shadows, no specular highlights.
"""

from __future__ import annotations

import cv2
import numpy as np

from depthbench.core.errors import ShapeError

__all__ = ["render_view", "render_depth", "exposure_gain", "shade"]



def exposure_gain(tau: float, params, seed) -> float:
    """Smooth auto-exposure gain at time ``tau`` (seconds), deterministic in ``seed``."""
    if params.exposure_log_std == 0:
        return 1.0
    rng = np.random.default_rng([*seed, 0xE7])
    total = 0.0
    count = 4
    for _ in range(count):
        period = params.exposure_period_s * rng.uniform(0.5, 2.0)
        total += np.sin(2 * np.pi * tau / period + rng.uniform(0, 2 * np.pi))
    return float(np.exp(params.exposure_log_std * total / np.sqrt(count / 2)))


#: Pixels shaded at a time: the temporaries of one chunk stay in the CPU's cache.
SHADE_CHUNK = 1 << 15


def shade(world, buf, K, params) -> np.ndarray:
    """(H, W, 3) float32 linear radiance of the visible surfaces (0 where there is none).

    Works on chunks of :data:`SHADE_CHUNK` pixels with one array per vector component; every
    pixel's arithmetic (each dot product summed x, y, z in order) does not depend on the chunking.
    """
    H, W = buf.depth_m.shape
    flat_hit = np.isfinite(buf.depth_m).ravel()
    out = np.zeros((H * W, 3), np.float32)
    if not flat_hit.any():
        return out.reshape(H, W, 3)
    idx = None if flat_hit.all() else np.flatnonzero(flat_hit)

    def take(a, ch):
        a = a.reshape(H * W, ch) if ch > 1 else a.reshape(H * W)
        return a if idx is None else a[idx]

    z, D, n = take(buf.depth_m, 1), take(buf.dirs_world, 3), take(buf.normal, 3)
    mat, uv = take(buf.material, 1), take(buf.uv_m, 2)
    view = {"focal": np.float32(0.5 * (K[0, 0] + K[1, 1])), "origin": buf.origin.astype(np.float32),
            "lights": [(lp.astype(np.float32), (lc * world.light_norm).astype(np.float32))
                       for lp, lc in zip(world.lights_pos, world.lights_rgb, strict=True)]}
    radiance = np.empty((len(z), 3), np.float32)
    for s in range(0, len(z), SHADE_CHUNK):
        e = min(s + SHADE_CHUNK, len(z))
        radiance[s:e] = _shade_points(world, params, view, z[s:e], D[s:e], n[s:e], mat[s:e], uv[s:e])
    if idx is None:
        return radiance.reshape(H, W, 3)
    out[idx] = radiance
    return out.reshape(H, W, 3)


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _shade_points(world, params, view, z, D, n, mat, uv) -> np.ndarray:
    """(P, 3) float32 radiance of P surface points: z (P,) depth, D (P, 3) ray directions (z = 1),
    n (P, 3) normals, mat (P,) materials, uv (P, 2) surface coordinates in metres."""
    Dc = [np.ascontiguousarray(D[:, k]) for k in range(3)]
    nc = [np.ascontiguousarray(n[:, k]) for k in range(3)]
    dn2 = _dot(Dc, Dc)
    p = [Dc[k] * z + view["origin"][k] for k in range(3)]
    cos_view = np.abs(_dot(nc, Dc)) / np.sqrt(dn2)
    footprint = z * dn2 / (view["focal"] * np.maximum(cos_view, np.float32(0.2)))
    scale = world.mat_scale[mat]
    level = np.log2(np.maximum(footprint / scale, np.float32(1e-6))) + np.float32(params.lod_bias)
    tx = uv[:, 0] / scale + world.mat_offset[mat, 0]
    ty = world.mat_offset[mat, 1] - uv[:, 1] / scale
    albedo = world.atlas.sample(world.mat_tex[mat], tx, ty, level)
    albedo *= world.mat_tint[mat]
    irr = [np.full(len(z), params.ambient, np.float32) for _ in range(3)]
    inv_falloff2 = np.float32(1.0 / world.light_falloff_m ** 2)
    for lp, lc in view["lights"]:
        L = [lp[k] - p[k] for k in range(3)]
        d2 = _dot(L, L)
        ndl = _dot(nc, L)
        np.maximum(ndl, 0.0, out=ndl)
        w = ndl / (np.sqrt(d2) * (1.0 + d2 * inv_falloff2))
        for k in range(3):
            irr[k] += w * lc[k]
    albedo *= np.stack(irr, 1)
    albedo *= np.float32(world.brightness)
    return albedo


def _checked_view(K, width, height) -> tuple[np.ndarray, int, int]:
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3):
        raise ShapeError(f"K: expected shape (3, 3), got {K.shape}")
    W, H = int(width), int(height)
    if W < 2 or H < 2:
        raise ShapeError(f"render size must be at least 2 x 2, got {W} x {H}")
    return K, W, H


def _depth_image(buf) -> np.ndarray:
    return np.where(np.isfinite(buf.depth_m), buf.depth_m, 0.0).astype(np.float32)


def render_depth(world, T_world_cam, K, width, height, *, tau, moving) -> np.ndarray:
    """(H, W) float32 z-depth in metres of one view, 0 where no surface: the ``depth_m`` that
    :func:`render_view` gives for the same view, without shading the image."""
    K, W, H = _checked_view(K, width, height)
    return _depth_image(world.raycast(T_world_cam, K, W, H, moving=moving, tau=tau))


def render_view(world, T_world_cam, K, width, height, *, tau, params, rng, moving, exposure_seed):
    """Render one view; see :class:`depthbench.synthetic.sequence.Render` for the result."""
    from depthbench.synthetic.sequence import Render

    K, W, H = _checked_view(K, width, height)
    buf = world.raycast(T_world_cam, K, W, H, moving=moving, tau=tau)
    radiance = shade(world, buf, K, params)
    gain = exposure_gain(tau, params, exposure_seed) * world.exposure
    if params.auto_exposure > 0:
        lum = radiance[::4, ::4].mean(axis=2)
        level = float(np.median(lum)) * gain
        if level > 0:
            gain *= float(np.clip((params.exposure_target / level) ** params.auto_exposure, 0.25, 4.0))
    if rng is not None and params.frame_gain_jitter > 0:
        gain *= float(np.exp(rng.normal(0, params.frame_gain_jitter)))
    img = radiance * np.float32(gain)
    if params.vignetting > 0:
        img *= _vignette(K, W, H, params.vignetting)[..., None]
    sigma = params.blur_sigma_px * H / 480.0
    if sigma > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
    if rng is not None:
        var = params.read_noise ** 2 + params.shot_noise * np.clip(img, 0, None)
        img = img + np.sqrt(var) * rng.standard_normal(img.shape, dtype=np.float32)
    img = np.clip(img, 0.0, 1.0) ** np.float32(1.0 / params.gamma)
    image = np.round(img * 255.0).astype(np.uint8)
    return Render(image=image, depth_m=_depth_image(buf), T_world_cam=np.asarray(T_world_cam, np.float64).copy(),
                  moving_mask=buf.moving.copy(), gain=float(gain))


_VIG: dict = {}


def _vignette(K, W, H, strength):
    key = (tuple(np.round(K.ravel(), 6)), W, H, strength)
    v = _VIG.get(key)
    if v is None:
        u, vv = np.meshgrid(np.arange(W), np.arange(H))
        x = (u - K[0, 2]) / K[0, 0]
        y = (vv - K[1, 2]) / K[1, 1]
        r2 = x * x + y * y
        r2max = max(((np.array([0, W - 1]) - K[0, 2]) / K[0, 0]) ** 2) + max(
            ((np.array([0, H - 1]) - K[1, 2]) / K[1, 1]) ** 2)
        v = (1.0 - strength * r2 / r2max).astype(np.float32)
        if len(_VIG) > 16:
            _VIG.clear()
        _VIG[key] = v
    return v
