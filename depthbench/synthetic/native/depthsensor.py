"""Depth-sensor artefacts for synthetic depth maps: stereo shadows, edge dropouts, z-noise, range.

Active-stereo and structured-light sensors (RealSense D400, the Structure sensor of ScanNet) do
not return the renderer's clean z-depth. :func:`sensor_depth_mm` applies the effects that matter to
a depth method trained or evaluated on them:

- an occlusion shadow: background pixels that the second imager (``baseline_m`` to the right)
  cannot see, a band on the left of every foreground edge, ``fx * baseline * (1/z_fg - 1/z_bg)`` wide;
- dropouts along depth discontinuities and a sprinkle of isolated missing pixels;
- depth noise growing with the square of the distance (stereo's ``sigma_z = c z^2``), then
  quantisation to millimetres;
- a working range: closer than ``min_m`` or further than ``max_m`` is invalid (0).
"""

from __future__ import annotations

import numpy as np

__all__ = ["sensor_depth_mm"]


def sensor_depth_mm(
    depth_m: np.ndarray,
    fx_px: float,
    rng: np.random.Generator,
    *,
    baseline_m: float = 0.05,
    noise_c_per_m: float = 0.0025,
    min_m: float = 0.28,
    max_m: float = 10.0,
    edge_dropout: float = 0.6,
    speckle: float = 0.004,
    max_shadow_px: int = 48,
) -> np.ndarray:
    """Turn a clean z-depth map into what a stereo depth camera would store.

    Args:
        depth_m: (H, W) float32 z-depth in metres, 0 = no surface.
        fx_px: focal length of that image in pixels (sets the shadow width).
        rng: the random generator (seed it per frame for reproducible output).
        baseline_m: stereo baseline; 0 disables the shadow.
        noise_c_per_m: sigma_z = c * z^2 (metres).
        min_m, max_m: valid range in metres.
        edge_dropout: probability that a pixel on a depth discontinuity is missing.
        speckle: probability of an isolated missing pixel.
        max_shadow_px: widest shadow band considered.
    Returns:
        (H, W) uint16 depth in millimetres, 0 = invalid.
    """
    z = np.asarray(depth_m, dtype=np.float32)
    valid = np.isfinite(z) & (z > 0)
    z = np.where(valid, z, 0.0).astype(np.float32)
    invalid = ~valid

    if baseline_m > 0:
        disparity = np.where(valid, fx_px * baseline_m / np.maximum(z, 1e-6), 0.0).astype(np.float32)
        shadow = np.zeros_like(valid)
        width = z.shape[1]
        # no two pixels differ by more than the disparity's span, so no wider band can exist
        span = float(disparity.max() - disparity.min()) if disparity.size else 0.0
        for k in range(1, min(max_shadow_px, width - 1, int(np.floor(span))) + 1):
            # a pixel k columns to the right with k more pixels of disparity hides this one from the
            # second imager
            shadow[:, :-k] |= (disparity[:, k:] - disparity[:, :-k]) > k
        invalid |= shadow

    zc = np.where(valid, z, np.nan)
    with np.errstate(invalid="ignore"):
        gx = np.abs(np.diff(zc, axis=1, append=zc[:, -1:]))
        gy = np.abs(np.diff(zc, axis=0, append=zc[-1:, :]))
        edge = (np.nan_to_num(np.maximum(gx, gy), nan=0.0) > 0.06 * np.nan_to_num(zc, nan=1.0)) & valid
    edge[:, 1:] |= edge[:, :-1]
    edge[1:, :] |= edge[:-1, :]
    invalid |= edge & (rng.random(z.shape) < edge_dropout)
    invalid |= rng.random(z.shape) < speckle

    noisy = z + rng.standard_normal(z.shape).astype(np.float32) * noise_c_per_m * z * z
    invalid |= (noisy < min_m) | (noisy > max_m)
    mm = np.rint(np.where(invalid, 0.0, noisy) * 1000.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)
