"""Scene families that mirror the datasets' environments; a seed picks one world of a family.

Every family builds a room shell (a rectilinear footprint: rectangle, L-shape or a wall with a
boxed-in column; floor, ceiling that may slope, walls with doorways and windows that open onto
further geometry, skirting boards, closed doors, posters), then furniture placed with rejection
sampling against a plan-view occupancy grid (rotated boxes, tables with legs, chairs, shelves
filled with items, sofas, beds, cylinders, stairs, ramps and leaning boards), then point lights.

Families: "euroc-vicon" (about 8 x 8 x 4 m, cluttered around a free flight volume in the centre),
"euroc-hall" (machine hall), "openloris-home", "openloris-corridor", "openloris-office", "openloris-market",
"openloris-cafe", "scannet-room" (bedroom, living room, kitchen, bathroom, office, conference
room) and "advio-mall" (shops behind openings, pillars, stairs to a mezzanine).
"""

from __future__ import annotations

import functools

import numpy as np

from depthbench.core.errors import ConfigError
from depthbench.synthetic.params import FAMILY_NAMES
from depthbench.synthetic.scene import World, WorldBuilder, rotation_xyz, rotation_z

__all__ = ["build_world", "FAMILY_NAMES"]

Z = np.array([0.0, 0.0, 1.0])
MAX_LIGHTS = 8  # shading cost grows with the number of lights
# Vicon rooms: the flight volume is every cell at least this far from the walls (plan view, metres);
# the real flights span about 4 x 5 m of rooms about 8 x 8 m.
VICON_FLIGHT_WALL_M = 1.4
# ... and clutter keeps this far outside it (metres).
VICON_CLUTTER_KEEPOUT_M = 0.3


class _Palette:
    """Draws materials by role, each a fresh texture variant with a physical scale."""

    # At most this many distinct textures per role and world; further materials of the role reuse
    # one of them with a new scale, tint and offset (keeps the atlas small in item-heavy scenes).
    POOL = {"wall": 8, "floor": 6, "ceiling": 4, "furniture": 16, "fabric": 8, "item": 24, "poster": 16,
            "other": 12}

    def __init__(self, b: WorldBuilder, rng: np.random.Generator):
        self.b = b
        self.rng = rng
        self.pools: dict[str, list[tuple[str, int]]] = {}

    def _variant(self, role, kind):
        pool = self.pools.setdefault(role, [])
        if len(pool) >= self.POOL.get(role, 12):
            return pool[self.rng.integers(len(pool))]
        key = (kind, int(self.rng.integers(1 << 30)))
        pool.append(key)
        return key

    def _m(self, kind, scale_range, tint_jitter=0.1, role="other"):
        r = self.rng
        kind, variant = self._variant(role, kind)
        tint = 1.0 + r.uniform(-tint_jitter, tint_jitter, 3)
        return self.b.material(kind, variant, r.uniform(*scale_range), tint=tint, offset=r.uniform(0, 512, 2))

    def wall(self):
        kind = self.rng.choice(["paint", "paint", "paint", "plaster", "stripes", "bricks", "tiles", "photo",
                                "concrete", "wood"])
        return self._m(kind, {"paint": (0.008, 0.015), "plaster": (0.004, 0.01), "stripes": (0.004, 0.012),
                              "bricks": (0.006, 0.012), "tiles": (0.003, 0.008), "photo": (0.004, 0.01),
                              "concrete": (0.005, 0.012), "wood": (0.005, 0.01)}[kind], role="wall")

    def floor(self):
        kind = self.rng.choice(["wood", "tiles", "carpet", "concrete", "checker", "photo", "plaster"])
        return self._m(kind, {"wood": (0.004, 0.01), "tiles": (0.004, 0.012), "carpet": (0.002, 0.005),
                              "concrete": (0.005, 0.012), "checker": (0.004, 0.01), "photo": (0.004, 0.01),
                              "plaster": (0.004, 0.008)}[kind], role="floor")

    def ceiling(self):
        kind = self.rng.choice(["paint", "paint", "tiles", "plaster", "concrete"])
        return self._m(kind, (0.005, 0.012), 0.05, role="ceiling")

    def furniture(self):
        kind = self.rng.choice(["wood", "wood", "fabric", "metal", "paint", "photo", "photo", "carpet",
                                "stripes", "checker", "plaster"])
        return self._m(kind, (0.002, 0.006), 0.2, role="furniture")

    def fabric(self):
        return self._m(self.rng.choice(["fabric", "carpet", "photo", "stripes"]), (0.0015, 0.004), 0.2,
                       role="fabric")

    def item(self):
        return self._m(self.rng.choice(["photo", "photo", "photo", "stripes", "checker", "paint"]),
                       (0.0008, 0.003), 0.25, role="item")

    def dark(self):
        return self.b.material("paint", 0, 0.01,
                               tint=np.full(3, self.rng.uniform(0.08, 0.25)))

    def bright(self):
        return self.b.material("paint", 1, 0.01, tint=np.full(3, 4.0))

    def poster(self, width):
        kind, variant = self._variant("poster", "photo")
        return self.b.material(kind, variant, width / 256.0, offset=(128.0, 128.0))

    def foliage(self):
        return self._m("foliage", (0.001, 0.003))


class _Scene:
    """A world under construction: the builder, a palette, the room's walls and light helpers."""

    def __init__(self, name, rng, bounds):
        self.rng = rng
        self.b = WorldBuilder(name, bounds)
        self.p = _Palette(self.b, rng)
        self.walls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (a, b, inward normal) usable
        self.poly = None
        self.height = 3.0

    # -- shell --------------------------------------------------------------------------------
    def shell(self, poly, height, *, doors=2, windows=1, sloped=False, wall_mats=None, floor_mat=None,
              ceil_mat=None, opening_depth=(1.0, 4.0), skip_edges=()):
        b, p, rng = self.b, self.p, self.rng
        poly = np.asarray(poly, float)
        self.poly, self.height = poly, height
        b.ceiling_m = height
        b.mark_free_polygon(poly, True)
        x0, y0 = poly.min(0)
        x1, y1 = poly.max(0)
        fm = p.floor() if floor_mat is None else floor_mat
        cm = p.ceiling() if ceil_mat is None else ceil_mat
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        b.quad([cx, cy, 0.0], [1, 0, 0], [0, 1, 0], (x1 - x0) / 2 + 0.2, (y1 - y0) / 2 + 0.2, fm)
        top = height
        if sloped:
            drop = rng.uniform(0.4, 1.2)
            ang = np.arctan2(drop, x1 - x0)
            u = np.array([np.cos(ang), 0.0, -np.sin(ang)])
            b.quad([cx, cy, height - drop / 2], u, [0, 1, 0], (x1 - x0) / 2 / np.cos(ang) + 0.3,
                   (y1 - y0) / 2 + 0.2, cm)
            self.height = height - drop
        else:
            b.quad([cx, cy, height], [1, 0, 0], [0, 1, 0], (x1 - x0) / 2 + 0.2, (y1 - y0) / 2 + 0.2, cm)
        mats = wall_mats or [p.wall()]
        n = len(poly)
        edges = [(poly[i], poly[(i + 1) % n]) for i in range(n)]
        lengths = np.array([np.linalg.norm(q - a) for a, q in edges])
        door_edges = set(rng.choice(n, size=min(doors, n), replace=False, p=lengths / lengths.sum()).tolist()) \
            if doors else set()
        win_edges = set(rng.choice(n, size=min(windows, n), replace=False).tolist()) if windows else set()
        skirt = p.furniture() if rng.uniform() < 0.7 else None
        for i, (a, q) in enumerate(edges):
            if i in skip_edges:
                continue
            mat = mats[i % len(mats)] if rng.uniform() < 0.8 else p.wall()
            e = q - a
            L = float(np.linalg.norm(e))
            e = e / L
            inward = np.array([-e[1], e[0]])
            holes = []
            if i in door_edges and L > 2.0:
                w = min(rng.uniform(0.8, 2.5), L - 1.0)
                s0 = rng.uniform(0.4, L - w - 0.4)
                holes.append((s0, s0 + w, 0.0, min(rng.uniform(2.0, 2.6), top - 0.2), "door"))
            if i in win_edges and L > 2.5 and not holes:
                w = min(rng.uniform(0.8, 2.5), L - 1.0)
                s0 = rng.uniform(0.4, L - w - 0.4)
                sill = rng.uniform(0.7, 1.0)
                holes.append((s0, s0 + w, sill, min(sill + rng.uniform(1.0, 1.6), top - 0.15), "window"))
            self._wall_with_holes(a, e, inward, L, top, mat, holes, skirt, opening_depth)
        return fm, cm

    def _wall_with_holes(self, a, e, inward, L, top, mat, holes, skirt, opening_depth):
        b = self.b
        a3 = np.array([a[0], a[1], 0.0])
        e3 = np.array([e[0], e[1], 0.0])
        n3 = np.array([inward[0], inward[1], 0.0])

        def piece(s0, s1, z0, z1, m, off=0.0):
            if s1 - s0 < 1e-3 or z1 - z0 < 1e-3:
                return
            c = a3 + e3 * (s0 + s1) / 2 + Z * (z0 + z1) / 2 + n3 * off
            b.quad(c, e3, Z, (s1 - s0) / 2, (z1 - z0) / 2, m)

        cuts = [0.0]
        for s0, s1, z0, z1, kind in holes:
            piece(s0, s1, z1, top, mat)
            piece(s0, s1, 0.0, z0, mat)
            self._opening(a3, e3, n3, s0, s1, z0, z1, kind, opening_depth)
            cuts += [s0, s1]
        cuts.append(L)
        for k in range(0, len(cuts), 2):
            s0, s1 = cuts[k], cuts[k + 1]
            piece(s0, s1, 0.0, top, mat)
            if s1 - s0 > 0.3:
                self.walls.append((a + e * s0, a + e * s1, inward))
                if skirt is not None:
                    piece(s0, s1, 0.0, 0.08, skirt, off=0.012)

    def _opening(self, a3, e3, n3, s0, s1, z0, z1, kind, opening_depth):
        """Geometry behind a doorway (a short room or corridor stub) or a window (a far backdrop)."""
        b, p, rng = self.b, self.p, self.rng
        w = s1 - s0
        mid = a3 + e3 * (s0 + s1) / 2
        out = -n3
        if kind == "window":
            dist = rng.uniform(4.0, 15.0)
            width = w + 2.5 * dist
            c = mid + out * dist + Z * (z0 + z1) / 2
            kind, variant = p._variant("poster", "photo")
            b.quad(c, e3, Z, width / 2, (z1 - z0) / 2 + 1.2 * dist,
                   p.b.material(kind, variant, width / 256.0, tint=np.full(3, 1.6)))
            return
        depth = rng.uniform(*opening_depth)
        wide = w + rng.uniform(0.5, 3.0)
        h = z1 + rng.uniform(0.0, 0.6)
        m_wall, m_floor = p.wall(), p.floor()
        back = mid + out * depth
        b.quad(back + Z * h / 2, e3, Z, wide / 2, h / 2, m_wall)
        for sgn in (-1.0, 1.0):
            b.quad(mid + out * depth / 2 + e3 * sgn * wide / 2 + Z * h / 2, out, Z, depth / 2, h / 2, m_wall)
        b.quad(mid + out * depth / 2, e3, out, wide / 2, depth / 2, m_floor)
        b.quad(mid + out * depth / 2 + Z * h, e3, out, wide / 2, depth / 2, p.ceiling())
        if rng.uniform() < 0.6 and depth > 1.2:
            sz = rng.uniform(0.3, 0.8, 3)
            c = back - out * (sz[1] + 0.05) + e3 * rng.uniform(-wide / 3, wide / 3) + Z * sz[2]
            b.box(c, rotation_z(np.arctan2(e3[1], e3[0]) + rng.uniform(-0.3, 0.3)), sz, p.furniture())
        self.b.light(mid + out * depth / 2 + Z * (h - 0.3), np.full(3, rng.uniform(0.3, 0.8)))

    # -- decorations --------------------------------------------------------------------------
    def posters(self, count, size=(0.4, 1.3), z=(1.0, 1.9)):
        rng, b, p = self.rng, self.b, self.p
        for _ in range(count):
            if not self.walls:
                return
            a, q, inward = self.walls[rng.integers(len(self.walls))]
            L = np.linalg.norm(q - a)
            w = min(rng.uniform(*size), L - 0.2)
            if w < 0.2:
                continue
            h = w * rng.uniform(0.6, 1.3)
            e = (q - a) / L
            s = rng.uniform(w / 2 + 0.05, L - w / 2 - 0.05)
            zc = min(rng.uniform(*z), self.height - h / 2 - 0.1)
            c = np.array([*(a + e * s + inward * 0.02), zc])
            e3 = np.array([e[0], e[1], 0.0])
            b.quad(c, e3, Z, w / 2, h / 2, p.poster(w))
            if rng.uniform() < 0.6:
                frame = np.array([*(a + e * s + inward * 0.012), zc])
                b.quad(frame, e3, Z, w / 2 + 0.04, h / 2 + 0.04, p.dark() if rng.uniform() < 0.5 else p.furniture())

    def doors(self, count):
        rng, b, p = self.rng, self.b, self.p
        for _ in range(count):
            if not self.walls:
                return
            a, q, inward = self.walls[rng.integers(len(self.walls))]
            L = np.linalg.norm(q - a)
            if L < 1.3:
                continue
            e = (q - a) / L
            s = rng.uniform(0.5, L - 0.5)
            e3 = np.array([e[0], e[1], 0.0])
            c = np.array([*(a + e * s + inward * 0.015), 1.02])
            b.quad(c, e3, Z, 0.45, 1.02, p.furniture())
            hc = c + e3 * 0.35 + np.array([*(inward * 0.03), 0.0])
            b.box(hc, rotation_z(np.arctan2(e[1], e[0])), [0.06, 0.02, 0.015], p.dark())

    def lights(self, count=None, intensity=(0.7, 1.3), z_below=0.15):
        rng, b, p = self.rng, self.b, self.p
        x0, y0 = self.poly.min(0)
        x1, y1 = self.poly.max(0)
        area = (x1 - x0) * (y1 - y0)
        count = min(count or int(np.clip(area / 14.0, 2, 8)), MAX_LIGHTS)
        # light reach grows with the spacing of the lights, so big halls are lit with few lights
        b.light_falloff_m = float(max(3.0, 0.5 * np.sqrt(area / count)))
        cells = np.argwhere(b.free)
        lamp = p.bright()
        warm = rng.uniform(-0.15, 0.15)
        for _ in range(count):
            xy = b.grid_origin + cells[rng.integers(len(cells))][::-1] * b.grid_res
            z = self.height - z_below
            colour = rng.uniform(*intensity) * np.array([1.0 + warm, 1.0, 1.0 - warm])
            b.light([xy[0], xy[1], z], colour)
            if rng.uniform() < 0.5:
                b.box([xy[0], xy[1], self.height - 0.02], rotation_z(rng.uniform(0, np.pi)), [0.3, 0.15, 0.02], lamp)
            else:
                b.cylinder(xy[0], xy[1], self.height - 0.05, self.height - 0.001, 0.15, lamp)
        b.brightness = rng.uniform(0.7, 1.3)

    # -- furniture ----------------------------------------------------------------------------
    def spot(self, l, w, *, near_wall=0.6, margin=0.1, tries=40, gap=0.03):
        """(x, y, yaw) for a footprint l x w (half sizes) that fits in free space, or None."""
        rng, b = self.rng, self.b
        x0, y0 = self.poly.min(0)
        x1, y1 = self.poly.max(0)
        for _ in range(tries):
            if self.walls and rng.uniform() < near_wall:
                a, q, inward = self.walls[rng.integers(len(self.walls))]
                L = np.linalg.norm(q - a)
                if L < 2 * l + 0.1:
                    continue
                e = (q - a) / L
                s = rng.uniform(l, L - l)
                c = a + e * s + inward * (w + gap)
                yaw = np.arctan2(e[1], e[0]) + rng.normal(0, 0.03)
            else:
                r = max(l, w)
                if x1 - x0 <= 2 * r or y1 - y0 <= 2 * r:
                    return None
                c = np.array([rng.uniform(x0 + r, x1 - r), rng.uniform(y0 + r, y1 - r)])
                yaw = rng.uniform(0, np.pi)
            fp = _rect(c, l, w, yaw)
            if b.footprint_free(fp, margin):
                return c[0], c[1], yaw
        return None

    def occupy(self, x, y, yaw, l, w):
        self.b.block_polygon(_rect(np.array([x, y]), l, w, yaw))

    def box_at(self, x, y, yaw, l, w, h, mat, mat_top=None, z0=0.0, tilt=(0.0, 0.0)):
        R = rotation_xyz(tilt[0], tilt[1], yaw)
        self.b.box([x, y, z0 + h], R, [l, w, h], mat, mat_top)

    def furniture_box(self, size, mat=None, **kw):
        l, w, h = size
        s = self.spot(l, w, **kw)
        if s is None:
            return None
        mat = self.p.furniture() if mat is None else mat
        self.box_at(s[0], s[1], s[2], l, w, h, mat, self.p.furniture() if self.rng.uniform() < 0.3 else None)
        self.occupy(s[0], s[1], s[2], l, w)
        return s

    def table(self, l, w, h, *, round_top=False, chairs=0, **kw):
        rng, b, p = self.rng, self.b, self.p
        reach = l + (0.5 if chairs else 0.0)
        s = self.spot(reach, (w + (0.5 if chairs else 0.0)) if not round_top else reach, **kw)
        if s is None:
            return None
        x, y, yaw = s
        top_m, leg_m = p.furniture(), p.furniture() if rng.uniform() < 0.5 else p.dark()
        t = rng.uniform(0.02, 0.05)
        if round_top:
            b.cylinder(x, y, h - t, h, l, top_m)
            b.cylinder(x, y, 0.0, h - t, rng.uniform(0.03, 0.06), leg_m)
            b.cylinder(x, y, 0.0, 0.03, min(l * 0.6, 0.3), leg_m)
        else:
            R = rotation_z(yaw)
            b.box([x, y, h - t / 2], R, [l, w, t / 2], top_m)
            leg = rng.uniform(0.018, 0.035)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    off = R[:2, :2] @ np.array([sx * (l - leg - 0.03), sy * (w - leg - 0.03)])
                    b.box([x + off[0], y + off[1], (h - t) / 2], R, [leg, leg, (h - t) / 2], leg_m)
        self.occupy(x, y, yaw, reach, reach if round_top else w + (0.5 if chairs else 0.0))
        for k in range(chairs):
            ang = yaw + 2 * np.pi * k / chairs + rng.normal(0, 0.1)
            dist = (l if round_top else (l if k % 2 == 0 else w)) + 0.3
            cxy = np.array([x, y]) + dist * np.array([np.cos(ang), np.sin(ang)])
            self.chair(cxy[0], cxy[1], ang + np.pi)
        if rng.uniform() < 0.6:
            for _ in range(rng.integers(1, 4)):
                sz = rng.uniform(0.04, 0.2, 3)
                off = rotation_z(yaw)[:2, :2] @ (rng.uniform(-0.6, 0.6, 2) * [l, w if not round_top else l] * 0.8)
                if rng.uniform() < 0.5:
                    b.box([x + off[0], y + off[1], h + sz[2]], rotation_z(rng.uniform(0, np.pi)), sz, p.item())
                else:
                    b.cylinder(x + off[0], y + off[1], h, h + 2 * sz[2], sz[0] * 0.6, p.item())
        return s

    def chair(self, x, y, yaw, mat=None):
        rng, b, p = self.rng, self.b, self.p
        mat = p.furniture() if mat is None else mat
        R = rotation_z(yaw)
        hs = rng.uniform(0.19, 0.25)
        seat = rng.uniform(0.42, 0.48)
        b.box([x, y, seat], R, [hs, hs, 0.025], mat)
        leg = 0.018
        for sx in (-1, 1):
            for sy in (-1, 1):
                off = R[:2, :2] @ np.array([sx * (hs - 0.03), sy * (hs - 0.03)])
                b.box([x + off[0], y + off[1], (seat - 0.025) / 2], R, [leg, leg, (seat - 0.025) / 2], mat)
        back = R[:2, :2] @ np.array([-hs + 0.015, 0.0])
        bh = rng.uniform(0.18, 0.3)
        b.box([x + back[0], y + back[1], seat + 0.025 + bh], R @ rotation_xyz(0, rng.uniform(-0.15, 0.0), 0),
              [0.015, hs, bh], mat)
        self.b.block_circle(x, y, hs * 1.3)

    def free_chair(self):
        spot = self.spot(0.3, 0.3, near_wall=0.3)
        if spot is not None:
            self.chair(*spot)
        return spot

    def shelf(self, l, d, h, *, levels=None, near_wall=0.9, items=True, at=None, **kw):
        rng, b, p = self.rng, self.b, self.p
        s = self.spot(l, d, near_wall=near_wall, **kw) if at is None else at
        if s is None:
            return None
        x, y, yaw = s
        R = rotation_z(yaw)
        m = p.furniture()
        th = 0.015
        levels = levels or int(rng.integers(3, 6))

        def local(px, py):
            o = R[:2, :2] @ np.array([px, py])
            return x + o[0], y + o[1]

        for sx in (-1, 1):
            cx, cy = local(sx * (l - th), 0.0)
            b.box([cx, cy, h / 2], R, [th, d, h / 2], m)
        cx, cy = local(0.0, -d + th)
        b.box([cx, cy, h / 2], R, [l, th, h / 2], m)
        for k in range(levels + 1):
            z = 0.05 + k * (h - 0.07) / levels
            b.box([x, y, z], R, [l - 2 * th, d, th], m)
            if items and k < levels:
                gap = (h - 0.07) / levels
                pos = -l + 2 * th
                while pos < l - 0.1:
                    wid = rng.uniform(0.03, 0.2)
                    if pos + 2 * wid > l - 2 * th:
                        break
                    if rng.uniform() < 0.85:
                        ht = rng.uniform(0.3, 0.9) * gap / 2
                        dep = rng.uniform(0.5, 0.95) * d
                        cx, cy = local(pos + wid, -d + 2 * th + dep)
                        b.box([cx, cy, z + th + ht], rotation_z(yaw + rng.normal(0, 0.05)), [wid, dep, ht],
                              p.item() if rng.uniform() < 0.7 else m)
                    pos += 2 * wid + rng.uniform(0.0, 0.05)
        self.occupy(x, y, yaw, l, d)
        return s

    def sofa(self):
        rng, b, p = self.rng, self.b, self.p
        l, w = rng.uniform(0.8, 1.3), rng.uniform(0.4, 0.5)
        s = self.spot(l, w, near_wall=0.8)
        if s is None:
            return None
        x, y, yaw = s
        R = rotation_z(yaw)
        m = p.fabric()
        b.box([x, y, 0.22], R, [l, w, 0.22], m)
        o = R[:2, :2] @ np.array([0.0, -w + 0.1])
        b.box([x + o[0], y + o[1], 0.6], R, [l, 0.1, 0.2], m)
        for sx in (-1, 1):
            o = R[:2, :2] @ np.array([sx * (l - 0.1), 0.0])
            b.box([x + o[0], y + o[1], 0.55], R, [0.1, w, 0.12], m)
        self.occupy(x, y, yaw, l, w)
        return s

    def bed(self):
        rng, b, p = self.rng, self.b, self.p
        l, w = rng.uniform(0.95, 1.05), rng.uniform(0.45, 0.9)
        s = self.spot(w, l, near_wall=0.9)
        if s is None:
            return None
        x, y, yaw = s
        R = rotation_z(yaw)
        b.box([x, y, 0.2], R, [w, l, 0.2], p.furniture())
        b.box([x, y, 0.47], R, [w - 0.02, l - 0.02, 0.07], p.fabric())
        o = R[:2, :2] @ np.array([0.0, -l + 0.03])
        b.box([x + o[0], y + o[1], 0.55], R, [w, 0.03, 0.55], p.furniture())
        o = R[:2, :2] @ np.array([0.0, -l + 0.3])
        b.box([x + o[0], y + o[1], 0.6], R, [w * 0.7, 0.15, 0.06], p.fabric())
        self.occupy(x, y, yaw, w, l)
        return s

    def plant(self):
        rng, b, p = self.rng, self.b, self.p
        r = rng.uniform(0.12, 0.3)
        s = self.spot(r, r, near_wall=0.5)
        if s is None:
            return None
        x, y, _ = s
        hp = rng.uniform(0.25, 0.6)
        b.cylinder(x, y, 0.0, hp, r, p.furniture())
        b.cylinder(x, y, hp, hp + rng.uniform(0.3, 1.2), r * rng.uniform(1.2, 2.0), p.foliage())
        b.block_circle(x, y, r * 2.0)
        return s

    def cylinder_obj(self, r_range=(0.1, 0.5), h_range=(0.3, 1.2), to_ceiling=False):
        rng, b, p = self.rng, self.b, self.p
        r = rng.uniform(*r_range)
        s = self.spot(r, r, near_wall=0.3)
        if s is None:
            return None
        x, y, _ = s
        h = self.height + 0.5 if to_ceiling else rng.uniform(*h_range)
        b.cylinder(x, y, 0.0, h, r, p.furniture() if rng.uniform() < 0.6 else p.wall())
        b.block_circle(x, y, r)
        return s

    def leaning_board(self):
        rng, b, p = self.rng, self.b, self.p
        l, h = rng.uniform(0.3, 0.8), rng.uniform(0.6, 1.1)
        s = self.spot(l, 0.25, near_wall=1.0, gap=0.0)
        if s is None:
            return None
        x, y, yaw = s
        tilt = rng.uniform(0.15, 0.45)
        R = rotation_xyz(-tilt, 0.0, yaw)
        b.box([x, y, h * np.cos(tilt) - 0.02], R, [l, 0.02, h], p.furniture())
        self.occupy(x, y, yaw, l, 0.3)
        return s

    def ramp(self):
        rng, b, p = self.rng, self.b, self.p
        l, w = rng.uniform(0.5, 1.5), rng.uniform(0.4, 1.0)
        s = self.spot(l, w, near_wall=0.4)
        if s is None:
            return None
        x, y, yaw = s
        ang = rng.uniform(0.1, 0.35)
        R = rotation_xyz(0.0, ang, yaw)
        b.box([x, y, 0.0], R, [l, w, l * np.sin(ang) * 0.9 + 0.02], p.furniture())
        self.occupy(x, y, yaw, l, w)
        return s

    def stairs(self, width, steps, rise, run, *, near_wall=0.8):
        b, p = self.b, self.p
        L = steps * run / 2
        s = self.spot(L, width / 2, near_wall=near_wall, margin=0.2)
        if s is None:
            return None
        x, y, yaw = s
        R = rotation_z(yaw)
        m, mt = p.furniture(), p.floor()
        for i in range(steps):
            o = R[:2, :2] @ np.array([-L + (i + 0.5) * run, 0.0])
            hh = (i + 1) * rise / 2
            b.box([x + o[0], y + o[1], hh], R, [run / 2, width / 2, hh], m, mt)
        for sy in (-1, 1):
            o = R[:2, :2] @ np.array([0.0, sy * (width / 2 + 0.02)])
            rail = R @ rotation_xyz(0.0, -np.arctan2(rise, run), 0.0)
            b.box([x + o[0], y + o[1], steps * rise / 2 + 0.9], rail, [L * 1.05, 0.02, 0.04], p.dark())
        self.occupy(x, y, yaw, L, width / 2)
        return s

    def stack(self):
        """A pile of 1-3 boxes, rotated against each other (EuRoC-like clutter)."""
        rng, b, p = self.rng, self.b, self.p
        l, w = rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.6)
        s = self.spot(l, w, near_wall=0.5)
        if s is None:
            return None
        x, y, yaw = s
        z = 0.0
        for _ in range(rng.integers(1, 4)):
            h = rng.uniform(0.1, 0.5)
            yy = yaw + rng.normal(0, 0.3)
            b.box([x + rng.normal(0, 0.05), y + rng.normal(0, 0.05), z + h], rotation_z(yy),
                  [l * rng.uniform(0.6, 1.0), w * rng.uniform(0.6, 1.0), h], p.furniture(), p.item())
            z += 2 * h
        self.occupy(x, y, yaw, l * 1.2, w * 1.2)
        return s

    def ladder(self):
        rng, b, p = self.rng, self.b, self.p
        s = self.spot(0.3, 0.3, near_wall=0.9, gap=0.1)
        if s is None:
            return None
        x, y, yaw = s
        h = rng.uniform(1.5, 2.5)
        tilt = rng.uniform(0.1, 0.3)
        R = rotation_xyz(-tilt, 0.0, yaw)
        m = p._m("metal", (0.001, 0.003), role="furniture")
        for sx in (-1, 1):
            o = R @ np.array([sx * 0.22, 0.0, h / 2])
            b.box([x + o[0], y + o[1], o[2]], R, [0.02, 0.03, h / 2], m)
        for k in range(int(h / 0.3)):
            o = R @ np.array([0.0, 0.0, 0.25 + 0.3 * k])
            b.box([x + o[0], y + o[1], o[2]], R, [0.22, 0.015, 0.015], m)
        self.occupy(x, y, yaw, 0.3, 0.4)
        return s

    def build(self) -> World:
        return self.b.build()


def _rect(c, l, w, yaw):
    R = rotation_z(yaw)[:2, :2]
    corners = np.array([[-l, -w], [l, -w], [l, w], [-l, w]])
    return c[None] + corners @ R.T


def _polygon(rng, w, d, *, l_shape=0.25, notch=0.25):
    u = rng.uniform()
    if u < l_shape and min(w, d) > 3.5:
        cw, cd = rng.uniform(0.25, 0.45) * w, rng.uniform(0.25, 0.45) * d
        return np.array([[0, 0], [w, 0], [w, d - cd], [w - cw, d - cd], [w - cw, d], [0, d]], float)
    if u < l_shape + notch and w > 3.0:
        nw, nd = rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.8)
        a = rng.uniform(0.5, w - nw - 0.5)
        return np.array([[0, 0], [a, 0], [a, nd], [a + nw, nd], [a + nw, 0], [w, 0], [w, d], [0, d]], float)
    return np.array([[0, 0], [w, 0], [w, d], [0, d]], float)


def _ensure_free(s: _Scene, min_frac=0.18, clearance=0.5):
    """Sanity: the planner needs room; nothing to do if enough free space with clearance remains."""
    from scipy.ndimage import distance_transform_edt

    clear = distance_transform_edt(s.b.free) * s.b.grid_res
    inside = s.b.free.sum()
    return (clear > clearance).sum() >= min_frac * max(inside, 1)


# ----------------------------------------------------------------------------------------------
# families


def _euroc_vicon(rng, name):
    w, d = rng.uniform(7.0, 9.0), rng.uniform(7.0, 9.0)
    s = _Scene(name, rng, (0, 0, w, d))
    H = rng.uniform(3.5, 4.5)
    walls = [s.p.wall() for _ in range(rng.integers(1, 4))]
    s.shell(_polygon(rng, w, d, l_shape=0.1, notch=0.3), H, doors=int(rng.integers(0, 2)),
            windows=int(rng.integers(0, 2)), wall_mats=walls)
    s.posters(int(rng.integers(3, 10)), size=(0.5, 2.0), z=(0.8, 2.8))
    # The MAV flies in the middle of the room, the clutter stands around it: keep a free flight
    # volume (cells this far from the walls), and no clutter within VICON_CLUTTER_KEEPOUT_M of it.
    from scipy.ndimage import distance_transform_edt

    wall_m = distance_transform_edt(s.b.free) * s.b.grid_res
    flight = wall_m >= VICON_FLIGHT_WALL_M
    reserved = s.b.free & (wall_m >= VICON_FLIGHT_WALL_M - VICON_CLUTTER_KEEPOUT_M)
    s.b.free[reserved] = False
    for _ in range(int(rng.integers(4, 10))):
        s.stack()
    for _ in range(int(rng.integers(1, 4))):
        s.leaning_board()
    for _ in range(int(rng.integers(0, 3))):
        s.ladder()
    for _ in range(int(rng.integers(1, 4))):
        s.cylinder_obj((0.03, 0.1), to_ceiling=rng.uniform() < 0.5)
    for _ in range(int(rng.integers(2, 6))):
        s.furniture_box(rng.uniform([0.3, 0.2, 0.2], [1.0, 0.7, 1.0]), near_wall=0.8)
    if rng.uniform() < 0.7:
        s.table(rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.5), rng.uniform(0.7, 0.8), chairs=0, near_wall=0.8)
    for _ in range(int(rng.integers(0, 3))):
        s.ramp()
    if rng.uniform() < 0.4:
        s.stairs(rng.uniform(0.8, 1.2), int(rng.integers(3, 6)), 0.17, 0.28)
    for _ in range(int(rng.integers(0, 3))):
        s.free_chair()
    s.b.free[reserved] = True
    s.b.flight_region = flight
    s.lights(intensity=(0.6, 1.4))
    return s




def _euroc_hall(rng, name):
    w, d = rng.uniform(18, 30), rng.uniform(12, 20)
    s = _Scene(name, rng, (0, 0, w, d))
    H = rng.uniform(8, 12)
    s.shell(_polygon(rng, w, d), H, doors=2, windows=2, wall_mats=[s.p.wall(), s.p.wall()],
            opening_depth=(2.0, 6.0))
    s.posters(int(rng.integers(3, 8)), size=(0.8, 3.0), z=(1.5, 5.0))
    for _ in range(int(rng.integers(6, 14))):
        s.furniture_box(rng.uniform([0.5, 0.5, 0.5], [2.5, 1.5, 3.0]), near_wall=0.6)
    for _ in range(int(rng.integers(3, 8))):
        s.cylinder_obj((0.3, 1.5), (1.0, 5.0))
    for _ in range(int(rng.integers(2, 5))):
        s.shelf(rng.uniform(1.0, 2.5), rng.uniform(0.4, 0.6), rng.uniform(2.0, 3.5))
    for _ in range(int(rng.integers(1, 3))):
        s.stairs(rng.uniform(0.8, 1.5), int(rng.integers(6, 14)), 0.18, 0.27)
    for _ in range(int(rng.integers(3, 8))):
        s.stack()
    s.lights(intensity=(1.5, 3.0), z_below=1.0)
    return s


def _home(rng, name):
    w, d = rng.uniform(4.0, 7.0), rng.uniform(3.5, 6.0)
    s = _Scene(name, rng, (0, 0, w, d))
    s.shell(_polygon(rng, w, d), rng.uniform(2.5, 2.9), doors=int(rng.integers(1, 3)),
            windows=int(rng.integers(1, 3)), sloped=rng.uniform() < 0.1)
    s.posters(int(rng.integers(1, 5)))
    s.doors(int(rng.integers(0, 2)))
    s.sofa()
    s.table(rng.uniform(0.35, 0.6), rng.uniform(0.25, 0.4), rng.uniform(0.35, 0.5), near_wall=0.0)
    s.furniture_box([rng.uniform(0.5, 1.0), 0.22, rng.uniform(0.25, 0.35)], near_wall=1.0)  # TV bench
    s.shelf(rng.uniform(0.4, 0.9), rng.uniform(0.15, 0.2), rng.uniform(0.9, 2.0))
    if rng.uniform() < 0.7:
        s.table(rng.uniform(0.5, 0.9), rng.uniform(0.4, 0.5), 0.75, round_top=rng.uniform() < 0.3,
                chairs=int(rng.integers(2, 5)), near_wall=0.2)
    if rng.uniform() < 0.3:
        s.bed()
    for _ in range(int(rng.integers(1, 4))):
        s.plant()
    for _ in range(int(rng.integers(0, 3))):
        s.furniture_box(rng.uniform([0.2, 0.2, 0.2], [0.6, 0.3, 1.0]), near_wall=0.9)
    if rng.uniform() < 0.5:  # rug
        rl, rw = rng.uniform(0.6, 1.2), rng.uniform(0.5, 0.9)
        sp = s.spot(rl, rw, near_wall=0.0, margin=0.0)
        if sp is not None:
            s.box_at(sp[0], sp[1], sp[2], rl, rw, 0.004, s.p.fabric())
    s.lights(intensity=(0.5, 1.1))
    return s


def _corridor(rng, name):
    L, W = rng.uniform(18.0, 35.0), rng.uniform(1.8, 3.0)
    if rng.uniform() < 0.5:
        L2 = rng.uniform(6.0, 14.0)
        poly = np.array([[0, 0], [L, 0], [L, L2], [L - W, L2], [L - W, W], [0, W]], float)
        bounds = (0, 0, L, L2)
    else:
        poly = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
        bounds = (0, 0, L, W)
    s = _Scene(name, rng, bounds)
    s.shell(poly, rng.uniform(2.6, 3.2), doors=int(rng.integers(2, 5)), windows=int(rng.integers(0, 2)),
            opening_depth=(1.5, 5.0))
    s.doors(int(rng.integers(3, 9)))
    s.posters(int(rng.integers(3, 9)))
    for _ in range(int(rng.integers(1, 5))):
        s.cylinder_obj((0.15, 0.3), (0.4, 1.0))
    for _ in range(int(rng.integers(1, 4))):
        s.furniture_box([rng.uniform(0.3, 0.8), rng.uniform(0.1, 0.2), rng.uniform(0.3, 0.6)], near_wall=1.0,
                        margin=0.0)
    for _ in range(int(rng.integers(0, 3))):
        s.plant()
    s.lights(count=int(L / 3.0), intensity=(0.5, 1.0))
    s.b.moving_default = 1
    return s


def _office(rng, name):
    w, d = rng.uniform(8.0, 14.0), rng.uniform(6.0, 10.0)
    s = _Scene(name, rng, (0, 0, w, d))
    s.shell(_polygon(rng, w, d), rng.uniform(2.7, 3.2), doors=int(rng.integers(1, 3)),
            windows=int(rng.integers(1, 4)))
    s.posters(int(rng.integers(2, 6)))
    s.doors(int(rng.integers(0, 2)))
    for _ in range(int(rng.integers(3, 8))):
        sp = s.table(rng.uniform(0.6, 0.8), rng.uniform(0.35, 0.45), rng.uniform(0.72, 0.76), near_wall=0.4)
        if sp is None:
            continue
        x, y, yaw = sp
        R = rotation_z(yaw)
        o = R[:2, :2] @ np.array([rng.uniform(-0.3, 0.3), -0.15])
        s.b.box([x + o[0], y + o[1], 0.75 + 0.2], R, [rng.uniform(0.22, 0.3), 0.02, 0.16], s.p.dark())
        s.chair(*(np.array([x, y]) + R[:2, :2] @ np.array([0.0, 0.75])), yaw - np.pi / 2)
    for _ in range(int(rng.integers(1, 4))):
        s.shelf(rng.uniform(0.4, 0.9), rng.uniform(0.2, 0.3), rng.uniform(1.0, 2.0))
    for _ in range(int(rng.integers(0, 3))):
        s.furniture_box([rng.uniform(0.6, 1.2), 0.03, rng.uniform(0.6, 0.8)], near_wall=0.3)  # partitions
    for _ in range(int(rng.integers(0, 3))):
        s.cylinder_obj((0.2, 0.4), to_ceiling=True)
    for _ in range(int(rng.integers(1, 4))):
        s.plant()
    s.lights(intensity=(0.7, 1.2))
    return s


def _market(rng, name):
    w, d = rng.uniform(12.0, 20.0), rng.uniform(10.0, 16.0)
    s = _Scene(name, rng, (0, 0, w, d))
    s.shell(_polygon(rng, w, d, l_shape=0.15, notch=0.1), rng.uniform(3.5, 5.0), doors=2, windows=2)
    s.posters(int(rng.integers(3, 8)), size=(0.8, 2.0), z=(1.8, 3.0))
    aisle = rng.uniform(1.8, 2.6)
    depth = rng.uniform(0.3, 0.45)
    y = 1.5
    horizontal = rng.uniform() < 0.5
    while y < (d if horizontal else w) - 1.5:
        length = rng.uniform(2.0, 4.0)
        pos = 1.5
        while pos + 2 * length < (w if horizontal else d) - 1.5:
            c = (pos + length, y) if horizontal else (y, pos + length)
            yaw = 0.0 if horizontal else np.pi / 2
            if s.b.footprint_free(_rect(np.array(c), length, 2 * depth, yaw), 0.05):
                for side in (-1, 1):
                    off = rotation_z(yaw)[:2, :2] @ np.array([0.0, side * depth])
                    s.shelf(length, depth, rng.uniform(1.4, 2.1), levels=int(rng.integers(4, 7)),
                            at=(c[0] + off[0], c[1] + off[1], yaw + (np.pi if side < 0 else 0.0)))
            pos += 2 * length + rng.uniform(1.5, 2.5)
        y += 4 * depth + aisle
    for _ in range(int(rng.integers(1, 4))):
        s.furniture_box([rng.uniform(0.8, 1.5), rng.uniform(0.3, 0.5), 0.45], near_wall=0.7)
    for _ in range(int(rng.integers(2, 6))):
        s.stack()
    s.lights(intensity=(1.0, 1.8))
    s.b.moving_default = 2
    return s


def _cafe(rng, name):
    w, d = rng.uniform(8.0, 12.0), rng.uniform(6.0, 10.0)
    s = _Scene(name, rng, (0, 0, w, d))
    s.shell(_polygon(rng, w, d), rng.uniform(3.0, 3.6), doors=int(rng.integers(1, 3)),
            windows=int(rng.integers(2, 4)))
    s.posters(int(rng.integers(2, 7)))
    s.furniture_box([rng.uniform(1.2, 2.5), rng.uniform(0.3, 0.45), 0.55], near_wall=1.0)  # counter
    s.shelf(rng.uniform(0.6, 1.2), 0.2, rng.uniform(1.6, 2.2))
    for _ in range(int(rng.integers(4, 9))):
        s.table(rng.uniform(0.3, 0.45), rng.uniform(0.3, 0.4), 0.74, round_top=rng.uniform() < 0.6,
                chairs=int(rng.integers(0, 5)), near_wall=0.3)
    for _ in range(int(rng.integers(1, 4))):
        s.plant()
    for _ in range(int(rng.integers(2, 6))):  # pendant lamps
        xy = s.b.grid_origin + np.argwhere(s.b.free)[rng.integers(int(s.b.free.sum()))][::-1] * s.b.grid_res
        s.b.cylinder(xy[0], xy[1], s.height - rng.uniform(0.6, 1.2), s.height - 0.4, rng.uniform(0.1, 0.25),
                     s.p.furniture())
    s.lights(intensity=(0.5, 1.0))
    s.b.moving_default = 2
    return s


def _scannet(rng, name):
    kind = rng.choice(["bedroom", "living", "kitchen", "bathroom", "office", "conference"])
    small = kind in ("bathroom", "kitchen")
    w = rng.uniform(2.5, 4.5) if small else rng.uniform(3.5, 7.0)
    d = rng.uniform(2.5, 4.0) if small else rng.uniform(3.0, 6.0)
    s = _Scene(name, rng, (0, 0, w, d))
    s.shell(_polygon(rng, w, d), rng.uniform(2.3, 3.0), doors=int(rng.integers(1, 3)),
            windows=int(rng.integers(0, 3)), sloped=rng.uniform() < 0.2)
    s.posters(int(rng.integers(0, 5)))
    s.doors(int(rng.integers(0, 2)))
    if kind == "bedroom":
        s.bed()
        for _ in range(2):
            s.furniture_box(rng.uniform([0.2, 0.2, 0.25], [0.3, 0.25, 0.3]), near_wall=1.0)
        s.furniture_box([rng.uniform(0.5, 1.0), 0.3, rng.uniform(0.9, 1.1)], near_wall=1.0)
        s.table(0.55, 0.3, 0.74, near_wall=1.0)
    elif kind == "living":
        s.sofa()
        s.table(0.5, 0.3, 0.42, near_wall=0.0)
        s.shelf(rng.uniform(0.4, 0.9), 0.18, rng.uniform(1.0, 2.0))
        s.furniture_box([0.8, 0.2, 0.25], near_wall=1.0)
    elif kind == "kitchen":
        for _ in range(int(rng.integers(2, 5))):
            sp = s.furniture_box([rng.uniform(0.4, 1.0), 0.3, 0.45], near_wall=1.0, margin=0.0)
            if sp is not None and rng.uniform() < 0.7:
                x, y, yaw = sp
                o = rotation_z(yaw)[:2, :2] @ np.array([0.0, -0.12])
                s.b.box([x + o[0], y + o[1], 1.85], rotation_z(yaw), [0.45, 0.17, 0.35], s.p.furniture())
        s.furniture_box([0.3, 0.33, 0.9], near_wall=1.0)  # fridge
        s.table(0.45, 0.4, 0.74, chairs=int(rng.integers(0, 4)), near_wall=0.0)
    elif kind == "bathroom":
        s.furniture_box([0.75, 0.35, 0.28], near_wall=1.0)  # tub
        s.furniture_box([0.4, 0.25, 0.43], near_wall=1.0)  # sink counter
        sp = s.spot(0.2, 0.3, near_wall=1.0)
        if sp is not None:
            s.b.cylinder(sp[0], sp[1], 0.0, 0.42, 0.2, s.p.b.material("paint", 3, 0.01, tint=(2.5, 2.5, 2.5)))
            s.occupy(sp[0], sp[1], sp[2], 0.25, 0.3)
    elif kind == "office":
        for _ in range(int(rng.integers(1, 4))):
            s.table(0.6, 0.35, 0.74, near_wall=0.8)
            s.free_chair()
        s.shelf(rng.uniform(0.4, 0.9), 0.18, rng.uniform(1.0, 2.0))
    else:
        s.table(rng.uniform(0.9, 1.8), rng.uniform(0.45, 0.7), 0.74, chairs=int(rng.integers(4, 9)), near_wall=0.0)
        s.posters(2, size=(1.0, 1.8))
    for _ in range(int(rng.integers(0, 4))):
        s.furniture_box(rng.uniform([0.15, 0.15, 0.1], [0.4, 0.4, 0.6]), near_wall=0.7)
    for _ in range(int(rng.integers(0, 3))):
        s.plant()
    if rng.uniform() < 0.3:
        s.leaning_board()
    if rng.uniform() < 0.3:
        s.cylinder_obj((0.1, 0.25), (0.3, 0.8))
    s.lights(intensity=(0.5, 1.1))
    return s


def _mall(rng, name):
    w, d = rng.uniform(30.0, 55.0), rng.uniform(16.0, 28.0)
    s = _Scene(name, rng, (0, 0, w, d))
    H = rng.uniform(6.0, 10.0)
    s.shell(np.array([[0, 0], [w, 0], [w, d], [0, d]], float), H, doors=0, windows=0,
            wall_mats=[s.p.wall()], skip_edges=(0, 2))
    # shop fronts: openings along the two long walls, each onto a shop interior
    for a, e, inward, L in [(np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), w),
                            (np.array([w, d]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]), w)]:
        holes, pos = [], rng.uniform(0.5, 2.0)
        while pos < L - 4.0:
            width = rng.uniform(3.0, 8.0)
            if pos + width > L - 1.0:
                break
            holes.append((pos, pos + width, 0.0, rng.uniform(3.0, 4.0), "door"))
            pos += width + rng.uniform(0.6, 3.0)
        s._wall_with_holes(a, e, inward, L, H, s.p.wall(), holes, None, (3.0, 8.0))
        for s0, s1, _, z1, _k in holes:  # shop signs
            c = np.array([*(a + e * (s0 + s1) / 2 + inward * 0.03), z1 + 0.5])
            s.b.quad(c, [e[0], e[1], 0.0], Z, (s1 - s0) / 2 * 0.8, 0.4, s.p.poster((s1 - s0) * 0.8))
    s.posters(int(rng.integers(2, 6)), size=(1.0, 3.0), z=(2.0, 4.0))
    for _ in range(int(rng.integers(4, 10))):
        s.cylinder_obj((0.3, 0.6), to_ceiling=True)
    for _ in range(int(rng.integers(2, 6))):
        s.furniture_box([rng.uniform(0.8, 1.5), rng.uniform(0.6, 1.0), rng.uniform(0.8, 1.3)], near_wall=0.0)
    for _ in range(int(rng.integers(2, 6))):
        s.furniture_box([rng.uniform(0.8, 1.2), 0.25, 0.22], near_wall=0.2)  # benches
    for _ in range(int(rng.integers(2, 6))):
        s.plant()
    if rng.uniform() < 0.8:
        steps = int(rng.integers(10, 20))
        sp = s.stairs(rng.uniform(1.5, 3.0), steps, 0.17, 0.3, near_wall=0.2)
        if sp is not None and rng.uniform() < 0.7:
            x, y, yaw = sp
            R = rotation_z(yaw)
            top = steps * 0.17
            o = R[:2, :2] @ np.array([steps * 0.15 + 2.0, 0.0])
            s.b.box([x + o[0], y + o[1], top - 0.15], R, [2.0, rng.uniform(2.0, 5.0), 0.15], s.p.floor())
    if rng.uniform() < 0.5:
        s.ramp()
    s.lights(intensity=(2.0, 4.0), z_below=0.5)
    s.b.moving_default = 4
    return s


_FAMILIES = {
    "euroc-vicon": _euroc_vicon,
    "euroc-hall": _euroc_hall,
    "openloris-home": _home,
    "openloris-corridor": _corridor,
    "openloris-office": _office,
    "openloris-market": _market,
    "openloris-cafe": _cafe,
    "scannet-room": _scannet,
    "advio-mall": _mall,
}


@functools.lru_cache(maxsize=4)
def build_world(family: str, seed: int) -> World:
    """The world of ``family`` picked by ``seed`` (cached; deterministic)."""
    if family not in _FAMILIES:
        raise ConfigError(f"unknown scene family {family!r}; expected one of {', '.join(_FAMILIES)}")
    rng = np.random.default_rng([int(seed), sum(map(ord, family)), 0xF00D])
    scene = _FAMILIES[family](rng, f"{family}/{seed}")
    b = scene.b
    b.moving_materials = [scene.p.fabric() for _ in range(4)]
    return scene.build()
