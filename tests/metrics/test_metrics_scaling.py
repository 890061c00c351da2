"""Scaling properties: global factor, sequence ratio, affine inverse depth recovered."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from depthbench.metrics import EvalProtocol, depth_metrics, evaluate, lsq_inverse_fit


def _gt(n=3, h=6, w=8, seed=0):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 4.0, (n, h, w))
    gt[:, 0, 0] = 0.0  # one invalid pixel per frame
    return torch.from_numpy(gt)


def test_global_factor_two_perfect_under_median_bad_under_none():
    gt = _gt()
    pred = 2.0 * gt
    med = depth_metrics(pred, gt, EvalProtocol(scaling="median"))
    assert med["abs_rel"].abs().max().item() < 1e-12
    assert med["a1"].tolist() == [1.0, 1.0, 1.0]
    assert med["scale"].tolist() == pytest.approx([0.5, 0.5, 0.5], abs=1e-12)
    none = depth_metrics(pred, gt, EvalProtocol(scaling="none"))
    # |g - 2g| / g = 1 everywhere; ratio 2 fails every threshold below 1.953125
    assert none["abs_rel"].tolist() == pytest.approx([1.0, 1.0, 1.0], abs=1e-12)
    assert none["a3"].tolist() == [0.0, 0.0, 0.0]


def test_median_seq_uses_one_ratio_for_the_sequence():
    gt = _gt()
    pred = gt.clone()
    pred[0] *= 2.0
    pred[1] *= 2.0
    pred[2] *= 4.0  # per-frame ratios 0.5, 0.5, 0.25 -> sequence ratio (their median) 0.5

    def batches():
        yield [0, 1, 2], pred, gt

    res = evaluate(batches, EvalProtocol(scaling="median-seq"), sequence="s", bin_edges_m=None)
    assert res.sequence_ratios == {"s": pytest.approx(0.5, abs=1e-12)}
    assert res.frames["abs_rel"].tolist() == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    summary = res.summary
    assert summary["metrics"]["abs_rel"]["mean"] == pytest.approx(1 / 3, abs=1e-12)
    assert summary["scale"]["kind"] == "per-sequence"
    # per-frame median scaling would have made every frame perfect
    per_frame = evaluate(batches, EvalProtocol(scaling="median"), bin_edges_m=None)
    assert per_frame.summary["metrics"]["abs_rel"]["mean"] == pytest.approx(0.0, abs=1e-12)
    assert per_frame.summary["scale"]["mean"] == pytest.approx((0.5 + 0.5 + 0.25) / 3, abs=1e-12)


def test_lsq_inv_recovers_affine_inverse_depth_exactly():
    gt = _gt()
    valid = gt > 0
    inv = torch.where(valid, 1.0 / torch.where(valid, gt, torch.ones_like(gt)), torch.zeros_like(gt))
    pred_inv = 3.0 * inv + 0.2  # affine distortion in inverse depth
    s, t = lsq_inverse_fit(pred_inv, gt, valid)
    assert s.tolist() == pytest.approx([1 / 3] * 3, abs=1e-12)
    assert t.tolist() == pytest.approx([-0.2 / 3] * 3, abs=1e-12)
    out = depth_metrics(pred_inv, gt, EvalProtocol(scaling="lsq-inv"), pred_inverse=True)
    assert out["abs_rel"].abs().max().item() < 1e-12
    assert out["rmse"].abs().max().item() < 1e-12
    assert out["a1"].tolist() == [1.0, 1.0, 1.0]
    # the same distortion given as depth
    out = depth_metrics(1.0 / pred_inv, gt, EvalProtocol(scaling="lsq-inv"))
    assert out["abs_rel"].abs().max().item() < 1e-12
    # ... and not recovered by median scaling (a shift is not a scale)
    med = depth_metrics(1.0 / pred_inv, gt, EvalProtocol(scaling="median"))
    assert med["abs_rel"].min().item() > 1e-3


def test_lsq_inv_constant_prediction_falls_back_to_mean_inverse_depth():
    gt = torch.tensor([[[1.0, 2.0], [4.0, 4.0]]], dtype=torch.float64)
    s, t = lsq_inverse_fit(torch.full_like(gt, 7.0), gt, gt > 0)
    assert s.item() == 0.0
    assert t.item() == pytest.approx((1 + 0.5 + 0.25 + 0.25) / 4, abs=1e-15)


def test_median_seq_without_ratio_is_refused():
    from depthbench.core.errors import ShapeError

    with pytest.raises(ShapeError, match="median-seq"):
        depth_metrics(torch.ones(1, 2, 2), torch.ones(1, 2, 2), EvalProtocol(scaling="median-seq"))
