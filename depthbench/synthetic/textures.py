"""Texture library: photographs cut into patches and procedural patterns, with mip pyramids.

Every texture is a square tile of ``TILE`` x ``TILE`` texels of linear RGB albedo in [0, 1],
addressed with mirrored repeat (seamless without being periodic in TILE), generated
deterministically from ``(kind, variant)``. Its physical size comes from the material that uses it
(metres per texel), so the same tile can be a 1 m poster or a 3 m stretch of wall.

Kinds: "photo" (a crop of one of the bundled scikit-image photographs at a random scale, rotation,
flip and colour grade), "paint" (plain painted wall: flat colour, very low-frequency shading and
a faint fine grain), "plaster", "concrete", "carpet", "stripes", "checker", "tiles", "wood",
"bricks", "fabric", "metal", "foliage". Variants are unbounded integers, so the number of distinct
textures is limited only by the seeds used.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

__all__ = ["TILE", "KINDS", "make_texture", "TextureAtlas", "PHOTO_SOURCES"]

TILE = 256
LEVELS = 9  # 256, 128, ..., 1

KINDS = ("photo", "paint", "plaster", "concrete", "carpet", "stripes", "checker", "tiles", "wood",
         "bricks", "fabric", "metal", "foliage")

PHOTO_SOURCES = ("astronaut", "coffee", "chelsea", "cat", "rocket", "hubble_deep_field",
                 "immunohistochemistry", "retina", "colorwheel", "camera", "brick", "grass", "gravel",
                 "moon", "coins", "clock", "page", "text", "cell", "motorcycle_left", "motorcycle_right",
                 "logo")


@functools.cache
def _photo(name: str) -> np.ndarray:
    """A bundled photograph as (h, w, 3) float32 sRGB in [0, 1]."""
    import skimage.data as data

    if name.startswith("motorcycle"):
        left, right, _ = data.stereo_motorcycle()
        img = left if name.endswith("left") else right
    else:
        img = getattr(data, name)()
    img = np.asarray(img)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[2] == 4:
        img = img[:, :, :3]
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 1) * 255
    return (img.astype(np.float32) / 255.0).copy()


def _srgb_to_linear(x: np.ndarray) -> np.ndarray:
    return np.power(np.clip(x, 0, 1), 2.2).astype(np.float32)


def _noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth value noise (size, size) in about [-1, 1], `cells` features per tile side (periodic)."""
    cells = max(1, int(cells))
    grid = rng.standard_normal((cells, cells)).astype(np.float32)
    tiled = np.tile(grid, (3, 3))
    up = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    return up[size:2 * size, size:2 * size]


def _fbm(rng: np.random.Generator, size: int, base_cells: int, octaves: int, persistence: float = 0.5):
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    cells = base_cells
    for _ in range(octaves):
        out += amp * _noise(rng, size, cells)
        total += amp
        amp *= persistence
        cells *= 2
        if cells > size // 2:
            break
    return out / total


def _colour(rng: np.random.Generator, sat=(0.1, 0.6), val=(0.3, 0.9)) -> np.ndarray:
    hue = rng.uniform(0, 1)
    s = rng.uniform(*sat)
    v = rng.uniform(*val)
    rgb = np.clip(np.abs(np.mod(hue * 6 + np.array([0.0, 4.0, 2.0]), 6) - 3) - 1, 0, 1)
    return (v * ((1 - s) + s * rgb)).astype(np.float32)


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0, 1)[..., None]
    return a * (1 - t) + b * t


def _coords(size: int):
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    return x / size, y / size


def _kind_photo(rng, size):
    name = PHOTO_SOURCES[rng.integers(len(PHOTO_SOURCES))]
    img = _photo(name)
    h, w = img.shape[:2]
    side = int(rng.uniform(0.2, 1.0) * min(h, w))
    side = max(32, side)
    y0 = rng.integers(0, h - side + 1)
    x0 = rng.integers(0, w - side + 1)
    crop = img[y0:y0 + side, x0:x0 + side]
    crop = cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA if side > size else cv2.INTER_CUBIC)
    crop = np.rot90(crop, rng.integers(4))
    if rng.uniform() < 0.5:
        crop = crop[:, ::-1]
    grey = crop.mean(axis=2, keepdims=True)
    sat = rng.uniform(0.3, 1.2)
    crop = grey + sat * (crop - grey)
    tint = 1.0 + rng.uniform(-0.25, 0.25, 3).astype(np.float32)
    contrast = rng.uniform(0.6, 1.2)
    crop = (crop - 0.5) * contrast + 0.5 + rng.uniform(-0.1, 0.1)
    return _srgb_to_linear(crop * tint)


def _kind_paint(rng, size):
    base = _colour(rng, sat=(0.0, 0.25), val=(0.55, 0.95))
    low = _fbm(rng, size, 2, 2) * rng.uniform(0.01, 0.04)
    grain = _noise(rng, size, size // 2) * rng.uniform(0.005, 0.02)
    return _srgb_to_linear(base[None, None] * (1 + low + grain)[..., None])


def _kind_plaster(rng, size):
    base = _colour(rng, sat=(0.0, 0.3), val=(0.5, 0.9))
    n = _fbm(rng, size, 4, 6, 0.6)
    return _srgb_to_linear(base[None, None] * (1 + rng.uniform(0.05, 0.15) * n)[..., None])


def _kind_concrete(rng, size):
    base = _colour(rng, sat=(0.0, 0.1), val=(0.35, 0.7))
    n = _fbm(rng, size, 8, 6, 0.65)
    spots = (_noise(rng, size, 64) > 1.6).astype(np.float32) * -0.2
    return _srgb_to_linear(base[None, None] * (1 + 0.25 * n + spots)[..., None])


def _kind_carpet(rng, size):
    a, b = _colour(rng, (0.2, 0.7), (0.2, 0.6)), _colour(rng, (0.2, 0.7), (0.2, 0.6))
    fine = _noise(rng, size, size // 2)
    mid = _fbm(rng, size, 6, 3)
    return _srgb_to_linear(_mix(a, b, 0.5 + 0.35 * mid) * (1 + 0.25 * fine)[..., None])


def _kind_stripes(rng, size):
    x, y = _coords(size)
    a, b = _colour(rng), _colour(rng)
    freq = rng.integers(2, 24)
    vertical = rng.uniform() < 0.6
    s = x if vertical else y
    wave = 0.5 + 0.5 * np.sign(np.sin(2 * np.pi * freq * s + rng.uniform(0, 6.28)))
    if rng.uniform() < 0.5:
        wave = 0.5 + 0.5 * np.sin(2 * np.pi * freq * s)
    out = _mix(a, b, wave) * (1 + 0.05 * _fbm(rng, size, 8, 3))[..., None]
    return _srgb_to_linear(out)


def _kind_checker(rng, size):
    x, y = _coords(size)
    n = rng.integers(2, 12)
    a = _colour(rng, (0, 0.5), (0.05, 0.4))
    b = _colour(rng, (0, 0.5), (0.6, 0.95))
    chk = ((np.floor(x * n) + np.floor(y * n)) % 2).astype(np.float32)
    return _srgb_to_linear(_mix(a, b, chk) * (1 + 0.03 * _noise(rng, size, 32))[..., None])


def _kind_tiles(rng, size):
    x, y = _coords(size)
    n = rng.integers(2, 9)
    grout_w = rng.uniform(0.01, 0.04) * n
    fx, fy = (x * n) % 1.0, (y * n) % 1.0
    grout = ((fx < grout_w) | (fy < grout_w)).astype(np.float32)
    base = _colour(rng, (0, 0.4), (0.5, 0.95))
    gcol = base * rng.uniform(0.4, 0.8)
    ids = (np.floor(x * n) * 31 + np.floor(y * n) * 17).astype(np.int64)
    jitter = (np.sin(ids * 12.9898) * 43758.5453) % 1.0
    tile = base[None, None] * (0.9 + 0.2 * jitter)[..., None] * (1 + 0.05 * _fbm(rng, size, 8, 4))[..., None]
    return _srgb_to_linear(_mix(tile, gcol, grout))


def _kind_wood(rng, size):
    x, y = _coords(size)
    warp = _fbm(rng, size, 3, 4)
    rings = np.sin(2 * np.pi * (rng.uniform(4, 16) * (y + 0.08 * warp) + 3 * x * rng.uniform(0, 0.3)))
    light = np.array([rng.uniform(0.55, 0.8), rng.uniform(0.35, 0.55), rng.uniform(0.15, 0.3)], np.float32)
    dark = light * rng.uniform(0.6, 0.85)
    grain = _noise(rng, size, size // 2) * 0.08
    planks = rng.integers(1, 6)
    seam = ((x * planks) % 1.0 < 0.01).astype(np.float32) * 0.5
    out = _mix(light, dark, 0.5 + 0.5 * rings) * (1 + grain - seam)[..., None]
    if rng.uniform() < 0.5:
        out = out.transpose(1, 0, 2)
    return _srgb_to_linear(out)


def _kind_bricks(rng, size):
    x, y = _coords(size)
    rows = rng.integers(6, 16)
    cols = rows // 2
    ry = y * rows
    row = np.floor(ry)
    rx = x * cols + 0.5 * (row % 2)
    mortar = ((ry % 1.0 < 0.08) | (rx % 1.0 < 0.04)).astype(np.float32)
    base = np.array([rng.uniform(0.45, 0.75), rng.uniform(0.2, 0.35), rng.uniform(0.12, 0.25)], np.float32)
    ids = (row * 57 + np.floor(rx) * 13).astype(np.int64)
    jitter = (np.sin(ids * 78.233) * 43758.5453) % 1.0
    brick = base[None, None] * (0.75 + 0.5 * jitter)[..., None] * (1 + 0.12 * _fbm(rng, size, 16, 3))[..., None]
    mcol = np.full(3, rng.uniform(0.5, 0.8), np.float32)
    return _srgb_to_linear(_mix(brick, mcol, mortar))


def _kind_fabric(rng, size):
    x, y = _coords(size)
    f = rng.integers(24, 64)
    weave = 0.5 + 0.25 * (np.sin(2 * np.pi * f * x) * np.sin(2 * np.pi * f * y))
    a, b = _colour(rng, (0.2, 0.8), (0.2, 0.7)), _colour(rng, (0.2, 0.8), (0.2, 0.7))
    pattern = _fbm(rng, size, 4, 2) if rng.uniform() < 0.5 else np.sin(2 * np.pi * rng.integers(2, 8) * x)
    return _srgb_to_linear(_mix(a, b, 0.5 + 0.5 * pattern) * (0.8 + 0.4 * weave)[..., None])


def _kind_metal(rng, size):
    x, y = _coords(size)
    base = np.full(3, rng.uniform(0.4, 0.8), np.float32) * (1 + rng.uniform(-0.05, 0.05, 3)).astype(np.float32)
    brushed = cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0),
                               sigmaX=8.0, sigmaY=0.5)
    return _srgb_to_linear(base[None, None] * (1 + 0.3 * brushed)[..., None])


def _kind_foliage(rng, size):
    leaves = _fbm(rng, size, 16, 4, 0.7)
    a = np.array([0.1, rng.uniform(0.25, 0.45), 0.08], np.float32)
    b = np.array([0.3, rng.uniform(0.5, 0.7), 0.15], np.float32)
    return _srgb_to_linear(_mix(a, b, 0.5 + 0.8 * leaves))


_GENERATORS = {
    "photo": _kind_photo, "paint": _kind_paint, "plaster": _kind_plaster, "concrete": _kind_concrete,
    "carpet": _kind_carpet, "stripes": _kind_stripes, "checker": _kind_checker, "tiles": _kind_tiles,
    "wood": _kind_wood, "bricks": _kind_bricks, "fabric": _kind_fabric, "metal": _kind_metal,
    "foliage": _kind_foliage,
}


@functools.lru_cache(maxsize=64)
def make_texture(kind: str, variant: int) -> np.ndarray:
    """(TILE, TILE, 3) float32 linear albedo in [0, 1] for ``(kind, variant)`` (cached, read-only)."""
    if kind not in _GENERATORS:
        raise ValueError(f"unknown texture kind {kind!r}")
    rng = np.random.default_rng([KINDS.index(kind), int(variant), 0x7E57])
    tex = np.clip(_GENERATORS[kind](rng, TILE), 0.0, 1.0).astype(np.float32)
    tex = np.ascontiguousarray(tex)
    tex.setflags(write=False)
    return tex


def _pyramid(tex: np.ndarray) -> list[np.ndarray]:
    levels = [tex]
    cur = tex
    for _ in range(LEVELS - 1):
        h = cur.shape[0] // 2
        cur = cur.reshape(h, 2, h, 2, 3).mean(axis=(1, 3))
        levels.append(cur)
    return levels


LEVEL_SIZES = np.array([TILE >> l for l in range(LEVELS)], np.int64)
LEVEL_OFFSETS = np.concatenate([[0], np.cumsum(LEVEL_SIZES ** 2)[:-1]]).astype(np.int64)
TEXELS_PER_TEXTURE = int(np.sum(LEVEL_SIZES ** 2))
LEVEL_OFFSETS32 = LEVEL_OFFSETS.astype(np.int32)
LOG2_TILE = int(np.log2(TILE))


class TextureAtlas:
    """The textures of one world, flattened with their mip levels for vectorised lookup.

    ``data`` is (T * TEXELS_PER_TEXTURE, 4) float32 (RGB + padding); texture t, level l, texel (y, x) is row
    ``t * TEXELS_PER_TEXTURE + LEVEL_OFFSETS[l] + y * LEVEL_SIZES[l] + x``.
    """

    def __init__(self, textures: list[np.ndarray]):
        rows = []
        for tex in textures:
            rows.extend(level.reshape(-1, 3) for level in _pyramid(tex))
        rgb = np.concatenate(rows, axis=0)
        # RGBA padding lets a row be gathered as one 16-byte scalar (much faster than a 3-wide gather).
        self.data = np.zeros((len(rgb), 4), np.float32)
        self.data[:, :3] = rgb
        self._rows = self.data.view(np.complex128).reshape(-1)
        self.count = len(textures)

    def sample(self, tex_id: np.ndarray, x: np.ndarray, y: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Trilinear, mirrored-repeat lookup.

        Args:
            tex_id: (P,) int texture indices.
            x, y: (P,) float texel coordinates at level 0 (continuous; texel centres at k + 0.5).
            level: (P,) float mip level >= 0.
        Returns:
            (P, 3) float32 albedo.
        """
        level = np.clip(level, 0.0, LEVELS - 1.0).astype(np.float32)
        l0 = level.astype(np.int32)  # floor, level >= 0
        frac = level - l0
        l1 = np.minimum(l0 + 1, LEVELS - 1)
        base = tex_id.astype(np.int32) * np.int32(TEXELS_PER_TEXTURE)
        x = x.astype(np.float32)
        y = y.astype(np.float32)
        a = self._bilinear(base, x, y, l0)
        b = self._bilinear(base, x, y, l1)
        b -= a
        b *= frac[:, None]
        b += a
        return b[:, :3]

    def _bilinear(self, base, x, y, lvl):
        shift = (LOG2_TILE - lvl).astype(np.int32)  # log2 of the level size
        size = np.left_shift(np.int32(1), shift)
        inv = np.ldexp(np.float32(1.0), -lvl).astype(np.float32)
        xl = x * inv - np.float32(0.5)
        yl = y * inv - np.float32(0.5)
        x0f = np.floor(xl)
        y0f = np.floor(yl)
        fx = (xl - x0f)[:, None]
        fy = (yl - y0f)[:, None]
        x0 = x0f.astype(np.int32)
        y0 = y0f.astype(np.int32)
        xa, xb = _mirror(x0, shift), _mirror(x0 + 1, shift)
        ya, yb = _mirror(y0, shift), _mirror(y0 + 1, shift)
        row = base + LEVEL_OFFSETS32[lvl]
        ra = row + ya * size
        rb = row + yb * size
        d = self._rows

        def gather(i):
            return d[i].view(np.float32).reshape(-1, 4)

        c00 = gather(ra + xa)
        c01 = gather(ra + xb)
        c10 = gather(rb + xa)
        c11 = gather(rb + xb)
        c01 -= c00
        c01 *= fx
        c01 += c00
        c11 -= c10
        c11 *= fx
        c11 += c10
        c11 -= c01
        c11 *= fy
        c11 += c01
        return c11


def _mirror(i: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Mirrored-repeat index into [0, 2**shift): ..., 1, 0 | 0, 1, ..., S-1 | S-1, ..., 0 | 0, ..."""
    period_mask = np.left_shift(np.int32(2), shift) - 1
    m = i & period_mask  # two's complement: a true modulo for negative i as well
    flip = -(np.right_shift(m, shift) & 1) & period_mask
    return m ^ flip
