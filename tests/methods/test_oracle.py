"""The oracle network: the true inverse depth through a seeded, documented degradation."""

from __future__ import annotations

import math

import pytest
import torch

from depthbench.core.errors import ConfigError, ShapeError
from depthbench.methods.networks import build_network
from depthbench.methods.networks.oracle import fill_invalid, gaussian_blur
from depthbench.methods.selfsup import needs_gt_depth


def _gt(seed=0, h=48, w=64):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(2, 1, h, w, generator=g) * 4 + 0.5).float()


def test_sigma_zero_is_an_exact_affine_of_inverse_depth():
    net = build_network("oracle")
    gt = _gt()
    gt[0, 0, :3, :3] = 0  # invalid pixels: filled from their neighbours, never NaN
    out = net(torch.zeros(2, 3, 48, 64), gt_depth_m=gt)
    assert out.shape == (2, 1, 48, 64) and torch.isfinite(out).all()
    valid = gt > 0
    inv = (out.double() - net.out_shift) / net.out_scale
    torch.testing.assert_close(inv[valid], (1.0 / gt.double())[valid], rtol=1e-6, atol=1e-6)
    # the unknown affine is drawn from the seed: log-uniform scale in [0.5, 2], shift in [0, 0.3]
    assert 0.5 <= net.out_scale <= 2.0 and 0.0 <= net.out_shift <= 0.3
    other = build_network("oracle:seed=3")
    assert (other.out_scale, other.out_shift) != (net.out_scale, net.out_shift)
    assert needs_gt_depth(net) and not needs_gt_depth(build_network("tiny"))


def test_noise_has_the_stated_log_std_and_is_the_same_for_the_same_frame():
    net = build_network("oracle:sigma=0.1,corr=2")
    gt = _gt(1, 96, 128)
    a = net(torch.zeros(2, 3, 96, 128), gt_depth_m=gt)
    b = net(torch.zeros(2, 3, 96, 128), gt_depth_m=gt)
    torch.testing.assert_close(a, b)  # seeded by the frame's GT: deterministic
    clean = (1.0 / gt.double())
    log_ratio = torch.log((a.double() - net.out_shift) / net.out_scale / clean)
    for k in range(2):
        assert abs(float(log_ratio[k].std()) - 0.1) < 0.01
        assert abs(float(log_ratio[k].mean())) < 0.01
    # a different frame gets different noise
    assert not torch.allclose(log_ratio[0], log_ratio[1])


def test_blur_of_a_step_is_its_midpoint_at_the_edge():
    x = torch.zeros(1, 1, 9, 20, dtype=torch.float64)
    x[..., 10:] = 1.0
    y = gaussian_blur(x, 2.0)
    assert abs(float(y[0, 0, 4, 9]) + float(y[0, 0, 4, 10]) - 1.0) < 1e-9  # symmetric around the edge
    assert float(y[0, 0, 4, 0]) < 1e-3 and float(y[0, 0, 4, 19]) > 1 - 1e-3
    torch.testing.assert_close(y.sum(dim=-1), x.sum(dim=-1))  # reflect padding keeps the mass here


def test_fill_invalid_takes_the_neighbourhood_value():
    x = torch.full((1, 1, 8, 8), 2.0, dtype=torch.float64)
    valid = torch.ones_like(x, dtype=torch.bool)
    valid[0, 0, 3:5, 3:5] = False
    x[~valid] = 100.0
    torch.testing.assert_close(fill_invalid(x, valid), torch.full_like(x, 2.0))


def test_specs_and_missing_gt_are_clear_errors():
    with pytest.raises(ConfigError, match="oracle:sigma"):
        build_network("oracle:noise=1")
    with pytest.raises(ConfigError, match="must be a number"):
        build_network("oracle:sigma=abc")
    with pytest.raises(ConfigError, match=">= 0"):
        build_network("oracle:sigma=-1")
    with pytest.raises(ShapeError, match="gt_depth_m"):
        build_network("oracle")(torch.zeros(1, 3, 32, 32))
    net = build_network("oracle:sigma=0.05,blur=4")
    assert net.config == {"sigma": 0.05, "blur": 4.0, "corr": 8.0, "seed": 0}
    assert math.isclose(net.sigma, 0.05)
