"""The torch engine gives the numbers of the plain per-frame numpy loop (to 1e-6)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from depthbench.metrics import METRIC_NAMES, EvalProtocol, depth_metrics, evaluate
from depthbench.metrics.reference import reference_frame_metrics

TOL = 1e-6


def _data(n=5, h=40, w=56, seed=3):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.0, 12.0, (n, h, w)).astype(np.float32)  # some above the 10 m cap
    gt[rng.random((n, h, w)) < 0.2] = 0.0
    pred = (gt * rng.uniform(0.5, 1.8, (n, h, w)) + rng.uniform(-0.05, 0.3, (n, h, w))).astype(np.float32)
    pred = np.abs(pred) + np.float32(0.01)
    return pred, gt


@pytest.mark.parametrize("scaling", ["none", "median", "lsq-inv"])
@pytest.mark.parametrize("crop", [None, (0.1, 0.85, 0.2, 0.9)])
def test_engine_equals_numpy_reference_per_frame(scaling, crop):
    pred, gt = _data()
    protocol = EvalProtocol(scaling=scaling, crop=crop)
    out = depth_metrics(torch.from_numpy(pred), torch.from_numpy(gt), protocol)
    for i in range(len(gt)):
        ref = reference_frame_metrics(pred[i], gt[i], protocol)
        assert int(out["n_valid"][i]) == ref["n_valid"]
        for k in (*METRIC_NAMES, "scale", "shift"):
            a, b = float(out[k][i]), ref[k]
            assert abs(a - b) <= TOL * max(1.0, abs(b)), (k, i, a, b)


def test_batch_size_does_not_change_numbers():
    pred, gt = _data(n=6)
    protocol = EvalProtocol(scaling="median")
    whole = depth_metrics(torch.from_numpy(pred), torch.from_numpy(gt), protocol)
    for i in range(6):
        one = depth_metrics(torch.from_numpy(pred[i : i + 1]), torch.from_numpy(gt[i : i + 1]), protocol)
        for k in METRIC_NAMES:
            assert float(one[k][0]) == pytest.approx(float(whole[k][i]), rel=1e-7, abs=1e-9)


def test_chunking_does_not_change_numbers(monkeypatch):
    import depthbench.metrics.depth as engine

    pred, gt = _data(n=3, h=64, w=80)
    protocol = EvalProtocol()
    big = depth_metrics(torch.from_numpy(pred), torch.from_numpy(gt), protocol)
    monkeypatch.setattr(engine, "CHUNK_PIXELS", 200)  # one row of the batch per chunk
    small = depth_metrics(torch.from_numpy(pred), torch.from_numpy(gt), protocol)
    for k in METRIC_NAMES:
        np.testing.assert_allclose(small[k].numpy(), big[k].numpy(), rtol=1e-6, atol=1e-9)
    assert small["n_valid"].tolist() == big["n_valid"].tolist()


def test_summary_means_equal_reference_frame_means():
    pred, gt = _data(n=8)
    protocol = EvalProtocol(scaling="median")

    def batches():
        for s in range(0, 8, 3):
            yield list(range(s, min(8, s + 3))), torch.from_numpy(pred[s : s + 3]), torch.from_numpy(gt[s : s + 3])

    summary = evaluate(batches, protocol, bin_edges_m=None).summary
    refs = [reference_frame_metrics(pred[i], gt[i], protocol) for i in range(8)]
    for k in METRIC_NAMES:
        expected = float(np.mean([r[k] for r in refs]))
        assert abs(summary["metrics"][k]["mean"] - expected) <= TOL * max(1.0, abs(expected)), k
    assert summary["n_frames"] == 8


def test_bilinear_resize_matches_opencv():
    cv2 = pytest.importorskip("cv2")
    pred, gt = _data(n=2, h=48, w=64)
    small = np.stack([cv2.resize(p, (32, 24), interpolation=cv2.INTER_AREA) for p in pred])
    up = np.stack([cv2.resize(p, (64, 48), interpolation=cv2.INTER_LINEAR) for p in small])
    protocol = EvalProtocol()
    a = depth_metrics(torch.from_numpy(small), torch.from_numpy(gt), protocol)
    b = depth_metrics(torch.from_numpy(up), torch.from_numpy(gt), protocol)
    for k in ("abs_rel", "rmse", "rmse_log"):
        np.testing.assert_allclose(a[k].numpy(), b[k].numpy(), rtol=1e-5)


def test_depth_bins_pool_pixels():
    from depthbench.metrics import depth_bin_sums

    gt = torch.tensor([[[0.5, 1.5, 1.6, 9.0]]], dtype=torch.float64)
    pred = torch.tensor([[[1.0, 1.5, 0.8, 9.0]]], dtype=torch.float64)
    sums = depth_bin_sums(pred, gt, EvalProtocol(), [0.0, 1.0, 2.0])
    assert sums["n"].tolist() == [1.0, 2.0]  # 9 m is outside every bin
    assert sums["abs_rel"].tolist() == pytest.approx([1.0, 0.5], abs=1e-12)
    assert sums["c1"].tolist() == [0.0, 1.0]


def test_depth_bins_drop_invalid_and_out_of_bin_pixels_exactly():
    # invalid GT (0, NaN, negative) and GT outside every bin count nowhere; the per-bin sums are
    # those of the kept pixels, added in pixel order
    from depthbench.metrics import depth_bin_sums

    g = torch.Generator().manual_seed(5)
    gt = (torch.rand(3, 20, 30, generator=g, dtype=torch.float64) * 12)
    gt[0, :4] = 0.0
    gt[1, 3, :5] = float("nan")
    gt[2, 7, :3] = -1.0
    pred = gt.nan_to_num(2.0).clamp_min(0.2) * (0.8 + 0.4 * torch.rand(3, 20, 30, generator=g, dtype=torch.float64))
    edges = [0.5, 2.0, 4.0, 8.0]
    sums = depth_bin_sums(pred, gt, EvalProtocol(), edges)
    valid = torch.isfinite(gt) & (gt > EvalProtocol().min_depth_m) & (gt < EvalProtocol().max_depth_m)
    for k in range(3):
        keep = valid & (gt >= edges[k]) & (gt < edges[k + 1])
        gk, pk = gt[keep], pred[keep]
        assert sums["n"][k].item() == keep.sum().item()
        assert sums["abs_rel"][k].item() == pytest.approx(((gk - pk).abs() / gk).sum().item(), rel=1e-12)
        assert sums["sq"][k].item() == pytest.approx(((gk - pk) ** 2).sum().item(), rel=1e-12)
        assert sums["c1"][k].item() == (torch.maximum(gk / pk, pk / gk) < 1.25).sum().item()


def test_one_alignment_serves_metrics_and_bins():
    from depthbench.metrics import depth_bin_sums
    from depthbench.metrics.depth import aligned_batch

    g = torch.Generator().manual_seed(9)
    gt = torch.rand(2, 24, 32, generator=g) * 8 + 0.5
    pred = torch.rand(2, 12, 16, generator=g) * 3 + 0.2  # another size: resized to the GT's
    protocol = EvalProtocol(scaling="median")
    aligned = aligned_batch(pred, gt, protocol)
    for k, v in depth_metrics(pred, gt, protocol).items():
        assert torch.equal(v.nan_to_num(-1), depth_metrics(pred, gt, protocol, aligned=aligned)[k].nan_to_num(-1)), k
    plain, shared = depth_bin_sums(pred, gt, protocol, [0, 4, 9]), depth_bin_sums(pred, gt, protocol, [0, 4, 9],
                                                                                  aligned=aligned)
    assert all(torch.equal(plain[k], shared[k]) for k in plain)
    # the per-frame median ratios, as a direct median of the resized prediction gives them
    up = torch.nn.functional.interpolate(pred[:, None], size=(24, 32), mode="bilinear", align_corners=False)[:, 0]
    expected = torch.tensor([gt[i].median().item() / up[i].median().item() for i in range(2)], dtype=torch.float64)
    torch.testing.assert_close(aligned[2], expected, rtol=0.02, atol=0)
    # metrics keep working on a prediction that carries gradients (a training monitor's)
    out = depth_metrics(pred.clone().requires_grad_(True), gt, protocol)
    assert torch.equal(out["abs_rel"], depth_metrics(pred, gt, protocol)["abs_rel"])
