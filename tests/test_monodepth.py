"""MonoDepth (ResNet + monodepth2 decoder): exact encoder counts vs torchvision, decoder count vs monodepth2,
torchvision layer naming and weight loading, shapes, range, gradients."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from rtdepth.models import count_parameters, create_model
from rtdepth.models.monodepth import MonoDepth, MonoDepthDecoder, load_resnet_weights
from rtdepth.models.resnet import BasicBlock, Bottleneck, ResNetEncoder

from depth_output import check_depth_output

SMALL = dict(input_size=(64, 96))


@pytest.fixture(scope="module")
def md18() -> MonoDepth:
    torch.manual_seed(0)
    return create_model("monodepth", **SMALL).eval()


@pytest.mark.parametrize("layers,expected", [
    (18, 11_689_512 - 513_000),     # torchvision resnet18 minus fc (512·1000 + 1000)
    (34, 21_797_672 - 513_000),
    (50, 25_557_032 - 2_049_000),   # resnet50 minus fc (2048·1000 + 1000)
])
def test_encoder_parameter_counts_match_torchvision(layers, expected):
    assert count_parameters(ResNetEncoder(layers)) == expected


def _conv3x3(cin: int, cout: int) -> int:
    return 9 * cin * cout + cout


def _decoder_params(enc, dec=(16, 32, 64, 128, 256)) -> int:
    n = 0
    for i in range(5):
        n += _conv3x3(enc[-1] if i == 4 else dec[i + 1], dec[i])
        n += _conv3x3(dec[i] + (enc[i - 1] if i > 0 else 0), dec[i])
    return n


def test_decoder_parameter_count_matches_monodepth2(md18):
    # monodepth2's ResNet-18 DepthDecoder has 3,152,724 parameters with heads at 4 scales; we keep scale 0
    coarse_heads = _conv3x3(32, 1) + _conv3x3(64, 1) + _conv3x3(128, 1)
    assert coarse_heads == 289 + 577 + 1153
    assert count_parameters(md18.decoder) + count_parameters(md18.head) == 3_152_724 - coarse_heads
    assert count_parameters(md18.decoder) == _decoder_params((64, 64, 128, 256, 512))
    assert count_parameters(md18) == 11_176_512 + 3_150_705


def test_r50_decoder_follows_encoder_widths():
    m = create_model("monodepth_r50", **SMALL)
    assert m.encoder.num_ch_enc == (64, 256, 512, 1024, 2048)
    assert count_parameters(m.encoder) == 23_508_032
    assert count_parameters(m.decoder) == _decoder_params((64, 256, 512, 1024, 2048))


def test_torchvision_layer_names_and_shapes():
    sd18 = ResNetEncoder(18).state_dict()
    for key, shape in {"conv1.weight": (64, 3, 7, 7), "bn1.running_mean": (64,),
                       "layer1.0.conv1.weight": (64, 64, 3, 3), "layer2.0.downsample.0.weight": (128, 64, 1, 1),
                       "layer2.0.downsample.1.running_var": (128,), "layer4.1.bn2.weight": (512,)}.items():
        assert tuple(sd18[key].shape) == shape, key
    assert "layer1.0.downsample.0.weight" not in sd18 and not any(k.startswith("fc.") for k in sd18)
    enc50 = ResNetEncoder(50)
    sd50 = enc50.state_dict()
    for key, shape in {"layer1.0.conv1.weight": (64, 64, 1, 1), "layer1.0.conv3.weight": (256, 64, 1, 1),
                       "layer1.0.downsample.0.weight": (256, 64, 1, 1), "layer4.2.bn3.bias": (2048,),
                       "layer3.5.conv2.weight": (256, 256, 3, 3)}.items():
        assert tuple(sd50[key].shape) == shape, key
    # ResNet v1.5 (torchvision): the stride sits on the 3×3 conv of the first bottleneck of a stage
    assert enc50.layer2[0].conv1.stride == (1, 1) and enc50.layer2[0].conv2.stride == (2, 2)


def test_encoder_features_scales_and_channels():
    enc = ResNetEncoder(18).eval()
    with torch.no_grad():
        feats = enc(torch.rand(1, 3, 64, 96))
    assert [tuple(f.shape[1:]) for f in feats] == [(64, 32, 48), (64, 16, 24), (128, 8, 12), (256, 4, 6),
                                                    (512, 2, 3)]


def test_residual_blocks_are_identity_plus_relu_when_branch_is_zero():
    x = torch.randn(2, 64, 5, 5)
    for block in (BasicBlock(64, 64), Bottleneck(64, 16)):
        for mod in block.modules():
            if isinstance(mod, nn.Conv2d):
                nn.init.zeros_(mod.weight)
        block.eval()
        with torch.no_grad():
            assert torch.equal(block(x), torch.relu(x))


def test_load_resnet_weights_from_torchvision_style_state_dict():
    torch.manual_seed(1)
    md18 = create_model("monodepth", **SMALL)
    donor = ResNetEncoder(18)
    for t in donor.state_dict().values():  # make every tensor distinct from md18's (variances positive)
        if t.is_floating_point():
            t.copy_(torch.rand_like(t) + 0.5)
    sd = dict(donor.state_dict())
    sd["fc.weight"], sd["fc.bias"] = torch.randn(1000, 512), torch.randn(1000)
    decoder_before = {k: v.clone() for k, v in md18.decoder.state_dict().items()}
    ignored = load_resnet_weights(md18, sd)
    assert sorted(ignored) == ["fc.bias", "fc.weight"]
    for k, v in donor.state_dict().items():
        assert torch.equal(md18.encoder.state_dict()[k], v), k
    assert all(torch.equal(md18.decoder.state_dict()[k], v) for k, v in decoder_before.items())
    # DataParallel prefix, and the bare encoder
    enc = ResNetEncoder(18)
    load_resnet_weights(enc, {f"module.{k}": v for k, v in sd.items()})
    assert torch.equal(enc.layer3[1].conv2.weight, donor.layer3[1].conv2.weight)


def test_load_resnet_weights_errors(md18):
    sd = ResNetEncoder(18).state_dict()
    with pytest.raises(ValueError, match="lacks 1 encoder tensor"):
        load_resnet_weights(md18, {k: v for k, v in sd.items() if k != "layer2.1.bn1.weight"})
    with pytest.raises(ValueError, match="layer1.0.conv1.weight"):
        load_resnet_weights(md18, ResNetEncoder(50).state_dict())  # wrong depth: shape mismatch named
    with pytest.raises(TypeError, match="ResNetEncoder"):
        load_resnet_weights(nn.Linear(2, 2), sd)


@pytest.mark.parametrize("name", ["monodepth", "monodepth_r50"])
def test_full_resolution_output_by_value(name, md18):
    m = md18 if name == "monodepth" else create_model(name, **SMALL).eval()
    check_depth_output(m, torch.rand(2, 3, 64, 96), (2, 1, 64, 96))
    assert m.output_stride == 1


def test_native_config_and_bad_input(md18):
    m = create_model("monodepth")
    assert m.input_size == (192, 640) and m.max_depth == 80.0
    with pytest.raises(ValueError, match="multiples of 32"):
        md18(torch.rand(1, 3, 64, 100))
    with pytest.raises(ValueError, match="num_layers"):
        create_model("monodepth", num_layers=20)
    with pytest.raises(ValueError, match="decoder_channels"):
        create_model("monodepth", decoder_channels=(16, 32, 64))


def test_decoder_is_monodepth2_style():
    dec = MonoDepthDecoder((64, 64, 128, 256, 512))
    pads = [m for m in dec.modules() if isinstance(m, nn.Conv2d)]
    assert len(pads) == 10 and all(c.padding == (0, 0) and c.kernel_size == (3, 3) for c in pads)
    assert sum(isinstance(m, nn.ReflectionPad2d) for m in dec.modules()) == 10
    assert sum(isinstance(m, nn.ELU) for m in dec.modules()) == 10
    assert [dec.upconv1[i][0][1].in_channels for i in range(5)] == [16, 32 + 64, 64 + 64, 128 + 128, 256 + 256]


def test_backward_finite():
    torch.manual_seed(2)
    m = create_model("monodepth", **SMALL).train()
    m(torch.rand(2, 3, 64, 96)).log().mean().backward()
    grads = [p.grad for p in m.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
