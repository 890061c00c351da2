"""The metric head: soft range in training, hard clamp at inference, the affine search, and
monodepth2's every-pixel photometric mean."""

from __future__ import annotations

import math

import torch

from depthbench.methods.losses import AUTOMASK_TIE_BREAK, min_reprojection_loss, photometric_error
from depthbench.methods.selfsup import MetricHead, search_head_affine, soft_clamp


def test_soft_clamp_is_the_identity_inside_and_exponential_outside():
    x = torch.tensor([0.05, 0.1, 1.0, 10.0, 20.0], dtype=torch.float64, requires_grad=True)
    y = soft_clamp(x, 0.1, 10.0)
    expected = [0.1 * math.exp(-0.5), 0.1, 1.0, 10.0, 10.0 * math.exp(1.0)]
    torch.testing.assert_close(y.detach(), torch.tensor(expected, dtype=torch.float64))
    y.sum().backward()
    assert (x.grad > 0).all()  # a gradient everywhere, slope 1 at the ends


def test_inverse_affine_head_scales_disparity_and_clamps_at_inference():
    head = MetricHead(0.1, 10.0)
    head.set_statistics(0.0, 1.0)
    head.set_affine(math.log(2.0), 0.5)
    s = torch.tensor([0.5, 0.0, -0.45, 100.0]).view(1, 1, 2, 2)
    _, disp, depth = head(s, clamp=True)
    # disp = 2 (s + 0.5): 2, 1, 0.1, 201 -> clamped to [0.1, 10] 1/m
    torch.testing.assert_close(disp.flatten(), torch.tensor([2.0, 1.0, 0.1, 10.0]))
    torch.testing.assert_close(depth.flatten(), torch.tensor([0.5, 1.0, 10.0, 0.1]))
    assert head.describe()["disp_scale"] == 2.0 and head.describe()["head"] == "inverse-affine"
    _, disp_soft, _ = head(s)
    assert float(disp_soft.detach().flatten()[3]) > 10.0  # training: the smooth continuation


def test_search_finds_the_scale_the_loss_prefers():
    head = MetricHead(0.1, 10.0)
    head.set_statistics(0.0, 1.0)
    d = torch.linspace(0.2, 0.8, 12).view(1, 1, 3, 4)
    target = 1.0 / (1.7 * (d + 0.2))  # the loss prefers disp = 1.7 (d + 0.2)
    result = search_head_affine(head, [{"d_tilde": d}], lambda batch, depth: ((depth - target) ** 2).mean())
    assert abs(result["disp_scale"] / 1.7 - 1) < 0.03 and abs(result["b"] - 0.2) < 0.03
    with torch.no_grad():
        _, _, depth = head(d)
    assert float(((depth - target).abs() / target).max()) < 0.02


def test_every_pixel_mean_charges_unexplained_pixels_their_identity_error():
    target = torch.zeros(1, 1, 6, 6)
    warped = [torch.zeros(1, 1, 6, 6)]  # explains every pixel it reaches exactly
    valid = [torch.ones(1, 1, 6, 6, dtype=torch.bool)]
    valid[0][..., 4:] = False  # the last two columns leave the source view
    source = [torch.full((1, 1, 6, 6), 0.5)]
    identity = photometric_error(source[0], target, 0.85)
    masked = min_reprojection_loss(target, warped, valid, source).loss
    every = min_reprojection_loss(target, warped, valid, source, every_pixel=True).loss
    assert float(masked) == 0.0  # the masked mean ignores the unexplained pixels
    expected = float(identity[..., 4:].sum()) / 36
    assert expected > 0 and math.isclose(float(every), expected, rel_tol=1e-6)
    assert float(identity.min()) > AUTOMASK_TIE_BREAK


def test_bounds_report_counts_pixels_at_the_range_ends_and_warns_above_five_percent():
    import numpy as np

    from depthbench.methods.evaluation import bounds_warning, count_at_bounds, range_report

    depth = np.full((10, 10), 2.0, np.float32)
    depth[0, :3] = 0.1  # 3 % at the near bound
    depth[1, :4] = 10.0  # 4 % at the far bound
    depth[2, 0] = 0.0  # not predicted: not counted
    counts = count_at_bounds(depth, 0.1, 10.0)
    assert counts.tolist() == [99, 3, 4]
    report = range_report(counts, 0.1, 10.0)
    assert math.isclose(report["at_bounds_fraction"], 7 / 99) and report["warning"] is True
    assert "7.1 % of predicted pixels" in bounds_warning(report)
    assert bounds_warning(range_report(np.array([100, 2, 2]), 0.1, 10.0)) is None
