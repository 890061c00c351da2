"""Figures from run files: qualitative grid, training curves, error against depth, fused point cloud.

Every figure is drawn on a fresh :class:`matplotlib.figure.Figure` under matplotlib's default
style (no pyplot state, no user rc file) and saved as PNG and PDF without timestamps, so the same
runs give the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from depthbench.core.io import atomic_path
from depthbench.core.runs import PointCloudSource, Run, Sample
from depthbench.report.tables import Entry

__all__ = ["qualitative_grid", "training_curves", "error_vs_depth", "fuse_point_cloud", "write_ply",
           "render_point_cloud", "save_figure", "DEPTH_CMAP", "MAX_CLOUD_POINTS"]

#: The one colormap of every depth panel; invalid / missing pixels are grey.
DEPTH_CMAP = "magma_r"
INVALID_GREY = (0.6, 0.6, 0.6, 1.0)
MAX_CLOUD_POINTS = 60_000
_DPI = 120


def save_figure(fig: Figure, stem: Path) -> list[Path]:
    """Write ``stem``.png and ``stem``.pdf atomically, without creation dates."""
    out = []
    for ext, meta in (("png", {"Software": None}), ("pdf", {"CreationDate": None, "Producer": None,
                                                            "Creator": None})):
        path = stem.with_suffix(f".{ext}")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=_DPI, metadata=meta)
        out.append(path)
    return out


def _new_figure(w: float, h: float) -> Figure:
    return Figure(figsize=(w, h), dpi=_DPI, layout="constrained")


def _style():
    """matplotlib's defaults, whatever the user's rc file says."""
    return mpl.rc_context(rc={**mpl.rcParamsDefault, "backend": "agg", "svg.hashsalt": "depthbench",
                              "pdf.compression": 6, "figure.max_open_warning": 0})


# --------------------------------------------------------------------------------------------
# qualitative grid
# --------------------------------------------------------------------------------------------
def _depth_image(depth: np.ndarray, valid: np.ndarray | None = None) -> np.ma.MaskedArray:
    d = np.asarray(depth, dtype=np.float64)
    bad = ~np.isfinite(d) | (d <= 0)
    if valid is not None:
        bad |= ~valid
    return np.ma.masked_array(d, mask=bad)


def qualitative_grid(entries: list[Entry], stem: Path, *, max_frames: int = 4) -> list[Path]:
    """Rows = frames, columns = image | GT | each entry's prediction, one colour scale per row."""
    with_samples = [(e, {(s.sequence, s.frame): s for s in e.runs[0].samples()}) for e in entries]
    with_samples = [(e, s) for e, s in with_samples if s]
    if not with_samples:
        return []
    common = set.intersection(*(set(s) for _, s in with_samples))
    keys = sorted(common) if common else sorted(with_samples[0][1])
    keys = keys[:max_frames]
    cmap = mpl.colormaps[DEPTH_CMAP].with_extremes(bad=INVALID_GREY)
    ncols = 2 + len(with_samples)
    with _style():
        fig = _new_figure(2.2 * ncols, 1.8 * len(keys) + 0.6)
        axes = fig.subplots(len(keys), ncols, squeeze=False)
        for r, key in enumerate(keys):
            ref: Sample | None = next((s[key] for _, s in with_samples if key in s), None)
            gt = ref.gt_m if ref is not None else None
            valid_gt = None if gt is None else gt[np.isfinite(gt) & (gt > 0)]
            vmax = float(np.percentile(valid_gt, 95)) if valid_gt is not None and valid_gt.size else 10.0
            ax = axes[r, 0]
            image = ref.image if ref is not None else None
            if image is not None and image.ndim == 3 and image.shape[2] == 1:
                image = image[..., 0]
            if image is not None:
                ax.imshow(image, cmap=None if image.ndim == 3 else "gray", vmin=0, vmax=255,
                          interpolation="nearest")
            ax.set_ylabel(f"{key[0]} #{key[1]}", fontsize=7)
            im = axes[r, 1].imshow(_depth_image(gt), cmap=cmap, vmin=0.0, vmax=vmax, interpolation="nearest")
            for c, (_, samples) in enumerate(with_samples, start=2):
                s = samples.get(key)
                if s is not None:
                    axes[r, c].imshow(_depth_image(s.pred_m), cmap=cmap, vmin=0.0, vmax=vmax,
                                      interpolation="nearest")
                else:
                    axes[r, c].text(0.5, 0.5, "no sample", ha="center", va="center", fontsize=7,
                                    transform=axes[r, c].transAxes)
            fig.colorbar(im, ax=list(axes[r, 1:]), fraction=0.02, pad=0.01, label="depth [m]")
        titles = ["image", "GT"] + [_entry_label(e) for e, _ in with_samples]
        for c, t in enumerate(titles):
            axes[0, c].set_title(t, fontsize=8)
        for ax in axes.ravel():
            ax.set_xticks([])
            ax.set_yticks([])
        fig.suptitle(f"{entries[0].data}: predictions (grey = no depth)", fontsize=9)
        return save_figure(fig, stem)


def _entry_label(e: Entry) -> str:
    label = e.label
    return label if e.ablation == "full" else f"{label} ({e.ablation})"


# --------------------------------------------------------------------------------------------
# training curves (the paper's Fig. 4)
# --------------------------------------------------------------------------------------------
CURVE_PANELS = (("distill", "distillation loss"), ("photo", "photometric loss"))


def training_curves(entries: list[Entry], stem: Path) -> list[Path]:
    """Distillation and photometric loss against step, one line per configuration."""
    curves = [(e, e.runs[0].curves()) for e in entries]
    curves = [(e, c) for e, c in curves if c and "step" in c]
    if not curves:
        return []
    panels = [(k, t) for k, t in CURVE_PANELS if any(k in c for _, c in curves)]
    if not panels:
        names = sorted({k for _, c in curves for k in c if k not in ("step", "epoch")})[:4]
        panels = [(k, k) for k in names]
    if not panels:
        return []
    with _style():
        fig = _new_figure(4.0 * len(panels), 3.0)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (key, title) in zip(axes, panels, strict=True):
            for e, c in curves:
                if key in c:
                    ok = np.isfinite(c[key])
                    ax.plot(c["step"][ok], c[key][ok], label=_entry_label(e), linewidth=1.2)
            ax.set_title(f"({chr(ord('a') + list(axes).index(ax))}) {title}", fontsize=9)
            ax.set_xlabel("step")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"{entries[0].data}: training curves", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# error against depth
# --------------------------------------------------------------------------------------------
def error_vs_depth(entries: list[Entry], stem: Path) -> list[Path]:
    """Abs Rel and RMSE against GT-depth bins (pooled over pixels), one line per configuration."""
    series = [(e, e.runs[0].bins()) for e in entries]
    series = [(e, b) for e, b in series if any(r["n_pixels"] > 0 for r in b)]
    if not series:
        return []
    with _style():
        fig = _new_figure(8.0, 3.0)
        axes = fig.subplots(1, 2, squeeze=False)[0]
        for e, bins in series:
            rows = [r for r in bins if r["n_pixels"] > 0]
            x = np.array([(r["lo_m"] + r["hi_m"]) / 2 for r in rows])
            for ax, key in zip(axes, ("abs_rel", "rmse"), strict=True):
                ax.plot(x, [r[key] for r in rows], marker="o", markersize=3, linewidth=1.2,
                        label=f"{_entry_label(e)} [{e.primary_scaling}]")
        for ax, title in zip(axes, ("Abs Rel", "RMSE [m]"), strict=True):
            ax.set_xlabel("GT depth [m]")
            ax.set_title(title, fontsize=9)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{entries[0].data}: error against depth", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# point cloud (the paper's Fig. 5)
# --------------------------------------------------------------------------------------------
def fuse_point_cloud(src: PointCloudSource, *, max_depth_m: float | None = None,
                     max_points: int = MAX_CLOUD_POINTS) -> tuple[np.ndarray, np.ndarray | None]:
    """World points (M, 3) float32 and colours (M, 3) uint8 or None from a cloud source.

    A fused cloud is returned as saved (subsampled evenly to ``max_points``). Otherwise each
    frame's depth is lifted with the pinhole K (pixel (u, v) = (column, row), z-depth) and moved
    to the world with T_world_cam; pixels with depth <= 0, non-finite or beyond ``max_depth_m``
    are dropped, and a regular pixel stride keeps the total under ``max_points``.
    """
    if src.points_xyz is not None:
        pts = np.asarray(src.points_xyz, dtype=np.float32)
        col = None if src.colors_rgb is None else np.asarray(src.colors_rgb, dtype=np.uint8)
        if len(pts) > max_points:
            keep = np.linspace(0, len(pts) - 1, max_points).astype(np.int64)
            pts = pts[keep]
            col = None if col is None else col[keep]
        return pts, col
    depth = np.asarray(src.depth_m, dtype=np.float64)
    n, h, w = depth.shape
    ok = np.isfinite(depth) & (depth > 0)
    if max_depth_m is not None:
        ok &= depth <= max_depth_m
    stride = max(1, int(math.ceil(math.sqrt(ok.sum() / max_points)))) if ok.any() else 1
    vv, uu = np.mgrid[0:h:stride, 0:w:stride]
    K = np.asarray(src.K, dtype=np.float64)
    rays = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones_like(uu, dtype=np.float64)], -1)
    pts_all, col_all = [], []
    for i in range(n):
        d = depth[i, ::stride, ::stride]
        m = ok[i, ::stride, ::stride]
        X = rays[m] * d[m][:, None]
        T = np.asarray(src.T_world_cam[i], dtype=np.float64)
        pts_all.append(X @ T[:3, :3].T + T[:3, 3])
        if src.image is not None:
            img = np.asarray(src.image[i])[::stride, ::stride]
            c = img[m]
            col_all.append(np.repeat(c[:, None], 3, axis=1) if c.ndim == 1 else c[:, :3])
    pts = np.concatenate(pts_all).astype(np.float32) if pts_all else np.zeros((0, 3), np.float32)
    col = np.concatenate(col_all).astype(np.uint8) if col_all else None
    if len(pts) > max_points:
        keep = np.linspace(0, len(pts) - 1, max_points).astype(np.int64)
        pts, col = pts[keep], (None if col is None else col[keep])
    return pts, col


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray | None) -> Path:
    """A binary little-endian PLY: float x, y, z (metres) and, if given, uchar red, green, blue."""
    n = len(points)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    data = np.empty(n, dtype=np.dtype(fields))
    data["x"], data["y"], data["z"] = points[:, 0], points[:, 1], points[:, 2]
    header = ["ply", "format binary_little_endian 1.0", "comment depthbench accumulated point cloud (metres)",
              f"element vertex {n}", "property float x", "property float y", "property float z"]
    if colors is not None:
        data["red"], data["green"], data["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    with atomic_path(path) as tmp:
        tmp.write_bytes(("\n".join(header) + "\n").encode("ascii") + data.tobytes())
    return path


def _view_axes(points: np.ndarray) -> np.ndarray:
    """Principal axes (rows, largest variance first) with a deterministic sign."""
    c = np.cov((points - points.mean(0)).T.astype(np.float64))
    _, vecs = np.linalg.eigh(c)
    axes = vecs[:, ::-1].T.copy()
    for a in axes:
        if a[np.argmax(np.abs(a))] < 0:
            a *= -1
    return axes


def _splat(a: np.ndarray, b: np.ndarray, depth: np.ndarray, colors: np.ndarray, size: tuple[int, int]):
    """Nearest-point z-buffer of points projected to (a, b): (H, W, 3) float image, white background."""
    W, H = size
    span_a = max(float(np.ptp(a)), 1e-9)
    span_b = max(float(np.ptp(b)), 1e-9)
    scale = min((W - 1) / span_a, (H - 1) / span_b)
    x = ((a - a.min()) * scale).astype(np.int64)
    y = (H - 1 - (b - b.min()) * scale).astype(np.int64)
    # each point covers 2 x 2 pixels, so that sparse clouds stay visible
    x = np.concatenate([x, np.minimum(x + 1, W - 1), x, np.minimum(x + 1, W - 1)])
    y = np.concatenate([y, y, np.maximum(y - 1, 0), np.maximum(y - 1, 0)])
    depth = np.tile(depth, 4)
    colors = np.tile(colors, (4, 1))
    pix = y * W + x
    order = np.lexsort((depth, pix))  # by pixel, nearest first
    pix_sorted = pix[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = pix_sorted[1:] != pix_sorted[:-1]
    img = np.ones((H * W, 3))
    img[pix_sorted[first]] = colors[order[first]]
    return img.reshape(H, W, 3)


def render_point_cloud(points: np.ndarray, colors: np.ndarray | None, stem: Path, title: str) -> list[Path]:
    """Two orthographic views of the cloud (along its least- and middle-variance axes) as PNG.

    Colours are the images' when saved, else height along the least-variance axis.
    """
    if len(points) == 0:
        return []
    axes = _view_axes(points)
    centred = points.astype(np.float64) - points.mean(0)
    proj = centred @ axes.T  # columns: largest, middle, least variance
    if colors is not None:
        rgb = colors.astype(np.float64) / 255.0
    else:
        h = proj[:, 2]
        rgb = mpl.colormaps["viridis"]((h - h.min()) / max(float(np.ptp(h)), 1e-9))[:, :3]
    views = [("view along the least-variance axis", proj[:, 0], proj[:, 1], -proj[:, 2]),
             ("view along the middle axis", proj[:, 0], proj[:, 2], proj[:, 1])]
    with _style():
        fig = _new_figure(10.0, 4.2)
        axs = fig.subplots(1, 2, squeeze=False)[0]
        for ax, (name, a, b, depth) in zip(axs, views, strict=True):
            ax.imshow(_splat(a, b, depth, rgb, (640, 420)), interpolation="nearest")
            ax.set_title(name, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        fig.suptitle(title, fontsize=9)
        png = stem.with_suffix(".png")
        with atomic_path(png) as tmp:
            fig.savefig(tmp, format="png", dpi=_DPI, metadata={"Software": None})
        return [png]


def cloud_for_run(run: Run, stem: Path) -> list[Path]:
    """PLY + rendered PNG of a run's accumulated cloud (nothing if the run saved none)."""
    src = run.point_cloud()
    if src is None:
        return []
    ev = run.evaluation()
    max_depth = None if ev is None else ev.get("protocol", {}).get("max_depth_m")
    pts, col = fuse_point_cloud(src, max_depth_m=max_depth)
    if len(pts) == 0:
        return []
    out = [write_ply(stem.with_suffix(".ply"), pts, col)]
    label = f"{run.run_id}: accumulated metric point cloud" + (f" ({src.sequence})" if src.sequence else "")
    out += render_point_cloud(pts, col, stem, label)
    return out
