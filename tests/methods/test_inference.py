"""The inference path: batch norm folded, channels_last, inference mode, equal to the eval forward."""

from __future__ import annotations

import torch
from torch import nn

from depthbench.methods.networks import build_network
from depthbench.methods.networks.inference import (
    fold_batchnorm,
    inference_network,
    inference_threads,
    max_relative_difference,
)


def _randomise_bn(net: nn.Module, seed: int = 0) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.BatchNorm2d):
                n = m.num_features
                m.running_mean.copy_(0.3 * torch.randn(n, generator=g))
                m.running_var.copy_(0.4 + torch.rand(n, generator=g))
                m.weight.copy_(0.5 + torch.rand(n, generator=g))
                m.bias.copy_(0.1 * torch.randn(n, generator=g))


def _image(h: int = 64, w: int = 96, b: int = 2) -> torch.Tensor:
    return torch.rand(b, 3, h, w, generator=torch.Generator().manual_seed(1))


def _bn_count(net: nn.Module) -> int:
    return sum(isinstance(m, nn.BatchNorm2d) for m in net.modules())


def test_tiny_and_md2_inference_path_matches_eval_forward():
    torch.manual_seed(0)
    for name, scale in (("tiny", {}), ("resnet18_md2", {})):
        net = build_network(name, **scale)
        _randomise_bn(net)
        net.eval()
        image = _image()
        with torch.no_grad():
            reference = net(image)
            reference_ms = net.forward_multiscale(image)
        with torch.inference_mode():
            fast = net(image)
            fast_ms = net(image, multiscale=True)
        assert reference.abs().max() > 0
        assert fast.shape == reference.shape and fast.is_contiguous()
        assert max_relative_difference(fast, reference) <= 1e-5
        assert len(fast_ms) == len(reference_ms)
        for a, b in zip(fast_ms, reference_ms):
            assert max_relative_difference(a, b) <= 1e-5
        copy = net.inference_copy()
        assert _bn_count(net) > 0 and _bn_count(copy) == 0  # every batch norm folded, the original kept


def test_fold_changes_weights_as_the_formula_says():
    conv = nn.Conv2d(2, 3, 1, bias=False)
    bn = nn.BatchNorm2d(3, eps=0.0)
    with torch.no_grad():
        conv.weight.copy_(torch.tensor([[1.0, 2.0], [0.5, -1.0], [0.0, 4.0]]).view(3, 2, 1, 1))
        bn.running_mean.copy_(torch.tensor([1.0, 0.0, -2.0]))
        bn.running_var.copy_(torch.tensor([4.0, 1.0, 0.25]))
        bn.weight.copy_(torch.tensor([2.0, 1.0, 1.0]))
        bn.bias.copy_(torch.tensor([0.0, 3.0, -1.0]))
    net = nn.Sequential(conv, bn).eval()
    assert fold_batchnorm(net, torch.zeros(1, 2, 4, 4)) == 1
    assert isinstance(net[1], nn.Identity)
    # scale = g / sqrt(v): 1, 1, 2; bias = (0 - m) * scale + beta: -1, 3, 3
    torch.testing.assert_close(net[0].weight.view(3, 2), torch.tensor([[1.0, 2.0], [0.5, -1.0], [0.0, 8.0]]))
    torch.testing.assert_close(net[0].bias, torch.tensor([-1.0, 3.0, 3.0]))


class _InPlaceBetween(nn.Module):
    """conv → in-place ReLU → batch norm: the batch norm must not be folded."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 4, 3, padding=1)
        self.bn = nn.BatchNorm2d(4)

    def forward(self, x):
        return self.bn(torch.relu_(self.conv(x)))


def test_no_fold_across_an_in_place_operation():
    torch.manual_seed(0)
    net = _InPlaceBetween()
    _randomise_bn(net)
    net.eval()
    fast = inference_network(net)
    assert _bn_count(fast) == 1
    image = _image(b=1)
    with torch.no_grad():
        expected = net(image)
    with torch.inference_mode():
        torch.testing.assert_close(fast(image.contiguous(memory_format=torch.channels_last)), expected)


def test_inference_copy_follows_weight_changes_and_training_is_untouched():
    torch.manual_seed(0)
    net = build_network("tiny")
    _randomise_bn(net)
    net.eval()
    image = _image()
    with torch.inference_mode():
        first = net(image)
    state = {k: v.clone() for k, v in net.state_dict().items()}
    with torch.no_grad():
        net.scratch.output_conv[0].weight.mul_(2.0)
    with torch.inference_mode():
        second = net(image)
    with torch.no_grad():
        reference = net(image)
    assert max_relative_difference(second, first) > 1e-3  # the cached copy was rebuilt
    assert max_relative_difference(second, reference) <= 1e-5
    assert not any(k.startswith("_") for k in net.state_dict())
    assert set(net.state_dict()) == set(state)
    net.train()
    with torch.inference_mode():
        out = net(image)  # training mode: the plain forward (batch statistics), not the folded copy
    with torch.no_grad():
        torch.testing.assert_close(out, net(image))


def test_inference_threads_is_the_available_cores():
    import os

    assert inference_threads() == len(os.sched_getaffinity(0))


def test_traced_inference_matches_eval_forward_per_shape():
    from depthbench.methods.networks.inference import TracedInference

    torch.manual_seed(0)
    net = build_network("tiny")
    _randomise_bn(net)
    net.eval()
    traced = inference_network(net, jit=True)
    assert isinstance(traced, TracedInference) and _bn_count(traced) == 0
    for image in (_image(h=32, w=32, b=1), _image(h=32, w=64, b=1)):
        with torch.no_grad():
            reference = net(image)
        with torch.inference_mode():
            fast = traced(image)
            assert traced.graph_for(image) is not None  # the TorchScript graph, not the eager fallback
            multi = traced(image, multiscale=True)
        assert reference.abs().max() > 0
        assert fast.shape == reference.shape
        assert max_relative_difference(fast, reference) <= 1e-5
        assert max_relative_difference(multi[0], reference) <= 1e-5
    assert len(traced.__dict__["_graphs"]) == 2  # one graph per input shape


def test_traced_inference_falls_back_to_the_eager_copy(monkeypatch):
    import depthbench.methods.networks.inference as inference

    torch.manual_seed(0)
    net = build_network("tiny")
    _randomise_bn(net)
    net.eval()
    image = _image(h=32, w=32, b=1)
    with torch.no_grad():
        reference = net(image)
    monkeypatch.setattr(inference, "FOLD_TOLERANCE", -1.0)  # every traced output "differs"
    traced = inference_network(net, fold=False, jit=True)
    with torch.inference_mode():
        out = traced(image)
        assert traced.graph_for(image) is None
    torch.testing.assert_close(out, reference)


class _DictOutput(nn.Module):
    """A module whose dict output the tracer refuses."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 2, 3, padding=1)

    def forward(self, x):
        return {"depth": self.conv(x)}


def test_traced_inference_keeps_the_eager_copy_when_tracing_fails():
    torch.manual_seed(0)
    net = _DictOutput().eval()
    image = _image(b=1)
    traced = inference_network(net, jit=True)
    with torch.no_grad():
        expected = net(image)["depth"]
    with torch.inference_mode():
        out = traced(image)
        assert traced.graph_for(image) is None
    torch.testing.assert_close(out["depth"], expected)


def test_same_padding_by_cropping_equals_the_padded_copy():
    from depthbench.methods.networks.layers import Conv2dSame

    g = torch.Generator().manual_seed(0)
    for kernel, stride, dilation, groups in ((3, 2, 1, 1), (5, 2, 1, 4), (3, 2, 2, 4), (3, 1, 1, 1), (4, 3, 1, 1)):
        conv = Conv2dSame(4, 8, kernel, stride=stride, dilation=dilation, groups=groups, bias=True).eval()
        for size in ((16, 24), (15, 23), (17, 9), (5, 7)):
            x = torch.rand(2, 4, *size, generator=g)
            for layout in (torch.contiguous_format, torch.channels_last):
                x = x.contiguous(memory_format=layout)
                with torch.no_grad():
                    conv.pad_by_cropping = False
                    padded = conv(x)
                    conv.pad_by_cropping = True
                    cropped = conv(x)
                assert cropped.shape == padded.shape == (2, 8, -(-size[0] // stride), -(-size[1] // stride))
                torch.testing.assert_close(cropped, padded, rtol=0, atol=1e-6)


def test_midas_small_inference_copy_pads_by_cropping_and_matches_eval_forward():
    from depthbench.methods.networks.layers import Conv2dSame

    net = build_network("midas_small").eval()
    copy = inference_network(net)
    same = [m for m in copy.modules() if isinstance(m, Conv2dSame)]
    assert len(same) == 5 and all(m.pad_by_cropping for m in same)  # the stem and four stride-2 blocks
    assert not any(m.pad_by_cropping for m in net.modules() if isinstance(m, Conv2dSame))
    x = torch.rand(1, 3, 96, 128, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        want = net(x)
    with torch.inference_mode():
        got = copy(x.contiguous(memory_format=torch.channels_last))
    assert max_relative_difference(got, want) <= 1e-5
