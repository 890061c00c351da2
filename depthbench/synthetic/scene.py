"""Analytic scenes and a vectorised ray caster.

A :class:`World` holds three kinds of primitive, all opaque:

- quads: planar rectangles of any orientation (walls, floors, ceilings, posters, ramps, doors);
- boxes: oriented boxes (furniture, steps, table tops and legs, shelves), any rotation;
- cylinders: vertical circular cylinders with caps (pillars, bins, round tables, people).

Ray casting works on rays with camera-frame direction ``K^-1 [u, v, 1]`` so the ray parameter is
the z-depth itself. Every primitive's bounding box is projected into the image (clipped against
the near plane) and only the pixels inside that rectangle are tested, so a frame costs about the
total screen area of the visible primitives. Results land in a z-buffer with, per pixel, the
material, surface coordinates in metres (for textures at physical scale) and the world normal.

Units: metres, world z up. ``T_world_cam`` maps camera points (x right, y down, z forward) to world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from depthbench.core.errors import ShapeError

__all__ = ["World", "WorldBuilder", "HitBuffers", "MovingObject", "NEAR_M", "rotation_z", "rotation_xyz"]

NEAR_M = 0.05

# Box corners: index bits (x, y, z) -> sign; edges join corners that differ in one bit.
_SIGNS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], np.float64) * 2 - 1
_EDGES = np.array([(i, i | b) for i in range(8) for b in (1, 2, 4) if not i & b], np.int64)


def rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_xyz(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], np.float64)
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], np.float64)
    return rotation_z(yaw) @ Ry @ Rx


@dataclass
class HitBuffers:
    """Per-pixel result of ray casting an (H, W) view.

    Attributes:
        depth_m: (H, W) float32 z-depth, inf where no surface.
        material: (H, W) int32 material index, -1 where no surface.
        uv_m: (H, W, 2) float32 surface coordinates in metres (texture space).
        normal: (H, W, 3) float32 unit world normal facing the camera.
        moving: (H, W) bool, True where the surface belongs to a moving object.
        dirs_world: (H, W, 3) float32 world ray directions (camera z component 1).
        origin: (3,) float64 camera centre in the world.
    """

    depth_m: np.ndarray
    material: np.ndarray
    uv_m: np.ndarray
    normal: np.ndarray
    moving: np.ndarray
    dirs_world: np.ndarray
    origin: np.ndarray


@dataclass(frozen=True)
class MovingObject:
    """A person-like cylinder or a trolley-like box moving back and forth between two points.

    Attributes:
        kind: "cylinder" or "box".
        a_xy, b_xy: (2,) end points of its path, metres.
        speed_m_s: peak speed; the motion is a smooth ping-pong.
        phase_s: time offset.
        size: cylinder (radius, height) or box (half length, half width, half height).
        material: material index.
    """

    kind: str
    a_xy: tuple[float, float]
    b_xy: tuple[float, float]
    speed_m_s: float
    phase_s: float
    size: tuple[float, ...]
    material: int

    def state(self, tau: float) -> tuple[np.ndarray, float]:
        """(xy (2,), yaw) at time ``tau`` seconds."""
        a = np.asarray(self.a_xy)
        b = np.asarray(self.b_xy)
        length = float(np.linalg.norm(b - a))
        # s goes 0 -> 1 -> 0 smoothly with peak speed speed_m_s: s = (1 - cos(w t)) / 2, w = 2 v / L
        w = 2.0 * self.speed_m_s / max(length, 1e-6)
        s = 0.5 - 0.5 * np.cos(w * (tau + self.phase_s))
        direction = b - a
        sign = np.sign(np.sin(w * (tau + self.phase_s))) or 1.0
        yaw = float(np.arctan2(direction[1], direction[0]) + (0.0 if sign > 0 else np.pi))
        return a + s * direction, yaw


class WorldBuilder:
    """Collects primitives, materials and lights; :meth:`build` returns a :class:`World`."""

    def __init__(self, name: str, bounds_xy: tuple[float, float, float, float], grid_res_m: float = 0.05):
        self.name = name
        self.quads: list[tuple] = []
        self.boxes: list[tuple] = []
        self.cylinders: list[tuple] = []
        self.materials: list[tuple] = []
        self.texture_keys: list[tuple[str, int]] = []
        self.lights: list[tuple[np.ndarray, np.ndarray]] = []
        x0, y0, x1, y1 = bounds_xy
        self.grid_res = grid_res_m
        self.grid_origin = np.array([x0 - 0.5, y0 - 0.5])
        nx = int(np.ceil((x1 - x0 + 1.0) / grid_res_m))
        ny = int(np.ceil((y1 - y0 + 1.0) / grid_res_m))
        self.free = np.zeros((ny, nx), bool)
        self.moving_default = 0
        self.moving_materials: list[int] = []
        self.brightness = 1.0
        self.light_falloff_m = 3.0
        self.ceiling_m = 3.0
        self.flight_region: np.ndarray | None = None  # (Gy, Gx) bool, or None: the whole free space

    # -- materials -----------------------------------------------------------------------------
    def material(self, kind: str, variant: int, m_per_texel: float, tint=(1.0, 1.0, 1.0),
                 offset=(0.0, 0.0)) -> int:
        key = (kind, int(variant))
        if key in self.texture_keys:
            tex = self.texture_keys.index(key)
        else:
            tex = len(self.texture_keys)
            self.texture_keys.append(key)
        self.materials.append((tex, float(m_per_texel), np.asarray(offset, float), np.asarray(tint, float)))
        return len(self.materials) - 1

    # -- primitives ----------------------------------------------------------------------------
    def quad(self, center, u, v, half_u: float, half_v: float, mat: int) -> None:
        u = np.asarray(u, float)
        v = np.asarray(v, float)
        u = u / np.linalg.norm(u)
        v = v - u * (u @ v)
        v = v / np.linalg.norm(v)
        self.quads.append((np.asarray(center, float), u, v, float(half_u), float(half_v), int(mat)))

    def box(self, center, R, half, mat_side: int, mat_top: int | None = None) -> None:
        self.boxes.append((np.asarray(center, float), np.asarray(R, float), np.asarray(half, float),
                           int(mat_side), int(mat_side if mat_top is None else mat_top)))

    def cylinder(self, cx: float, cy: float, z0: float, z1: float, radius: float, mat_side: int,
                 mat_cap: int | None = None) -> None:
        self.cylinders.append((float(cx), float(cy), float(z0), float(z1), float(radius), int(mat_side),
                               int(mat_side if mat_cap is None else mat_cap)))

    def light(self, position, colour) -> None:
        self.lights.append((np.asarray(position, float), np.asarray(colour, float)))

    # -- free space (plan view) ---------------------------------------------------------------
    def _pix(self, xy: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(xy, float) - self.grid_origin) / self.grid_res).astype(np.int32)

    def mark_free_polygon(self, xy, free: bool = True) -> None:
        import cv2

        mask = np.zeros(self.free.shape, np.uint8)
        cv2.fillPoly(mask, [self._pix(xy).reshape(-1, 1, 2)], 1)
        self.free[mask.astype(bool)] = free

    def block_polygon(self, xy) -> None:
        self.mark_free_polygon(xy, free=False)

    def block_circle(self, cx: float, cy: float, r: float) -> None:
        import cv2

        mask = np.zeros(self.free.shape, np.uint8)
        c = self._pix([cx, cy])
        cv2.circle(mask, (int(c[0]), int(c[1])), int(np.ceil(r / self.grid_res)), 1, -1)
        self.free[mask.astype(bool)] = False

    def footprint_free(self, xy, margin: float = 0.0) -> bool:
        """True if the polygon ``xy`` (K, 2) lies in free space with ``margin`` metres to spare."""
        import cv2

        mask = np.zeros(self.free.shape, np.uint8)
        cv2.fillPoly(mask, [self._pix(xy).reshape(-1, 1, 2)], 1)
        if margin > 0:
            k = int(np.ceil(margin / self.grid_res)) * 2 + 1
            mask = cv2.dilate(mask, np.ones((k, k), np.uint8))
        inside = mask.astype(bool)
        return bool(inside.any() and self.free[inside].all())

    def build(self) -> World:
        from depthbench.synthetic.textures import TextureAtlas, make_texture

        atlas = TextureAtlas([make_texture(k, v) for k, v in self.texture_keys])
        return World(self, atlas)


class World:
    """A static scene (plus the templates of its moving objects), ready for ray casting.

    Attributes:
        name: family and seed, e.g. "euroc-vicon/1".
        atlas: the :class:`~depthbench.synthetic.textures.TextureAtlas` of its textures.
        mat_tex (M,), mat_scale (M,) metres per texel, mat_offset (M, 2) texels, mat_tint (M, 3).
        lights_pos (L, 3), lights_rgb (L, 3): point lights (radiometric units, see render).
        free (Gy, Gx) bool plan-view free space, grid_origin (2,), grid_res metres;
        clearance_m (Gy, Gx) float32 distance to the nearest obstacle or wall, metres.
        flight_region: (Gy, Gx) bool cells that rig paths are planned in (a family may keep a free
            volume in the room centre, e.g. the Vicon rooms for the MAV), or None for all free cells.
        plan_clearance_m: (Gy, Gx) float32 distance to the nearest cell outside
            ``free & flight_region``, metres (= ``clearance_m`` without a flight region).
        ceiling_m: nominal ceiling height.
    """

    def __init__(self, b: WorldBuilder, atlas):
        from scipy.ndimage import distance_transform_edt

        self.name = b.name
        self.atlas = atlas
        self.texture_keys = list(b.texture_keys)
        m = b.materials
        self.mat_tex = np.array([x[0] for x in m], np.int64)
        self.mat_scale = np.array([x[1] for x in m], np.float32)
        self.mat_offset = np.array([x[2] for x in m], np.float32).reshape(-1, 2)
        self.mat_tint = np.array([x[3] for x in m], np.float32).reshape(-1, 3)
        self.lights_pos = np.array([p for p, _ in b.lights], np.float64).reshape(-1, 3)
        self.lights_rgb = np.array([c for _, c in b.lights], np.float64).reshape(-1, 3)
        self.brightness = float(b.brightness)
        self.light_falloff_m = float(b.light_falloff_m)
        self.ceiling_m = float(b.ceiling_m)
        self.moving_default = int(b.moving_default)
        self._moving_material_ids = list(b.moving_materials) or [0]
        self.grid_origin = b.grid_origin.copy()
        self.grid_res = float(b.grid_res)
        self.free = b.free.copy()
        self.clearance_m = (distance_transform_edt(self.free) * self.grid_res).astype(np.float32)
        self.flight_region = None if b.flight_region is None else np.asarray(b.flight_region, bool).copy()
        if self.flight_region is None:
            self.plan_clearance_m = self.clearance_m
        else:
            inside = self.free & self.flight_region
            self.plan_clearance_m = (distance_transform_edt(inside) * self.grid_res).astype(np.float32)
        self._compile(b.quads, b.boxes, b.cylinders)
        self.light_norm = self._light_norm()
        self.exposure = 0.75

    # -- compile -----------------------------------------------------------------------------
    def _compile(self, quads, boxes, cylinders) -> None:
        Q = len(quads)
        self.q_center = np.array([q[0] for q in quads], np.float64).reshape(Q, 3)
        self.q_u = np.array([q[1] for q in quads], np.float64).reshape(Q, 3)
        self.q_v = np.array([q[2] for q in quads], np.float64).reshape(Q, 3)
        self.q_n = np.cross(self.q_u, self.q_v)
        self.q_half = np.array([[q[3], q[4]] for q in quads], np.float64).reshape(Q, 2)
        self.q_mat = np.array([q[5] for q in quads], np.int32)
        B = len(boxes)
        self.b_center = np.array([b[0] for b in boxes], np.float64).reshape(B, 3)
        self.b_R = np.array([b[1] for b in boxes], np.float64).reshape(B, 3, 3)
        self.b_half = np.array([b[2] for b in boxes], np.float64).reshape(B, 3)
        self.b_mat = np.array([[b[3], b[4]] for b in boxes], np.int32).reshape(B, 2)
        C = len(cylinders)
        cyl = np.array([c[:5] for c in cylinders], np.float64).reshape(C, 5)
        self.c_xy, self.c_z0, self.c_z1, self.c_r = cyl[:, :2], cyl[:, 2], cyl[:, 3], cyl[:, 4]
        self.c_mat = np.array([[c[5], c[6]] for c in cylinders], np.int32).reshape(C, 2)
        self.static_corners = np.concatenate([
            _quad_corners(self.q_center, self.q_u, self.q_v, self.q_half),
            _box_corners(self.b_center, self.b_R, self.b_half),
            _cyl_corners(self.c_xy, self.c_z0, self.c_z1, self.c_r)], axis=0)

    def _light_norm(self) -> float:
        """1 / mean unoccluded light irradiance at free-space points (facing the lights half the time)."""
        if len(self.lights_pos) == 0:
            return 1.0
        rng = np.random.default_rng(0)
        cells = np.argwhere(self.free)
        if len(cells) == 0:
            return 1.0
        xy = self.grid_to_world(cells[rng.integers(len(cells), size=256)])
        pts = np.concatenate([xy, rng.uniform(0.1, max(self.ceiling_m - 0.3, 0.2), (256, 1))], 1)
        d = np.linalg.norm(pts[:, None] - self.lights_pos[None], axis=2)
        irr = (self.lights_rgb.mean(1)[None] / (1.0 + (d / self.light_falloff_m) ** 2)).sum(1)
        return float(1.0 / max(0.5 * irr.mean(), 1e-6))

    @property
    def num_primitives(self) -> int:
        return len(self.q_mat) + len(self.b_mat) + len(self.c_mat)

    # -- plan view ----------------------------------------------------------------------------
    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """(M,) clearance in metres at world points ``xy`` (M, 2) (0 outside the grid)."""
        return self._lookup(self.clearance_m, xy)

    def plan_clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """(M,) distance in metres to the edge of the flight region or the nearest obstacle at ``xy`` (M, 2)."""
        return self._lookup(self.plan_clearance_m, xy)

    def _lookup(self, grid: np.ndarray, xy: np.ndarray) -> np.ndarray:
        ij = np.round((np.asarray(xy, float) - self.grid_origin) / self.grid_res).astype(np.int64)
        gy, gx = grid.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < gx) & (ij[:, 1] >= 0) & (ij[:, 1] < gy)
        out = np.zeros(len(ij), np.float32)
        out[ok] = grid[ij[ok, 1], ij[ok, 0]]
        return out

    def grid_to_world(self, ij: np.ndarray) -> np.ndarray:
        """(M, 2) world xy of grid cells ``ij`` given as (row, col)."""
        ij = np.asarray(ij, float)
        return self.grid_origin + ij[:, ::-1] * self.grid_res

    # -- moving objects -----------------------------------------------------------------------
    def place_moving_objects(self, trajectory, spec, t_end_s: float) -> list[MovingObject]:
        """Choose the moving objects of one sequence: paths in free space away from the rig."""
        count = self.moving_default if spec.moving.count is None else spec.moving.count
        if count == 0:
            return []
        rng = np.random.default_rng([spec.seed, spec.trajectory_seed, 0xB0B])
        taus = np.linspace(0.0, trajectory.tau_end, max(2, int(trajectory.tau_end / 0.1) + 1))
        cam_xy = trajectory.position(taus)[:, :2]
        cells = np.argwhere(self.clearance_m > 0.5)
        if len(cells) == 0:
            return []
        out: list[MovingObject] = []
        mats = self._moving_mats()
        for k in range(count):
            for _attempt in range(40):
                a = self.grid_to_world(cells[rng.integers(len(cells))][None])[0]
                b = self.grid_to_world(cells[rng.integers(len(cells))][None])[0]
                length = np.linalg.norm(b - a)
                if not (2.0 < length < 12.0):
                    continue
                seg = a[None] + np.linspace(0, 1, int(length / 0.1) + 2)[:, None] * (b - a)[None]
                if (self.clearance_at(seg) < 0.45).any():
                    continue
                person = rng.uniform() < 0.75
                size = ((rng.uniform(0.18, 0.26), rng.uniform(1.5, 1.9)) if person
                        else (rng.uniform(0.35, 0.5), rng.uniform(0.22, 0.32), rng.uniform(0.4, 0.55)))
                obj = MovingObject("cylinder" if person else "box", tuple(a), tuple(b),
                                   float(rng.uniform(*spec.moving.speed_m_s)), float(rng.uniform(0, 30)),
                                   tuple(float(s) for s in size), int(mats[k % len(mats)]))
                xy = np.array([obj.state(t)[0] for t in taus])
                if np.min(np.linalg.norm(xy - cam_xy, axis=1)) >= spec.moving.min_camera_distance_m + 0.5:
                    out.append(obj)
                    break
        return out

    def _moving_mats(self) -> list[int]:
        return self._moving_material_ids

    # -- ray casting --------------------------------------------------------------------------
    def raycast(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int, *,
                moving: list[MovingObject] | None = None, tau: float = 0.0) -> HitBuffers:
        """Cast one ray per pixel (centres at integer pixel coordinates) and resolve visibility."""
        T = np.asarray(T_world_cam, np.float64)
        K = np.asarray(K, np.float64)
        if T.shape != (4, 4):
            raise ShapeError(f"T_world_cam: expected shape (4, 4), got {T.shape}")
        if K.shape != (3, 3):
            raise ShapeError(f"K: expected shape (3, 3), got {K.shape}")
        W, H = int(width), int(height)
        R = T[:3, :3]
        o = T[:3, 3].copy()
        dirs_cam = _camera_dirs(K, W, H)
        D = (dirs_cam.reshape(-1, 3) @ R.T.astype(np.float32)).reshape(H, W, 3)
        buf = HitBuffers(
            depth_m=np.full((H, W), np.inf, np.float32),
            material=np.full((H, W), -1, np.int32),
            uv_m=np.zeros((H, W, 2), np.float32),
            normal=np.zeros((H, W, 3), np.float32),
            moving=np.zeros((H, W), bool),
            dirs_world=D, origin=o)

        dyn = _dynamic_primitives(moving or [], tau)
        corners = self.static_corners
        if dyn is not None:
            corners = np.concatenate([corners, dyn["corners"]], axis=0)
        rects = _screen_rects(corners, R, o, K, W, H)
        nq, nb, nc = len(self.q_mat), len(self.b_mat), len(self.c_mat)
        # Draw big, near things first? Order does not change the result; the z-test decides.
        for p in np.flatnonzero(rects[:, 0] >= 0):
            x0, x1, y0, y1 = rects[p]
            sl = (slice(y0, y1), slice(x0, x1))
            if p < nq:
                _hit_quad(buf, sl, o, self.q_center[p], self.q_u[p], self.q_v[p], self.q_n[p], self.q_half[p],
                          self.q_mat[p], False)
            elif p < nq + nb:
                j = p - nq
                _hit_box(buf, sl, o, self.b_center[j], self.b_R[j], self.b_half[j], self.b_mat[j], False)
            elif p < nq + nb + nc:
                j = p - nq - nb
                _hit_cylinder(buf, sl, o, self.c_xy[j], self.c_z0[j], self.c_z1[j], self.c_r[j], self.c_mat[j],
                              False)
            else:
                j = p - nq - nb - nc
                prim = dyn["prims"][j]
                if prim[0] == "box":
                    _hit_box(buf, sl, o, *prim[1:], True)
                else:
                    _hit_cylinder(buf, sl, o, *prim[1:], True)
        return buf

    # -- surface sampling ---------------------------------------------------------------------
    def sample_surface(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) float64 points uniform over the static surfaces (box bottoms on the floor excluded)."""
        faces_c, faces_u, faces_v, areas = [], [], [], []
        for c, u, v, h in zip(self.q_center, self.q_u, self.q_v, self.q_half):
            faces_c.append(c)
            faces_u.append(u * h[0])
            faces_v.append(v * h[1])
            areas.append(4 * h[0] * h[1])
        for c, R, h in zip(self.b_center, self.b_R, self.b_half):
            for ax in range(3):
                a1, a2 = [a for a in range(3) if a != ax]
                for sgn in (-1.0, 1.0):
                    if ax == 2 and sgn < 0 and c[2] - h[2] < 0.02:
                        continue
                    faces_c.append(c + sgn * h[ax] * R[:, ax])
                    faces_u.append(R[:, a1] * h[a1])
                    faces_v.append(R[:, a2] * h[a2])
                    areas.append(4 * h[a1] * h[a2])
        nf = len(areas)
        cyl_area = 2 * np.pi * self.c_r * (self.c_z1 - self.c_z0) + np.pi * self.c_r ** 2
        all_areas = np.concatenate([np.asarray(areas, float), cyl_area])
        prob = all_areas / all_areas.sum()
        pick = rng.choice(len(all_areas), size=n, p=prob)
        out = np.empty((n, 3))
        fsel = pick < nf
        if fsel.any():
            idx = pick[fsel]
            fc, fu, fv = np.array(faces_c)[idx], np.array(faces_u)[idx], np.array(faces_v)[idx]
            a = rng.uniform(-1, 1, (len(idx), 1))
            b = rng.uniform(-1, 1, (len(idx), 1))
            out[fsel] = fc + a * fu + b * fv
        csel = ~fsel
        if csel.any():
            j = pick[csel] - nf
            side = 2 * np.pi * self.c_r[j] * (self.c_z1[j] - self.c_z0[j])
            top = np.pi * self.c_r[j] ** 2
            on_side = rng.uniform(size=len(j)) < side / (side + top)
            ang = rng.uniform(0, 2 * np.pi, len(j))
            rad = np.where(on_side, self.c_r[j], self.c_r[j] * np.sqrt(rng.uniform(size=len(j))))
            z = np.where(on_side, rng.uniform(self.c_z0[j], self.c_z1[j]), self.c_z1[j])
            out[csel] = np.stack([self.c_xy[j, 0] + rad * np.cos(ang), self.c_xy[j, 1] + rad * np.sin(ang), z], 1)
        return out


# ----------------------------------------------------------------------------------------------
# helpers

_DIRS_CACHE: dict = {}


def _camera_dirs(K: np.ndarray, W: int, H: int) -> np.ndarray:
    key = (tuple(np.round(K.ravel(), 9)), W, H)
    d = _DIRS_CACHE.get(key)
    if d is None:
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        Kinv = np.linalg.inv(K)
        pix = np.stack([u, v, np.ones_like(u)], -1)
        d = (pix @ Kinv.T).astype(np.float32)
        d[..., 2] = 1.0
        if len(_DIRS_CACHE) > 16:
            _DIRS_CACHE.clear()
        _DIRS_CACHE[key] = d
    return d


def _quad_corners(c, u, v, h):
    s = _SIGNS[None, :, :2]
    return c[:, None] + s[..., :1] * (u * h[:, :1])[:, None] + s[..., 1:2] * (v * h[:, 1:2])[:, None]


def _box_corners(c, R, h):
    local = _SIGNS[None] * h[:, None, :]  # (B, 8, 3)
    return c[:, None] + np.einsum("bij,bkj->bki", R, local)


def _cyl_corners(xy, z0, z1, r):
    lo = np.stack([xy[:, 0] - r, xy[:, 1] - r, z0], 1)
    hi = np.stack([xy[:, 0] + r, xy[:, 1] + r, z1], 1)
    t = (_SIGNS[None] + 1) / 2
    return lo[:, None] + t * (hi - lo)[:, None]


def _screen_rects(corners: np.ndarray, R: np.ndarray, o: np.ndarray, K: np.ndarray, W: int, H: int):
    """(P, 4) int pixel rectangles [x0, x1, y0, y1) covering each primitive, or -1 rows if culled."""
    P = corners.shape[0]
    Xc = (corners - o) @ R  # (P, 8, 3) camera frame
    z = Xc[..., 2]
    a, b = Xc[:, _EDGES[:, 0]], Xc[:, _EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    cross = (za - NEAR_M) * (zb - NEAR_M) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, (NEAR_M - za) / (zb - za), 0.0)
    clip = a + s[..., None] * (b - a)
    pts = np.concatenate([Xc, clip], axis=1)
    ok = np.concatenate([z >= NEAR_M, cross], axis=1)
    zz = np.maximum(pts[..., 2], NEAR_M)
    u = K[0, 0] * pts[..., 0] / zz + K[0, 2]
    v = K[1, 1] * pts[..., 1] / zz + K[1, 2]
    big = 1e9
    umin = np.where(ok, u, big).min(1)
    umax = np.where(ok, u, -big).max(1)
    vmin = np.where(ok, v, big).min(1)
    vmax = np.where(ok, v, -big).max(1)
    out = np.full((P, 4), -1, np.int64)
    any_ok = ok.any(1)
    x0 = np.clip(np.floor(umin) - 1, 0, W).astype(np.int64)
    x1 = np.clip(np.ceil(umax) + 2, 0, W).astype(np.int64)
    y0 = np.clip(np.floor(vmin) - 1, 0, H).astype(np.int64)
    y1 = np.clip(np.ceil(vmax) + 2, 0, H).astype(np.int64)
    keep = any_ok & (x1 > x0) & (y1 > y0)
    out[keep] = np.stack([x0, x1, y0, y1], 1)[keep]
    return out


def _write(buf: HitBuffers, sl, t, mask, mat, uv_a, uv_b, normal, moving: bool) -> None:
    """The z-test: where ``mask`` and ``t`` is nearer than the buffer, write the hit (masked copies,
    no gathering)."""
    zb = buf.depth_m[sl]
    closer = mask & (t < zb)
    if not closer.any():
        return
    np.copyto(zb, t, where=closer)
    np.copyto(buf.material[sl], mat, where=closer)
    uvb = buf.uv_m[sl]
    np.copyto(uvb[..., 0], uv_a, where=closer)
    np.copyto(uvb[..., 1], uv_b, where=closer)
    np.copyto(buf.normal[sl], normal, where=closer[..., None])
    np.copyto(buf.moving[sl], moving, where=closer)


def _hit_quad(buf, sl, o, c, u, v, n, half, mat, moving) -> None:
    D = buf.dirs_world[sl]
    M = np.stack([n, u, v], 1).astype(np.float32)  # (3, 3) columns n, u, v
    proj = D @ M  # (h, w, 3): D.n, D.u, D.v
    dn = proj[..., 0]
    rel = o - c
    num = float(-(rel @ n))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / dn
    a = float(rel @ u) + t * proj[..., 1]
    b = float(rel @ v) + t * proj[..., 2]
    mask = (t > NEAR_M) & (np.abs(a) <= half[0]) & (np.abs(b) <= half[1])
    facing = np.where(dn < 0, 1.0, -1.0).astype(np.float32)
    normal = facing[..., None] * n.astype(np.float32)
    _write(buf, sl, t, mask, mat, a, b, normal, moving)


def _hit_box(buf, sl, o, c, R, half, mats, moving) -> None:
    D = buf.dirs_world[sl]
    Dl = D @ R.astype(np.float32)  # (h, w, 3) local directions (R^T d)
    ol = (R.T @ (o - c)).astype(np.float32)
    h = half.astype(np.float32)
    # slab test per local axis k, one (h, w) array each
    tmin, tmax = [], []
    for k in range(3):
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / Dl[..., k]
            t1 = (-h[k] - ol[k]) * inv
            t2 = (h[k] - ol[k]) * inv
        lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
        tmin.append(np.where(np.isnan(lo), -np.inf, lo))
        tmax.append(np.where(np.isnan(hi), np.inf, hi))
    tnear = np.maximum(np.maximum(tmin[0], tmin[1]), tmin[2])
    tfar = np.minimum(np.minimum(tmax[0], tmax[1]), tmax[2])
    mask = (tnear <= tfar) & (tnear > NEAR_M)
    if not mask.any():
        return
    # the entry face: the first axis whose slab is entered last (argmax's first maximum)
    axis = np.where(tmin[0] == tnear, 0, np.where(tmin[1] == tnear, 1, 2))
    pl = ol + tnear[..., None] * Dl
    dsel = np.where(axis == 0, Dl[..., 0], np.where(axis == 1, Dl[..., 1], Dl[..., 2]))
    sgn = np.where(dsel > 0, -1.0, 1.0).astype(np.float32)
    normal = (R.astype(np.float32).T[axis]) * sgn[..., None]  # R[:, axis] for each pixel
    top = (axis == 2) & (sgn > 0)
    mat = np.where(top, mats[1], mats[0]).astype(np.int32)
    x, y, z = pl[..., 0], pl[..., 1], pl[..., 2] + h[2]
    ua = np.where(axis == 0, y + 1.7, x)
    ub = np.where(axis == 2, y + 3.1, z)
    _write(buf, sl, tnear, mask, mat, ua, ub, normal, moving)


def _hit_cylinder(buf, sl, o, xy, z0, z1, r, mats, moving) -> None:
    D = buf.dirs_world[sl]
    dx, dy, dz = D[..., 0], D[..., 1], D[..., 2]
    ox, oy, oz = float(o[0] - xy[0]), float(o[1] - xy[1]), float(o[2])
    a = dx * dx + dy * dy
    b = 2.0 * (ox * dx + oy * dy)
    cc = ox * ox + oy * oy - r * r
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
    z_side = oz + t_side * dz
    side_ok = (disc >= 0) & (t_side > NEAR_M) & (z_side >= z0) & (z_side <= z1) & (cc > 0)
    t = np.where(side_ok, t_side, np.inf).astype(np.float32)
    px = ox + t_side * dx
    py = oy + t_side * dy
    ua = np.arctan2(py, px) * r
    ub = z_side - z0
    normal = np.stack([px / r, py / r, np.zeros_like(px)], -1).astype(np.float32)
    mat = np.full(t.shape, mats[0], np.int32)
    cap_z = z1 if oz > z1 else (z0 if oz < z0 else None)
    if cap_z is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            t_cap = (cap_z - oz) / dz
        cx = ox + t_cap * dx
        cy = oy + t_cap * dy
        cap_ok = (t_cap > NEAR_M) & (cx * cx + cy * cy <= r * r) & (t_cap < t)
        t = np.where(cap_ok, t_cap, t)
        ua = np.where(cap_ok, cx, ua)
        ub = np.where(cap_ok, cy, ub)
        cap_n = np.array([0, 0, 1.0 if oz > z1 else -1.0], np.float32)
        normal = np.where(cap_ok[..., None], cap_n, normal)
        mat = np.where(cap_ok, mats[1], mat).astype(np.int32)
    mask = np.isfinite(t)
    _write(buf, sl, t, mask, mat, ua.astype(np.float32), ub.astype(np.float32), normal, moving)


def _dynamic_primitives(moving: list[MovingObject], tau: float):
    if not moving:
        return None
    prims, corners = [], []
    for obj in moving:
        xy, yaw = obj.state(tau)
        if obj.kind == "box":
            hl, hw, hh = obj.size
            c = np.array([xy[0], xy[1], hh])
            R = rotation_z(yaw)
            half = np.array([hl, hw, hh])
            prims.append(("box", c, R, half, np.array([obj.material, obj.material], np.int32)))
            corners.append(_box_corners(c[None], R[None], half[None])[0])
        else:
            r, height = obj.size
            prims.append(("cylinder", np.asarray(xy, float), 0.0, height, r,
                          np.array([obj.material, obj.material], np.int32)))
            corners.append(_cyl_corners(np.asarray(xy, float)[None], np.array([0.0]), np.array([height]),
                                        np.array([r]))[0])
    return {"prims": prims, "corners": np.array(corners)}
