"""Figures from run files: qualitative grid, training curves, error against depth, fused point cloud.

Every figure is drawn on a fresh :class:`matplotlib.figure.Figure` under matplotlib's default
style (no pyplot state, no user rc file) and saved as PNG and PDF without timestamps, so the same
runs give the same bytes. Conventions a reader can rely on across figures:

- one colour per configuration (:func:`method_colors`, keyed by the tables' names), the same in
  every figure of a report;
- depth panels of one dataset share one colour scale (:func:`depth_range_m`), with an overflow
  arrow on the colourbar for depth beyond it; invalid pixels are grey;
- names are the tables' (:attr:`~depthbench.report.tables.Entry.display_name`), with their marks.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from depthbench.core.io import atomic_path
from depthbench.core.runs import Run
from depthbench.geometry.pointcloud import MAX_CLOUD_POINTS, fuse_depth_maps, subsample_points, write_ply
from depthbench.report.tables import Entry, ladder_rung

__all__ = ["qualitative_grid", "training_curves", "error_vs_depth", "ladder_figure", "cloud_for_run",
           "render_point_cloud", "save_figure", "method_colors", "depth_range_m", "entry_name", "DEPTH_CMAP",
           "ERROR_CMAP", "ERROR_RANGE", "CURVE_PANELS"]

#: The one colormap of every depth panel; invalid / missing pixels are grey.
DEPTH_CMAP = "magma_r"
#: Signed relative error (pred − GT) / GT: blue too near, red too far.
ERROR_CMAP = "RdBu_r"
#: The error maps' colour range (± 50 %); beyond it the colourbar's arrows.
ERROR_RANGE = 0.5
INVALID_GREY = (0.6, 0.6, 0.6, 1.0)
_DPI = 120
#: GT percentile that ends a dataset's depth colour scale (robust to a few far pixels).
DEPTH_PERCENTILE = 95


_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None, "Creator": None}}


def save_figure(fig: Figure, stem: Path, formats: tuple[str, ...] = ("png", "pdf")) -> list[Path]:
    """Write ``stem``.png and ``stem``.pdf (or ``formats``) atomically, without creation dates."""
    out = []
    for ext in formats:
        meta = _METADATA[ext]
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


def entry_name(e: Entry) -> str:
    """The tables' name of a configuration, with its marks."""
    return f"{e.display_name} {e.marks}".strip()


def method_colors(entries: list[Entry]) -> dict[str, tuple]:
    """One colour per configuration name (:attr:`Entry.display_name`), in table order: tab10,
    then tab20's lighter shades, then grey."""
    names: list[str] = []
    for e in entries:
        if e.display_name not in names:
            names.append(e.display_name)
    palette = list(mpl.colormaps["tab10"].colors) + list(mpl.colormaps["tab20"].colors[1::2])
    return {n: tuple(palette[k]) if k < len(palette) else (0.4, 0.4, 0.4) for k, n in enumerate(names)}


def _color(colors: dict | None, e: Entry):
    return None if colors is None else colors.get(e.display_name)


def depth_range_m(entries: list[Entry]) -> tuple[float, float]:
    """(0, the 95th percentile of the valid GT depth of every saved sample of ``entries``): the
    one colour scale of a dataset's depth panels (10 m without samples)."""
    values = [s.gt_m[np.isfinite(s.gt_m) & (s.gt_m > 0)] for e in entries for s in e.runs[0].samples()]
    values = [v for v in values if v.size]
    if not values:
        return 0.0, 10.0
    return 0.0, float(np.percentile(np.concatenate(values), DEPTH_PERCENTILE))


# --------------------------------------------------------------------------------------------
# qualitative grid
# --------------------------------------------------------------------------------------------
def _masked(values: np.ndarray, bad: np.ndarray) -> np.ma.MaskedArray:
    return np.ma.masked_array(np.asarray(values, dtype=np.float64), mask=bad)


def _depth_image(depth: np.ndarray) -> np.ma.MaskedArray:
    d = np.asarray(depth, dtype=np.float64)
    return _masked(d, ~np.isfinite(d) | (d <= 0))


def _error_image(pred: np.ndarray, gt: np.ndarray) -> np.ma.MaskedArray:
    """(pred − gt) / gt where both are valid."""
    p, g = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    ok = np.isfinite(p) & np.isfinite(g) & (g > 0) & (p > 0)
    return _masked(np.where(ok, (p - np.where(ok, g, 1.0)) / np.where(ok, g, 1.0), 0.0), ~ok)


def qualitative_grid(entries: list[Entry], stem: Path, *, max_frames: int = 4, colors: dict | None = None,
                     depth_range: tuple[float, float] | None = None) -> list[Path]:
    """Rows = frames; columns = image | GT | for each configuration its prediction and its error
    map ((pred − GT) / GT). One depth scale for the whole figure (``depth_range``, default
    :func:`depth_range_m`), colourbars with overflow arrows, titles in the configuration's colour."""
    with_samples = [(e, {(s.sequence, s.frame): s for s in e.runs[0].samples()}) for e in entries]
    with_samples = [(e, s) for e, s in with_samples if s]
    if not with_samples:
        return []
    common = set.intersection(*(set(s) for _, s in with_samples))
    keys = sorted(common) if common else sorted(with_samples[0][1])
    keys = keys[:max_frames]
    vmin, vmax = depth_range or depth_range_m([e for e, _ in with_samples])
    cmap = mpl.colormaps[DEPTH_CMAP].with_extremes(bad=INVALID_GREY)
    ecmap = mpl.colormaps[ERROR_CMAP].with_extremes(bad=INVALID_GREY)
    ncols = 2 + 2 * len(with_samples)
    with _style():
        fig = _new_figure(1.6 * ncols + 1.2, 1.4 * len(keys) + 0.9)
        axes = fig.subplots(len(keys), ncols, squeeze=False)
        depth_im = error_im = None
        for r, key in enumerate(keys):
            ref = next(s[key] for _, s in with_samples if key in s)
            image = ref.image[..., 0] if ref.image.ndim == 3 and ref.image.shape[2] == 1 else ref.image
            axes[r, 0].imshow(image, cmap=None if image.ndim == 3 else "gray", vmin=0, vmax=255,
                              interpolation="nearest")
            axes[r, 0].set_ylabel(f"{key[0]} #{key[1]}", fontsize=7)
            depth_im = axes[r, 1].imshow(_depth_image(ref.gt_m), cmap=cmap, vmin=vmin, vmax=vmax,
                                         interpolation="nearest")
            for c, (_, samples) in enumerate(with_samples):
                s = samples.get(key)
                ax_p, ax_e = axes[r, 2 + 2 * c], axes[r, 3 + 2 * c]
                if s is None:
                    for ax in (ax_p, ax_e):
                        ax.text(0.5, 0.5, "no sample", ha="center", va="center", fontsize=7, transform=ax.transAxes)
                    continue
                ax_p.imshow(_depth_image(s.pred_m), cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
                error_im = ax_e.imshow(_error_image(s.pred_m, s.gt_m), cmap=ecmap, vmin=-ERROR_RANGE,
                                       vmax=ERROR_RANGE, interpolation="nearest")
        axes[0, 0].set_title("image", fontsize=8)
        axes[0, 1].set_title("GT", fontsize=8)
        for c, (e, _) in enumerate(with_samples):
            axes[0, 2 + 2 * c].set_title(entry_name(e), fontsize=8, color=_color(colors, e))
            axes[0, 3 + 2 * c].set_title("error", fontsize=8, color=_color(colors, e))
        for ax in axes.ravel():
            ax.set_xticks([])
            ax.set_yticks([])
        fig.colorbar(depth_im, ax=list(axes[:, -1]), fraction=0.03, pad=0.01, extend="max", label="depth [m]")
        if error_im is not None:
            fig.colorbar(error_im, ax=list(axes[:, -1]), fraction=0.03, pad=0.01, extend="both",
                         label="(pred − GT) / GT")
        fig.suptitle(f"{entries[0].data}: predictions and their relative error (grey = no depth)", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# training curves (the paper's Fig. 4)
# --------------------------------------------------------------------------------------------
#: (curve column, panel title, y-axis label).
CURVE_PANELS = (("distill", "distillation loss", "L_d"), ("photo", "photometric loss", "L_photo"))


def training_curves(entries: list[Entry], stem: Path, *, colors: dict | None = None) -> list[Path]:
    """Distillation and photometric loss against step, one line per configuration (the tables'
    names and colours)."""
    curves = [(e, e.runs[0].curves()) for e in entries]
    curves = [(e, c) for e, c in curves if c and "step" in c]
    if not curves:
        return []
    panels = [p for p in CURVE_PANELS if any(p[0] in c for _, c in curves)]
    if not panels:
        names = sorted({k for _, c in curves for k in c if k not in ("step", "epoch", "lr")})[:4]
        panels = [(k, k, k) for k in names]
    if not panels:
        return []
    with _style():
        fig = _new_figure(4.0 * len(panels), 3.0)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for n, (ax, (key, title, ylabel)) in enumerate(zip(axes, panels, strict=True)):
            for e, c in curves:
                if key in c:
                    ok = np.isfinite(c[key])
                    ax.plot(c["step"][ok], c[key][ok], label=entry_name(e), linewidth=1.2, color=_color(colors, e))
            ax.set_title(f"({chr(ord('a') + n)}) {title}", fontsize=9)
            ax.set_xlabel("step")
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"{entries[0].data}: training curves", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# error against depth
# --------------------------------------------------------------------------------------------
def error_vs_depth(entries: list[Entry], stem: Path, *, colors: dict | None = None) -> list[Path]:
    """Abs Rel and RMSE against GT-depth bins (pooled over pixels), one line per configuration,
    broken at empty bins, and the GT pixels of each bin (log scale)."""
    series = [(e, e.runs[0].bins()) for e in entries]
    series = [(e, b) for e, b in series if any(r["n_pixels"] > 0 for r in b)]
    if not series:
        return []
    with _style():
        fig = _new_figure(11.0, 3.0)
        axes = fig.subplots(1, 3, squeeze=False)[0]
        for e, bins in series:
            x = np.array([(r["lo_m"] + r["hi_m"]) / 2 for r in bins])
            n = np.array([r["n_pixels"] for r in bins], dtype=np.float64)
            label = f"{entry_name(e)} [{e.primary_scaling}]"
            for ax, key in zip(axes[:2], ("abs_rel", "rmse"), strict=True):
                y = np.array([r[key] if r["n_pixels"] > 0 else np.nan for r in bins], dtype=np.float64)
                ax.plot(x, y, marker="o", markersize=3, linewidth=1.2, label=label, color=_color(colors, e))
            axes[2].plot(x, np.where(n > 0, n, np.nan), marker="o", markersize=3, linewidth=1.0,
                         drawstyle="steps-mid", label=label, color=_color(colors, e))
        for ax, title, ylabel in zip(axes, ("Abs Rel", "RMSE", "GT pixels per bin"),
                                     ("Abs Rel", "RMSE [m]", "pixels"), strict=True):
            ax.set_xlabel("GT depth [m]")
            ax.set_ylabel(ylabel)
            ax.set_title(title, fontsize=9)
            ax.grid(True, alpha=0.3)
        axes[2].set_yscale("log")
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{entries[0].data}: error against depth (bins without GT are left out)", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# the scale-recovery ladder (Table V)
# --------------------------------------------------------------------------------------------
def ladder_figure(entries: list[Entry], stem: Path, *, metric: str = "rmse") -> list[Path]:
    """Rung D: unscaled ``metric`` against the teacher's lsq-inv AbsRel (oracle teachers σ = 0 ...
    0.2 and the release teacher), with Monodepth2's and rung C's values as reference lines.

    Args:
        entries: one data setting's entries (rows of Table V and the Monodepth2 row).
    """
    points = []
    refs = []
    for e in entries:
        rung = ladder_rung(e)
        value = e.mean(metric, "none")
        if value is None:
            continue
        quality = (e.runs[0].summary.get("teacher_quality") or {}).get("abs_rel")
        if rung and rung.startswith("D-") and isinstance(quality, float):
            points.append((quality, value, rung))
        elif rung == "C":
            refs.append(("rung C (frozen release student)", value, "tab:green"))
        elif e.method == "monodepth2" and rung is None:
            refs.append(("Monodepth2", value, "tab:red"))
    if not points:
        return []
    points.sort()
    with _style():
        fig = _new_figure(5.0, 3.4)
        ax = fig.subplots()
        x = np.array([p[0] for p in points])
        y = np.array([p[1] for p in points])
        ax.plot(x, y, marker="o", color="tab:blue", linewidth=1.2, label="SelfTune (rung D)")
        for qx, qy, rung in points:
            ax.annotate(rung.removeprefix("D-").replace("oracle", "σ="), (qx, qy), textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
        for label, value, color in refs:
            ax.axhline(value, color=color, linestyle="--", linewidth=1.0, label=f"{label}: {value:.3f}")
        ax.set_xlabel("teacher AbsRel (lsq-inv aligned, test frames)")
        ax.set_ylabel(f"unscaled {metric.upper() if metric == 'rmse' else metric}" + (" [m]" if metric == "rmse"
                                                                                       else ""))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"{entries[0].data}: student quality against teacher quality", fontsize=9)
        return save_figure(fig, stem)


# --------------------------------------------------------------------------------------------
# point cloud (the paper's Fig. 5)
# --------------------------------------------------------------------------------------------
def _view_axes(points: np.ndarray) -> np.ndarray:
    """Principal axes (rows, largest variance first) with a deterministic sign."""
    c = np.cov((points - points.mean(0)).T.astype(np.float64))
    _, vecs = np.linalg.eigh(c)
    axes = vecs[:, ::-1].T.copy()
    for a in axes:
        if a[np.argmax(np.abs(a))] < 0:
            a *= -1
    return axes


class _View:
    """Orthographic mapping of view coordinates (a, b) in metres to pixels of a W x H image."""

    def __init__(self, a: np.ndarray, b: np.ndarray, size: tuple[int, int]):
        self.W, self.H = size
        self.a0, self.b0 = float(a.min()), float(b.min())
        span_a = max(float(np.ptp(a)), 1e-9)
        span_b = max(float(np.ptp(b)), 1e-9)
        #: pixels per metre
        self.scale = min((self.W - 1) / span_a, (self.H - 1) / span_b)

    def pixels(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (a - self.a0) * self.scale, self.H - 1 - (b - self.b0) * self.scale


def _splat(view: _View, a: np.ndarray, b: np.ndarray, depth: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """Nearest-point z-buffer of points projected to (a, b): (H, W, 3) float image, white background."""
    W, H = view.W, view.H
    xf, yf = view.pixels(a, b)
    x, y = np.clip(xf.astype(np.int64), 0, W - 1), np.clip(yf.astype(np.int64), 0, H - 1)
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


#: Scale-bar lengths tried, metres: 1 m unless it does not fit the view.
_BAR_LENGTHS_M = (1.0, 0.5, 0.2, 0.1)


def _scale_bar(ax, view: _View) -> None:
    length = next((m for m in _BAR_LENGTHS_M if m * view.scale <= 0.4 * view.W), _BAR_LENGTHS_M[-1])
    x0, y0 = 0.05 * view.W, 0.93 * view.H
    ax.plot([x0, x0 + length * view.scale], [y0, y0], color="black", linewidth=3, solid_capstyle="butt")
    ax.text(x0 + length * view.scale / 2, y0 - 0.03 * view.H, f"{length:g} m", ha="center", va="bottom",
            fontsize=8, bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.0})


def render_point_cloud(points: np.ndarray, colors: np.ndarray | None, stem: Path, title: str, *,
                       camera_xyz: np.ndarray | None = None) -> list[Path]:
    """Two orthographic views of the cloud (along its least- and middle-variance axes) as PNG,
    with the camera trajectory (``camera_xyz`` (N, 3) metres, world frame) and a scale bar.

    Colours are the images' when saved, else height along the least-variance axis.
    """
    if len(points) == 0:
        return []
    axes = _view_axes(points)
    mean = points.astype(np.float64).mean(0)
    proj = (points.astype(np.float64) - mean) @ axes.T  # columns: largest, middle, least variance
    cams = None if camera_xyz is None or len(camera_xyz) == 0 else (np.asarray(camera_xyz, np.float64) - mean) @ axes.T
    if colors is not None:
        rgb = colors.astype(np.float64) / 255.0
    else:
        h = proj[:, 2]
        rgb = mpl.colormaps["viridis"]((h - h.min()) / max(float(np.ptp(h)), 1e-9))[:, :3]
    views = [("view along the least-variance axis", 0, 1, -proj[:, 2]),
             ("view along the middle axis", 0, 2, proj[:, 1])]
    with _style():
        fig = _new_figure(10.0, 4.4)
        axs = fig.subplots(1, 2, squeeze=False)[0]
        for ax, (name, ia, ib, depth) in zip(axs, views, strict=True):
            a_all = proj[:, ia] if cams is None else np.concatenate([proj[:, ia], cams[:, ia]])
            b_all = proj[:, ib] if cams is None else np.concatenate([proj[:, ib], cams[:, ib]])
            view = _View(a_all, b_all, (640, 420))
            ax.imshow(_splat(view, proj[:, ia], proj[:, ib], depth, rgb), interpolation="nearest")
            if cams is not None:
                cx, cy = view.pixels(cams[:, ia], cams[:, ib])
                ax.plot(cx, cy, color="tab:red", linewidth=1.5, label="camera trajectory")
                ax.plot(cx[:1], cy[:1], marker="o", color="tab:red", markersize=4, linestyle="none")
                ax.legend(fontsize=7, loc="upper right")
            _scale_bar(ax, view)
            ax.set_xlim(-0.5, view.W - 0.5)
            ax.set_ylim(view.H - 0.5, -0.5)
            ax.set_title(name, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        fig.suptitle(title if cams is not None else f"{title} (no camera poses saved)", fontsize=9)
        return save_figure(fig, stem, formats=("png",))


def cloud_for_run(run: Run, stem: Path) -> list[Path]:
    """PLY + rendered PNG of a run's accumulated cloud (nothing if the run saved none)."""
    src = run.point_cloud()
    if src is None:
        return []
    cams = None
    if src.points_xyz is not None:
        pts = np.asarray(src.points_xyz, dtype=np.float32)
        col = None if src.colors_rgb is None else np.asarray(src.colors_rgb, dtype=np.uint8)
        pts, col = subsample_points(pts, col, MAX_CLOUD_POINTS)
    else:
        ev = run.evaluation()
        max_depth = None if ev is None else ev.get("protocol", {}).get("max_depth_m")
        pts, col = fuse_depth_maps(src.depth_m, src.T_world_cam, src.K, src.image, max_depth_m=max_depth)
        cams = np.asarray(src.T_world_cam, dtype=np.float64)[:, :3, 3]
    if len(pts) == 0:
        return []
    out = [write_ply(stem.with_suffix(".ply"), pts, col)]
    label = f"{run.run_id}: accumulated metric point cloud" + (f" ({src.sequence})" if src.sequence else "")
    out += render_point_cloud(pts, col, stem, label, camera_xyz=cams)
    return out
