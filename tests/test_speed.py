"""SPEED: TF-"same" layers against independent computations, pyramid pooling, parameter counts against the
reference Keras model (NOTES.md), shapes, refinement plug-in, gradients, variants."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from rtdepth.models import count_macs, create_model, list_models
from rtdepth.models.blocks import (ConvBNAct, DepthwiseSeparable, SeparableConv2d, count_bn_statistics, hpo2,
                                   same_padding)
from rtdepth.models.speed import DSPP, MDSPP, SPEED, SameConvTranspose2d, pool_kernel, pyramid_pool

from depth_output import check_depth_output


@pytest.fixture(scope="module")
def speed_model() -> SPEED:
    torch.manual_seed(0)
    return create_model("speed").eval()


# --- TF "same" padding and the transposed convolution ----------------------------------------------
def test_same_padding_values():
    assert same_padding(3, 2, "same-tf") == (0, 1)      # bottom/right by one
    assert same_padding(3, 1, "same-tf") == (1, 1)
    assert same_padding(5, 1, "same-tf") == (2, 2)
    assert same_padding(1, 1, "same-tf") == (0, 0)
    assert same_padding(3, 2, "symmetric") == (1, 1)
    with pytest.raises(ValueError, match="odd"):
        same_padding(4, 1, "same-tf")
    with pytest.raises(ValueError, match="padding mode"):
        same_padding(3, 1, "valid")


def test_stride2_depthwise_pads_bottom_right_only():
    torch.manual_seed(0)
    block = DepthwiseSeparable(8, 16, stride=2, padding="same-tf").eval()
    x = torch.randn(2, 8, 12, 16)
    _, raw = block.forward_with_depthwise(x)
    expected = F.conv2d(F.pad(x, (0, 1, 0, 1)), block.dw.weight, stride=2, groups=8)
    torch.testing.assert_close(raw, expected, rtol=0, atol=1e-6)
    assert raw.shape == (2, 8, 6, 8)
    symmetric = F.conv2d(x, block.dw.weight, stride=2, padding=1, groups=8)
    assert not torch.allclose(raw, symmetric, atol=1e-3)  # the test can tell the two conventions apart


def test_stem_conv_bn_relu6_matches_explicit_formula():
    torch.manual_seed(0)
    stem = ConvBNAct(3, 4, 3, 2, padding="same-tf", act="relu6", bn_eps=1e-3)
    with torch.no_grad():
        stem.bn.running_mean.uniform_(-0.5, 0.5)
        stem.bn.running_var.uniform_(0.5, 2.0)
        stem.bn.weight.uniform_(0.5, 1.5)
        stem.bn.bias.uniform_(-0.5, 0.5)
    stem.eval()
    x = torch.randn(1, 3, 8, 10) * 3
    z = F.conv2d(F.pad(x, (0, 1, 0, 1)), stem.conv.weight, stride=2)
    bn = stem.bn
    z = (z - bn.running_mean.view(1, -1, 1, 1)) / torch.sqrt(bn.running_var.view(1, -1, 1, 1) + 1e-3)
    z = z * bn.weight.view(1, -1, 1, 1) + bn.bias.view(1, -1, 1, 1)
    torch.testing.assert_close(stem(x), z.clamp(0.0, 6.0), rtol=0, atol=1e-5)


def _zero_insertion_transposed_conv(x: torch.Tensor, weight: torch.Tensor, stride: int) -> torch.Tensor:
    """Full transposed conv by zero insertion + (k−1) padding + conv with the flipped, swapped kernel."""
    b, c, h, w = x.shape
    k = weight.shape[-1]
    up = x.new_zeros(b, c, (h - 1) * stride + 1, (w - 1) * stride + 1)
    up[..., ::stride, ::stride] = x
    up = F.pad(up, (k - 1, k - 1, k - 1, k - 1))
    return F.conv2d(up, weight.flip(-1, -2).transpose(0, 1))


def test_same_conv_transpose_equals_zero_insertion_cropped_to_first_2h_2w():
    torch.manual_seed(0)
    layer = SameConvTranspose2d(4, 3, 3, 2, bias=False).double()
    x = torch.randn(2, 4, 5, 7, dtype=torch.float64)
    full = _zero_insertion_transposed_conv(x, layer.conv.weight, 2)
    assert full.shape[-2:] == (11, 15)
    y = layer(x)
    assert y.shape == (2, 3, 10, 14)
    torch.testing.assert_close(y, full[..., :10, :14], rtol=0, atol=1e-12)


def test_same_conv_transpose_is_adjoint_of_tf_same_strided_conv():
    """TF defines Conv2DTranspose("same") as the gradient of the "same" strided conv: <A x, y> = <x, Aᵀ y>."""
    torch.manual_seed(1)
    layer = SameConvTranspose2d(5, 4, 3, 2, bias=False).double()
    w = layer.conv.weight  # [in_T, out_T, k, k] = the forward conv's [out, in, k, k]
    x = torch.randn(1, 4, 12, 16, dtype=torch.float64)
    y = torch.randn(1, 5, 6, 8, dtype=torch.float64)
    ax = F.conv2d(F.pad(x, (0, 1, 0, 1)), w, stride=2)
    lhs = (ax * y).sum()
    rhs = (x * layer(y)).sum()
    torch.testing.assert_close(lhs, rhs, rtol=1e-12, atol=1e-12)


def test_separable_conv_is_rank_one_dense_conv():
    torch.manual_seed(0)
    sep = SeparableConv2d(4, 6, 3, bias=True)
    with torch.no_grad():
        sep.pw.bias.uniform_(-1, 1)
    assert sum(p.numel() for p in sep.parameters()) == 9 * 4 + 4 * 6 + 6
    dense = sep.pw.weight[:, :, 0, 0][:, :, None, None] * sep.dw.weight[:, 0][None]  # [6, 4, 3, 3]
    x = torch.randn(2, 4, 7, 9)
    torch.testing.assert_close(sep(x), F.conv2d(x, dense, sep.pw.bias, padding=1), rtol=1e-5, atol=1e-5)
    assert SeparableConv2d(4, 6, 3, bias=False).pw.bias is None


def test_hpo2():
    assert [hpo2(v) for v in (96, 48, 24, 64, 68, 1)] == [64, 32, 16, 64, 64, 1]
    with pytest.raises(ValueError):
        hpo2(0)


# --- pyramid pooling -----------------------------------------------------------------------------
def test_pool_kernels_reference_and_clamped():
    assert [pool_kernel(12, 16, b) for b in (2, 4, 6, 8)] == [(6, 8), (3, 4), (2, 2), (1, 2)]  # NOTES
    assert [pool_kernel(24, 32, b) for b in (2, 4, 6, 8)] == [(12, 16), (6, 8), (4, 5), (3, 4)]
    # 96×128 input: the 1/16 feature is 6×8; b = 8 gives (0, 1), clamped to (1, 1)
    assert [pool_kernel(6, 8, b) for b in (2, 4, 6, 8)] == [(3, 4), (1, 2), (1, 1), (1, 1)]


def test_pyramid_pool_against_adaptive_and_manual_means():
    torch.manual_seed(0)
    x = torch.randn(2, 3, 12, 16)
    for b, out in zip((2, 4, 6, 8), ((2, 2), (4, 4), (6, 8), (12, 8))):  # dividing sizes: adaptive == fixed
        torch.testing.assert_close(pyramid_pool(x, b), F.adaptive_avg_pool2d(x, out), rtol=0, atol=1e-6)
    x = torch.randn(2, 3, 24, 32)  # b = 6: kernel (4, 5) → 6×6, the last two columns are dropped (floor)
    manual = x[..., :24, :30].reshape(2, 3, 6, 4, 6, 5).mean(dim=(3, 5))
    torch.testing.assert_close(pyramid_pool(x, 6), manual, rtol=0, atol=1e-6)


def _resize(t: torch.Tensor, size) -> torch.Tensor:
    return F.interpolate(t, size=size, mode="bilinear", align_corners=False)


def test_dspp_wiring_and_parameters():
    torch.manual_seed(0)
    layer = DSPP(8)
    assert layer.out_channels == 8 + 4 * 2
    assert sum(p.numel() for p in layer.parameters()) == 4 * (9 * 8 + 8 * 2 + 2)  # separable, with bias
    x = torch.randn(1, 8, 12, 16)
    pooled = [F.adaptive_avg_pool2d(x, s) for s in ((2, 2), (4, 4), (6, 8), (12, 8))]
    manual = torch.cat([x] + [_resize(c(p), (12, 16)) for c, p in zip(layer.branches, pooled)], dim=1)
    torch.testing.assert_close(layer(x), manual, rtol=0, atol=1e-6)


def test_mdspp_wiring_and_no_bias():
    torch.manual_seed(0)
    layer = MDSPP(8, 16)
    assert layer.out_channels == 16 + 8
    assert all(m.bias is None for m in layer.modules() if isinstance(m, torch.nn.Conv2d))
    x = torch.randn(1, 8, 12, 16)
    pooled = [F.adaptive_avg_pool2d(x, s) for s in ((2, 2), (4, 4), (6, 8), (12, 8))]
    y2, y4, y6, y8 = [_resize(c(p), (12, 16)) for c, p in zip(layer.branches, pooled)]
    even = F.relu(layer.even(F.relu(torch.cat([y2, y6], 1))))
    odd = F.relu(layer.odd(F.relu(torch.cat([y4, y8], 1))))
    torch.testing.assert_close(layer(x), torch.cat([even, odd, x], 1), rtol=0, atol=1e-6)


# --- the whole network ---------------------------------------------------------------------------
def test_registered_variants():
    assert {"speed", "speed_spp", "speed_96x128", "speed_050"} <= set(list_models("speed*"))


def test_output_shape_and_value(speed_model):
    check_depth_output(speed_model, torch.rand(2, 3, 192, 256), (2, 1, 48, 64))
    assert speed_model.output_stride == 4 and speed_model.input_size == (192, 256)


def test_extreme_logits_stay_in_depth_range():
    torch.manual_seed(0)
    model = create_model("speed_96x128", min_depth=0.5, max_depth=80.0).eval()
    with torch.no_grad():
        model.decoder.head.bias.fill_(50.0)
        hi = model(torch.rand(1, 3, 96, 128))
        model.decoder.head.bias.fill_(-50.0)
        lo = model(torch.rand(1, 3, 96, 128))
    assert torch.allclose(hi, torch.full_like(hi, 80.0)) and torch.allclose(lo, torch.full_like(lo, 0.5))


def test_parameter_counts_match_reference(speed_model):
    trainable = speed_model.parameter_breakdown()
    assert trainable == {"encoder": 2_154_816, "dspp": 281_088, "decoder": 503_313, "pre_head": 0,
                         "total": 2_658_129}
    keras = speed_model.parameter_breakdown(include_bn_statistics=True)  # Keras "total params"
    assert (keras["encoder"], keras["dspp"], keras["decoder"], keras["total"]) == (2_168_000, 281_088, 503_313,
                                                                                   2_671_313)
    assert count_bn_statistics(speed_model) == 13_184
    # per layer, as in the paper's Table 1 (Keras counts: BN with γ, β, mean, var)
    enc = speed_model.encoder
    with_stats = [sum(p.numel() for p in m.parameters()) + count_bn_statistics(m)
                  for m in (enc.stem, *enc.blocks, enc.dspp, enc.block12, enc.block13)]
    assert with_stats == [992, 2720, 9536, 18560, 35456, 69888, 136448, 270848, 281088, 1_065_984, 276_480]
    # DSPP: four separable 3×3 convs 512 → 128 with bias
    assert 4 * (9 * 512 + 512 * 128 + 128) == 281_088


def test_bn_eps_is_keras_and_all_bn_affine(speed_model):
    bns = [m for m in speed_model.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert len(bns) == 1 + 2 * 9 and all(m.eps == 1e-3 and m.affine for m in bns)


def test_speed_spp_parameter_count():
    model = create_model("speed_spp")
    b = model.parameter_breakdown()
    dspp = 4 * (9 * 512 * 128 + 128)
    # MDSPP with dense 3×3 convs: up2 (64 → 4·16, 2·(32 → 32)), up3 (32 → 4·8, 2·(16 → 16)), no bias
    mdspp_dense = 4 * 9 * 64 * 16 + 2 * 9 * 32 * 32 + 4 * 9 * 32 * 8 + 2 * 9 * 16 * 16
    mdspp_sep = 4 * (9 * 64 + 64 * 16) + 2 * (9 * 32 + 32 * 32) + 4 * (9 * 32 + 32 * 8) + 2 * (9 * 16 + 16 * 16)
    assert b["dspp"] == dspp == 2_359_808
    assert b["decoder"] == 503_313 - mdspp_sep + mdspp_dense == 560_433
    assert b["total"] == 2_658_129 - 281_088 + dspp - mdspp_sep + mdspp_dense == 4_793_969


def test_skips_are_raw_depthwise_outputs(speed_model):
    enc = speed_model.encoder
    captured = {}
    hooks = [enc.blocks[i].dw.register_forward_hook(lambda m, inp, out, i=i: captured.__setitem__(i, out))
             for i in (1, 3, 5)]
    try:
        with torch.no_grad():
            _, skips = enc(torch.randn(1, 3, 192, 256))
    finally:
        for h in hooks:
            h.remove()
    assert [tuple(s.shape[1:]) for s in skips] == [(64, 48, 64), (128, 24, 32), (256, 12, 16)]
    for s, i in zip(skips, (1, 3, 5)):
        assert torch.equal(s, captured[i])


def test_macs_match_reference(speed_model):
    assert abs(count_macs(speed_model, (192, 256)) / 0.417e9 - 1) < 0.005


def test_keras_initialisation(speed_model):
    for m in speed_model.modules():
        if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
            rf = m.weight[0, 0].numel()
            bound = math.sqrt(6.0 / (m.weight.shape[0] * rf + m.weight.shape[1] * rf))
            assert m.weight.abs().max() <= bound + 1e-7
            if m.bias is not None:
                assert torch.count_nonzero(m.bias) == 0


def test_simam_adds_alpha_only_and_is_identity_at_eval():
    torch.manual_seed(0)
    with_simam = create_model("speed_96x128", refine=["simam"]).eval()
    plain = create_model("speed_96x128").eval()
    added = sum(p.numel() for p in with_simam.parameters()) - sum(p.numel() for p in plain.parameters())
    assert added == with_simam.decoder.out_channels == 16
    state = {k: v for k, v in with_simam.state_dict().items() if k != "pre_head.alpha"}
    plain.load_state_dict(state, strict=True)
    x = torch.rand(2, 3, 96, 128)
    with torch.no_grad():
        assert torch.equal(with_simam(x), plain(x))


def test_backward_gives_finite_grads_everywhere():
    torch.manual_seed(0)
    model = create_model("speed_96x128", refine=["simam"]).train()
    depth = model(torch.rand(2, 3, 96, 128))
    (depth - 2.0).abs().mean().backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
    assert model.decoder.head.weight.grad.abs().sum() > 0 and model.encoder.stem.conv.weight.grad.abs().sum() > 0


def test_96x128_variant_output_and_pools():
    torch.manual_seed(0)
    model = create_model("speed_96x128").eval()
    assert model.parameter_breakdown()["total"] == 2_658_129
    with torch.no_grad():
        y = model(torch.rand(1, 3, 96, 128))
    assert y.shape == (1, 1, 24, 32)
    assert pyramid_pool(torch.randn(1, 2, 6, 8), 8).shape == (1, 2, 6, 8)  # clamped kernel: no pooling


def test_width_variant():
    model = create_model("speed_050").eval()
    with torch.no_grad():
        y = model(torch.rand(1, 3, 192, 256))
    assert y.shape == (1, 1, 48, 64)
    assert model.encoder.out_channels == 128 and model.dspp.branch_channels == 64
    assert model.parameter_breakdown()["total"] == 683_177  # as docs/MODELS.md states


def test_list_config_accepted():
    model = create_model("speed", input_size=[96, 128], refine=["simam"])
    assert model.input_size == (96, 128) and model.refine == ("simam",)


def test_bad_input_errors():
    with pytest.raises(ValueError, match="divisible by 32"):
        create_model("speed", input_size=(100, 256))
    with pytest.raises(ValueError, match="pyramid_conv"):
        create_model("speed", pyramid_conv="dense")
    with pytest.raises(ValueError, match="width"):
        create_model("speed", width=0.0)
    model = create_model("speed_96x128")
    with pytest.raises(ValueError, match=r"image must have H and W divisible by 32.*100×128"):
        model(torch.rand(1, 3, 100, 128))
    with pytest.raises(ValueError, match=r"\[B,3,H,W\]"):
        model(torch.rand(1, 1, 96, 128))


def test_onnx_export_matches_eager(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    torch.manual_seed(0)
    model = create_model("speed_96x128").eval()
    with torch.no_grad():
        model.decoder.head.bias.fill_(0.3)
    x = torch.rand(1, 3, 96, 128)
    path = tmp_path / "speed.onnx"
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (x,), str(path), dynamo=False, input_names=["image"], output_names=["depth"])
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x2 = torch.rand(1, 3, 96, 128)
    out = sess.run(None, {"image": x2.numpy()})[0]
    with torch.no_grad():
        ref = model(x2).numpy()
    assert out.shape == (1, 1, 24, 32)
    assert abs(out - ref).max() < 1e-4
