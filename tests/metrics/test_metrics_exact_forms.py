"""The evaluation's faster forms return the bits of the forms they replaced.

The depth-bin sums work chunk by chunk, the per-frame medians select two values per frame, and
the inverse-depth fit works in place. Each result must equal, bit for bit, the earlier form kept
in :mod:`depthbench.metrics.reference` (or, for the medians, the batched GPU form), so the
committed tables do not move.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import depthbench.metrics.depth as engine
from depthbench.metrics import EvalProtocol, depth_bin_sums, masked_median
from depthbench.metrics.depth import align_prediction, aligned_batch, lsq_inverse_fit, masked_median_batched
from depthbench.metrics.evaluate import default_bin_edges
from depthbench.metrics.reference import reference_depth_bin_sums, reference_lsq_inverse_fit

BIN_KEYS = ("n", "abs_rel", "sq_rel", "sq", "c1")


def _hostile(n=4, h=37, w=53, seed=11, dtype=torch.float32, pred_size=None):
    """GT in (-1, 13) m with holes, NaN, +-inf; a positive prediction (another size if asked)."""
    g = torch.Generator().manual_seed(seed)
    gt = torch.rand(n, h, w, generator=g, dtype=torch.float64) * 14 - 1
    gt[torch.rand(n, h, w, generator=g) < 0.15] = 0.0
    gt[0, 2, :6] = math.nan
    gt[1, 3, :4] = math.inf
    gt[1, 4, :4] = -math.inf
    gt[2, 5, :3] = 3.0  # on an edge exactly
    ph, pw = pred_size or (h, w)
    pred = torch.rand(n, ph, pw, generator=g, dtype=torch.float64) * 9 + 0.05
    return pred.to(dtype), gt.to(dtype)


def _same(a: dict, b: dict, keys) -> bool:
    return all(torch.equal(a[k], b[k]) for k in keys)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("scaling", ["none", "median", "lsq-inv"])
@pytest.mark.parametrize("edges", ["default", [0.5, 1.3, 2.7, 9.1], [0.1 * i for i in range(40)],
                                   [float(i) for i in range(2, 9)], [0.01 * i for i in range(300)]],
                         ids=["unit-from-0", "uneven", "float32-inexact", "unit-from-2", "over-255"])
def test_chunked_bins_equal_the_whole_batch_form(monkeypatch, dtype, scaling, edges):
    pred, gt = _hostile(dtype=dtype, pred_size=(20, 30))
    protocol = EvalProtocol(scaling=scaling)
    e = default_bin_edges(protocol) if edges == "default" else edges
    want = reference_depth_bin_sums(pred, gt, protocol, e)
    assert want["n"].sum() > 100
    got = depth_bin_sums(pred, gt, protocol, e)
    assert _same(got, want, BIN_KEYS)
    monkeypatch.setattr(engine, "BIN_CHUNK_PIXELS", 120)  # two rows per chunk: many chunks per frame
    assert _same(depth_bin_sums(pred, gt, protocol, e), want, BIN_KEYS)
    monkeypatch.setattr(engine, "_bins_in_chunks", lambda device: False)  # the GPU's one piece
    assert _same(depth_bin_sums(pred, gt, protocol, e), want, BIN_KEYS)


@pytest.mark.parametrize("case", ["crop", "scale", "inverse", "no-clip", "two-threads", "float64-pred"])
def test_chunked_bins_equal_the_whole_batch_form_in_every_option(monkeypatch, case):
    pred, gt = _hostile(n=3, h=48, w=64, seed=4)
    kwargs: dict = {}
    protocol = EvalProtocol(scaling="median")
    if case == "crop":
        protocol = EvalProtocol(scaling="median", crop=(0.1, 0.85, 0.2, 0.9))
    elif case == "scale":
        protocol = EvalProtocol(scaling="none")
        kwargs["scale"] = torch.tensor([0.7, 1.3, 2.0])
    elif case == "inverse":
        pred = pred.reciprocal()
        pred[0, 0, :5] = 0.0  # infinitely far: clipped to the far bound
        kwargs["pred_inverse"] = True
    elif case == "no-clip":
        protocol = EvalProtocol(scaling="median", clip_pred=False)
    elif case == "float64-pred":
        pred = pred.double()
    monkeypatch.setattr(engine, "BIN_CHUNK_PIXELS", 200)
    threads = torch.get_num_threads()
    if case == "two-threads":
        torch.set_num_threads(2)
    try:
        edges = default_bin_edges(protocol)
        want = reference_depth_bin_sums(pred, gt, protocol, edges, **kwargs)
        got = depth_bin_sums(pred, gt, protocol, edges, **kwargs)
    finally:
        torch.set_num_threads(threads)
    assert want["n"].sum() > 100
    assert _same(got, want, BIN_KEYS)


def test_bins_of_a_hand_computed_case():
    # GT 0.5 | 1.0 | 1.99 | 2.0 | 0 (invalid) | 12 (beyond the range), pred 1.0 everywhere
    gt = torch.tensor([[[0.5, 1.0, 1.99, 2.0, 0.0, 12.0]]])
    pred = torch.ones(1, 1, 6)
    sums = depth_bin_sums(pred, gt, EvalProtocol(), [0.0, 1.0, 2.0, 3.0])
    assert sums["n"].tolist() == [1.0, 2.0, 1.0]
    assert sums["c1"].tolist() == [0.0, 1.0, 0.0]  # 0.5 -> ratio 2; 1.99 -> 1.99; 2.0 -> 2
    assert sums["abs_rel"][0].item() == pytest.approx(1.0)
    assert sums["abs_rel"][1].item() == pytest.approx(0.0 + 0.99 / 1.99)
    assert sums["sq"][2].item() == pytest.approx(1.0)


def test_selected_medians_equal_the_batched_form():
    g = torch.Generator().manual_seed(2)
    for dtype in (torch.float32, torch.float64):
        x = (torch.rand(6, 31, 29, generator=g) * 10).to(dtype)
        x[0, 0, :7] = math.nan  # not counted
        x[1, 0, :3] = math.inf
        x[2] = torch.round(x[2])  # many ties
        mask = torch.rand(6, 31, 29, generator=g) > 0.3
        mask[3] = False  # no counted value: NaN
        mask[4] = False
        mask[4, 5, 5] = True  # one value
        mask[5] = False
        mask[5, 1, 1:3] = True  # two values: their mean
        got, want = masked_median(x, mask), masked_median_batched(x, mask)
        assert got.dtype == torch.float64
        assert torch.equal(got.nan_to_num(-1.0), want.nan_to_num(-1.0))
        assert math.isnan(got[3].item())
        assert got[4].item() == float(x[4, 5, 5])
        assert got[5].item() == (float(x[5, 1, 1]) + float(x[5, 1, 2])) / 2
        # numpy's definition on the counted, non-NaN values
        v = x[0][mask[0]].double().numpy()
        assert got[0].item() == float(np.median(v[~np.isnan(v)]))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_in_place_lsq_fit_equals_the_formula_and_leaves_its_inputs(dtype):
    pred, gt = _hostile(dtype=dtype)
    x = pred.reciprocal()
    x[0, 0, :3] = math.nan
    x[1, 0, :3] = 0.0
    valid = (gt > 0.1) & (gt < 10.0)
    valid[3] = False  # no valid pixel: scale 0, shift NaN
    x_before, gt_before = x.clone(), gt.clone()
    s, t = lsq_inverse_fit(x, gt, valid)
    s_ref, t_ref = reference_lsq_inverse_fit(x, gt, valid)
    assert torch.equal(s.nan_to_num(-9.0), s_ref.nan_to_num(-9.0))
    assert torch.equal(t.nan_to_num(-9.0), t_ref.nan_to_num(-9.0))
    assert s[3].item() == 0.0 and math.isnan(t[3].item())
    assert torch.isfinite(s[1:3]).all() and torch.isfinite(t[1:3]).all()  # frame 0 has a NaN inverse depth
    assert torch.equal(x.nan_to_num(-1.0), x_before.nan_to_num(-1.0))
    assert torch.equal(gt.nan_to_num(-1.0), gt_before.nan_to_num(-1.0))


@pytest.mark.parametrize("clip", [True, False])
def test_fitted_depth_equals_the_formula(clip):
    pred, gt = _hostile(pred_size=(20, 30))
    pred[0, 0, :4] = -1.0  # a negative depth: a negative inverse depth, infinitely far unclipped
    protocol = EvalProtocol(scaling="lsq-inv", clip_pred=clip)
    p, _, _, s, t = aligned_batch(pred, gt, protocol)
    up = engine.resize_prediction(pred, tuple(gt.shape[-2:]))
    lo, hi = protocol.pred_range_m
    z = up.reciprocal().double() * s[:, None, None] + t[:, None, None]
    z = z.clamp(1.0 / hi, 1.0 / lo) if clip else z
    want = torch.where(z > 0, z.reciprocal(), torch.tensor(math.inf, dtype=torch.float64)).float()
    assert torch.equal(p.nan_to_num(-1.0), want.nan_to_num(-1.0))
    whole, _, _ = align_prediction(pred, gt, protocol)
    assert torch.equal(whole.nan_to_num(-1.0), want.nan_to_num(-1.0))
