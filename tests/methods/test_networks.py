"""Tests of depthbench.methods.networks: architectures, official key names, loading, interface."""

from __future__ import annotations

import collections
import sys

import pytest
import torch
import torch.nn.functional as F

from depthbench.core.errors import ConfigError, DepthbenchError, InputError, RegistryError, ShapeError
from depthbench.methods.networks import NETWORKS, build_network, load_pretrained, save_network
from depthbench.methods.networks.efficientnet import make_divisible
from depthbench.methods.networks.layers import Conv2dSame, same_padding
from depthbench.methods.networks.monodepth2 import monodepth2_decoder_keys
from depthbench.methods.networks.resnet import ResNetEncoder

MIDAS_SMALL_PARAMS = 21_320_545  # encoder 6,422,016 + decoder 14,898,529 (see test below)


def _randomise(net: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Random weights and batch-norm statistics, so that loading errors change the output."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for key, value in net.state_dict().items():
            if not value.is_floating_point():
                continue
            if key.endswith("running_var") or (value.dim() == 1 and "bn" in key and key.endswith("weight")):
                value.copy_(0.8 + 0.4 * torch.rand(value.shape, generator=g))
            else:
                value.copy_(0.05 * torch.randn(value.shape, generator=g))
    return net.eval()


@pytest.fixture(scope="module")
def midas():
    torch.manual_seed(0)
    return _randomise(build_network("midas_small"))


@pytest.fixture(scope="module")
def image():
    return torch.rand(1, 3, 64, 96, generator=torch.Generator().manual_seed(1))


# -- MiDaS small: architecture and official key names --------------------------------------------
def test_midas_small_parameter_count(midas):
    n = sum(p.numel() for p in midas.parameters())
    assert n == MIDAS_SMALL_PARAMS
    assert round(n / 1e6, 1) == 21.3
    assert sum(p.numel() for p in midas.pretrained.parameters()) == 6_422_016


def test_midas_small_parameter_count_by_hand():
    # inverted residual with expansion 6: 1x1 in→6in, BN, kxk depthwise, BN, 1x1 6in→out, BN
    def ir(i, o, k):
        m = 6 * i
        return i * m + 2 * m + m * k * k + 2 * m + m * o + 2 * o

    encoder = 3 * 32 * 9 + 2 * 32 + (32 * 9 + 2 * 32 + 32 * 24 + 2 * 24)  # stem + depthwise-separable
    for blocks, k, i, o in [(3, 3, 24, 32), (3, 5, 32, 48), (5, 3, 48, 96), (5, 5, 96, 136),
                            (6, 5, 136, 232), (1, 3, 232, 384)]:
        encoder += ir(i, o, k) + (blocks - 1) * ir(o, o, k)
    decoder = 9 * (32 * 64 + 48 * 128 + 136 * 256 + 384 * 512)  # layer*_rn, no bias
    for c, out in [(512, 256), (256, 128), (128, 64), (64, 64)]:
        decoder += 2 * 2 * (9 * c * c + c) + c * out + out  # two residual units + out_conv
    decoder += (9 * 64 * 32 + 32) + (9 * 32 * 32 + 32) + (32 + 1)  # output_conv
    assert (encoder, decoder) == (6_422_016, 14_898_529)
    assert encoder + decoder == MIDAS_SMALL_PARAMS


GOLDEN_KEYS = {
    "pretrained.layer1.0.weight": (32, 3, 3, 3),  # conv_stem
    "pretrained.layer1.1.running_var": (32,),  # bn1
    "pretrained.layer1.3.0.conv_dw.weight": (32, 1, 3, 3),  # stage 0: depthwise separable
    "pretrained.layer1.3.0.conv_pw.weight": (24, 32, 1, 1),
    "pretrained.layer1.4.0.conv_pw.weight": (144, 24, 1, 1),  # stage 1, first block
    "pretrained.layer1.4.2.conv_pwl.weight": (32, 192, 1, 1),  # stage 1, third block
    "pretrained.layer2.0.0.conv_dw.weight": (192, 1, 5, 5),  # stage 2
    "pretrained.layer3.0.4.bn2.weight": (576,),  # stage 3, fifth block
    "pretrained.layer3.1.4.bn3.running_mean": (136,),  # stage 4, fifth block
    "pretrained.layer4.0.5.conv_pw.weight": (1392, 232, 1, 1),  # stage 5, sixth block
    "pretrained.layer4.1.0.conv_pwl.weight": (384, 1392, 1, 1),  # stage 6
    "scratch.layer1_rn.weight": (64, 32, 3, 3),
    "scratch.layer2_rn.weight": (128, 48, 3, 3),
    "scratch.layer3_rn.weight": (256, 136, 3, 3),
    "scratch.layer4_rn.weight": (512, 384, 3, 3),
    "scratch.refinenet4.resConfUnit1.conv1.weight": (512, 512, 3, 3),
    "scratch.refinenet4.out_conv.weight": (256, 512, 1, 1),
    "scratch.refinenet1.resConfUnit2.conv2.bias": (64,),
    "scratch.refinenet1.out_conv.weight": (64, 64, 1, 1),
    "scratch.output_conv.0.weight": (32, 64, 3, 3),
    "scratch.output_conv.2.weight": (32, 32, 3, 3),
    "scratch.output_conv.4.weight": (1, 32, 1, 1),
    "scratch.output_conv.4.bias": (1,),
}


def test_midas_small_golden_keys(midas):
    sd = midas.state_dict()
    assert len(sd) == 482
    for key, shape in GOLDEN_KEYS.items():
        assert tuple(sd[key].shape) == shape, key
    prefixes = collections.Counter(".".join(k.split(".")[:2]) for k in sd)
    assert prefixes["pretrained.layer1"] == 72 and prefixes["pretrained.layer2"] == 54
    assert prefixes["pretrained.layer3"] == 180 and prefixes["pretrained.layer4"] == 126
    assert sum(v for k, v in prefixes.items() if k.startswith("scratch.")) == 50
    assert {k.split(".")[0] for k in sd} == {"pretrained", "scratch"}
    assert "pretrained.layer1.3.0.0.conv_dw.weight" not in sd  # stages are unpacked into layer1
    assert not any(k.startswith("pretrained.layer4.1.1.") for k in sd)  # the last stage has one block
    assert not any("input_mean" in k or "input_std" in k for k in sd)


def test_midas_small_blocks_per_stage(midas):
    p = midas.pretrained
    stages = [p.layer1[3], p.layer1[4], p.layer2[0], p.layer3[0], p.layer3[1], p.layer4[0], p.layer4[1]]
    assert [len(s) for s in stages] == [1, 3, 3, 5, 5, 6, 1]
    assert [make_divisible(c * 1.2) for c in (16, 24, 40, 80, 112, 192, 320)] == [24, 32, 48, 96, 136, 232, 384]
    # stride-2 convolutions use dynamic TF padding; stride-1 ones symmetric static padding
    assert type(p.layer1[0]) is Conv2dSame and type(p.layer2[0][0].conv_dw) is Conv2dSame
    assert type(p.layer2[0][1].conv_dw) is torch.nn.Conv2d and p.layer2[0][1].conv_dw.padding == (2, 2)
    assert p.layer1[1].eps == pytest.approx(1e-3)
    assert midas.pretrained.channels == [32, 48, 136, 384]


def test_midas_small_feature_strides(midas, image):
    with torch.no_grad():
        feats = midas.pretrained(midas.normalise(image))
    assert [tuple(f.shape) for f in feats] == [(1, 32, 16, 24), (1, 48, 8, 12), (1, 136, 4, 6), (1, 384, 2, 3)]


def test_midas_normalisation_inside(midas, image):
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    with torch.no_grad():
        a = midas(image)
        b = midas.forward_official((image - mean) / std)
    assert b.shape == (1, 64, 96)
    assert torch.equal(a[:, 0], b)


# -- loading ----------------------------------------------------------------------------------
def test_load_plain_state_dict_and_model_dict(midas, image, tmp_path):
    with torch.no_grad():
        expected = midas(image)
    assert float(expected.max()) > 0
    plain = tmp_path / "midas_v21_small_256.pt"
    torch.save(midas.state_dict(), plain)
    nested = tmp_path / "legacy.pt"
    torch.save({"model": midas.state_dict(), "optimizer": {"lr": 1e-4}}, nested)
    fresh = build_network("midas_small").eval()
    with torch.no_grad():
        assert not torch.equal(fresh(image), expected)
    for path in (plain, nested):
        net = load_pretrained("midas_small", path)
        assert not net.training
        with torch.no_grad():
            assert torch.equal(net(image), expected)


def test_depthbench_checkpoint_round_trip_with_config(image, tmp_path):
    net = _randomise(build_network("tiny", decoder_widths=(16, 24, 32, 40)))
    with torch.no_grad():
        net.scratch.output_conv[4].bias.fill_(0.5)  # keep the final ReLU open
        assert float(net(image).min()) > 0
    path = save_network(net, tmp_path / "tiny.pt")
    loaded = load_pretrained("tiny", path)
    assert loaded.config["decoder_widths"] == [16, 24, 32, 40]
    with torch.no_grad():
        assert torch.equal(loaded(image), net(image))
    half = load_pretrained("tiny", save_network(net, tmp_path / "tiny16.pt", half=True))
    assert half.scratch.layer1_rn.weight.dtype == torch.float32
    with torch.no_grad():
        diff = (half(image) - net(image)).abs().max()
    assert 0 < float(diff) < 1e-2
    with pytest.raises(InputError, match=r"tiny\.pt: checkpoint is for network 'tiny', not 'teacher_large'"):
        load_pretrained("teacher_large", path)


def test_missing_unexpected_and_misshaped_keys_are_named(midas, tmp_path):
    sd = midas.state_dict()
    broken = dict(sd)
    del broken["scratch.output_conv.4.weight"]
    path = tmp_path / "broken.pt"
    torch.save(broken, path)
    with pytest.raises(InputError, match=r"broken\.pt: .*1 missing keys: scratch\.output_conv\.4\.weight") as err:
        load_pretrained("midas_small", path)
    assert err.value.path == str(path)

    extra = dict(sd, **{"pretrained.layer1.3.0.0.conv_dw.weight": torch.zeros(32, 1, 3, 3)})
    torch.save(extra, path)
    with pytest.raises(InputError, match=r"1 unexpected keys: pretrained\.layer1\.3\.0\.0\.conv_dw\.weight"):
        load_pretrained("midas_small", path)

    reshaped = dict(sd, **{"scratch.layer1_rn.weight": torch.zeros(64, 32, 1, 1)})
    torch.save(reshaped, path)
    with pytest.raises(InputError, match=r"scratch\.layer1_rn\.weight \(64, 32, 1, 1\) \(expected \(64, 32, 3, 3\)\)"):
        load_pretrained("midas_small", path)


def test_many_missing_keys_are_summarised(tmp_path):
    path = tmp_path / "other.pt"
    torch.save(build_network("tiny").state_dict(), path)
    with pytest.raises(InputError, match=r"436 missing keys: pretrained\.layer1\.0\.weight, .*\(and 431 more\); "
                                        r"72 unexpected keys: encoder\.conv1\.weight, "):
        load_pretrained("midas_small", path)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(InputError, match=r"nope\.pt: no such checkpoint file"):
        load_pretrained("tiny", tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match=r"junk\.pt: (cannot be read safely|truncated or corrupt checkpoint)"):
        load_pretrained("tiny", junk)
    listing = tmp_path / "list.pt"
    torch.save([torch.zeros(1)], listing)
    with pytest.raises(InputError, match=r"list\.pt: expected a state_dict"):
        load_pretrained("tiny", listing)


# -- the common interface ------------------------------------------------------------------------
EXPECTED_PARAMS = {"midas_small": MIDAS_SMALL_PARAMS, "teacher_large": 11_546_209, "tiny": 222_369,
                   "resnet18_md2": 14_329_236}


def test_registry_names_and_parameter_counts():
    # midas_large and leres are counted in test_official_networks.py; hf:<dir> models bring their own
    assert NETWORKS.names() == ["midas_small", "midas_large", "leres", "teacher_large", "tiny", "resnet18_md2",
                                "oracle", "hf"]
    for name, count in EXPECTED_PARAMS.items():
        net = build_network(name)
        assert net.network_name == name
        assert net.num_parameters() == count, name
    assert EXPECTED_PARAMS["tiny"] < 500_000
    assert 2 * EXPECTED_PARAMS["teacher_large"] <= 25_000_000  # float16 bytes


@pytest.mark.parametrize("name", ["midas_small", "teacher_large", "tiny", "resnet18_md2"])
def test_output_shape_and_non_negative(name):
    torch.manual_seed(2)
    net = build_network(name).eval()
    with torch.no_grad():
        out = net(torch.rand(2, 3, 64, 96))
    assert out.shape == (2, 1, 64, 96) and out.dtype == torch.float32
    assert float(out.min()) >= 0.0
    assert torch.isfinite(out).all()


def test_bad_inputs_raise_shape_error():
    net = build_network("tiny")
    with pytest.raises(ShapeError, match=r"height 65 and width 96 must be positive multiples of 32"):
        net(torch.rand(1, 3, 65, 96))
    with pytest.raises(ShapeError, match=r"height 64 and width 100"):
        net.forward_multiscale(torch.rand(1, 3, 64, 100))
    with pytest.raises(ShapeError, match=r"expected shape \(B, 3, H, W\)"):
        net(torch.rand(1, 1, 64, 96))
    with pytest.raises(ShapeError, match=r"expected 4 dimensions"):
        net(torch.rand(3, 64, 96))
    with pytest.raises(ShapeError, match=r"floating-point"):
        net(torch.zeros(1, 3, 64, 96, dtype=torch.uint8))
    with pytest.raises(ShapeError, match=r"multiples of 32"):
        build_network("resnet18_md2").forward_multiscale(torch.rand(1, 3, 48, 64))


def test_build_network_errors():
    with pytest.raises(RegistryError, match=r"unknown network 'midas_smal' \(did you mean 'midas_small'\?\)"):
        build_network("midas_smal")
    with pytest.raises(ConfigError, match=r"network 'tiny': invalid arguments \['depth'\]"):
        build_network("tiny", depth=3)
    with pytest.raises(ConfigError, match=r"expected 4 stages"):
        build_network("tiny", layers=(1, 1, 1))
    with pytest.raises(ConfigError, match=r"scales must include 0"):
        build_network("resnet18_md2", scales=(1, 2))


def test_every_parameter_of_tiny_gets_a_gradient():
    net = build_network("tiny").train()
    net(torch.rand(1, 3, 64, 64)).mean().backward()
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in net.parameters())


# -- ResNet-18 + monodepth2 ----------------------------------------------------------------------
def test_resnet18_encoder_uses_torchvision_names():
    enc = ResNetEncoder()
    sd = enc.state_dict()
    assert len(sd) == 120  # torchvision resnet18 has 122 entries: these plus fc.weight, fc.bias
    golden = {"conv1.weight": (64, 3, 7, 7), "bn1.running_mean": (64,), "layer1.0.conv1.weight": (64, 64, 3, 3),
              "layer1.1.bn2.weight": (64,), "layer2.0.conv1.weight": (128, 64, 3, 3),
              "layer2.0.downsample.0.weight": (128, 64, 1, 1), "layer2.0.downsample.1.running_var": (128,),
              "layer3.1.conv2.weight": (256, 256, 3, 3), "layer4.0.downsample.0.weight": (512, 256, 1, 1),
              "layer4.1.bn2.num_batches_tracked": ()}
    for key, shape in golden.items():
        assert tuple(sd[key].shape) == shape, key
    assert not any(k.startswith("layer1.0.downsample") for k in sd)
    assert sum(p.numel() for p in enc.parameters()) == 11_689_512 - 513_000  # torchvision total minus fc
    tv = {k: torch.randn_like(v) if v.is_floating_point() else v for k, v in sd.items()}
    tv.update({"fc.weight": torch.zeros(1000, 512), "fc.bias": torch.zeros(1000)})
    other = ResNetEncoder()
    other.load_torchvision(tv)
    assert torch.equal(other.layer3[1].conv2.weight, tv["layer3.1.conv2.weight"])


def test_monodepth2_multiscale_outputs():
    net = build_network("resnet18_md2").eval()
    with torch.no_grad():
        outs = net.forward_multiscale(torch.rand(1, 3, 64, 96))
        single = net(torch.rand(1, 3, 64, 96))
    assert [tuple(o.shape) for o in outs] == [(1, 1, 64, 96), (1, 1, 32, 48), (1, 1, 16, 24), (1, 1, 8, 12)]
    assert all(float(o.min()) > 0 and float(o.max()) < 1 for o in outs)
    assert single.shape == (1, 1, 64, 96)
    sd = net.state_dict()
    assert tuple(sd["decoder.convs.upconv_4_0.conv.conv.weight"].shape) == (256, 512, 3, 3)
    assert tuple(sd["decoder.convs.upconv_4_1.conv.conv.weight"].shape) == (256, 256 + 256, 3, 3)
    assert tuple(sd["decoder.convs.upconv_0_1.conv.conv.weight"].shape) == (16, 16, 3, 3)
    assert tuple(sd["decoder.convs.dispconv_3.conv.weight"].shape) == (1, 128, 3, 3)
    assert sum(p.numel() for p in net.decoder.parameters()) == 3_152_724
    only_full = build_network("resnet18_md2", scales=(0,)).eval()
    assert len(only_full.forward_multiscale(torch.rand(1, 3, 64, 64))) == 1
    with pytest.raises(ShapeError, match=r"height 32 and width 64 must be at least 64"):
        only_full(torch.rand(1, 3, 32, 64))


def test_monodepth2_decoder_key_mapping():
    net = build_network("resnet18_md2")
    ours = {k[len("decoder."):]: v for k, v in net.state_dict().items() if k.startswith("decoder.")}
    order = [f"upconv_{i}_{j}" for i in range(4, -1, -1) for j in (0, 1)] + [f"dispconv_{s}" for s in range(4)]
    official = {}
    for key, value in ours.items():
        name, rest = key[len("convs."):].split(".", 1)
        official[f"decoder.{order.index(name)}.{rest}"] = value
    assert "decoder.13.conv.weight" in official  # dispconv_3 in monodepth2's numbering
    renamed = monodepth2_decoder_keys(official)
    assert renamed.keys() == {f"decoder.{k}" for k in ours}


# -- TF 'SAME' padding ---------------------------------------------------------------------------
def test_same_padding_values():
    assert same_padding(5, 3, 2) == (1, 1)  # odd: symmetric
    assert same_padding(4, 3, 2) == (0, 1)  # even: the extra row/column goes after
    assert same_padding(7, 5, 2) == (2, 2)
    assert same_padding(8, 5, 2) == (1, 2)
    assert same_padding(9, 3, 1) == (1, 1)


def test_conv2d_same_matches_manual_padding_and_hand_counts():
    conv = Conv2dSame(1, 1, 3, stride=2, bias=False)
    with torch.no_grad():
        conv.weight.fill_(1.0)
    # all-ones kernel on all-ones input: each output counts the in-bounds taps
    odd = conv(torch.ones(1, 1, 5, 5))[0, 0]
    assert odd.tolist() == [[4.0, 6.0, 4.0], [6.0, 9.0, 6.0], [4.0, 6.0, 4.0]]
    even = conv(torch.ones(1, 1, 4, 4))[0, 0]
    assert even.tolist() == [[9.0, 6.0], [6.0, 4.0]]  # padding only after: bottom/right

    g = torch.Generator().manual_seed(3)
    conv5 = Conv2dSame(2, 3, 5, stride=2, bias=True)
    x = torch.randn(1, 2, 7, 9, generator=g)  # odd sizes: pad (2, 2) on both axes
    manual = F.conv2d(F.pad(x, (2, 2, 2, 2)), conv5.weight, conv5.bias, stride=2)
    with torch.no_grad():
        out = conv5(x)
    assert out.shape == (1, 3, 4, 5)
    assert torch.allclose(out, manual, atol=1e-6)
    y = torch.randn(1, 2, 8, 10, generator=g)  # even sizes: pad (1, 2)
    with torch.no_grad():
        assert torch.allclose(conv5(y), F.conv2d(F.pad(y, (1, 2, 1, 2)), conv5.weight, conv5.bias, stride=2),
                              atol=1e-6)


# -- optional transformers teacher ----------------------------------------------------------------
def test_hf_teacher_without_transformers_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "transformers", None)  # makes `import transformers` fail
    from depthbench.methods.networks import HFDepthTeacher

    (tmp_path / "config.json").write_text('{"model_type": "dpt"}')  # the folder is checked first
    (tmp_path / "model.safetensors").write_bytes(b"\x02\x00\x00\x00\x00\x00\x00\x00{}")
    with pytest.raises(DepthbenchError, match=r"^HFDepthTeacher needs .*: pip install depthbench\[hf\]$"):
        HFDepthTeacher(tmp_path)
