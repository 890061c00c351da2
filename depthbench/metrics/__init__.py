"""Depth metrics, evaluation protocols and scaling: one implementation for every caller.

Imports only ``depthbench.core``, numpy and torch (never datasets or methods).

- :class:`EvalProtocol`, :func:`protocol_for`: the versioned rules of an evaluation.
- :func:`depth_metrics`: per-frame metrics of a (B, H, W) batch (training monitors call this).
- :func:`evaluate`, :class:`Evaluator`, :class:`EvalResult`: a sequence, streamed in batches.
"""

from depthbench.metrics.depth import (
    DELTA_THRESHOLDS,
    EIGEN_METRICS,
    METRIC_NAMES,
    METRICS,
    VOID_METRICS,
    MetricInfo,
    align_prediction,
    depth_bin_sums,
    depth_metrics,
    lsq_inverse_fit,
    masked_median,
    median_ratios,
    metric_info,
    resize_prediction,
)
from depthbench.metrics.evaluate import (
    FRAME_COLUMNS,
    EvalResult,
    Evaluator,
    combine_results,
    default_bin_edges,
    evaluate,
)
from depthbench.metrics.protocol import (
    DATASET_DEPTH_RANGES_M,
    GARG_CROP,
    INDOOR_DEPTH_RANGE_M,
    PROTOCOL_VERSION,
    RESIZE_MODES,
    SCALING_LABELS,
    SCALING_MODES,
    EvalProtocol,
    protocol_for,
)
from depthbench.metrics.summary import bootstrap_ci, summarize

__all__ = [
    "DELTA_THRESHOLDS", "EIGEN_METRICS", "METRIC_NAMES", "METRICS", "VOID_METRICS", "MetricInfo",
    "align_prediction", "depth_bin_sums", "depth_metrics", "lsq_inverse_fit", "masked_median",
    "median_ratios", "metric_info", "resize_prediction",
    "FRAME_COLUMNS", "EvalResult", "Evaluator", "combine_results", "default_bin_edges", "evaluate",
    "DATASET_DEPTH_RANGES_M", "GARG_CROP", "INDOOR_DEPTH_RANGE_M", "PROTOCOL_VERSION", "RESIZE_MODES",
    "SCALING_LABELS", "SCALING_MODES", "EvalProtocol", "protocol_for",
    "bootstrap_ci", "summarize",
]
