"""EMTNet: shapes, parameter budget, MoSA branch sharing, MTB without LayerNorm, the SA ablation's attention
against a manual softmax(QKᵀ/√d)V, Ghost and SE blocks, range, gradients, ONNX export."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from rtdepth.models import count_parameters, create_model
from rtdepth.models.emtnet import (
    EMTNet,
    GhostModule,
    MobileTransformerBlock,
    MoSA,
    MultiHeadSelfAttention,
    SqueezeExcite,
    _from_tokens,
    _to_tokens,
)

TINY = dict(widths=(8, 16, 32, 64), depths=(1, 1, 2, 1), decoder_width=16, input_size=(64, 96))


@pytest.fixture(scope="module")
def emt() -> EMTNet:
    torch.manual_seed(0)
    return create_model("emtnet", input_size=(64, 96)).eval()


def test_emtnet_parameters_within_10_percent_of_paper(emt):
    n = count_parameters(emt)
    assert abs(n - 16.3e6) / 16.3e6 < 0.10
    assert n == 16_721_365  # the documented widths (40, 80, 160, 320), decoder 128


def test_emtnet_sa_parameter_difference_matches_formula(emt):
    # per MTB: SA has 4 linears (4C² + 4C); MoSA has F^v (C² + 2C BN), DW (9C + 2C), Ghost C→C (C²/2 + 6.5C)
    sa = create_model("emtnet_sa", input_size=(64, 96))
    expected = sum(n * ((4 * c * c + 4 * c) - (1.5 * c * c + 19.5 * c)) for c, n in ((160, 12), (320, 6)))
    assert count_parameters(sa) - count_parameters(emt) == int(expected)


@pytest.mark.parametrize("size", [(64, 96), (96, 128)])
def test_output_at_quarter_resolution_and_in_range(emt, size):
    x = torch.rand(2, 3, *size)
    with torch.no_grad():
        d = emt(x)
    assert d.shape == (2, 1, size[0] // 4, size[1] // 4)
    assert emt.output_stride == 4
    assert torch.isfinite(d).all()
    assert d.min() >= emt.min_depth and d.max() <= emt.max_depth


def test_native_configs():
    m = create_model("emtnet_s")
    assert m.input_size == (192, 640) and (m.min_depth, m.max_depth) == (1e-3, 80.0)
    assert count_parameters(m) == 5_732_461  # as docs/MODELS.md and the module docstring state
    assert create_model("emtnet").input_size == (320, 1056)  # the paper's KITTI crop


def test_stage_resolutions_and_widths(emt):
    with torch.no_grad():
        feats = emt.encode(torch.rand(1, 3, 64, 96))
    assert [tuple(f.shape[1:]) for f in feats] == [(40, 16, 24), (80, 8, 12), (160, 4, 6), (320, 2, 3)]
    kinds = [{type(b).__name__ for b in s} for s in emt.stages]
    assert kinds == [{"LocalBlock"}, {"LocalBlock"}, {"MobileTransformerBlock"}, {"MobileTransformerBlock"}]
    assert [len(s) for s in emt.stages] == [4, 4, 12, 6]


def test_input_not_multiple_of_32_is_rejected(emt):
    with pytest.raises(ValueError, match="multiples of 32"):
        emt(torch.rand(1, 3, 64, 80))
    with pytest.raises(ValueError, match="input_size"):
        create_model("emtnet", input_size=(100, 96))
    with pytest.raises(ValueError, match="widths"):
        create_model("emtnet", widths=(8, 16, 32))
    with pytest.raises(ValueError, match="head_dim"):
        create_model("emtnet", widths=(8, 16, 40, 64))


def test_mosa_shares_q_k_v_through_one_projection():
    torch.manual_seed(0)
    mosa = MoSA(64, head_dim=32).eval()
    x = torch.randn(2, 64, 4, 5)
    with torch.no_grad():
        q, k, v = mosa.qkv(x)
        assert torch.equal(q, k) and torch.equal(k, v)
        y0 = mosa(x)
        mosa.v[0].weight.add_(0.1 * torch.randn_like(mosa.v[0].weight))  # perturb the shared projection
        q2, k2, v2 = mosa.qkv(x)
        y1 = mosa(x)
    for before, after in ((q, q2), (k, k2), (v, v2)):
        assert not torch.allclose(before, after)
    assert torch.equal(q2, k2) and torch.equal(k2, v2)
    assert not torch.allclose(y0, y1)
    # exactly one C×C projection feeds the attention (the other weights are depthwise or the Ghost output)
    full = [n for n, p in mosa.named_parameters() if p.ndim == 4 and p.shape[:2] == (64, 64)]
    assert full == ["v.0.weight"]


def test_mosa_equals_manual_formula():
    torch.manual_seed(1)
    mosa = MoSA(64, head_dim=16).eval()
    x = torch.randn(2, 64, 3, 4)
    with torch.no_grad():
        vmap = mosa.v(x)                                  # [B, C, H, W]
        heads = []
        for h in range(4):                                # Eq. 6 per head, tokens [B, HW, d]
            vh = vmap[:, 16 * h:16 * (h + 1)].flatten(2).transpose(1, 2)
            a = torch.softmax(vh @ vh.transpose(1, 2) / math.sqrt(16), dim=-1) @ vh
            heads.append(a.transpose(1, 2).reshape(2, 16, 3, 4))
        expected = mosa.proj(torch.cat(heads, 1) + mosa.dw(vmap))
        assert torch.allclose(mosa(x), expected, atol=1e-5)


def test_multi_head_self_attention_equals_manual_softmax():
    torch.manual_seed(2)
    sa = MultiHeadSelfAttention(64, head_dim=16).eval()
    x = torch.randn(2, 64, 3, 5)
    t = x.flatten(2).transpose(1, 2)                      # [B, N, C]
    q, k, v = (t @ lin.weight.T + lin.bias for lin in (sa.q, sa.k, sa.v))
    out = torch.empty_like(t)
    for h in range(4):
        s = slice(16 * h, 16 * (h + 1))
        att = torch.softmax(q[..., s] @ k[..., s].transpose(1, 2) / 4.0, dim=-1)
        out[..., s] = att @ v[..., s]
    expected = (out @ sa.proj.weight.T + sa.proj.bias).transpose(1, 2).reshape(2, 64, 3, 5)
    with torch.no_grad():
        assert torch.allclose(sa(x), expected, atol=1e-5)
    # three separate projections: perturbing Q changes Q only
    with torch.no_grad():
        k0, v0 = sa.qkv(x)[1:]
        sa.q.weight.add_(0.5)
        _, k1, v1 = sa.qkv(x)
    assert torch.equal(k0, k1) and torch.equal(v0, v1)


def test_no_layernorm_in_any_mtb():
    for name in ("emtnet", "emtnet_sa"):
        m = create_model(name, **TINY)
        mtbs = [b for b in m.modules() if isinstance(b, MobileTransformerBlock)]
        assert len(mtbs) == 3
        for b in mtbs:
            norms = {type(mod) for mod in b.modules() if "Norm" in type(mod).__name__}
            assert norms == {nn.BatchNorm2d}, norms
        assert isinstance(mtbs[0].attn, MoSA if name == "emtnet" else MultiHeadSelfAttention)


@pytest.mark.parametrize("cin,cout", [(16, 24), (16, 7), (5, 2)])
def test_ghost_module_channels_and_halves(cin, cout):
    torch.manual_seed(3)
    g = GhostModule(cin, cout).eval()
    x = torch.randn(2, cin, 6, 5)
    with torch.no_grad():
        y = g(x)
        p = g.primary(x)
        c = g.cheap(p)
    init = math.ceil(cout / 2)
    assert y.shape == (2, cout, 6, 5) and p.shape[1] == init
    assert g.cheap[0].groups == init  # the cheap operation is depthwise
    assert torch.equal(y[:, : cout - init], c[:, : cout - init])  # Eq. 7: [DWConv(P), P]
    assert torch.equal(y[:, cout - init:], p)


def test_se_gate_in_open_unit_interval():
    torch.manual_seed(4)
    se = SqueezeExcite(32)
    assert se.reduce.out_channels == 8  # squeeze to C/4
    x = 3 * torch.randn(4, 32, 5, 5)
    g = se.gate(x)
    assert g.shape == (4, 32, 1, 1)
    assert (g > 0).all() and (g < 1).all()
    assert torch.allclose(se(x), x * g)


def test_tokens_round_trip():
    x = torch.randn(2, 64, 3, 5)
    t = _to_tokens(x, 4)
    assert t.shape == (2, 4, 15, 16)
    assert torch.equal(t[1, 2, 7], x[1, 32:48].flatten(1)[:, 7])  # token 7 of head 2 = pixel 7's channels
    assert torch.equal(_from_tokens(t, 3, 5), x)


@pytest.mark.parametrize("name", ["emtnet", "emtnet_sa"])
def test_backward_finite(name):
    torch.manual_seed(5)
    m = create_model(name, **TINY).train()
    d = m(torch.rand(2, 3, 64, 96))
    d.log().mean().backward()
    grads = [p.grad for p in m.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(int(g.abs().sum() > 0) for g in grads) > 0.9 * len(grads)


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::torch.jit.TracerWarning")
def test_onnx_export_matches_pytorch(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    torch.manual_seed(6)
    m = create_model("emtnet", **TINY).eval()
    x = torch.rand(1, 3, 64, 96)
    path = tmp_path / "emtnet.onnx"
    torch.onnx.export(m, (x,), str(path), dynamo=False, input_names=["image"], output_names=["depth"])
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    out = sess.run(None, {"image": x.numpy()})[0]
    with torch.no_grad():
        ref = m(x).numpy()
    assert out.shape == (1, 1, 16, 24)
    assert abs(out - ref).max() < 1e-4
