"""Golden metric values computed by hand on tiny arrays, and the masking rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from depthbench.metrics import EvalProtocol, depth_metrics, masked_median

LN2 = math.log(2.0)
LN43 = math.log(4.0 / 3.0)


def _one(pred, gt, **protocol):
    out = depth_metrics(torch.tensor([pred], dtype=torch.float64), torch.tensor([gt], dtype=torch.float64),
                        EvalProtocol(**protocol))
    return {k: float(v[0]) for k, v in out.items()}


def test_golden_values_2x2():
    # Valid pixels (gt, pred): (1, 2), (2, 2), (4, 3); the fourth has gt 0 and must not count.
    m = _one([[2.0, 2.0], [3.0, 5.0]], [[1.0, 2.0], [4.0, 0.0]])
    assert m["n_valid"] == 3
    assert m["abs_rel"] == pytest.approx((1 / 1 + 0 + 1 / 4) / 3, abs=1e-12)
    assert m["sq_rel"] == pytest.approx((1 / 1 + 0 + 1 / 4) / 3, abs=1e-12)
    assert m["rmse"] == pytest.approx(math.sqrt(2 / 3), abs=1e-12)
    assert m["rmse_log"] == pytest.approx(math.sqrt((LN2**2 + LN43**2) / 3), abs=1e-12)
    # ratios max(g/p, p/g): 2, 1, 4/3 -> below 1.25: {1}; below 1.5625: {1, 4/3}; below 1.953125: same
    assert m["a1"] == pytest.approx(1 / 3, abs=1e-12)
    assert m["a2"] == pytest.approx(2 / 3, abs=1e-12)
    assert m["a3"] == pytest.approx(2 / 3, abs=1e-12)
    assert m["log10"] == pytest.approx((math.log10(2) + math.log10(4 / 3)) / 3, abs=1e-12)
    e_mean = (LN2 - LN43) / 3
    e2_mean = (LN2**2 + LN43**2) / 3
    assert m["silog"] == pytest.approx(100 * math.sqrt(e2_mean - e_mean**2), abs=1e-10)
    assert m["mae_mm"] == pytest.approx(1000 * 2 / 3, abs=1e-9)
    assert m["rmse_mm"] == pytest.approx(1000 * math.sqrt(2 / 3), abs=1e-9)
    # |1/g - 1/p| per metre: 1/2, 0, 1/12 -> in 1/km times 1000
    assert m["imae_per_km"] == pytest.approx(1000 * (0.5 + 1 / 12) / 3, abs=1e-9)
    assert m["irmse_per_km"] == pytest.approx(1000 * math.sqrt((0.25 + 1 / 144) / 3), abs=1e-9)
    assert m["scale"] == 1.0 and m["shift"] == 0.0


def test_delta_threshold_is_strict():
    # ratio exactly 1.25 (either direction) is not an inlier of a1, but is of a2
    m = _one([[1.25, 1.0]], [[1.0, 1.25]])
    assert m["a1"] == 0.0
    assert m["a2"] == 1.0


def test_invalid_gt_never_counted():
    # gt 0, NaN, inf, == min (0.1) and == max (10) are all outside the open valid interval;
    # their (terrible) predictions must not change anything.
    gt = [[2.0, 0.0, math.nan, math.inf, 0.1, 10.0]]
    pred = [[2.0, 9.0, 0.5, 7.0, 3.0, 0.2]]
    m = _one(pred, gt)
    assert m["n_valid"] == 1
    assert m["abs_rel"] == 0.0 and m["rmse"] == 0.0 and m["a1"] == 1.0 and m["silog"] == 0.0


def test_prediction_clipped_to_range():
    # a prediction of 100 m against gt 5 m is clipped to the 10 m cap: abs_rel = |5 - 10| / 5 = 1
    m = _one([[100.0]], [[5.0]])
    assert m["abs_rel"] == pytest.approx(1.0, abs=1e-12)
    unclipped = _one([[100.0]], [[5.0]], clip_pred=False)
    assert unclipped["abs_rel"] == pytest.approx(19.0, abs=1e-12)


def test_frame_without_valid_gt_is_nan():
    out = depth_metrics(torch.ones(2, 2, 2), torch.tensor([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]]]),
                        EvalProtocol())
    assert out["n_valid"].tolist() == [0, 1]
    assert math.isnan(float(out["abs_rel"][0]))
    assert float(out["abs_rel"][1]) == 0.0


def test_crop_selects_window():
    # 4x4 frame; crop rows 2:4, cols 0:2 (fractions 0.5-1, 0-0.5): only that block counts
    gt = np.full((4, 4), 2.0)
    pred = np.full((4, 4), 4.0)
    pred[2:, :2] = 2.0
    m = _one(pred.tolist(), gt.tolist(), crop=(0.5, 1.0, 0.0, 0.5))
    assert m["n_valid"] == 4 and m["abs_rel"] == 0.0
    assert _one(pred.tolist(), gt.tolist())["abs_rel"] == pytest.approx(12 / 16, abs=1e-12)


def test_nearest_resize_golden():
    # a 2x2 prediction upsampled to the 4x4 GT size by nearest: each value covers a 2x2 block
    gt = torch.tensor([[[1.0, 1.0, 2.0, 2.0], [1.0, 1.0, 2.0, 2.0], [3.0, 3.0, 4.0, 4.0], [3.0, 3.0, 4.0, 4.0]]])
    pred = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    out = depth_metrics(pred, gt, EvalProtocol(resize="nearest"))
    assert float(out["abs_rel"][0]) == 0.0 and int(out["n_valid"][0]) == 16
    # bilinear of a constant prediction stays constant
    out = depth_metrics(torch.full((1, 2, 3), 2.0), torch.full((1, 5, 7), 4.0), EvalProtocol())
    assert float(out["abs_rel"][0]) == pytest.approx(0.5, abs=1e-7)


def test_masked_median_matches_numpy_definition():
    x = torch.tensor([[4.0, 1.0, 3.0, 2.0, 100.0], [5.0, 7.0, 6.0, 0.0, 0.0]])
    mask = torch.tensor([[True, True, True, True, False], [True, True, True, False, False]])
    med = masked_median(x, mask)
    assert med.tolist() == [2.5, 6.0]  # even count: mean of the two middle values
    assert math.isnan(float(masked_median(x[:1], torch.zeros(1, 5, dtype=torch.bool))[0]))


def test_shape_errors_name_the_argument():
    from depthbench.core.errors import ShapeError

    with pytest.raises(ShapeError, match="gt"):
        depth_metrics(torch.ones(1, 2, 2), torch.ones(2, 2), EvalProtocol())
    with pytest.raises(ShapeError, match="2 frames"):
        depth_metrics(torch.ones(2, 2, 2), torch.ones(1, 2, 2), EvalProtocol())
    with pytest.raises(ShapeError, match="floating"):
        depth_metrics(torch.ones(1, 2, 2, dtype=torch.int64), torch.ones(1, 2, 2), EvalProtocol())
