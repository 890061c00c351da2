"""Streaming evaluation of a sequence: batches in, per-frame table + summary + depth bins out.

Typical use (a method's test pass, ``depthbench eval``)::

    result = evaluate(lambda: batches(), protocol_for("euroc", scaling="median"), sequence="V2_01")
    result.summary["metrics"]["abs_rel"]["mean"]

``batches`` yields ``(frame_indices, pred (B, h, w), gt (B, H, W))``; it is called twice for
``median-seq`` (first pass: the sequence ratio, the median of the per-frame ratios). Training
monitors call :func:`depthbench.metrics.depth.depth_metrics` directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from depthbench.core.errors import ShapeError
from depthbench.metrics.depth import (
    EIGEN_METRICS,
    METRIC_NAMES,
    align_prediction,
    aligned_batch,
    depth_bin_sums,
    depth_metrics,
    median_ratios,
)
from depthbench.metrics.protocol import EvalProtocol
from depthbench.metrics.summary import summarize

__all__ = ["EvalResult", "Evaluator", "evaluate", "combine_results", "default_bin_edges", "FRAME_COLUMNS"]

#: Columns of the per-frame table, in order.
FRAME_COLUMNS: tuple[str, ...] = ("sequence", "frame", "scaling", "n_valid", *METRIC_NAMES, "scale", "shift")

Batch = tuple[Sequence[int], torch.Tensor, torch.Tensor]


def default_bin_edges(protocol: EvalProtocol) -> list[float]:
    """GT-depth bin edges for error-against-depth: 1 m wide from 0 to ceil(max_depth_m)."""
    return [float(e) for e in range(0, int(math.ceil(protocol.max_depth_m)) + 1)]


@dataclass
class EvalResult:
    """The outcome of one evaluation (one protocol, one or more sequences).

    Attributes:
        protocol: the protocol.
        frames: per-frame columns (:data:`FRAME_COLUMNS` minus ``scaling``): ``sequence`` (str
            array), ``frame`` (int64), ``n_valid`` (int64), each metric, ``scale``, ``shift`` (float64).
        bin_edges_m: (K+1,) GT-depth bin edges or None; ``bin_sums`` the pooled sums per bin.
        sequence_ratios: for ``median-seq``, the ratio of each sequence.
        samples: aligned predictions kept for figures: (sequence, frame) -> (H, W) float32 metres.
        n_clipped: valid GT pixels (all frames) whose aligned prediction was clipped to the
            protocol's prediction range (or was NaN); see :attr:`clipped_fraction`.
    """

    protocol: EvalProtocol
    frames: dict[str, np.ndarray]
    bin_edges_m: np.ndarray | None = None
    bin_sums: dict[str, np.ndarray] | None = None
    sequence_ratios: dict[str, float] = field(default_factory=dict)
    samples: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)
    n_clipped: int = 0

    @property
    def clipped_fraction(self) -> float:
        """The share of valid GT pixels whose prediction was clipped (0 when none was evaluated)."""
        total = int(self.frames["n_valid"].sum()) if len(self.frames.get("n_valid", ())) else 0
        return self.n_clipped / total if total else 0.0

    @property
    def scaling(self) -> str:
        return self.protocol.scaling

    @property
    def n_frames(self) -> int:
        return int((self.frames["n_valid"] > 0).sum())

    @property
    def summary(self) -> dict[str, Any]:
        """See :func:`depthbench.metrics.summary.summarize`."""
        return summarize(self.frames, self.protocol, self.sequence_ratios or None)

    def means(self) -> dict[str, float]:
        """Mean of each metric over frames with valid GT (NaN if none)."""
        used = self.frames["n_valid"] > 0
        return {k: float(np.mean(self.frames[k][used])) if used.any() else math.nan for k in METRIC_NAMES}

    def frame_rows(self) -> list[dict[str, Any]]:
        """The per-frame table as rows (for the run files), in :data:`FRAME_COLUMNS` order."""
        n = len(self.frames["frame"])
        rows = []
        for i in range(n):
            row: dict[str, Any] = {"sequence": str(self.frames["sequence"][i]),
                                   "frame": int(self.frames["frame"][i]),
                                   "scaling": self.scaling, "n_valid": int(self.frames["n_valid"][i])}
            for k in (*METRIC_NAMES, "scale", "shift"):
                row[k] = float(self.frames[k][i])
            rows.append(row)
        return rows

    def bin_rows(self) -> list[dict[str, Any]]:
        """Error against GT depth, pooled over pixels: one row per bin."""
        if self.bin_sums is None or self.bin_edges_m is None:
            return []
        rows = []
        s = self.bin_sums
        for k in range(len(self.bin_edges_m) - 1):
            n = float(s["n"][k])
            ok = n > 0
            rows.append({
                "scaling": self.scaling,
                "lo_m": float(self.bin_edges_m[k]), "hi_m": float(self.bin_edges_m[k + 1]),
                "n_pixels": int(n),
                "abs_rel": float(s["abs_rel"][k] / n) if ok else math.nan,
                "sq_rel": float(s["sq_rel"][k] / n) if ok else math.nan,
                "rmse": float(math.sqrt(s["sq"][k] / n)) if ok else math.nan,
                "a1": float(s["c1"][k] / n) if ok else math.nan,
            })
        return rows

    def to_json(self) -> dict[str, Any]:
        """One flat object: the Eigen metrics and the others (means), n_frames, scaling, and details."""
        summary = self.summary
        out: dict[str, Any] = {k: summary["metrics"][k]["mean"] for k in EIGEN_METRICS}
        out["n_frames"] = summary["n_frames"]
        out["scaling"] = self.scaling
        for k in METRIC_NAMES:
            if k not in out:
                out[k] = summary["metrics"][k]["mean"]
        out["n_frames_without_gt"] = summary["n_frames_without_gt"]
        out["ci95"] = {k: summary["metrics"][k]["ci95"] for k in METRIC_NAMES}
        out["scale"] = summary["scale"]
        out["protocol"] = summary["protocol"]
        return out


class Evaluator:
    """Accumulates the per-frame metrics of batches under one protocol.

    Args:
        protocol: the protocol.
        scale: the fixed ratio for ``median-seq`` (required then; :func:`evaluate` computes it).
        bin_edges_m: GT-depth bin edges for the error-against-depth table (None: no bins).
        keep_frames: frame indices whose aligned prediction is kept in ``result().samples``.
        pred_inverse: predictions are inverse depth.
    """

    def __init__(self, protocol: EvalProtocol, *, scale: float | None = None,
                 bin_edges_m: Sequence[float] | None = None, keep_frames: Iterable[int] = (),
                 pred_inverse: bool = False):
        if protocol.scaling == "median-seq" and scale is None:
            raise ShapeError("scaling 'median-seq' needs the sequence ratio (scale=); use evaluate()")
        if protocol.scaling != "median-seq" and scale is not None:
            raise ShapeError(f"scale= is only for scaling 'median-seq', not {protocol.scaling!r}")
        self.protocol = protocol
        self.scale = scale
        self.bin_edges_m = None if bin_edges_m is None else np.asarray(bin_edges_m, dtype=np.float64)
        self.keep_frames = {int(i) for i in keep_frames}
        self.pred_inverse = pred_inverse
        columns = ("frame", "n_valid", *METRIC_NAMES, "scale", "shift")
        # The per-frame values are kept as Python numbers (in the interpreter's own arenas), not as
        # small arrays: a few dozen small blocks kept per batch in the C heap, between the batch's
        # large temporaries, fragment it, and a 5,000-frame 480 x 640 evaluation peaked at 1.6 GB
        # instead of 0.6 (benchmarks/bench_eval_memory.py; docs/performance.md).
        self._cols: dict[str, list] = {k: [] for k in columns}
        self._seq: list[str] = []
        self._bins: dict[str, np.ndarray] | None = None
        self._samples: dict[tuple[str, int], np.ndarray] = {}
        self._n_clipped = 0

    def add(self, frames: Sequence[int], pred: torch.Tensor, gt: torch.Tensor, *,
            sequence: str = "") -> dict[str, torch.Tensor]:
        """Evaluate one batch; returns :func:`depth_metrics`'s per-frame dict.

        Args:
            frames: (B,) frame indices (within ``sequence``).
            pred: (B, h, w) float predicted depth, metres (inverse depth with ``pred_inverse``).
            gt: (B, H, W) float GT depth, metres, 0 = invalid.
        """
        idx = np.asarray(frames, dtype=np.int64).reshape(-1)
        if idx.size != gt.shape[0]:
            raise ShapeError(f"frames: {idx.size} indices for a batch of {gt.shape[0]} frames")
        # one alignment (resize, crop, per-frame medians) serves the metrics and the depth bins
        aligned = aligned_batch(pred, gt, self.protocol, scale=self.scale, pred_inverse=self.pred_inverse)
        out = depth_metrics(pred, gt, self.protocol, aligned=aligned)
        self._cols["frame"].extend(idx.tolist())
        self._n_clipped += int(out["n_clipped"].sum())
        for k, v in out.items():
            if k in self._cols:
                self._cols[k].extend(v.cpu().tolist())
        self._seq.extend([sequence] * idx.size)
        if self.bin_edges_m is not None:
            sums = depth_bin_sums(pred, gt, self.protocol, self.bin_edges_m, aligned=aligned)
            if self._bins is None:
                self._bins = {k: v.cpu().numpy().copy() for k, v in sums.items()}
            else:  # in place: the same sums, no new block per batch
                for k in self._bins:
                    self._bins[k] += sums[k].cpu().numpy()
        keep = [j for j, i in enumerate(idx) if int(i) in self.keep_frames]
        if keep:
            aligned, _, _ = align_prediction(pred[keep], gt[keep], self.protocol, scale=self.scale,
                                             pred_inverse=self.pred_inverse)
            for j, a in zip(keep, aligned.float().cpu().numpy(), strict=True):
                self._samples[(sequence, int(idx[j]))] = a
        return out

    def result(self) -> EvalResult:
        """The accumulated :class:`EvalResult`."""
        frames: dict[str, np.ndarray] = {}
        for k, values in self._cols.items():
            frames[k] = np.array(values, dtype=np.int64 if k in ("frame", "n_valid") else np.float64)
        frames["sequence"] = np.array(self._seq, dtype=object)
        bins = None if self._bins is None else {k: v.copy() for k, v in self._bins.items()}
        return EvalResult(self.protocol, frames, self.bin_edges_m, bins, {}, dict(self._samples),
                          self._n_clipped)


def evaluate(batches: Callable[[], Iterable[Batch]], protocol: EvalProtocol, *, sequence: str = "",
             bin_edges_m: Sequence[float] | None | str = "default", keep_frames: Iterable[int] = (),
             pred_inverse: bool = False) -> EvalResult:
    """Evaluate one sequence.

    Args:
        batches: a callable returning an iterable of ``(frame_indices, pred, gt)`` batches (shapes
            as :meth:`Evaluator.add`); called a second time for ``median-seq``.
        protocol: the protocol.
        sequence: the sequence name recorded in the per-frame table.
        bin_edges_m: GT-depth bins (``"default"``: :func:`default_bin_edges`; None: no bins).
        keep_frames: frames whose aligned prediction is kept (``result.samples``).
        pred_inverse: predictions are inverse depth.
    """
    scale = None
    if protocol.scaling == "median-seq":
        ratios = []  # Python floats, as the Evaluator keeps its columns
        for _, p, g in batches():
            ratios.extend(median_ratios(p, g, protocol, pred_inverse=pred_inverse).cpu().tolist())
        r = np.array(ratios, dtype=np.float64)
        r = r[np.isfinite(r)]
        scale = float(np.median(r)) if r.size else math.nan
    edges = default_bin_edges(protocol) if isinstance(bin_edges_m, str) and bin_edges_m == "default" \
        else bin_edges_m
    ev = Evaluator(protocol, scale=scale, bin_edges_m=edges, keep_frames=keep_frames,
                   pred_inverse=pred_inverse)
    for frames, pred, gt in batches():
        ev.add(frames, pred, gt, sequence=sequence)
    result = ev.result()
    if scale is not None:
        result.sequence_ratios = {sequence: scale}
    return result


def combine_results(results: Sequence[EvalResult]) -> EvalResult:
    """Several sequences' results under the same protocol as one (frames concatenated, bins summed)."""
    if not results:
        raise ShapeError("combine_results: no results")
    protocol = results[0].protocol
    for r in results[1:]:
        if r.protocol != protocol:
            raise ShapeError(f"combine_results: protocols differ ({r.protocol} vs {protocol})")
    frames = {k: np.concatenate([r.frames[k] for r in results]) for k in results[0].frames}
    edges = results[0].bin_edges_m
    bins = None
    if all(r.bin_sums is not None for r in results):
        if any(not np.array_equal(r.bin_edges_m, edges) for r in results):
            raise ShapeError("combine_results: bin edges differ")
        bins = {k: sum(r.bin_sums[k] for r in results) for k in results[0].bin_sums}
    ratios: dict[str, float] = {}
    samples: dict[tuple[str, int], np.ndarray] = {}
    for r in results:
        ratios.update(r.sequence_ratios)
        samples.update(r.samples)
    return EvalResult(protocol, frames, edges if bins is not None else None, bins, ratios, samples,
                      sum(r.n_clipped for r in results))
