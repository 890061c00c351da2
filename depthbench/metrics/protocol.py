"""Evaluation protocols: which pixels count, how a prediction is aligned, and the version of it all.

A protocol is a frozen, versioned dataclass. Every result records ``protocol.to_dict()`` (version
included), so a number can always be traced to the exact rules that produced it. The choices and
their reasons are written out in ``docs/evaluation.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from depthbench.core.errors import ConfigError

__all__ = [
    "PROTOCOL_VERSION",
    "SCALING_MODES",
    "RESIZE_MODES",
    "SCALING_LABELS",
    "INDOOR_DEPTH_RANGE_M",
    "DATASET_DEPTH_RANGES_M",
    "GARG_CROP",
    "EvalProtocol",
    "protocol_for",
]

#: Bump whenever a change could alter any number computed under an unchanged protocol.
PROTOCOL_VERSION = 1

#: ``none``: the prediction is taken as metric. ``median``: per frame, pred *= median(gt)/median(pred)
#: (the paper's MiDaS and LeReS rows). ``median-seq``: one such ratio per sequence (the median of the
#: per-frame ratios). ``lsq-inv``: per frame, scale and shift fitted by least squares in inverse depth
#: (for affine-invariant relative methods).
SCALING_MODES = ("none", "median", "median-seq", "lsq-inv")

#: How a prediction of another size is brought to the GT size (torch ``interpolate`` modes;
#: ``bilinear`` uses ``align_corners=False``, the same sampling as OpenCV's INTER_LINEAR).
RESIZE_MODES = ("bilinear", "nearest")

#: How tables name each scaling mode.
SCALING_LABELS = {"none": "metric", "median": "GT median", "median-seq": "GT median (seq.)",
                  "lsq-inv": "LSQ inv. depth"}

#: The indoor default GT range, metres: the depth sensors of the indoor datasets (RealSense D435i,
#: Structure sensor, Vicon-room laser scans) are unreliable past ~10 m, and 0.1 m is below every
#: sensor's minimum range; indoor self-supervised work evaluates with the same 10 m cap.
INDOOR_DEPTH_RANGE_M = (0.1, 10.0)

#: GT depth range per dataset, metres. A dataset not listed gets the indoor default.
DATASET_DEPTH_RANGES_M: dict[str, tuple[float, float]] = {
    "euroc": INDOOR_DEPTH_RANGE_M,
    "openloris": INDOOR_DEPTH_RANGE_M,
    "scannet": INDOOR_DEPTH_RANGE_M,
    "synthetic": INDOOR_DEPTH_RANGE_M,
    # The VOID / VI-Depth / KBNet protocol: GT in (0.2, 5.0) m, predictions clipped to [0.1, 8.0] m.
    "void": (0.2, 5.0),
}

_DATASET_PRED_RANGES_M: dict[str, tuple[float, float]] = {"void": (0.1, 8.0)}

#: The Garg/Eigen crop of KITTI as fractions (top, bottom, left, right) of the GT height and width.
GARG_CROP = (0.40810811, 0.99189189, 0.03594771, 0.96405229)


@dataclass(frozen=True)
class EvalProtocol:
    """The rules of one evaluation.

    Attributes:
        min_depth_m, max_depth_m: GT pixels count only if ``min_depth_m < gt < max_depth_m``
            (open interval, as monodepth2); GT 0, NaN and inf are never counted.
        scaling: one of :data:`SCALING_MODES`.
        crop: ``None`` or (top, bottom, left, right) as fractions of the GT height / width; the
            evaluated window is rows ``int(top*H):int(bottom*H)``, cols ``int(left*W):int(right*W)``.
            Scale ratios are computed inside the window too.
        resize: how a prediction of another size is resized to the GT size (:data:`RESIZE_MODES`).
        clip_pred: clip the (aligned) prediction to ``[pred_min_m, pred_max_m]`` before scoring,
            as monodepth2 does after median scaling; without it a 0 or inf prediction pixel makes
            abs_rel or rmse_log infinite.
        pred_min_m, pred_max_m: the clip range; ``None`` means the GT range.
        name: a label (the dataset or preset it came from); it does not change any number.
        version: :data:`PROTOCOL_VERSION` when the protocol was written; any other value is refused.
    """

    min_depth_m: float = INDOOR_DEPTH_RANGE_M[0]
    max_depth_m: float = INDOOR_DEPTH_RANGE_M[1]
    scaling: str = "none"
    crop: tuple[float, float, float, float] | None = None
    resize: str = "bilinear"
    clip_pred: bool = True
    pred_min_m: float | None = None
    pred_max_m: float | None = None
    name: str = "indoor"
    version: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        for key in ("min_depth_m", "max_depth_m"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"protocol.{key}: expected a finite number of metres, got {value!r}")
            object.__setattr__(self, key, float(value))
        if not 0.0 <= self.min_depth_m < self.max_depth_m:
            raise ConfigError(f"protocol: need 0 <= min_depth_m < max_depth_m, got "
                              f"{self.min_depth_m} and {self.max_depth_m}")
        if self.scaling not in SCALING_MODES:
            raise ConfigError(f"protocol.scaling: {self.scaling!r} is not one of {', '.join(SCALING_MODES)}")
        if self.resize not in RESIZE_MODES:
            raise ConfigError(f"protocol.resize: {self.resize!r} is not one of {', '.join(RESIZE_MODES)}")
        if not isinstance(self.clip_pred, bool):
            raise ConfigError(f"protocol.clip_pred: expected true or false, got {self.clip_pred!r}")
        if self.crop is not None:
            crop = tuple(self.crop)
            if len(crop) != 4 or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in crop):
                raise ConfigError("protocol.crop: expected 4 fractions (top, bottom, left, right), "
                                  f"got {self.crop!r}")
            crop = tuple(float(c) for c in crop)
            top, bottom, left, right = crop
            if not (0.0 <= top < bottom <= 1.0 and 0.0 <= left < right <= 1.0):
                raise ConfigError(f"protocol.crop: need 0 <= top < bottom <= 1 and 0 <= left < right <= 1, "
                                  f"got {crop}")
            object.__setattr__(self, "crop", crop)
        for key in ("pred_min_m", "pred_max_m"):
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"protocol.{key}: expected a finite number of metres or null, "
                                  f"got {value!r}")
            object.__setattr__(self, key, float(value))
        lo, hi = self.pred_range_m
        if not 0.0 < lo < hi:
            raise ConfigError(f"protocol: the prediction clip range must satisfy 0 < min < max, "
                              f"got ({lo}, {hi}); set pred_min_m when min_depth_m is 0")
        if not isinstance(self.name, str):
            raise ConfigError(f"protocol.name: expected a string, got {self.name!r}")
        if isinstance(self.version, bool) or self.version != PROTOCOL_VERSION:
            raise ConfigError(f"protocol.version: {self.version!r} is not supported (this is version "
                              f"{PROTOCOL_VERSION}); re-run the evaluation")

    @property
    def pred_range_m(self) -> tuple[float, float]:
        """The clip range of the prediction, metres."""
        lo = self.min_depth_m if self.pred_min_m is None else self.pred_min_m
        hi = self.max_depth_m if self.pred_max_m is None else self.pred_max_m
        return lo, hi

    def crop_box(self, height: int, width: int) -> tuple[int, int, int, int]:
        """The evaluated window in pixels of an H x W GT map: (row0, row1, col0, col1), ends exclusive."""
        if self.crop is None:
            return 0, int(height), 0, int(width)
        top, bottom, left, right = self.crop
        return int(top * height), int(bottom * height), int(left * width), int(right * width)

    def replace(self, **changes: Any) -> EvalProtocol:
        """A copy with some fields changed (validated again)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ConfigError(f"protocol: unknown key(s) {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-safe data (the crop as a list)."""
        out = dataclasses.asdict(self)
        if out["crop"] is not None:
            out["crop"] = list(out["crop"])
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EvalProtocol:
        """Inverse of :meth:`to_dict`; unknown keys and other versions raise :class:`ConfigError`."""
        if not isinstance(data, dict):
            raise ConfigError(f"protocol: expected a mapping, got {data!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"protocol: unknown key(s) {', '.join(unknown)}; "
                              f"known: {', '.join(sorted(known))}")
        kwargs = dict(data)
        if kwargs.get("crop") is not None:
            if not isinstance(kwargs["crop"], (list, tuple)):
                raise ConfigError(f"protocol.crop: expected 4 fractions, got {kwargs['crop']!r}")
            kwargs["crop"] = tuple(kwargs["crop"])
        return cls(**kwargs)


def protocol_for(dataset: str | None, **overrides: Any) -> EvalProtocol:
    """The default protocol of ``dataset`` (its GT range; indoor 0.1-10 m if not listed) with overrides.

    >>> protocol_for("euroc", scaling="median").max_depth_m
    10.0
    """
    key = (dataset or "").lower()
    lo, hi = DATASET_DEPTH_RANGES_M.get(key, INDOOR_DEPTH_RANGE_M)
    base: dict[str, Any] = {"min_depth_m": lo, "max_depth_m": hi,
                            "name": key if key in DATASET_DEPTH_RANGES_M else "indoor"}
    if key in _DATASET_PRED_RANGES_M:
        base["pred_min_m"], base["pred_max_m"] = _DATASET_PRED_RANGES_M[key]
    known = {f.name for f in dataclasses.fields(EvalProtocol)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ConfigError(f"protocol: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    base.update({k: v for k, v in overrides.items()})
    return EvalProtocol(**base)
