"""The run directory: what every method's run writes and all that ``depthbench report`` reads.

Schema version 1 (``docs/evaluation.md``, section "Run directory")::

    runs/<run-id>/
      config.yaml          the effective config of the run (write_config)
      summary.json         identity + one evaluation summary per scaling mode (write_summary);
                           its presence marks the run as complete
      frames.csv           per-frame metrics, every scaling (column ``scaling``)
      depth_bins.csv       error against GT depth, pooled over pixels, per scaling
      curves.csv           training curves: ``step`` then one column per logged value
      samples/<seq>__<frame>.npz   a few frames for the qualitative figure: image, gt_m, pred_m
      cloud/points.npz     a fused world point cloud (points_xyz, colors_rgb), or
      cloud/source.npz     what to fuse one: depth_m, T_world_cam, K, image, frames

Every file is written atomically (a temporary file renamed into place), and a whole run is
written as ``<run-id>.partial/`` and renamed to ``<run-id>/`` once its summary is written
(:func:`claim_run_dir`, :func:`complete_run_dir`): an existing run is never touched unless it is
resumed or replaced on purpose. This module depends only on the standard library, PyYAML and
numpy, so any code (a method, an external script) can write runs that the report understands.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as _dt
import io
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from depthbench.core.errors import FormatError, InputError, ShapeError
from depthbench.core.io import atomic_path, partial_name, replace_dir, write_text_atomic

__all__ = [
    "RUN_SCHEMA",
    "RUN_SCHEMA_VERSION",
    "RUN_FILES",
    "SCALING_NAMES",
    "REQUIRED_METRICS",
    "DEFAULT_ABLATION",
    "RunWriter",
    "Run",
    "Sample",
    "PointCloudSource",
    "read_run",
    "read_runs",
    "validate_summary",
    "environment_info",
    "machine_info",
    "machine_kind",
    "run_id_for",
    "run_id_of",
    "claim_run_dir",
    "complete_run_dir",
    "PARTIAL_SUFFIX",
]

RUN_SCHEMA = "depthbench.run"
RUN_SCHEMA_VERSION = 1

RUN_FILES = {
    "config": "config.yaml",
    "summary": "summary.json",
    "frames": "frames.csv",
    "bins": "depth_bins.csv",
    "curves": "curves.csv",
    "samples": "samples",
    "cloud_points": "cloud/points.npz",
    "cloud_source": "cloud/source.npz",
}

#: The scaling modes an evaluation may be keyed by (the same as depthbench.metrics.SCALING_MODES).
SCALING_NAMES = ("none", "median", "median-seq", "lsq-inv")
#: Metrics every evaluation summary must hold (depthbench.metrics.EIGEN_METRICS).
REQUIRED_METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
#: The ablation name of a method's main configuration.
DEFAULT_ABLATION = "full"

_INT_COLUMNS = {"frame", "n_valid", "step", "n_pixels", "epoch"}
_STR_COLUMNS = {"sequence", "scaling"}
_LEAD_COLUMNS = ("sequence", "frame", "scaling", "n_valid")
_CURVE_FLUSH_EVERY = 100
#: Optional provenance fields of a summary and their types (``list``: of strings); the report
#: groups and marks rows by them.
_PROVENANCE_TYPES = {"preset": str, "trains": bool, "train": list, "test": list, "train_skipped": list,
                     "pose_source": str, "pose_source_is_gt": bool, "metric_pose_sources": list,
                     "sparse_source": str, "sparse_gt_derived": bool, "git_commit": str, "git_dirty": bool,
                     "device": str}
#: Suffix of a run directory being written (renamed away when the run completes).
PARTIAL_SUFFIX = ".partial"


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def run_id_for(method: str, dataset: str, *, ablation: str = DEFAULT_ABLATION, setting: str | None = None,
               preset: str | None = None, seed: int | None = None) -> str:
    """A readable, file-safe run id: ``<method>_<ablation>_<dataset>[_<setting>]_<preset>[_s<seed>]``.

    ``preset`` is a preset name or a YAML path (its stem is used); None (no preset) reads
    ``default``, so a ``tiny`` smoke test and a ``cpu`` run never share a directory.
    """
    preset_part = Path(preset).stem if preset and Path(preset).suffix else (preset or "default")
    parts = [method, ablation, dataset] + ([setting] if setting and setting != dataset else []) \
        + [preset_part] + ([f"s{seed}"] if seed is not None else [])
    return "_".join(_safe(p) for p in parts)


def run_id_of(run_dir: str | os.PathLike) -> str:
    """The run id of a run directory: its name without the ``.partial`` suffix."""
    name = Path(run_dir).name
    return name[: -len(PARTIAL_SUFFIX)] if name.endswith(PARTIAL_SUFFIX) else name


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9.=-]+", "-", str(name)).strip("-") or "x"


def machine_info() -> dict[str, Any]:
    """The machine kind a run's floats depend on beyond the code and the packages.

    The same code and inputs give the same bits only on the same kind: torch's kernels (and
    oneDNN's and MKL's) pick their vector code by the CPU, and the order of a vectorised sum
    changes its last bits, which training then amplifies; so does the number of threads that
    split a CPU convolution. Returns ``arch`` (``platform.machine()``), ``cpu`` (the CPU model,
    None where the system does not say), ``torch_cpu_capability`` (the instruction set torch's CPU
    kernels dispatch to, e.g. ``AVX2``) and ``torch_threads`` (``torch.get_num_threads()``); the
    torch fields are None where torch is not loaded (this never imports it).
    """
    cpu = None
    with contextlib.suppress(OSError, UnicodeDecodeError):
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                cpu = value.strip()
                break
    cpu = cpu or platform.processor() or None
    capability = threads = None
    if "torch" in sys.modules:
        import torch.backends.cpu

        threads = int(torch.get_num_threads())
        with contextlib.suppress(AttributeError, RuntimeError):
            capability = str(torch.backends.cpu.get_cpu_capability())
    return {"arch": platform.machine() or None, "cpu": cpu, "torch_cpu_capability": capability,
            "torch_threads": threads}


def machine_kind(summary: Mapping[str, Any]) -> str:
    """One line naming a run summary's machine kind (``unknown`` for a run that did not record it)."""
    m = summary.get("machine")
    if not isinstance(m, Mapping):
        return "unknown"
    parts = [str(m[k]) for k in ("cpu", "arch", "torch_cpu_capability") if m.get(k)]
    if isinstance(m.get("torch_threads"), int) and not isinstance(m["torch_threads"], bool):
        parts.append(f"{m['torch_threads']} thread(s)")
    return ", ".join(parts) or "unknown"


def environment_info() -> dict[str, Any]:
    """The git commit of the depthbench source (None outside a checkout), package versions and
    the machine kind (:func:`machine_info`)."""
    here = Path(__file__).resolve().parent
    commit = dirty = None
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        if out.returncode == 0:
            commit = out.stdout.strip() or None
            st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                capture_output=True, text=True, timeout=10)
            dirty = bool(st.stdout.strip()) if st.returncode == 0 else None
    versions = {"python": platform.python_version()}
    for package in ("depthbench", "numpy", "torch", "pyyaml", "h5py", "pandas", "matplotlib"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            versions[package] = metadata.version(package)
    return {"git_commit": commit, "git_dirty": dirty, "versions": versions, "machine": machine_info()}


def _jsonable(obj: Any) -> Any:
    """Plain JSON data; NaN and inf become null, numpy scalars become Python numbers."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(dataclasses.asdict(obj))
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def _format_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # shortest round-trip text: reads back bit-identical
    return str(value)


def _write_csv(path: Path, rows: list[dict[str, Any]], lead: Iterable[str] = ()) -> Path:
    columns: list[str] = [c for c in lead if any(c in r for r in rows)]
    for r in rows:
        for k in r:
            if k not in columns:
                columns.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_format_cell(r.get(c)) for c in columns])
    write_text_atomic(path, buf.getvalue())
    return path


def _parse_cell(column: str, text: str, path: Path, line: int) -> Any:
    if column in _STR_COLUMNS:
        return text
    if text == "":
        return None if column in _INT_COLUMNS else math.nan
    try:
        return int(text) if column in _INT_COLUMNS else float(text)
    except ValueError:
        kind = "an integer" if column in _INT_COLUMNS else "a number"
        raise InputError(path, f"column {column!r}: expected {kind}, got {text!r}", line=line) from None


def _read_csv(path: Path) -> list[dict[str, Any]]:
    with open(path, encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(path, "empty file: expected a header line") from None
        rows = []
        for lineno, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise InputError(path, f"expected {len(header)} comma-separated values, got {len(cells)}",
                                 line=lineno)
            rows.append({c: _parse_cell(c, t, path, lineno) for c, t in zip(header, cells, strict=True)})
    return rows


def _save_npz(path: Path, **arrays: Any) -> Path:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
def validate_summary(summary: Any, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Check a summary against schema version 1; raise :class:`FormatError` naming the field."""
    def bad(message: str):
        return FormatError(path, message)

    if not isinstance(summary, dict):
        raise bad(f"expected a JSON object, got {type(summary).__name__}")
    if summary.get("schema") != RUN_SCHEMA:
        raise bad(f"field 'schema' is {summary.get('schema')!r}, expected {RUN_SCHEMA!r}")
    if summary.get("schema_version") != RUN_SCHEMA_VERSION:
        raise bad(f"field 'schema_version' is {summary.get('schema_version')!r}, expected {RUN_SCHEMA_VERSION}")
    for key in ("run_id", "method", "dataset", "ablation", "split"):
        if not isinstance(summary.get(key), str) or not summary[key]:
            raise bad(f"field {key!r}: expected a non-empty string, got {summary.get(key)!r}")
    if summary.get("setting") is not None and not isinstance(summary["setting"], str):
        raise bad(f"field 'setting': expected a string or null, got {summary['setting']!r}")
    seed = summary.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise bad(f"field 'seed': expected an integer or null, got {seed!r}")
    evals = summary.get("evaluations")
    unscored = summary.get("scored") is False  # trained on data without GT depth: nothing to score
    if not isinstance(evals, dict) or (not evals and not unscored):
        raise bad("field 'evaluations': expected a non-empty object keyed by scaling mode")
    for scaling, ev in evals.items():
        where = f"evaluations.{scaling}"
        if scaling not in SCALING_NAMES:
            raise bad(f"{where}: unknown scaling mode; known: {', '.join(SCALING_NAMES)}")
        if not isinstance(ev, dict):
            raise bad(f"{where}: expected an object")
        if ev.get("scaling", scaling) != scaling:
            raise bad(f"{where}.scaling is {ev.get('scaling')!r}")
        n = ev.get("n_frames")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise bad(f"{where}.n_frames: expected a non-negative integer, got {n!r}")
        if not isinstance(ev.get("protocol"), dict):
            raise bad(f"{where}.protocol: expected the protocol object")
        metrics = ev.get("metrics")
        if not isinstance(metrics, dict):
            raise bad(f"{where}.metrics: expected an object")
        for name in REQUIRED_METRICS:
            m = metrics.get(name)
            if not isinstance(m, dict) or "mean" not in m:
                raise bad(f"{where}.metrics.{name}: expected an object with 'mean'")
            if m["mean"] is not None and (isinstance(m["mean"], bool) or not isinstance(m["mean"], (int, float))):
                raise bad(f"{where}.metrics.{name}.mean: expected a number or null, got {m['mean']!r}")
    if summary.get("primary_scaling") not in evals and not (unscored and summary.get("primary_scaling") is None):
        raise bad(f"field 'primary_scaling' is {summary.get('primary_scaling')!r}, expected one of "
                  f"{', '.join(evals)}")
    for key, kind in _PROVENANCE_TYPES.items():
        value = summary.get(key)
        if value is None:
            continue
        ok = (isinstance(value, list) and all(isinstance(v, str) for v in value)) if kind is list \
            else isinstance(value, kind)
        if not ok:
            what = "a list of strings" if kind is list else f"a {kind.__name__}"
            raise bad(f"field {key!r}: expected {what} or null, got {value!r}")
    return summary


# --------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------
class RunWriter:
    """Writes one run directory (see the module docstring for the layout).

    Use it as a context manager (or call :meth:`close`) so buffered training curves reach disk::

        with RunWriter("runs/selftune_full_OL-Market_s0") as w:
            w.write_config(config)
            w.append_curve(step, photo=0.12, distill=0.03)
            w.write_evaluation(result_none)       # a depthbench.metrics.EvalResult
            w.write_evaluation(result_median)
            w.write_samples(12, image=img, gt_m=gt, pred_m=pred, sequence="market-1")
            w.write_point_cloud_source(depth_m, T_world_cam, K, image=images, frames=idx)
            w.write_summary(method="selftune", dataset="openloris", setting="OL-Market", seed=0)

    Args:
        run_dir: the directory (created); usually ``<run-id>.partial`` from :func:`claim_run_dir`.
        resume: keep the curves an interrupted run logged (the training loop truncates them to
            its checkpoint); a fresh run starts with none, even if a ``curves.csv`` is there.
    """

    def __init__(self, run_dir: str | os.PathLike, *, resume: bool = False):
        self.path = Path(run_dir)
        self.path.mkdir(parents=True, exist_ok=True)
        self._evaluations: dict[str, dict[str, Any]] = {}
        self._curves: list[dict[str, Any]] = []
        self._unflushed = 0
        curves = self.path / RUN_FILES["curves"]
        if resume and curves.exists():
            self._curves = _read_csv(curves)
        elif curves.exists():
            curves.unlink()

    @property
    def run_id(self) -> str:
        return run_id_of(self.path)

    # -- config and curves ----------------------------------------------------------------------
    def write_config(self, config: Any) -> Path:
        """The effective config (a mapping or a dataclass) as YAML, keys in their given order."""
        data = _jsonable(config)
        if not isinstance(data, dict):
            raise ShapeError(f"write_config: expected a mapping or a dataclass, got {type(config).__name__}")
        path = self.path / RUN_FILES["config"]
        write_text_atomic(path, yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
        return path

    def append_curve(self, step: int, **values: float) -> None:
        """Log training values at ``step`` (e.g. ``photo=``, ``distill=``, ``consistency=``, ``total=``).

        The report's Fig. 4 plots the columns ``distill`` and ``photo``. Rows are buffered and
        written atomically every 100 rows and on :meth:`close`.
        """
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)):
            raise ShapeError(f"append_curve: step must be an integer, got {step!r}")
        row: dict[str, Any] = {"step": int(step)}
        for k, v in values.items():
            if k == "step":
                raise ShapeError("append_curve: 'step' is the first argument, not a value name")
            row[k] = int(v) if k in _INT_COLUMNS else float(v)
        self._curves.append(row)
        self._unflushed += 1
        if self._unflushed >= _CURVE_FLUSH_EVERY:
            self.flush_curves()

    def truncate_curves(self, step: int) -> None:
        """Forget curve rows logged at ``step`` or later (a resumed run re-logs them)."""
        self._curves = [row for row in self._curves if int(row["step"]) < int(step)]
        self.flush_curves()

    def flush_curves(self) -> Path | None:
        """Write ``curves.csv`` now (atomically)."""
        self._unflushed = 0
        if not self._curves:
            return None
        return _write_csv(self.path / RUN_FILES["curves"], self._curves, lead=("step", "epoch"))

    # -- evaluation results -----------------------------------------------------------------------
    def write_frame_metrics(self, rows: Iterable[Mapping[str, Any]]) -> Path:
        """Per-frame metrics rows (each with ``sequence``, ``frame``, ``scaling`` and metric values).

        Rows already in ``frames.csv`` with a scaling present in ``rows`` are replaced.
        """
        return self._merge_rows(RUN_FILES["frames"], rows, _LEAD_COLUMNS)

    def write_bins(self, rows: Iterable[Mapping[str, Any]]) -> Path:
        """Error-against-depth rows (``scaling``, ``lo_m``, ``hi_m``, ``n_pixels``, metrics)."""
        return self._merge_rows(RUN_FILES["bins"], rows, ("scaling", "lo_m", "hi_m", "n_pixels"))

    def _merge_rows(self, name: str, rows: Iterable[Mapping[str, Any]], lead: tuple[str, ...]) -> Path:
        new = [dict(r) for r in rows]
        for r in new:
            if r.get("scaling") not in SCALING_NAMES:
                raise ShapeError(f"{name}: every row needs a 'scaling' in {SCALING_NAMES}, got {r.get('scaling')!r}")
        path = self.path / name
        scalings = {r["scaling"] for r in new}
        old = [r for r in _read_csv(path) if r.get("scaling") not in scalings] if path.exists() else []
        return _write_csv(path, old + new, lead=lead)

    def write_evaluation(self, result: Any) -> None:
        """Write one evaluation (a :class:`depthbench.metrics.EvalResult`, or anything with
        ``summary``, ``frame_rows()`` and ``bin_rows()``): its frames and bins go to the CSV files,
        its summary is kept for :meth:`write_summary`. Combine several sequences first
        (``depthbench.metrics.combine_results``); a second result of the same scaling replaces the first.
        """
        summary = _jsonable(result.summary)
        scaling = summary.get("scaling")
        if scaling not in SCALING_NAMES:
            raise ShapeError(f"write_evaluation: summary has scaling {scaling!r}")
        self.write_frame_metrics(result.frame_rows())
        bins = result.bin_rows()
        if bins:
            self.write_bins(bins)
        self._evaluations[scaling] = summary

    def write_summary(self, *, method: str, dataset: str, ablation: str = DEFAULT_ABLATION,
                      setting: str | None = None, split: str = "test", seed: int | None = None,
                      primary_scaling: str | None = None, evaluations: Mapping[str, Any] | None = None,
                      extra: Mapping[str, Any] | None = None) -> Path:
        """Write ``summary.json``, which marks the run complete.

        Args:
            method: registered method name (``selftune``, ``monodepth2``, ...).
            dataset: dataset name (``euroc``, ``openloris``, ``scannet``, ``synthetic``).
            ablation: the configuration variant (``full`` is the main one; e.g. ``no-lc``,
                ``teacher=depth``).
            setting: the experimental setting within the dataset (``OL-Market``); tables use it
                as the row's data label when given.
            split: the evaluated split.
            seed: the training seed.
            primary_scaling: the scaling of the headline row (default ``none`` when evaluated,
                else the first evaluation).
            evaluations: summaries keyed by scaling; default: those given to :meth:`write_evaluation`.
            extra: more fields (e.g. ``losses: {photo: true, d: true, c: false}``,
                ``from_scratch``, ``teacher``, ``teacher_space``); they may not override the above.
        """
        evals = _jsonable(dict(evaluations) if evaluations is not None else self._evaluations)
        if primary_scaling is None:
            primary_scaling = "none" if "none" in evals else next(iter(evals), None)
        summary: dict[str, Any] = {
            "schema": RUN_SCHEMA,
            "schema_version": RUN_SCHEMA_VERSION,
            "run_id": self.run_id,
            "method": method,
            "ablation": ablation,
            "dataset": dataset,
            "setting": setting,
            "split": split,
            "seed": seed,
            "primary_scaling": primary_scaling,
            "evaluations": evals,
            **environment_info(),
            "created_utc": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        }
        for k, v in (extra or {}).items():
            if k in summary:
                raise ShapeError(f"write_summary: extra field {k!r} would override a schema field")
            summary[k] = _jsonable(v)
        path = self.path / RUN_FILES["summary"]
        validate_summary(summary, path)
        write_text_atomic(path, json.dumps(summary, indent=2, allow_nan=False) + "\n")
        return path

    # -- figure material ---------------------------------------------------------------------------
    def write_samples(self, frame: int, *, image: np.ndarray, gt_m: np.ndarray, pred_m: np.ndarray,
                      sequence: str = "", scaling: str | None = None) -> Path:
        """One frame for the qualitative figure.

        Args:
            frame: the frame index in its sequence (methods should save the same frames).
            image: (H, W, 3) or (H, W) uint8.
            gt_m: (H, W) float GT depth, metres, 0 = invalid.
            pred_m: (H, W) float prediction in metres as scored: at the GT size, aligned under
                the run's primary scaling (``EvalResult.samples`` holds exactly this).
            sequence: the sequence name.
            scaling: the scaling ``pred_m`` was aligned with (default: not recorded).
        """
        image = np.asarray(image)
        gt = np.asarray(gt_m, dtype=np.float32)
        pred = np.asarray(pred_m, dtype=np.float32)
        if gt.ndim != 2 or pred.shape != gt.shape:
            raise ShapeError(f"write_samples: gt_m and pred_m must both be (H, W), got {gt.shape} and {pred.shape}")
        if image.dtype != np.uint8 or image.shape[:2] != gt.shape or image.ndim not in (2, 3):
            raise ShapeError(f"write_samples: image must be (H, W[, C]) uint8 of size {gt.shape}, "
                             f"got {image.shape} {image.dtype}")
        name = f"{_safe(sequence) if sequence else 'seq'}__{int(frame):06d}.npz"
        return _save_npz(self.path / RUN_FILES["samples"] / name, image=image, gt_m=gt, pred_m=pred,
                         frame=np.int64(frame), sequence=np.str_(sequence), scaling=np.str_(scaling or ""))

    def write_point_cloud(self, points_xyz: np.ndarray, colors_rgb: np.ndarray | None = None, *,
                          sequence: str = "") -> Path:
        """A fused point cloud in the world frame: (M, 3) float metres, optional (M, 3) uint8."""
        pts = np.asarray(points_xyz, dtype=np.float32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ShapeError(f"write_point_cloud: points_xyz must be (M, 3), got {pts.shape}")
        arrays: dict[str, Any] = {"points_xyz": pts, "sequence": np.str_(sequence)}
        if colors_rgb is not None:
            col = np.asarray(colors_rgb)
            if col.shape != pts.shape or col.dtype != np.uint8:
                raise ShapeError(f"write_point_cloud: colors_rgb must be (M, 3) uint8, got {col.shape} {col.dtype}")
            arrays["colors_rgb"] = col
        return _save_npz(self.path / RUN_FILES["cloud_points"], **arrays)

    def write_point_cloud_source(self, depth_m: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, *,
                                 image: np.ndarray | None = None, frames: np.ndarray | None = None,
                                 sequence: str = "") -> Path:
        """Predicted depth of consecutive test frames with their poses, to fuse into a cloud.

        Args:
            depth_m: (N, H, W) float predicted depth in metres (as scored), 0 or non-finite = none.
            T_world_cam: (N, 4, 4) float64 camera-to-world poses (metric).
            K: (3, 3) pinhole intrinsics in pixels for H x W.
            image: optional (N, H, W, 3) or (N, H, W) uint8 colours.
            frames: optional (N,) frame indices.
        """
        depth = np.asarray(depth_m, dtype=np.float32)
        T = np.asarray(T_world_cam, dtype=np.float64)
        K = np.asarray(K, dtype=np.float64)
        if depth.ndim != 3:
            raise ShapeError(f"write_point_cloud_source: depth_m must be (N, H, W), got {depth.shape}")
        n = depth.shape[0]
        if T.shape != (n, 4, 4):
            raise ShapeError(f"write_point_cloud_source: T_world_cam must be ({n}, 4, 4), got {T.shape}")
        if K.shape != (3, 3):
            raise ShapeError(f"write_point_cloud_source: K must be (3, 3), got {K.shape}")
        arrays: dict[str, Any] = {"depth_m": depth, "T_world_cam": T, "K": K, "sequence": np.str_(sequence),
                                  "frames": np.arange(n) if frames is None else np.asarray(frames, np.int64)}
        if image is not None:
            img = np.asarray(image)
            if img.dtype != np.uint8 or img.shape[:3] != depth.shape:
                raise ShapeError(f"write_point_cloud_source: image must be (N, H, W[, C]) uint8 matching depth, "
                                 f"got {img.shape} {img.dtype}")
            arrays["image"] = img
        return _save_npz(self.path / RUN_FILES["cloud_source"], **arrays)

    # -- lifetime --------------------------------------------------------------------------------
    def close(self) -> None:
        """Flush the training curves."""
        if self._unflushed:
            self.flush_curves()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sample:
    """One saved frame: image (H, W[, C]) uint8, gt_m and pred_m (H, W) float32 metres (0 = invalid GT)."""

    sequence: str
    frame: int
    image: np.ndarray
    gt_m: np.ndarray
    pred_m: np.ndarray
    scaling: str


@dataclass(frozen=True)
class PointCloudSource:
    """Either a fused cloud (``points_xyz`` (M, 3) float32, ``colors_rgb`` (M, 3) uint8 or None) or
    the material to fuse one (``depth_m`` (N, H, W), ``T_world_cam`` (N, 4, 4), ``K``, ``image``)."""

    sequence: str
    points_xyz: np.ndarray | None = None
    colors_rgb: np.ndarray | None = None
    depth_m: np.ndarray | None = None
    T_world_cam: np.ndarray | None = None
    K: np.ndarray | None = None
    image: np.ndarray | None = None
    frames: np.ndarray | None = None


@dataclass(frozen=True)
class Run:
    """A complete run directory as read back (see :func:`read_run`)."""

    path: Path
    summary: dict[str, Any]
    config: dict[str, Any] | None

    @property
    def run_id(self) -> str:
        return self.summary["run_id"]

    @property
    def method(self) -> str:
        return self.summary["method"]

    @property
    def ablation(self) -> str:
        return self.summary["ablation"]

    @property
    def dataset(self) -> str:
        return self.summary["dataset"]

    @property
    def setting(self) -> str | None:
        return self.summary.get("setting")

    @property
    def split(self) -> str:
        return self.summary["split"]

    @property
    def seed(self) -> int | None:
        return self.summary.get("seed")

    @property
    def primary_scaling(self) -> str:
        return self.summary["primary_scaling"]

    def evaluation(self, scaling: str | None = None) -> dict[str, Any] | None:
        """The evaluation summary under ``scaling`` (default: the primary one), or None."""
        return self.summary["evaluations"].get(scaling or self.primary_scaling)

    def mean(self, metric: str, scaling: str | None = None) -> float | None:
        """The frame-mean of ``metric`` under ``scaling`` (None if not evaluated)."""
        ev = self.evaluation(scaling)
        if ev is None or metric not in ev["metrics"]:
            return None
        return ev["metrics"][metric]["mean"]

    def frame_metrics(self) -> list[dict[str, Any]]:
        """Rows of ``frames.csv`` (empty if absent)."""
        path = self.path / RUN_FILES["frames"]
        return _read_csv(path) if path.exists() else []

    def curves(self) -> dict[str, np.ndarray]:
        """Columns of ``curves.csv`` as float64 arrays (missing values NaN); empty if absent."""
        path = self.path / RUN_FILES["curves"]
        if not path.exists():
            return {}
        rows = _read_csv(path)
        cols: list[str] = []
        for r in rows:
            cols.extend(k for k in r if k not in cols)
        return {c: np.array([math.nan if r.get(c) is None else r.get(c, math.nan) for r in rows], dtype=np.float64)
                for c in cols}

    def bins(self, scaling: str | None = None) -> list[dict[str, Any]]:
        """Rows of ``depth_bins.csv`` for ``scaling`` (default primary), sorted by depth."""
        path = self.path / RUN_FILES["bins"]
        if not path.exists():
            return []
        s = scaling or self.primary_scaling
        return sorted((r for r in _read_csv(path) if r.get("scaling") == s), key=lambda r: r["lo_m"])

    def samples(self) -> list[Sample]:
        """The saved frames, sorted by (sequence, frame)."""
        folder = self.path / RUN_FILES["samples"]
        out = []
        for f in sorted(folder.glob("*.npz")) if folder.is_dir() else []:
            try:
                with np.load(f, allow_pickle=False) as z:
                    out.append(Sample(str(z["sequence"]), int(z["frame"]), z["image"], z["gt_m"], z["pred_m"],
                                      str(z["scaling"]) if "scaling" in z else ""))
            except (KeyError, ValueError, OSError) as exc:
                raise FormatError(f, f"not a sample file (expected image, gt_m, pred_m, frame, sequence): {exc}") \
                    from None
        return sorted(out, key=lambda s: (s.sequence, s.frame))

    def point_cloud(self) -> PointCloudSource | None:
        """The fused cloud if saved, else its source, else None."""
        for key in ("cloud_points", "cloud_source"):
            f = self.path / RUN_FILES[key]
            if not f.exists():
                continue
            try:
                with np.load(f, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
            except (ValueError, OSError) as exc:
                raise FormatError(f, f"not a point-cloud file: {exc}") from None
            seq = str(data.pop("sequence", ""))
            fields = {fl.name for fl in dataclasses.fields(PointCloudSource)}
            unknown = sorted(set(data) - fields)
            if unknown:
                raise FormatError(f, f"unknown array(s) {', '.join(unknown)}")
            if key == "cloud_points" and "points_xyz" not in data:
                raise FormatError(f, "expected points_xyz (M, 3)")
            if key == "cloud_source" and not {"depth_m", "T_world_cam", "K"} <= set(data):
                raise FormatError(f, "expected depth_m, T_world_cam and K")
            return PointCloudSource(sequence=seq, **data)
        return None


def read_run(run_dir: str | os.PathLike) -> Run:
    """Read a complete run directory; raise :class:`FormatError` if its summary is missing or invalid."""
    path = Path(run_dir)
    sfile = path / RUN_FILES["summary"]
    if not sfile.exists():
        raise FormatError(sfile, "no summary.json: the run is incomplete or this is not a run directory")
    try:
        summary = json.loads(sfile.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(sfile, f"not valid JSON ({exc.msg})", line=exc.lineno) from None
    validate_summary(summary, sfile)
    config = None
    cfile = path / RUN_FILES["config"]
    if cfile.exists():
        try:
            config = yaml.safe_load(cfile.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:
            raise FormatError(cfile, f"not valid YAML ({str(exc).splitlines()[0]})") from None
    return Run(path, summary, config)


def read_runs(root: str | os.PathLike) -> tuple[list[Run], list[Path]]:
    """All runs under ``root`` (its subdirectories), sorted by directory name.

    Returns:
        (complete runs, incomplete run directories): ``<id>.partial`` folders (being written, or
        interrupted) and folders without summary.json; a directory whose summary is invalid
        raises :class:`FormatError`.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "no such runs directory")
    runs, incomplete = [], []
    for d in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.endswith(".old")):
        if not d.name.endswith(PARTIAL_SUFFIX) and (d / RUN_FILES["summary"]).exists():
            runs.append(read_run(d))
        else:
            incomplete.append(d)
    return runs, incomplete


# --------------------------------------------------------------------------------------------
# lifecycle: <id>.partial while written, <id> once complete
# --------------------------------------------------------------------------------------------
def claim_run_dir(run_dir: str | os.PathLike, *, resume: bool = False, force: bool = False,
                  marker: str = RUN_FILES["summary"]) -> Path:
    """The working directory (``<run_dir>.partial``) a run is written into, after checking that
    nothing is overwritten.

    - neither flag: ``run_dir`` and ``run_dir.partial`` must not exist (a fresh run);
    - ``resume``: continue the interrupted ``run_dir.partial`` (a folder at ``run_dir`` without
      summary.json, as older versions left, is taken over); a complete run has nothing to resume;
    - ``force``: start over; a stale ``.partial`` is removed, a complete ``run_dir`` stays in place
      until the replacement completes (:func:`complete_run_dir`).

    A run is complete when its ``marker`` file (summary.json) exists. Raises
    :class:`InputError` naming the directory and what to do.
    """
    final = Path(run_dir)
    if final.name.endswith(PARTIAL_SUFFIX):
        final = final.with_name(run_id_of(final))
    work = partial_name(final)
    if resume and force:
        raise InputError(final, "--resume and --force exclude each other (continue or replace)")
    complete = (final / marker).exists()
    if resume:
        if work.is_dir():
            return work
        if final.is_dir() and not complete:
            os.replace(final, work)
            return work
        if complete:
            raise InputError(final, "is a complete run: nothing to resume (--force replaces it)")
        raise InputError(final, f"no interrupted run to resume (no {work.name})")
    if force:
        if work.exists():
            shutil.rmtree(work)
    elif final.exists():
        what = "a complete run" if complete else "a folder that is not a complete run"
        raise InputError(final, f"exists ({what}): a run is never overwritten; --force replaces it"
                                + ("" if complete else ", --resume continues it"))
    elif work.exists():
        raise InputError(work, "holds an interrupted run: --resume continues it, --force starts it over")
    work.mkdir(parents=True)
    return work


def complete_run_dir(work: str | os.PathLike, run_dir: str | os.PathLike | None = None, *,
                     marker: str = RUN_FILES["summary"]) -> Path:
    """Rename a finished ``<id>.partial`` to ``<id>`` (its ``marker`` file must exist); a run it
    replaces (``--force``) is removed only now."""
    work = Path(work)
    final = Path(run_dir) if run_dir is not None else work.with_name(run_id_of(work))
    if not (work / marker).exists():
        raise FormatError(work / marker, "missing: the run did not finish")
    return final if work == final else replace_dir(work, final)
