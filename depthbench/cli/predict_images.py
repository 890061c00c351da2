"""``depthbench predict --images DIR|GLOB|VIDEO``: depth for any images, as MiDaS's ``run.py`` does for MiDaS.

The model is a trained run (``--run RUN``: its ``load_predictor`` gives **metric** depth) or a
network and checkpoint (``--network NAME --checkpoint FILE``: **relative inverse depth**, unknown
scale and shift; every output file says ``relative`` in its name and the manifest says so).

Each input ``<stem>`` (video frames: ``frame_NNNNNN``) gets, in ``--out``:

============================================  ========================================================
metric (``--run``)                            relative (``--network``)
============================================  ========================================================
``<stem>.depth_m.npy`` float32 metres         ``<stem>.relative_inverse_depth.npy`` float32
``<stem>.depth_mm.png`` uint16 millimetres,   (none: a relative map has no millimetres)
0 = invalid, clipped at 65.535 m
``<stem>.color.png`` colourised inverse       ``<stem>.relative.color.png``
depth (``--colorbar``: with a scale in m)     (``--colorbar``: near / far)
``<stem>.side.png`` input | colour map        ``<stem>.relative.side.png``
(``--side-by-side``)
``<stem>.ply`` coloured metric point cloud    (refused: needs metric depth)
(``--intrinsics``)
============================================  ========================================================

and ``predictions.json`` lists the model, the mode, the outputs and every skipped input with
its reason. Images are predicted one at a time at their own aspect ratio (the long side at the
model's working size, both sides multiples of 32) and the result is resized back to the input
size. Unreadable images are skipped with one line each and counted; every file is written to a
temporary name and renamed.
"""

from __future__ import annotations

import glob
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from depthbench.core.errors import InputError
from depthbench.core.io import atomic_path, capture_native_stderr, make_dirs, read_file_bytes, read_text_file
from depthbench.datasets.images import decode_image

__all__ = ["collect_inputs", "working_size", "colourise", "run_images", "load_run", "IMAGE_SUFFIXES",
           "VIDEO_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")
#: Long side of the working size of a network used on its own (``--network``).
NETWORK_LONG_SIDE = 384
MM_MAX = 65535


@dataclass
class Inputs:
    """What ``--images`` named: image files, or one video."""

    kind: str  # "images" | "video"
    paths: list[Path]


def collect_inputs(spec: str) -> Inputs:
    """A folder (its images, sorted), a glob pattern, a video file, or one image file."""
    path = Path(spec)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(path, f"no images in this folder (expected {', '.join(IMAGE_SUFFIXES)})")
        return Inputs("images", files)
    if path.is_file():
        if path.suffix.lower() in VIDEO_SUFFIXES:
            return Inputs("video", [path])
        return Inputs("images", [path])
    if any(c in spec for c in "*?["):
        files = sorted(Path(p) for p in glob.glob(spec, recursive=True) if Path(p).is_file())
        if not files:
            raise InputError(None, f"--images {spec!r}: the pattern matches no file")
        return Inputs("images", files)
    raise InputError(path, "no such folder, image, video or pattern")


def _read_image(path: Path) -> tuple[np.ndarray | None, str]:
    """(RGB uint8 (H, W, 3), "") or (None, why not)."""
    from depthbench.datasets.scannet import jpeg_is_complete

    try:
        data = read_file_bytes(path, what="image file")
    except InputError as exc:  # gone or unreadable since it was listed
        return None, exc.detail
    if not jpeg_is_complete(data):
        return None, "truncated JPEG (no end-of-image marker)"
    try:
        image = decode_image(data, cv2.IMREAD_COLOR, path)
    except InputError as exc:  # empty, damaged or not an image: skipped with the decoder's reason
        return None, exc.detail
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB), ""


def _frames(inputs: Inputs, stride: int):
    """Yield (stem, source, RGB image or None, reason)."""
    if inputs.kind == "images":
        for path in inputs.paths[::stride]:
            image, why = _read_image(path)
            yield path.stem, str(path), image, why
        return
    video = inputs.paths[0]
    with capture_native_stderr() as native:  # ffmpeg prints its complaints on descriptor 2
        cap = cv2.VideoCapture(str(video))
        opened = cap.isOpened()
    if not opened:
        said = f"; the decoder said: {native.first_line}" if native.first_line else ""
        raise InputError(video, f"cannot open the video (truncated or an unsupported codec{said})")
    try:
        k = 0
        while True:
            with capture_native_stderr():
                ok = cap.grab()
            if not ok:
                break
            if k % stride == 0:
                with capture_native_stderr():
                    ok, frame = cap.retrieve()
                name = f"frame_{k:06d}"
                if not ok or frame is None:
                    yield name, f"{video}#{k}", None, "cannot decode this frame"
                else:
                    yield name, f"{video}#{k}", cv2.cvtColor(frame, cv2.COLOR_BGR2RGB), ""
            k += 1
    finally:
        cap.release()


def _video_length(inputs: Inputs, stride: int) -> int | None:
    if inputs.kind == "images":
        return len(inputs.paths[::stride])
    with capture_native_stderr():
        cap = cv2.VideoCapture(str(inputs.paths[0]))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
    return (n + stride - 1) // stride if n > 0 else None


def working_size(height: int, width: int, long_side: int, multiple: int = 32) -> tuple[int, int]:
    """(h, w) with the input's aspect ratio, the long side near ``long_side``, both multiples of
    ``multiple`` and at least ``2 * multiple``."""
    scale = long_side / max(height, width)
    h = max(2 * multiple, int(round(height * scale / multiple)) * multiple)
    w = max(2 * multiple, int(round(width * scale / multiple)) * multiple)
    return h, w


def colourise(inv: np.ndarray, *, colorbar: bool, metric: bool) -> np.ndarray:
    """(H, W) inverse depth (metric 1/m or relative; <= 0 or non-finite = invalid) -> (H, W', 3) BGR.

    Normalised between the 2nd and 98th percentile of the valid values (near = bright, the
    inferno colour map); ``colorbar`` adds a strip on the right labelled in metres (metric) or
    near / far (relative).
    """
    valid = np.isfinite(inv) & (inv > 0)
    lo, hi = (np.percentile(inv[valid], [2, 98]) if valid.any() else (0.0, 1.0))
    hi = hi if hi > lo else lo + 1e-6
    norm = np.clip((inv - lo) / (hi - lo), 0, 1)
    grey = np.where(valid, norm * 255, 0).astype(np.uint8)
    out = cv2.applyColorMap(grey, cv2.COLORMAP_INFERNO)
    out[~valid] = 0
    if not colorbar:
        return out
    h = out.shape[0]
    bar_w, label_w = max(12, h // 24), max(60, h // 6)
    ramp = np.linspace(255, 0, h).astype(np.uint8)[:, None].repeat(bar_w, axis=1)
    bar = cv2.applyColorMap(ramp, cv2.COLORMAP_INFERNO)
    panel = np.full((h, label_w, 3), 255, np.uint8)
    scale = max(0.35, h / 900)
    if metric:
        labels = [(1.0 / hi, 0.0), (1.0 / (lo + 0.5 * (hi - lo)), 0.5), (1.0 / lo if lo > 0 else float("inf"), 1.0)]
        texts = [(f"{d:.2f} m" if np.isfinite(d) else "far", y) for d, y in labels]
    else:
        texts = [("near", 0.0), ("far", 1.0)]
    for text, y in texts:
        row = int(np.clip(y * (h - 1), 12 * scale + 4, h - 6))
        cv2.putText(panel, text, (4, row), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([out, bar, panel], axis=1)


@dataclass
class Model:
    """A loaded predictor: ``predict(rgb (H, W, 3) uint8, K (3, 3)) -> (H, W) float32`` map."""

    predict: object
    metric: bool
    description: dict = field(default_factory=dict)
    #: (min_depth_m, max_depth_m) of a metric model's range, for the bounds report
    depth_range: tuple[float, float] | None = None


def read_run_summary(run_dir: Path) -> dict:
    """The summary of the finished run ``run_dir``: one InputError naming summary.json when
    ``run_dir`` is not one (missing, ``.partial``, not UTF-8 JSON, no ``method``)."""
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file() or run_dir.name.endswith(".partial"):
        raise InputError(summary_path, "not a finished run (no summary.json)")
    text = read_text_file(summary_path, what="run summary")
    try:
        summary = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(summary_path, f"not valid JSON ({exc.msg})", line=exc.lineno) from None
    if not isinstance(summary, dict) or not isinstance(summary.get("method"), str):
        raise InputError(summary_path, "not a run summary (expected a JSON object with a 'method')")
    return summary


def load_run(run_dir: Path):
    """(method name, method class, predictor, config) of a finished run that saved a model."""
    from depthbench.methods.registry import METHODS

    method = read_run_summary(run_dir)["method"]
    method_cls = METHODS.get(method)
    if not getattr(method_cls, "predicts_depth", True):
        raise InputError(run_dir, f"a {method} run has no depth predictor")
    predictor, cfg = method_cls.load_predictor(run_dir)
    return method, method_cls, predictor, cfg


def _load_run(run_dir: Path, size: tuple[int, int] | None) -> Model:
    import torch

    from depthbench.core.heap import set_heap_policy
    from depthbench.methods.networks.inference import set_inference_threads

    method, method_cls, predictor, cfg = load_run(run_dir)
    set_inference_threads()
    set_heap_policy("reuse")
    if getattr(method_cls, "uses_sparse", False):
        raise InputError(run_dir, f"method {method!r} needs sparse depth for every image: predict it on a sequence "
                                  "with --data FILE.h5")
    run_size = cfg.data.resize if hasattr(cfg, "data") else None
    long_side = max(run_size) if run_size else NETWORK_LONG_SIDE

    @torch.inference_mode()
    def predict(rgb: np.ndarray, K: np.ndarray) -> np.ndarray:
        h, w = size or working_size(rgb.shape[0], rgb.shape[1], long_side)
        x = _to_tensor(rgb, (h, w))
        Kt = torch.as_tensor(_scaled_K(K, rgb.shape[:2], (h, w)), dtype=torch.float32)[None]
        depth = predictor(x, Kt, {}).float()[:, None]
        return _back(depth, rgb.shape[:2])

    from depthbench.methods.evaluation import run_depth_range

    depth_range = run_depth_range(read_run_summary(run_dir))  # checked as at training time
    return Model(predict, True, {"run": str(run_dir), "method": method, "units": "metres (z-depth)"}, depth_range)


def _load_network(name: str, checkpoint: str, size: tuple[int, int] | None) -> Model:
    import torch

    from depthbench.core.heap import set_heap_policy
    from depthbench.methods.networks.inference import set_inference_threads
    from depthbench.methods.selfsup import load_network

    net = load_network(name, checkpoint).eval()
    set_inference_threads()
    set_heap_policy("reuse")

    @torch.inference_mode()
    def predict(rgb: np.ndarray, K: np.ndarray) -> np.ndarray:
        h, w = size or working_size(rgb.shape[0], rgb.shape[1], NETWORK_LONG_SIDE)
        return _back(net(_to_tensor(rgb, (h, w))).float(), rgb.shape[:2])

    return Model(predict, False, {"network": name, "checkpoint": checkpoint,
                                  "units": "relative inverse depth (unknown scale and shift; larger = nearer)"})


def _to_tensor(rgb: np.ndarray, size: tuple[int, int]):
    import torch

    from depthbench.methods.selfsup import resize_images

    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / 255.0
    return resize_images(x, size)


def _back(pred, hw: tuple[int, int]) -> np.ndarray:
    from depthbench.methods.selfsup import resize_images

    return resize_images(pred, hw)[0, 0].cpu().numpy().astype(np.float32)


def _scaled_K(K: np.ndarray, old_hw, new_hw) -> np.ndarray:
    from depthbench.geometry.cameras import resize_intrinsics

    return resize_intrinsics(K, tuple(old_hw), tuple(new_hw))


def _intrinsics(spec: str | None):
    """(K function of the image size, or None): ``fx,fy,cx,cy`` for every image, or a calibration file
    whose K is resized to each image's size (its distortion is not removed: the cloud uses K)."""
    if spec is None:
        return None
    if Path(spec).is_file():
        from depthbench.datasets.calibration import read_camera_file

        cam = read_camera_file(spec).camera
        return lambda hw: _scaled_K(cam.K, (cam.height, cam.width), hw)
    from depthbench.datasets.calibration import parse_intrinsics

    cam = parse_intrinsics(spec, 1, 1)
    return lambda hw: cam.K


def _nominal_K(hw) -> np.ndarray:
    """A 60-degree horizontal field of view for methods given no intrinsics (none of the shipped
    predictors uses K)."""
    h, w = hw
    f = 0.5 * w / np.tan(np.radians(30))
    return np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])


def _cloud(depth: np.ndarray, rgb: np.ndarray, K: np.ndarray, max_depth: float, max_points: int = 400_000):
    h, w = depth.shape
    step = max(1, int(np.ceil(np.sqrt(h * w / max_points))))
    v, u = np.mgrid[0:h:step, 0:w:step]
    z = depth[v, u]
    ok = np.isfinite(z) & (z > 0) & (z <= max_depth)
    u, v, z = u[ok], v[ok], z[ok]
    x = (u - K[0, 2] - K[0, 1] * (v - K[1, 2]) / K[1, 1]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1).astype(np.float32), rgb[v, u]


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise InputError(path, "cannot encode the PNG")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())


def _write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, array)


def run_images(args) -> int:
    """The ``--images`` mode of ``depthbench predict`` (arguments as its parser defines them)."""
    from tqdm import tqdm

    from depthbench.datasets.adapter import parse_size
    from depthbench.methods.evaluation import bounds_warning, count_at_bounds, range_report

    if bool(args.run) == bool(args.network):
        raise InputError(None, "--images needs a model: --run RUN (metric) or --network NAME --checkpoint FILE "
                               "(relative)")
    if args.network and not args.checkpoint:
        raise InputError(None, "--network needs --checkpoint FILE (or release:NAME for a shipped network)")
    size = parse_size(args.size) if args.size else None
    if size and (size[0] % 32 or size[1] % 32):
        raise InputError(None, f"--size {args.size}: height and width must be multiples of 32")
    K_of = _intrinsics(args.intrinsics)
    inputs = collect_inputs(args.images)
    model = _load_run(Path(args.run), size) if args.run else _load_network(args.network, args.checkpoint, size)
    if K_of is not None and not model.metric:
        raise InputError(None, "--intrinsics makes a point cloud, which needs metric depth: use --run RUN (a "
                               "relative inverse depth has an unknown scale and shift)")
    out = make_dirs(args.out)
    tag = "" if model.metric else ".relative"
    written, skipped, used = [], [], set()
    counts = np.zeros(3, np.int64)
    bar = tqdm(total=_video_length(inputs, args.stride), desc="predict", unit="image",
               disable=getattr(args, "no_progress", False), leave=False)
    try:
        for stem, source, rgb, why in _frames(inputs, args.stride):
            bar.update()
            if rgb is None:
                print(f"depthbench predict: skipped {source}: {why}", file=sys.stderr)
                skipped.append({"input": source, "reason": why})
                continue
            name, k = stem, 1
            while name in used:
                name, k = f"{stem}_{k}", k + 1
            used.add(name)
            hw = rgb.shape[:2]
            K = K_of(hw) if K_of is not None else _nominal_K(hw)
            pred = model.predict(rgb, K)
            files = []
            if model.metric:
                depth = np.where(np.isfinite(pred) & (pred > 0), pred, 0).astype(np.float32)
                if model.depth_range is not None:
                    counts += count_at_bounds(depth, *model.depth_range)
                _write_npy(out / f"{name}.depth_m.npy", depth)
                mm = np.clip(np.round(depth * 1000.0), 0, MM_MAX).astype(np.uint16)
                _write_png(out / f"{name}.depth_mm.png", mm)
                files += [f"{name}.depth_m.npy", f"{name}.depth_mm.png"]
                inv = np.where(depth > 0, 1.0 / np.where(depth > 0, depth, 1.0), 0.0)
            else:
                _write_npy(out / f"{name}.relative_inverse_depth.npy", pred)
                files.append(f"{name}.relative_inverse_depth.npy")
                inv = pred
            colour = colourise(inv, colorbar=args.colorbar, metric=model.metric)
            _write_png(out / f"{name}{tag}.color.png", colour)
            files.append(f"{name}{tag}.color.png")
            if args.side_by_side:
                left = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
                _write_png(out / f"{name}{tag}.side.png", np.concatenate([left, colour], axis=1))
                files.append(f"{name}{tag}.side.png")
            if K_of is not None:
                from depthbench.report.figures import write_ply

                points, colours = _cloud(depth, rgb, K, args.cloud_max_depth)
                write_ply(out / f"{name}.ply", points, colours)
                files.append(f"{name}.ply")
            written.append({"input": source, "outputs": files})
    finally:
        bar.close()
    manifest = {"mode": "metric" if model.metric else "relative", "model": model.description,
                "inputs": args.images, "written": written, "skipped": skipped}
    with atomic_path(out / "predictions.json") as tmp:
        tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    kind = "metric depth maps" if model.metric else "relative inverse depth maps (unknown scale and shift)"
    print(f"{len(written)} {kind} -> {out}" + (f"; {len(skipped)} input(s) skipped" if skipped else ""))
    warning = bounds_warning(range_report(counts, *model.depth_range)) if model.depth_range else None
    if warning:
        print(warning)
    if not written:
        raise InputError(args.images, f"no image could be read ({len(skipped)} skipped)")
    return 0
