"""Generic model tests (timm style): parametrized over ``list_models()``, so every registered model — the real-time
networks and the foundation experts — is covered, plus a tiny model defined here that is registered only while a
test runs. Also: the RASE-Net plug-ins themselves (SEU against a per-pixel loop over Eqs. 6–8, NoEffectSimAM) and
the ONNX node count with and without NoEffectSimAM.

Test inputs: a real-time model runs at its native size when that is at most 256×256 pixels, else at 64×128
(sides multiples of 32; the KITTI-shaped EMTNet and MonoDepth). Experts (built from tiny random configurations,
offline) run on a 48×64 image with a reduced processor size, so that each test stays well under a second.
"""

from __future__ import annotations

import copy
import inspect
import io
import json
import math
import warnings

import numpy as np
import pytest
import torch
from torch import nn

from rtdepth.models import DepthModel, create_model, list_models, load_model, model_tags
from rtdepth.models import registry
from rtdepth.models.refine import SEU, NoEffectSimAM, seu, simam_attention

TINY = "tiny_test_net"


class TinyNet(DepthModel):
    """A small real depth network: conv stem at stride 2, NoEffectSimAM slot, 3×3 head."""

    def __init__(self, width: int = 8, refine=(), seu_tau: float = 0.5, seu_beta: float = 0.3) -> None:
        super().__init__(input_size=(64, 64), output_stride=2, min_depth=0.1, max_depth=10.0, refine=refine,
                         seu_tau=seu_tau, seu_beta=seu_beta)
        self.stem = nn.Sequential(nn.Conv2d(3, width, 3, 2, 1), nn.BatchNorm2d(width), nn.ReLU(),
                                  nn.Conv2d(width, width, 3, 1, 1), nn.ReLU())
        self.init_pre_head(width)
        self.head = nn.Conv2d(width, 1, 3, 1, 1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pre_head(self.stem(x)))


def tiny_test_net(width: int = 8, refine=(), seu_tau: float = 0.5, seu_beta: float = 0.3) -> TinyNet:
    return TinyNet(width, refine, seu_tau, seu_beta)


@pytest.fixture(autouse=True)
def _tiny_registered(monkeypatch):
    monkeypatch.setitem(registry._ENTRY_POINTS, TINY, tiny_test_net)
    monkeypatch.setitem(registry._TAGS, TINY, {"realtime"})


def _experts_deduplicated() -> set[str]:
    """Experts whose tiny test configuration repeats another's (DA-V2 base/large = small at tiny size)."""
    try:
        from experts_fixtures import tiny_hf_config
        from rtdepth.models.experts import VARIANTS
    except ImportError:
        return set()
    seen, dup = set(), set()
    for name in sorted(VARIANTS, key=lambda n: (not n.endswith("small"), n)):
        key = json.dumps([VARIANTS[name].output_kind, tiny_hf_config(name)], sort_keys=True)
        (dup if key in seen else seen).add(name if key in seen else key)
    return dup


_DUPLICATES = _experts_deduplicated()
ALL = [pytest.param(n, marks=pytest.mark.slow) if n in _DUPLICATES else n for n in list_models()] + [TINY]
REALTIME = list_models(tag="realtime") + [TINY]
EXPERT_PREPROCESS = {"depth_anything": {"height": 70, "width": 70}, "zoedepth": {"height": 64, "width": 96}}


def _is_expert(name: str) -> bool:
    return name != TINY and "expert" in model_tags(name)


def build(name: str, **cfg) -> DepthModel:
    """A fresh copy of model ``name`` with fixed random weights (experts: tiny random configuration, small
    processor size); built once per configuration, since initialising the larger networks dominates test time."""
    if cfg:
        return _build(name, **cfg)
    if name not in _BUILT:
        _BUILT[name] = _build(name)
    model = copy.deepcopy(_BUILT[name])
    model.model_name, model.model_config = _BUILT[name].model_name, dict(_BUILT[name].model_config)
    return model


_BUILT: dict[str, DepthModel] = {}
_REF: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}


def reference(name: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``(x, model(x))`` in eval mode for the default configuration of ``name`` on its standard test input."""
    if name not in _REF:
        model = build(name).eval()
        x = _input(model)
        with torch.no_grad():
            _REF[name] = (x, model(x))
    return _REF[name]


def _build(name: str, **cfg) -> DepthModel:
    torch.manual_seed(0)
    if _is_expert(name):
        pytest.importorskip("transformers", reason="experts need transformers (rtdepth[hf])")
        from experts_fixtures import tiny_hf_config
        from rtdepth.models.experts import VARIANTS

        v = VARIANTS[name]
        prep = EXPERT_PREPROCESS.get(v.family, {"height": 64, "width": 64} if v.arch == "large" else None)
        return create_model(name, weights=None, hf_config=tiny_hf_config(name), preprocess=prep, **cfg)
    return create_model(name, **cfg)


def test_size(model: DepthModel) -> tuple[int, int]:
    if _is_expert(model.model_name):
        return 48, 64
    H, W = model.input_size
    if H * W <= 256 * 256:
        return H, W
    return 64, 128


test_size.__test__ = False  # a helper, not a test


def _input(model: DepthModel, batch: int = 2, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(batch, 3, *test_size(model), generator=g)


def _check_range(model: DepthModel, out: torch.Tensor) -> None:
    assert torch.isfinite(out).all()
    if model.output_kind == "metric":
        assert out.min() >= model.min_depth > 0 and out.max() <= model.max_depth
    else:
        assert out.min() >= 0


@pytest.mark.parametrize("name", ALL)
def test_forward_shape_and_range(name):
    model = build(name)
    x, out = reference(name)
    H, W = x.shape[-2:]
    s = model.output_stride
    assert out.shape == (2, 1, H // s, W // s)
    assert H % s == 0 and W % s == 0
    _check_range(model, out)
    assert model.output_kind in ("metric", "relative_inverse")


@pytest.mark.parametrize("name", ALL)
def test_backward_gives_finite_gradients(name):
    model = build(name).train()
    out = model(_input(model))
    out.mean().backward()
    params = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    missing = [n for n, p in params if p.grad is None]
    for n, p in params:
        if p.grad is not None:
            assert torch.isfinite(p.grad).all(), n
    if _is_expert(name):
        missing = _expected_unused_expert_parameters(name, missing)
    assert not missing, f"parameters without gradient (unused in forward?): {missing[:10]}"
    assert any(p.grad.abs().sum() > 0 for _, p in params if p.grad is not None)


#: parameters of the transformers models that a depth forward never reaches, by family, with the reason
_UNUSED_BY_DEPTH = {
    # DPT-style fusion (every family): the deepest fusion block has no skip feature, so its first residual
    # unit is never called (the reference DPT's refinenet4.resConfUnit1 likewise)
    "*": r"hf\.neck\.fusion_stage\.layers\.0\.residual_layer1\.",
    # DINOv2's mask token replaces masked patches in self-supervised pre-training only
    "depth_anything": r"hf\.backbone\.embeddings\.mask_token$",
    # the ViT's final LayerNorm: the DPT neck reads intermediate layers, not the last normalised one
    "dpt": r"hf\.dpt\.layernorm\.",
}
# ZoeDepth-NK: the domain classifier (its argmax routing is not differentiable), the relative-depth output that
# the multi-domain head does not read, and every head of the domain the batch was not routed to
_ZOE_NK_UNUSED = r"hf\.(relative_head\.conv3|metric_head\.(patch_transformer|mlp_classifier))\."
_ZOE_NK_DOMAIN = r"hf\.metric_head\.(seed_bin_regressors|attractors|conditional_log_binomial)\.(\w+)\."


def _expected_unused_expert_parameters(name: str, missing: list[str]) -> list[str]:
    """The parameters in ``missing`` that should have had a gradient: ``missing`` without the ones a depth forward
    cannot reach (:data:`_UNUSED_BY_DEPTH`, ZoeDepth-NK's routing), each of which must really be missing."""
    import re

    from rtdepth.models.experts import VARIANTS

    family = VARIANTS[name].family
    patterns = [_UNUSED_BY_DEPTH["*"]] + ([_UNUSED_BY_DEPTH[family]] if family in _UNUSED_BY_DEPTH else [])
    if name == "zoedepth_nyu_kitti":
        patterns.append(_ZOE_NK_UNUSED)
        domains = {m.group(2) for n in missing if (m := re.match(_ZOE_NK_DOMAIN, n))}
        assert len(domains) == 1, f"exactly one domain's heads go without gradient, got {sorted(domains)}"
        patterns.append(_ZOE_NK_DOMAIN.replace(r"(\w+)", re.escape(domains.pop())))
    for pattern in patterns:  # each exception names parameters that exist and really get no gradient
        assert any(re.match(pattern, n) for n in missing), f"{pattern} matched nothing: the exception is stale"
    return [n for n in missing if not any(re.match(pattern, n) for pattern in patterns)]


@pytest.mark.parametrize("name", ALL)
def test_save_load_round_trip_is_bit_exact(name, tmp_path):
    model = build(name).eval()
    x, ref = reference(name)
    model.save_pretrained(tmp_path / "m")
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    assert cfg["rtdepth_model"] == name
    loaded = load_model(tmp_path / "m")
    assert type(loaded) is type(model) and not loaded.training
    with torch.no_grad():
        assert torch.equal(loaded(x), ref)


@pytest.mark.parametrize("name", ALL)
def test_predict_returns_the_input_size(name):
    model = build(name)
    H, W = test_size(model)
    if (H, W) != model.input_size and not _is_expert(name):  # a heavy native size: the same model, smaller
        assert "input_size" in inspect.signature(registry._ENTRY_POINTS[name]).parameters
        model = build(name, input_size=(H, W))
        assert model.input_size == (H, W)
    img = torch.rand(3, H + 6, W - 10)  # an off-size image: predict resizes in and out
    out = model.predict(img)
    assert out.shape == (1, 1, H + 6, W - 10)
    _check_range(model, out)
    assert model.training  # predict restores the mode


@pytest.mark.parametrize("name", ALL)
def test_bad_folder_and_foreign_config_give_clear_errors(name, tmp_path):
    with pytest.raises(FileNotFoundError, match="not a model folder"):
        load_model(tmp_path / "nowhere")
    model = build(name)
    model.save_pretrained(tmp_path / "m")
    cfg_path = tmp_path / "m" / "config.json"
    cfg = json.loads(cfg_path.read_text())
    # the weights of `name` under the config of another model
    foreign = ({"rtdepth_model": TINY, "format_version": 1, "config": {}} if name != TINY else
               {"rtdepth_model": TINY, "format_version": 1, "config": {"width": 16}})
    cfg_path.write_text(json.dumps(foreign))
    with pytest.raises(ValueError, match="weights do not fit model"):
        load_model(tmp_path / "m")
    cfg_path.write_text(json.dumps({**cfg, "config": {**cfg["config"], "no_such_option": 1}}))
    with pytest.raises(ValueError, match=r"has no option\(s\) \['no_such_option'\]"):
        load_model(tmp_path / "m")
    cfg_path.write_text(json.dumps({**cfg, "rtdepth_model": "no_such_model"}))
    with pytest.raises(ValueError, match="'no_such_model' is not registered"):
        load_model(tmp_path / "m")
    (tmp_path / "m" / "model.safetensors").unlink()
    cfg_path.write_text(json.dumps(cfg))
    with pytest.raises(FileNotFoundError, match="missing weights"):
        load_model(tmp_path / "m")


# --- refine plug-ins on every model ------------------------------------------------------------------------

@pytest.mark.parametrize("name", REALTIME)
def test_simam_is_identity_at_eval_and_trains(name):
    with_simam = build(name, refine=["simam"])
    assert isinstance(with_simam.pre_head, NoEffectSimAM), "the model must call init_pre_head(channels)"
    missing, unexpected = with_simam.load_state_dict(build(name).state_dict(), strict=False)
    assert missing == ["pre_head.alpha"] and unexpected == []
    x, ref = reference(name)  # the same weights without NoEffectSimAM
    with torch.no_grad():
        assert torch.equal(with_simam.eval()(x), ref)
    with_simam.train()
    with_simam(x).mean().backward()
    g = with_simam.pre_head.alpha.grad
    assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0, \
        "the model must pass its head input through self.pre_head"


@pytest.mark.parametrize("name", ALL)
def test_seu_changes_the_output_as_refine_seu(name):
    base = build(name)
    refined = build(name, refine=["seu"]).eval()  # the paper's τ = 0.5, β = 0.3
    refined.load_state_dict(base.state_dict())
    x, d0 = reference(name)
    with torch.no_grad():
        d1 = refined(x)
    if base.output_kind == "metric":
        expected = seu(d0, tau=0.5, beta=0.3).clamp(base.min_depth, base.max_depth)
    else:  # relative inverse depth: SEU in depth order (experts.py)
        expected = -seu(-d0, tau=0.5, beta=0.3)
    assert torch.equal(d1, expected)
    assert not torch.equal(d1, d0)


# --- the plug-ins against independent implementations -------------------------------------------------------

def seu_loop(depth: np.ndarray, tau: float, beta: float, beta_mode: str) -> np.ndarray:
    """Eqs. 6–8 pixel by pixel: N = (D − min)/(max − min), F = 1 − N, M = 1[F > τ], D̂ = D − β'·M·(1 − F),
    with β' = β·(max − min) ("relative") or β ("absolute")."""
    lo, hi = depth.min(), depth.max()
    rng = max(hi - lo, 1e-6)
    out = depth.copy()
    for i in range(depth.shape[0]):
        for j in range(depth.shape[1]):
            f = 1.0 - (depth[i, j] - lo) / rng
            m = 1.0 if f > tau else 0.0
            scale = beta * rng if beta_mode == "relative" else beta
            out[i, j] = depth[i, j] - scale * m * (1.0 - f)
    return out


@pytest.mark.parametrize("beta_mode", ["relative", "absolute"])
def test_seu_equals_a_per_pixel_loop(beta_mode):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 12.0, (2, 1, 7, 9))
    got = seu(torch.from_numpy(depth), tau=0.5, beta=0.3, beta_mode=beta_mode).numpy()
    for b in range(2):  # min and max are per image
        np.testing.assert_allclose(got[b, 0], seu_loop(depth[b, 0], 0.5, 0.3, beta_mode), rtol=0, atol=1e-12)
    single = seu(torch.from_numpy(depth[0, 0]), tau=0.3, beta=0.5, beta_mode=beta_mode).numpy()  # [H,W] input
    np.testing.assert_allclose(single, seu_loop(depth[0, 0], 0.3, 0.5, beta_mode), rtol=0, atol=1e-12)
    # by hand: D = [1, 2, 3] → N = [0, .5, 1], F = [1, .5, 0], M = [1, 0, 0] → D̂ = D (1 − F = 0 where M = 1)
    d = torch.tensor([[1.0, 2.0, 3.0], [1.5, 2.5, 3.0]])  # N(1.5) = .25: F = .75 → D̂ = 1.5 − .3·2·.25 = 1.35
    assert torch.allclose(SEU(0.5, 0.3)(d), torch.tensor([[1.0, 2.0, 3.0], [1.35, 2.5, 3.0]]))


def simam_loop(x: np.ndarray, lam: float = 1e-4) -> np.ndarray:
    """SimAM per channel, position by position: y = d/(4(Σd/(HW−1) + λ)) + 0.5, out = x·σ(y)."""
    out = np.empty_like(x)
    B, C, H, W = x.shape
    for b in range(B):
        for c in range(C):
            mu = x[b, c].mean()
            dsum = sum((x[b, c, i, j] - mu) ** 2 for i in range(H) for j in range(W))
            for i in range(H):
                for j in range(W):
                    y = (x[b, c, i, j] - mu) ** 2 / (4 * (dsum / (H * W - 1) + lam)) + 0.5
                    out[b, c, i, j] = x[b, c, i, j] / (1 + math.exp(-y))
    return out


def test_noeffect_simam():
    m = NoEffectSimAM(4)
    assert m.alpha.shape == (1, 4, 1, 1) and torch.all(m.alpha == 1e-6)
    x = torch.randn(2, 4, 5, 6, dtype=torch.float64)
    np.testing.assert_allclose(simam_attention(x).numpy(), simam_loop(x.numpy()), rtol=1e-12, atol=1e-12)
    m.eval()
    assert m(x) is x  # identity at inference: no computation at all
    m.train().double()
    y = m(x)
    expected = (1 - 1e-6) * x + 1e-6 * simam_attention(x)
    torch.testing.assert_close(y, expected, rtol=0, atol=1e-14)
    assert not torch.equal(y, x)
    (y * torch.randn_like(y)).sum().backward()
    assert m.alpha.grad is not None and torch.all(m.alpha.grad != 0)


def _onnx_nodes(model: DepthModel, size: tuple[int, int]) -> list[str]:
    onnx = pytest.importorskip("onnx", reason="onnx is not installed (rtdepth[onnx])")
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model.eval(), (torch.rand(1, 3, *size),), buf, dynamo=False)
    return [n.op_type for n in onnx.load_from_string(buf.getvalue()).graph.node]


@pytest.mark.parametrize("name", [TINY] + list_models("speed", tag="realtime"))
def test_simam_adds_no_onnx_nodes(name):
    size = (64, 64) if name == TINY else (192, 256)
    plain = _onnx_nodes(build(name), size)
    with_simam = _onnx_nodes(build(name, refine=["simam"]), size)
    assert len(with_simam) == len(plain) and with_simam == plain
    # the export really contains the network (and SEU would add nodes: the comparison is not vacuous)
    assert "Conv" in plain
    if name == TINY:
        assert len(_onnx_nodes(build(name, refine=["seu"]), size)) > len(plain)


def test_shared_input_checks_name_the_model_and_the_problem():
    from rtdepth.models import resize_depth
    from rtdepth.models.refine import check_refine

    # input_multiple: one rule, checked on input_size at construction and on every forward input
    for name in ("speed", "fastdepth", "emtnet_s", "monodepth"):
        assert create_model(name).input_multiple == 32
    with pytest.raises(ValueError, match=r"MonoDepth: input_size must have H and W divisible by 32.*96×100"):
        create_model("monodepth", input_size=(96, 100))
    with pytest.raises(ValueError, match=r"speed: input_size \(H, W\) must be 2 integers >= 1, got \(96\.5, 128\)"):
        create_model("speed", input_size=(96.5, 128))  # int() would silently truncate to 96
    assert create_model("speed", input_size=(96.0, 128.0)).input_size == (96, 128)
    # predict resizes first, so an odd-sized image is fine there (the rule applies to the resized input)
    model = create_model("speed_96x128").eval()
    assert model.predict(torch.rand(1, 3, 50, 70)).shape == (1, 1, 50, 70)
    # the one depth resize refuses what it cannot resize
    with pytest.raises(ValueError, match=r"resize_depth: depth must be a \[B,C,h,w\] tensor, got \(4, 5\)"):
        resize_depth(torch.rand(4, 5), (8, 10))
    with pytest.raises(ValueError, match=r"resize_depth: size \(H, W\) must be 2 integers >= 1"):
        resize_depth(torch.rand(1, 1, 4, 5), (0, 10))
    # refine: a single name is one plug-in (a YAML override `refine=seu` gives a string), not three letters
    assert check_refine("seu") == ("seu",) and check_refine(["simam", "seu"]) == ("simam", "seu")
    assert build(TINY, refine="seu").refine == ("seu",)
    with pytest.raises(ValueError, match=r"unknown refine plug-in\(s\) \['sue'\]"):
        check_refine("sue")
    with pytest.raises(ValueError, match="beta_mode must be 'relative' or 'absolute'"):
        SEU(beta_mode="metres")


# --- the `rtdepth models` command ---------------------------------------------------------------------------

def test_models_command_table_and_json(tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app
    from rtdepth.models import count_macs, count_parameters

    out = tmp_path / "models.json"
    res = CliRunner().invoke(app, ["models", "tiny_*", "--json", str(out)], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert TINY in res.output and "64x64" in res.output
    rows = json.loads(out.read_text())["models"]
    assert [r["name"] for r in rows] == [TINY]
    ref = build(TINY)
    r = rows[0]
    assert r["params"] == count_parameters(ref) == 8 * 27 + 8 + 16 + 8 * 72 + 8 + 72 + 1  # conv, BN, conv, head
    assert r["macs"] == count_macs(ref, (64, 64)) and r["macs"] > 0
    assert (r["input_size"], r["output_stride"], r["output_kind"]) == ("64x64", 2, "metric")
    assert (r["min_depth"], r["max_depth"], r["tags"]) == (0.1, 10.0, ["realtime"])
    res = CliRunner().invoke(app, ["models", "no_such_*"])
    assert res.exit_code == 1 and "no registered model matches" in res.output


def test_models_command_describes_experts_without_weights():
    pytest.importorskip("transformers", reason="experts need transformers (rtdepth[hf])")
    from rtdepth.cli.models import describe_model

    info = describe_model("depth_anything_v2_metric_outdoor_small", macs=False)
    assert info["params"] == 24_785_089 and info["output_kind"] == "metric" and info["max_depth"] == 80.0
    assert info["hub_id"] == "depth-anything/Depth-Anything-V2-Metric-Outdoor-Small-hf" and info["macs"] is None
    assert "random weights" in info["note"] and info["input_size"] == "518x518"
    nk = describe_model("zoedepth_nyu_kitti")  # data-dependent routing: cannot run on the meta device
    assert nk["macs"] is None and "--slow-macs" in nk["note"] and nk["params"] == 345_073_307


def test_documented_parameter_counts_are_the_models():
    """Every row of docs/MODELS.md's real-time table states the model's exact trainable parameter count."""
    import re
    from pathlib import Path

    from rtdepth.models import count_parameters

    doc = Path(__file__).resolve().parents[1] / "docs" / "MODELS.md"
    if not doc.is_file():
        pytest.skip("docs/MODELS.md is not in this checkout")
    rows = dict(re.findall(r"^\| `(\w+)` \|[^|]*\| ([\d,]+) \|", doc.read_text(), flags=re.M))
    assert {"speed", "speed_050", "emtnet_s", "emtnet"} <= set(rows)
    assert set(rows) <= set(list_models(tag="realtime"))
    for name, text in rows.items():
        try:
            with torch.device("meta"):  # shapes only: the count does not depend on weight values
                model = create_model(name)
        except Exception:  # a model whose construction needs real tensors
            model = create_model(name)
        assert count_parameters(model) == int(text.replace(",", "")), name



def test_variant_tables_register_the_builders_signature_with_the_rows_defaults():
    """register_variants: options = the builder's keyword arguments with the row's defaults; fixed ones hidden."""
    from rtdepth.models.registry import Variant, variant_entry_point

    fn = variant_entry_point("tiny_half", TinyNet, Variant("half width", defaults={"width": 4}, fixed={"seu_tau": 0.7}))
    params = inspect.signature(fn).parameters
    assert list(params) == ["width", "refine", "seu_beta"] and params["width"].default == 4
    assert fn.__name__ == "tiny_half" and fn.__doc__ == "half width"
    model = fn(refine=["seu"])
    assert model.stem[0].out_channels == 4 and model.post.tau == 0.7
    with pytest.raises(TypeError):
        fn(seu_tau=0.1)  # a fixed argument is not an option
    with pytest.raises(TypeError, match="has no argument"):
        variant_entry_point("bad", TinyNet, Variant("typo", defaults={"widht": 4}))
    with pytest.raises(ValueError, match=r"no option\(s\) \['pyramid_conv'\]"):
        create_model("speed_spp", pyramid_conv="separable")  # speed_spp fixes its pyramid convs
