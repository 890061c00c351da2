"""Frame metrics to a summary: means over frames, bootstrap 95 % intervals, scale statistics.

Deterministic: the bootstrap uses a fixed seed, so the same frames always give the same bytes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from depthbench.metrics.depth import METRIC_NAMES
from depthbench.metrics.protocol import EvalProtocol

__all__ = ["BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED", "bootstrap_ci", "summarize", "finite_or_none"]

BOOTSTRAP_RESAMPLES = 1000
BOOTSTRAP_SEED = 0
CI_LEVEL = 0.95


def finite_or_none(x: float) -> float | None:
    """A float for JSON: NaN and inf become None (null)."""
    x = float(x)
    return x if math.isfinite(x) else None


def bootstrap_ci(values: np.ndarray, *, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED,
                 level: float = CI_LEVEL) -> np.ndarray:
    """Percentile bootstrap interval of the mean over frames, for each column.

    Args:
        values: (n, M) float64, one row per frame.
    Returns:
        (M, 2) float64 (low, high); with one frame both ends equal its value, with none NaN.
    """
    values = np.asarray(values, dtype=np.float64)
    n, m = values.shape
    if n == 0:
        return np.full((m, 2), np.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    counts = np.bincount((idx + n * np.arange(resamples)[:, None]).ravel(), minlength=resamples * n)
    weights = counts.reshape(resamples, n).astype(np.float64) / n
    means = weights @ values  # (resamples, M)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.percentile(means, [100 * alpha, 100 * (1 - alpha)], axis=0)
    return np.stack([lo, hi], axis=1)


def summarize(frames: dict[str, np.ndarray], protocol: EvalProtocol,
              sequence_ratios: dict[str, float] | None = None) -> dict[str, Any]:
    """The summary of one evaluation.

    Args:
        frames: columns of the per-frame table: each metric, ``n_valid``, ``scale``, ``shift``
            (arrays of equal length n).
        protocol: the protocol the frames were evaluated under.
        sequence_ratios: for ``median-seq``, the ratio applied to each sequence.
    Returns:
        ``{"scaling", "protocol", "n_frames", "n_frames_without_gt", "metrics": {name: {"mean",
        "ci95": [lo, hi]}}, "scale", "bootstrap"}``; frames without valid GT are left out of every
        mean; NaN becomes null.
    """
    n_valid = np.asarray(frames["n_valid"], dtype=np.int64)
    used = n_valid > 0
    values = np.stack([np.asarray(frames[k], dtype=np.float64)[used] for k in METRIC_NAMES], axis=1) \
        if used.any() else np.zeros((0, len(METRIC_NAMES)))
    means = values.mean(axis=0) if len(values) else np.full(len(METRIC_NAMES), np.nan)
    ci = bootstrap_ci(values)
    metrics = {k: {"mean": finite_or_none(means[j]),
                   "ci95": [finite_or_none(ci[j, 0]), finite_or_none(ci[j, 1])]}
               for j, k in enumerate(METRIC_NAMES)}
    scale = np.asarray(frames["scale"], dtype=np.float64)[used]
    shift = np.asarray(frames["shift"], dtype=np.float64)[used]
    scale_stats: dict[str, Any] | None = None
    if protocol.scaling in ("median", "median-seq") and scale.size:
        med = float(np.median(scale))
        scale_stats = {
            "kind": "per-frame" if protocol.scaling == "median" else "per-sequence",
            "mean": finite_or_none(scale.mean()),
            "std": finite_or_none(scale.std()),
            "median": finite_or_none(med),
            # monodepth2 prints std(ratios / median): the spread of the scale, scale-free.
            "std_rel": finite_or_none((scale / med).std()) if med else None,
        }
        if sequence_ratios:
            scale_stats["sequences"] = {k: finite_or_none(v) for k, v in sorted(sequence_ratios.items())}
    elif protocol.scaling == "lsq-inv" and scale.size:
        scale_stats = {"kind": "per-frame lsq in inverse depth",
                       "mean": finite_or_none(scale.mean()), "std": finite_or_none(scale.std()),
                       "shift_mean": finite_or_none(shift.mean()), "shift_std": finite_or_none(shift.std())}
    return {
        "scaling": protocol.scaling,
        "protocol": protocol.to_dict(),
        "n_frames": int(used.sum()),
        "n_frames_without_gt": int((~used).sum()),
        "metrics": metrics,
        "scale": scale_stats,
        "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED, "level": CI_LEVEL,
                      "over": "frames"},
    }
