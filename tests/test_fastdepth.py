"""FastDepth: exact parameter counts and MACs (NOTES.md), skip wiring against an independent re-computation,
symmetric padding, the sigmoid-friendly head, refinement plug-in, gradients, errors."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from rtdepth.models import count_macs, create_model, list_models
from rtdepth.models.fastdepth import FastDepth

from depth_output import check_depth_output


@pytest.fixture(scope="module")
def model() -> FastDepth:
    torch.manual_seed(0)
    return create_model("fastdepth").eval()


def test_registered_and_native_config(model):
    assert "fastdepth" in list_models()
    assert model.input_size == (224, 224) and model.output_stride == 1
    assert (model.min_depth, model.max_depth) == (0.1, 10.0)


def test_parameter_counts_exact(model):
    # the paper's 3,960,930 (decoder 753,954) less the head BN's γ/β plus the head conv's bias
    assert model.parameter_breakdown() == {"encoder": 3_206_976, "decoder": 753_953, "pre_head": 0,
                                           "total": 3_960_929}
    # by hand: stem 3·3·3·32 + BN(32) γ/β; first decoder block dw 5×5·1024 + BN + pw 1024·512 + BN; head
    assert sum(p.numel() for p in model.encoder.layers[0].parameters()) == 864 + 64
    assert sum(p.numel() for p in model.decoder.blocks[0].parameters()) == 25 * 1024 + 2048 + 1024 * 512 + 1024
    assert sum(p.numel() for p in model.decoder.head.parameters()) == 32 + 1


def test_macs_at_224(model):
    assert abs(count_macs(model, (224, 224)) / 0.737e9 - 1) < 0.005


def test_full_resolution_output_by_value(model):
    check_depth_output(model, torch.rand(2, 3, 224, 224), (2, 1, 224, 224))
    check_depth_output(model, torch.rand(2, 3, 64, 96), (2, 1, 64, 96))


def test_skip_wiring_against_independent_recomputation(model):
    """Encoder layer by layer, nearest ×2 by repeat_interleave, additive skips 2←5, 3←3, 4←1, head."""
    x = model.normalize(torch.rand(1, 3, 64, 96))
    with torch.no_grad():
        outs, h = [], x
        for layer in model.encoder.layers:
            h = layer(h)
            outs.append(h)
        assert [tuple(outs[i].shape[1:]) for i in (1, 3, 5, 13)] == [(64, 32, 48), (128, 16, 24), (256, 8, 12),
                                                                     (1024, 2, 3)]
        for i, block in enumerate(model.decoder.blocks, start=1):
            h = block(h).repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)
            h = h + {2: outs[5], 3: outs[3], 4: outs[1]}.get(i, 0)
        expected = model.decoder.head(h)
        torch.testing.assert_close(model.forward_logits(x), expected, rtol=0, atol=1e-5)


def test_symmetric_padding_and_activations(model):
    layer = model.encoder.layers[2]  # stride-2 depthwise block 64 → 128
    x = torch.randn(1, 64, 16, 16)
    with torch.no_grad():
        _, raw = layer.forward_with_depthwise(x)
        expected = F.conv2d(x, layer.dw.weight, stride=2, padding=1, groups=64)
    torch.testing.assert_close(raw, expected, rtol=0, atol=1e-6)
    assert all(isinstance(m.pw_act, torch.nn.ReLU6) for m in model.encoder.layers[1:])
    assert all(isinstance(b.dw_act, torch.nn.ReLU) and isinstance(b.pw_act, torch.nn.ReLU)
               for b in model.decoder.blocks)
    assert all(b.dw.kernel_size == (5, 5) for b in model.decoder.blocks)


def test_head_has_no_relu_so_depth_can_go_below_midpoint():
    torch.manual_seed(0)
    net = create_model("fastdepth", input_size=(64, 64), min_depth=1.0, max_depth=80.0).eval()
    with torch.no_grad():
        net.decoder.head[0].bias.fill_(-4.0)  # negative logits everywhere
        y = net(torch.rand(1, 3, 64, 64))
    assert y.max() < (1.0 + 80.0) / 2 and y.min() >= 1.0


def test_head_has_no_batchnorm_so_the_output_is_not_normalised_per_batch():
    """With BN on the logit, a batch of near scenes and one of far scenes got the same mean logit in training.
    Without it, a sample's prediction does not depend on the other samples of its batch."""
    net = create_model("fastdepth", input_size=(64, 64)).train()
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.decoder.head.modules())
    torch.manual_seed(0)
    x = torch.rand(4, 3, 64, 64)
    with torch.no_grad():
        alone = net.decoder.head(torch.ones(1, 32, 4, 4))
        batch = net.decoder.head(torch.cat([torch.ones(1, 32, 4, 4), 5 * torch.ones(3, 32, 4, 4)]))
        assert torch.equal(alone[0], batch[0])
        assert net(x).shape == (4, 1, 64, 64)


def test_initial_output_is_the_range_median():
    """The head bias starts at the logit of √(d_min·d_max) (log-sigmoid map); head weights are small (fan-in)."""
    torch.manual_seed(0)
    net = create_model("fastdepth", input_size=(64, 64), min_depth=0.5, max_depth=80.0).eval()
    with torch.no_grad():
        y = net(torch.rand(2, 3, 64, 64))
    median = float(y.median())
    assert abs(median / (0.5 * 80.0) ** 0.5 - 1) < 0.5, median


def test_simam_adds_alpha_only_and_is_identity_at_eval():
    torch.manual_seed(0)
    with_simam = create_model("fastdepth", input_size=[64, 96], refine=["simam"]).eval()
    plain = create_model("fastdepth", input_size=[64, 96]).eval()
    added = sum(p.numel() for p in with_simam.parameters()) - sum(p.numel() for p in plain.parameters())
    assert added == 32 == with_simam.parameter_breakdown()["pre_head"]
    plain.load_state_dict({k: v for k, v in with_simam.state_dict().items() if k != "pre_head.alpha"}, strict=True)
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        assert torch.equal(with_simam(x), plain(x))


def test_backward_gives_finite_grads_everywhere():
    torch.manual_seed(0)
    net = create_model("fastdepth", input_size=(64, 64), refine=["simam"]).train()
    depth = net(torch.rand(2, 3, 64, 64))
    (depth - 3.0).pow(2).mean().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
    assert net.encoder.layers[0].conv.weight.grad.abs().sum() > 0


def test_bad_input_errors():
    with pytest.raises(ValueError, match="divisible by 32"):
        create_model("fastdepth", input_size=(224, 200))
    net = create_model("fastdepth", input_size=(64, 64))
    with pytest.raises(ValueError, match=r"image must have H and W divisible by 32.*64×70"):
        net(torch.rand(1, 3, 64, 70))
    with pytest.raises(ValueError, match="min_depth"):
        create_model("fastdepth", min_depth=5.0, max_depth=1.0)
