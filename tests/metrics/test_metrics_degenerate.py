"""Degenerate predictions score as badly wrong, never as NaN or negative fractions."""

from __future__ import annotations

import math

import torch

from depthbench.metrics import depth_metrics, protocol_for


def test_all_zero_inverse_depth_under_median_scaling():
    gt = torch.full((1, 4, 4), 2.0, dtype=torch.float64)
    gt[0, 0, :] = 0.0  # 4 invalid pixels
    pred = torch.zeros(1, 4, 4, dtype=torch.float64)  # "infinitely far" everywhere
    m = depth_metrics(pred, gt, protocol_for("synthetic", scaling="median"), pred_inverse=True)
    # median ratio 2 / inf = 0, so 0 x inf: counted as the farthest allowed depth (10 m) -> |2 - 10| / 2
    assert float(m["abs_rel"][0]) == 4.0 and float(m["a1"][0]) == 0.0 and int(m["n_valid"][0]) == 12
    for key in ("a1", "a2", "a3"):
        assert 0.0 <= float(m[key][0]) <= 1.0
    assert all(math.isfinite(float(v[0])) for k, v in m.items() if k not in ("scale", "shift"))
