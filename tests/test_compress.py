"""Compression: scheme parsing, magnitude pruning (exact counts, magnitude order, fixed masks), sparse storage
(exact round trip, smaller file), structured pruning of SPEED (concat / depthwise / DSPP handled, parameters
and MACs shrink, channel plan round trip), FP16 and INT8 artifacts (size, QDQ, per-channel scales, closeness to
fp32), combinations, the artifact's records, and the command line.

The model is a small SPEED (width 0.5, 64×64 input) whose head weights are rescaled so that its depth output
spreads over the range (a freshly initialised SPEED predicts ~5 m everywhere, which would make every
"close to fp32" check trivially true).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from torch import nn

from rtdepth.deploy.compress import (CompressReport, Finetune, SchemeError, Step, compress, format_scheme,
                                     parse_scheme)
from rtdepth.deploy.finetune import finetune_model
from rtdepth.deploy.prune import (apply_masks, channel_plan, load_pruned_model,
                                  load_sparse_model, magnitude_masks, magnitude_prune, prunable_weights,
                                  save_pruned_model, sparsity_schedule, structured_prune)
from rtdepth.deploy.quantize import head_nodes, load_onnx, run_onnx, weight_quant_axes
from rtdepth.deploy.sparse import (SparseFormatError, decode_sparse, encode_sparse, load_sparse_state,
                                   save_sparse_state)
from rtdepth.models import count_macs, count_parameters, create_model, load_model

SIZE = (64, 64)


# --- fixtures ------------------------------------------------------------------------------------------------
def _spread_head(model: nn.Module, images: torch.Tensor, logit_std: float = 1.5) -> None:
    """Rescale the head so that its logits have std ``logit_std`` on ``images`` (depth then spans the range)."""
    feats = {}
    handle = model.decoder.head.register_forward_hook(lambda m, i, o: feats.setdefault("z", o.detach()))
    with torch.no_grad():
        model(images)
        handle.remove()
        z = feats["z"]
        model.decoder.head.weight.mul_(logit_std / float(z.std()))
        model.decoder.head.bias.fill_(0.0)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    from rtdepth.data import load_dataset
    from rtdepth.data.synthetic import render_dataset

    root = tmp_path_factory.mktemp("compress_data") / "indoor"
    render_dataset(root, scene="indoor", sequences=2, frames=4, size=SIZE, seed=3, progress=False)
    ds = load_dataset("folder", str(root))
    return root, [ds[i] for i in range(len(ds))]


@pytest.fixture(scope="session")
def tiny_model(tiny_data, tmp_path_factory):
    torch.manual_seed(0)
    # the INT8 tolerances below were set for the sigmoid depth map (linear in metres); the default log-sigmoid
    # map turns a logit error δz into a relative depth error L·σ(1−σ)·δz, L = log(max/min), everywhere
    model = create_model("speed", input_size=SIZE, width=0.5, depth_map="sigmoid").eval()
    images = torch.stack([s["image"] for s in tiny_data[1]])
    _spread_head(model, images)
    folder = model.save_pretrained(tmp_path_factory.mktemp("compress_src") / "model")
    return model, folder


@pytest.fixture(scope="session")
def images(tiny_data):
    return torch.stack([s["image"] for s in tiny_data[1]])


@pytest.fixture(scope="session")
def artifacts(tiny_model, tiny_data, tmp_path_factory):
    """One compress run per scheme, shared by the tests (REL measured on the tiny dataset)."""
    _, folder = tiny_model
    root, _ = tiny_data
    base = tmp_path_factory.mktemp("artifacts")
    spec = f"folder:{root}"
    runs = {
        "fp32": dict(),
        "fp16": dict(),
        "fp16-torch": dict(format="torch"),
        "int8": dict(calib=spec, calib_samples=8),
        "prune:0.3": dict(format="torch"),
        "sprune:0.3": dict(),
        "prune:0.2+fp16": dict(format="torch"),
        "sprune:0.3+int8": dict(calib=spec, calib_samples=4),
    }
    out = {}
    for name, kw in runs.items():
        scheme = name.replace("-torch", "")
        out[name] = compress(str(folder), scheme, base / name.replace(":", "_"), eval_data=spec, **kw)
    return out


# --- scheme parsing ------------------------------------------------------------------------------------------
def test_parse_scheme_steps_and_canonical_text():
    assert parse_scheme("fp16") == [Step("fp16")]
    assert parse_scheme(" Prune:0.10 + FP16 ") == [Step("prune", ratio=0.1), Step("fp16")]
    assert parse_scheme("sprune:0.3+int8") == [Step("sprune", ratio=0.3), Step("int8")]
    assert parse_scheme("int8:percentile") == [Step("int8", method="percentile")]
    assert parse_scheme("sprune:0.25+prune:0.1+fp32") == [Step("sprune", 0.25), Step("prune", 0.1), Step("fp32")]
    for text in ("prune:0.1+fp16", "sprune:0.3+int8:entropy", "fp32", "prune:0.05"):
        assert format_scheme(parse_scheme(text)) == text
    assert format_scheme(parse_scheme("PRUNE:0.100+fp16")) == "prune:0.1+fp16"


@pytest.mark.parametrize("text, match", [
    ("", "empty scheme"),
    ("fp8", "unknown step 'fp8'"),
    ("prune", "'prune' needs a ratio"),
    ("prune:", "'prune:' needs a ratio"),
    ("prune:abc", "ratio 'abc' is not a number"),
    ("prune:1.5", "strictly between 0 and 1"),
    ("sprune:0", "strictly between 0 and 1"),
    ("prune:nan", "strictly between 0 and 1"),
    ("fp16:2", "fp16 takes no argument"),
    ("int8:kl", "calibration method must be one of"),
    ("fp16+int8", "both precision steps"),
    ("int8+prune:0.1", "comes after a precision step"),
    ("prune:0.1+prune:0.2", "'prune' appears more than once"),
    ("prune:0.1++fp16", "empty step"),
    ("fp16+", "empty step"),
])
def test_bad_schemes_are_named(text, match):
    with pytest.raises(SchemeError, match=match):
        parse_scheme(text)


def test_scheme_must_be_a_string():
    with pytest.raises(SchemeError, match="must be a string"):
        parse_scheme(0.1)  # type: ignore[arg-type]


# --- magnitude pruning ---------------------------------------------------------------------------------------
def _toy_weights(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"a.weight": torch.randn(8, 4, 3, 3, generator=g), "b.weight": 5 * torch.randn(16, 8, generator=g),
            "c.weight": 0.1 * torch.randn(3, 7, generator=g)}


def test_sparsity_schedule_is_cubic_and_ends_at_ratio():
    assert sparsity_schedule(0.1, 1) == [0.1]
    s = sparsity_schedule(0.1, 2)  # 0.1·(1 − 0.5³), then 0.1
    assert s[0] == pytest.approx(0.0875) and s[1] == 0.1
    s4 = sparsity_schedule(0.4, 4)
    assert all(a < b for a, b in zip(s4, s4[1:])) and s4[-1] == 0.4
    with pytest.raises(ValueError, match="steps"):
        sparsity_schedule(0.1, 0)
    with pytest.raises(ValueError, match="ratio"):
        sparsity_schedule(1.0, 3)


@pytest.mark.parametrize("ratio", [0.05, 0.1, 0.15, 0.5])
def test_layer_masks_prune_exact_count_by_magnitude(ratio):
    weights = _toy_weights()
    masks = magnitude_masks(weights, ratio, "layer")
    for name, w in weights.items():
        keep = masks[name]
        assert int((~keep).sum()) == round(ratio * w.numel())
        kept, pruned = w[keep].abs(), w[~keep].abs()
        assert float(kept.min()) >= float(pruned.max())  # every kept |w| ≥ every pruned |w|, per layer


def test_global_masks_prune_exact_count_over_all_layers():
    weights = _toy_weights()
    n = sum(w.numel() for w in weights.values())
    masks = magnitude_masks(weights, 0.3, "global")
    assert sum(int((~m).sum()) for m in masks.values()) == round(0.3 * n)
    kept = torch.cat([w[masks[k]].abs() for k, w in weights.items()])
    pruned = torch.cat([w[~masks[k]].abs() for k, w in weights.items()])
    assert float(kept.min()) >= float(pruned.max())
    # the small-magnitude layer c loses more than its share, the large one b less: the ranking is global
    assert float((~masks["c.weight"]).float().mean()) > 0.3 > float((~masks["b.weight"]).float().mean())


def test_masks_only_grow_along_the_schedule():
    weights = _toy_weights()
    masks = None
    for s in sparsity_schedule(0.5, 4):
        new = magnitude_masks(weights, s, "layer", masks)
        if masks is not None:
            for k in new:
                assert not bool((~masks[k] & new[k]).any())  # nothing pruned comes back
        masks = new
        apply_masks(weights, masks)
        # a pruned weight is +0.0 exactly
        assert all(bool((w[~masks[k]] == 0).all()) for k, w in weights.items())


def test_prunable_weights_are_conv_and_linear_kernels(tiny_model):
    model, _ = tiny_model
    names = prunable_weights(model)
    convs = [n for n, m in model.named_modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))]
    assert sorted(names) == sorted(f"{n}.weight" for n in convs)
    assert not any("bn" in n or n.endswith("bias") for n in names)


def test_magnitude_prune_keeps_mask_fixed_during_finetuning(tiny_model, tiny_data):
    model = create_model("speed", input_size=SIZE, width=0.5)
    model.load_state_dict(tiny_model[0].state_dict())
    before = {k: v.detach().clone() for k, v in prunable_weights(model).items()}
    spec = Finetune(data=tiny_data[1], steps=4, lr=1e-3, batch_size=4)
    res = magnitude_prune(model, 0.2, steps=2, finetune=spec)
    assert res.finetune_steps == 4 and len(res.losses) == 4 and all(math.isfinite(v) for v in res.losses)
    assert res.schedule == pytest.approx([0.2 * (1 - 0.5 ** 3), 0.2])
    after = prunable_weights(model)
    for name, w in after.items():  # the last fine-tuning ran after the last masking: zeros stayed zeros
        assert int((w == 0).sum()) == round(0.2 * w.numel()), name
    changed = sum(int(((w != before[k]) & (w != 0)).sum()) for k, w in after.items())
    assert changed > 0
    assert res.sparsity == pytest.approx(sum(round(0.2 * w.numel()) for w in after.values())
                                         / sum(w.numel() for w in after.values()))


def test_finetune_loop_leaves_masked_weights_zero(tiny_model, tiny_data):
    model = create_model("speed", input_size=SIZE, width=0.5)
    model.load_state_dict(tiny_model[0].state_dict())
    weights = prunable_weights(model)
    masks = magnitude_masks(weights, 0.5, "layer")
    apply_masks(weights, masks)
    losses = finetune_model(model, Finetune(data=tiny_data[1], steps=3, lr=1e-2), 3, masks=masks,
                            weights=weights)
    assert len(losses) == 3
    for k, w in weights.items():
        assert bool((w[~masks[k]] == 0).all())
        assert int((w[masks[k]] == 0).sum()) < masks[k].sum()


# --- sparse storage --------------------------------------------------------------------------------------------
def test_encode_sparse_by_hand():
    t = torch.tensor([0.0, 1.5, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0])
    mask, values = encode_sparse(t)
    assert mask.tolist() == [0b01001000, 0b10000000]  # bits of positions 1, 4 and 8 (MSB first)
    assert values.tolist() == [1.5, 2.0, 3.0]
    assert torch.equal(decode_sparse(mask, values, (3, 3)), t.reshape(3, 3))
    with pytest.raises(SparseFormatError, match="3 set bits but there are 2 values"):
        decode_sparse(mask, values[:2], (3, 3))
    with pytest.raises(SparseFormatError, match="mask must be uint8"):
        decode_sparse(mask, values, (5, 5))  # 25 elements need 4 mask bytes


def test_sparse_state_round_trip_is_exact_and_smaller(tmp_path):
    from safetensors.torch import save_file

    g = torch.Generator().manual_seed(1)
    w = torch.randn(64, 32, 3, 3, generator=g)
    w[torch.rand(w.shape, generator=g) < 0.6] = 0.0
    h = torch.randn(128, 64, generator=g).half()
    h[torch.rand(h.shape, generator=g) < 0.3] = 0.0
    state = {"conv.weight": w, "fc.weight": h, "dense.weight": torch.randn(10, 10, generator=g),  # no zeros
             "nearly.weight": torch.ones(100), "count": torch.arange(5)}
    state["nearly.weight"][:2] = 0.0  # 2 % zeros: sparse would be larger (≥ 1/32 needed for fp32)
    info = save_sparse_state(state, tmp_path / "w.sparse.safetensors", metadata={"note": "x"})
    back = load_sparse_state(tmp_path / "w.sparse.safetensors")
    assert set(back) == set(state)
    for k, v in state.items():
        assert back[k].dtype == v.dtype and torch.equal(back[k], v), k
    assert info["sparse_tensors"] == 2  # conv.weight and fc.weight only
    save_file(state, str(tmp_path / "dense.safetensors"))
    dense = (tmp_path / "dense.safetensors").stat().st_size
    assert info["file_bytes"] < dense
    # payload accounting by hand: conv 60 % zeros, fp32
    n, nnz = w.numel(), int(torch.count_nonzero(w))
    assert info["dense_bytes"] - info["sparse_bytes"] == (n * 4 - ((n + 7) // 8 + nnz * 4)) + \
        (h.numel() * 2 - ((h.numel() + 7) // 8 + int(torch.count_nonzero(h)) * 2))


def test_sparse_loader_rejects_other_files(tmp_path):
    from safetensors.torch import save_file

    save_file({"a": torch.zeros(3)}, str(tmp_path / "plain.safetensors"))
    with pytest.raises(SparseFormatError, match="not an rtdepth sparse weights file"):
        load_sparse_state(tmp_path / "plain.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"not a file")
    with pytest.raises(SparseFormatError, match="not a readable safetensors"):
        load_sparse_state(tmp_path / "junk.safetensors")


# --- structured pruning --------------------------------------------------------------------------------------------
def _conv_channels(model: nn.Module) -> dict[str, int]:
    return {n: m.out_channels for n, m in model.named_modules() if isinstance(m, nn.modules.conv._ConvNd)}


def test_structured_prune_speed_handles_concat_depthwise_and_dspp(tiny_model, images):
    model = create_model("speed", input_size=SIZE, width=0.5).eval()
    model.load_state_dict(tiny_model[0].state_dict())
    before = _conv_channels(model)
    res = structured_prune(model, 0.3)
    after = _conv_channels(model)
    assert res.params_after < 0.7 * res.params_before and res.params_after == count_parameters(model)
    assert res.macs_after < 0.75 * res.macs_before and res.macs_after == count_macs(model, SIZE)
    y = model(images)
    assert y.shape == (len(images), 1, 16, 16) and torch.isfinite(y).all()
    assert after["decoder.head"] == 1
    kept = {n: after[n] / before[n] for n in before if before[n] > 1}
    # every layer is pruned, none collapses: the transposed convs concatenated with raw depthwise skips, the
    # DSPP branches and their depthwise convs (tied to the concat of the encoder output) included
    assert all(0.4 <= k <= 0.9 for k in kept.values()), {n: round(k, 2) for n, k in kept.items()}
    for name in ("decoder.up1.up.conv", "encoder.dspp.branches.0.dw", "encoder.blocks.5.dw", "encoder.block12.dw"):
        assert kept[name] < 0.9, name
    # depthwise convs stay depthwise after pruning
    for n, m in model.named_modules():
        if isinstance(m, nn.Conv2d) and n.endswith("dw"):
            assert m.groups == m.in_channels == m.out_channels, n


def test_structured_prune_round_to_aligns_group_channels(tiny_model):
    model = create_model("speed", input_size=SIZE, width=0.5).eval()
    model.load_state_dict(tiny_model[0].state_dict())
    structured_prune(model, 0.3, round_to=8)
    ch = _conv_channels(model)
    for name in ("encoder.block12.pw", "encoder.block13.pw", "decoder.conv0"):  # layers outside concatenations
        assert ch[name] % 8 == 0 and ch[name] < {"encoder.block12.pw": 512, "encoder.block13.pw": 128,
                                                  "decoder.conv0": 128}[name], name


def test_structured_prune_with_refine_plugin_and_finetuning(tiny_data):
    torch.manual_seed(0)
    model = create_model("speed", input_size=SIZE, width=0.25, refine=["simam"]).eval()
    spec = Finetune(data=tiny_data[1], steps=2, lr=1e-4)
    res = structured_prune(model, 0.25, steps=2, finetune=spec)
    assert res.finetune_steps == 2 and res.params_after < res.params_before
    alpha = model.pre_head.alpha
    assert alpha.shape[1] == model.decoder.head.in_channels  # the plug-in's per-channel α follows the pruning
    assert model(torch.rand(1, 3, *SIZE)).shape == (1, 1, 16, 16)


def test_pruned_model_channel_plan_round_trip(tiny_model, images, tmp_path):
    model = create_model("speed", input_size=SIZE, width=0.5).eval()
    model.load_state_dict(tiny_model[0].state_dict())
    structured_prune(model, 0.3)
    save_pruned_model(model, tmp_path / "pruned")
    cfg = json.loads((tmp_path / "pruned" / "config.json").read_text())
    assert cfg["channel_plan"] == channel_plan(model)
    loaded = load_pruned_model(tmp_path / "pruned")
    with torch.no_grad():
        torch.testing.assert_close(loaded(images), model.eval()(images), rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="do not fit"):
        load_model(tmp_path / "pruned")  # the registry loader alone cannot: the shapes changed
    cfg["channel_plan"]["encoder.nope"] = {"out_channels": 3}
    (tmp_path / "pruned" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="'encoder.nope' does not exist"):
        load_pruned_model(tmp_path / "pruned")


# --- compress: artifacts -------------------------------------------------------------------------------------------
def _runtime_depth(report: CompressReport, images: torch.Tensor) -> torch.Tensor:
    from rtdepth.deploy import load_runtime

    with torch.no_grad():
        return load_runtime(report.out)(images)


def test_artifacts_record_scheme_source_and_calibration(artifacts, tiny_model, tiny_data):
    from rtdepth.deploy.artifact import read_artifact

    _, folder = tiny_model
    root, _ = tiny_data
    for name, rep in artifacts.items():
        info = read_artifact(rep.out)
        assert info.scheme == rep.scheme == format_scheme(parse_scheme(name.replace("-torch", "")))
        assert info.source_model == str(folder)
        assert info.precision == rep.precision
        assert info.extra["rel_before"] == pytest.approx(rep.rel_before)
        assert info.extra["rel_after"] == pytest.approx(rep.rel_after)
        assert info.extra["eval_data"] == f"folder:{root}"
        if "int8" in name:
            assert info.calibration["data"] == f"folder:{root}"
            assert info.calibration["method"] == "percentile"  # the default
            assert info.calibration["samples"] == (8 if name == "int8" else 4)
        else:
            assert info.calibration is None
    # REL before is the source model's, the same for every scheme
    assert len({round(r.rel_before, 9) for r in artifacts.values()}) == 1


def test_fp16_halves_size_and_stays_close(artifacts, tiny_model, images):
    model, _ = tiny_model
    fp32, fp16 = artifacts["fp32"], artifacts["fp16"]
    assert fp16.precision == "fp16" and fp16.format == "onnx"
    assert 0.45 <= fp16.size_bytes / fp32.size_bytes <= 0.55
    proto = load_onnx(fp16.out / "model.onnx")
    assert proto.graph.input[0].type.tensor_type.elem_type == 1  # float32 in and out (keep_io_types)
    assert proto.graph.output[0].type.tensor_type.elem_type == 1
    with torch.no_grad():
        ref = model(images)
    err = (_runtime_depth(fp16, images) - ref).abs().max()
    assert float(err) <= 5e-3 * (model.max_depth - model.min_depth)  # stated tolerance: 5 mm per metre of range
    assert float((_runtime_depth(fp32, images) - ref).abs().max()) <= 1e-4 * model.max_depth
    assert abs(fp16.rel_after - fp16.rel_before) <= 0.01 * fp16.rel_before


def test_fp16_torch_artifact_stores_half_weights(artifacts, tiny_model, images):
    from safetensors import safe_open

    rep = artifacts["fp16-torch"]
    with safe_open(str(rep.out / "model" / "model.safetensors"), framework="pt") as f:
        dtypes = {f.get_tensor(k).dtype for k in f.keys()}
    assert dtypes == {torch.float16, torch.int64}  # every float tensor is half; BatchNorm counters stay int
    assert 0.45 <= rep.size_bytes / rep.size_before_bytes <= 0.55
    with torch.no_grad():
        ref = tiny_model[0](images)
    assert float((_runtime_depth(rep, images) - ref).abs().max()) <= 5e-3 * 9.9


def test_int8_artifact_is_qdq_per_channel_and_close(artifacts, tiny_model, images):
    model, _ = tiny_model
    rep = artifacts["int8"]
    proto = load_onnx(rep.out / "model.onnx")
    ops = [n.op_type for n in proto.graph.node]
    assert ops.count("QuantizeLinear") > 20 and ops.count("DequantizeLinear") > 20
    axes = weight_quant_axes(proto)
    inits = {t.name: t for t in proto.graph.initializer}
    conv_weights = [n.input[1] for n in proto.graph.node if n.op_type == "Conv"]
    # per-channel: each quantised conv weight has an axis and one scale per output channel
    quantised = {}
    producers = {o: n for n in proto.graph.node for o in n.output}
    for w in conv_weights:
        dq = producers.get(w)
        if dq is not None and dq.op_type == "DequantizeLinear" and dq.input[0] in axes:
            quantised[w] = axes[dq.input[0]]
            assert inits[dq.input[0]].data_type == 3  # INT8 weights
            assert quantised[w][0] == 0 and quantised[w][1] == inits[dq.input[0]].dims[0]
    assert len(quantised) >= 0.9 * (len(conv_weights) - 1)
    # the head (last conv → sigmoid → affine map) is kept in float
    assert rep.calibration["nodes_excluded"] and "Sigmoid" in {n.op_type for n in proto.graph.node}
    head_conv = [n for n in proto.graph.node if n.name in rep.calibration["nodes_excluded"] and n.op_type == "Conv"]
    assert len(head_conv) == 1 and head_conv[0].input[1] in inits  # a float initializer, not a DQ output
    with torch.no_grad():
        ref = model(images)
    got = _runtime_depth(rep, images)
    rel = ((got - ref).abs() / ref).mean()
    assert 0 < float(rel) < 0.05  # quantised (not identical), close on calibration-like inputs
    # the report's deviation is this measure at the images' resolution (predictions resized bilinearly)
    up = lambda d: torch.nn.functional.interpolate(d, size=SIZE, mode="bilinear", align_corners=False)  # noqa: E731
    assert rep.deviation == pytest.approx(float(((up(got) - up(ref)).abs() / up(ref)).mean()), rel=1e-3)
    assert artifacts["fp32"].deviation < 1e-5
    assert rep.size_bytes < 0.4 * artifacts["fp32"].size_bytes


def test_calibration_methods_differ_on_long_tailed_activations(tmp_path):
    """MinMax takes the extreme value; Percentile and Entropy clip the tail (ORT's own Entropy default, 128 bins
    for 128 levels, would return the MinMax range: calibrate_ranges uses 512 bins)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper
    from onnxruntime.quantization.calibrate import load_tensors_data

    from rtdepth.deploy.quantize import calibrate_ranges

    w = numpy_helper.from_array(np.eye(3, dtype=np.float32).reshape(3, 3, 1, 1), "w")
    nodes = [helper.make_node("Conv", ["image", "w"], ["y"]), helper.make_node("Relu", ["y"], ["depth"])]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 64, 64])],
                              [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 3, 64, 64])], [w])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(tmp_path / "m.onnx"))
    rng = np.random.default_rng(0)
    images = rng.exponential(1.0, (16, 3, 64, 64)).astype(np.float32)  # 196,608 values per tensor
    images[0, 0, 0, 0] = 50.0  # one outlier
    hi = {}
    for method in ("minmax", "percentile", "entropy"):
        cache = calibrate_ranges(tmp_path / "m.onnx", images, tmp_path / f"{method}.json", method=method)
        hi[method] = float(np.asarray(load_tensors_data(cache)["y"].range_value[1]).max())
    assert hi["minmax"] == pytest.approx(50.0)
    assert hi["percentile"] < 20.0 and hi["entropy"] < 20.0  # the outlier is clipped


def test_head_nodes_walk_back_to_the_last_conv(artifacts):
    proto = load_onnx(artifacts["fp32"].out / "model.onnx")
    names = head_nodes(proto)
    kinds = [n.op_type for n in proto.graph.node if n.name in names]
    assert kinds.count("Conv") == 1 and "Sigmoid" in kinds
    assert len(names) <= 6


def test_prune_artifact_sparse_file_is_smaller_and_exact(artifacts, tiny_model, images):
    rep = artifacts["prune:0.3"]
    assert rep.sparsity == pytest.approx(0.3, abs=1e-3)
    sparse = rep.out / "weights.sparse.safetensors"
    assert rep.sparse_size_bytes == sparse.stat().st_size < 0.85 * rep.size_bytes
    dense = load_model(rep.out / "model")  # what the runtime loads
    rebuilt = load_sparse_model(sparse)
    for (k, a), (k2, b) in zip(dense.state_dict().items(), rebuilt.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    weights = prunable_weights(rebuilt)
    for k, w in weights.items():
        assert int((w == 0).sum()) == round(0.3 * w.numel()), k
        orig = dict(tiny_model[0].named_parameters())[k].detach()
        kept, pruned = orig[w != 0].abs(), orig[w == 0].abs()
        assert float(kept.min()) >= float(pruned.max()), k  # pruned by the source weights' magnitude
    assert rep.nonzero_params_after < rep.params_after == rep.params_before
    with torch.no_grad():
        torch.testing.assert_close(_runtime_depth(rep, images), rebuilt(images), rtol=0, atol=1e-5)


def test_sprune_artifact_shrinks_and_runs(artifacts, images):
    rep = artifacts["sprune:0.3"]
    assert rep.params_after < 0.7 * rep.params_before and rep.macs_after < 0.75 * rep.macs_before
    assert rep.size_bytes < 0.75 * artifacts["fp32"].size_bytes
    depth = _runtime_depth(rep, images)
    assert depth.shape == (len(images), 1, 16, 16) and torch.isfinite(depth).all()
    torch_model = load_pruned_model(rep.out / "pruned_torch")
    with torch.no_grad():
        torch.testing.assert_close(depth, torch_model(images), rtol=0, atol=1e-4)
    assert count_parameters(torch_model) == rep.params_after


def test_combinations_apply_left_to_right(artifacts, images):
    from safetensors import safe_open

    pf = artifacts["prune:0.2+fp16"]
    assert pf.precision == "fp16" and pf.sparsity == pytest.approx(0.2, abs=1e-3)
    with safe_open(str(pf.out / "weights.sparse.safetensors"), framework="pt") as f:
        values = [f.get_tensor(k) for k in f.keys() if k.endswith("::values")]
    assert values and all(v.dtype == torch.float16 for v in values)  # pruned first, then halved
    assert pf.sparse_size_bytes < pf.size_bytes < 0.55 * pf.size_before_bytes
    si = artifacts["sprune:0.3+int8"]
    assert si.precision == "int8" and si.params_after < 0.7 * si.params_before
    assert si.size_bytes < artifacts["sprune:0.3"].size_bytes * 0.4
    assert "QuantizeLinear" in {n.op_type for n in load_onnx(si.out / "model.onnx").graph.node}
    assert _runtime_depth(si, images).shape == (len(images), 1, 16, 16)


# --- compress: options and errors --------------------------------------------------------------------------------
def test_compress_refuses_bad_combinations_and_existing_output(tiny_model, tiny_data, tmp_path):
    _, folder = tiny_model
    spec = f"folder:{tiny_data[0]}"
    with pytest.raises(ValueError, match="format 'torch' is not possible.*INT8"):
        compress(str(folder), "int8", tmp_path / "a", format="torch", eval_data=spec)
    with pytest.raises(ValueError, match="format 'torch' is not possible.*channel-pruned"):
        compress(str(folder), "sprune:0.2", tmp_path / "a", format="torch", eval_data=spec)
    with pytest.raises(SchemeError, match="unknown step"):
        compress(str(folder), "bf16", tmp_path / "a", eval_data=spec)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    with pytest.raises(FileExistsError, match="not empty"):
        compress(str(folder), "fp16", tmp_path / "full", eval_data=spec)
    with pytest.raises(FileNotFoundError):
        compress(str(tmp_path / "missing"), "fp16", tmp_path / "b", eval_data=spec)
    with pytest.raises(ValueError, match="evaluation data"):
        compress(str(folder), "fp16", tmp_path / "c", eval_data=f"folder:{tmp_path / 'nothing'}")


def test_compress_prune_with_finetuning_records_it(tiny_model, tiny_data, tmp_path):
    model, _ = tiny_model
    spec = f"folder:{tiny_data[0]}"
    rep = compress(model, "prune:0.25", tmp_path / "ft", eval_data=spec, format="torch",
                   finetune=Finetune(data=spec, epochs=1.0, batch_size=4, lr=1e-4), prune_steps=2)
    ft = rep.steps["finetune"]
    assert ft["steps"] == 2 and ft["data"] == spec  # 8 samples / batch 4 = 2 steps per epoch
    assert rep.steps["prune"]["finetune_steps"] == 2 and rep.steps["prune"]["steps"] == 2
    assert rep.sparsity == pytest.approx(0.25, abs=1e-3)
    assert rep.source_model == "speed"  # an in-memory model is named by its registry name
    assert not any(torch.equal(a, b) for a, b in zip(model.state_dict().values(),
                                                      load_model(rep.out / "model").state_dict().values())
                   if a.ndim == 4)  # the caller's model was copied, not pruned in place


# --- command line ------------------------------------------------------------------------------------------------
def test_cli_compress_reports_and_rejects_bad_schemes(tiny_model, tiny_data, tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    _, folder = tiny_model
    spec = f"folder:{tiny_data[0]}"
    runner = CliRunner()
    res = runner.invoke(app, ["compress", str(folder), "--scheme", "fp16+int8", "--out", str(tmp_path / "x"),
                              "--eval", spec, "--no-progress"])
    assert res.exit_code == 2 and "both precision steps" in res.output
    res = runner.invoke(app, ["compress", str(folder), "--scheme", "prune:0.1", "--out", str(tmp_path / "p"),
                              "--eval", spec, "--format", "torch", "--json", str(tmp_path / "p.json"),
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "REL (abs_rel)" in res.output and "sparse file" in res.output
    report = json.loads((tmp_path / "p.json").read_text())
    assert report["scheme"] == "prune:0.1" and report["sparsity"] == pytest.approx(0.1, abs=1e-3)
    assert json.loads((tmp_path / "p" / "artifact.json").read_text())["sparsity"] == report["sparsity"]


def test_activation_bytes_counts_every_float_tensor_by_hand(tmp_path):
    """What the calibration chunks are sized by: Conv [1,3,8,8]→[1,4,8,8] then Relu → two [1,4,8,8] float tensors
    (the intermediate and the output), 2 · 4·8·8 · 4 bytes; the chunk of images is bounded by it."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from rtdepth.deploy.quantize import activation_bytes

    w = numpy_helper.from_array(np.zeros((4, 3, 3, 3), np.float32), "w")
    graph = helper.make_graph(
        [helper.make_node("Conv", ["image", "w"], ["c"], pads=[1, 1, 1, 1]), helper.make_node("Relu", ["c"], ["depth"])],
        "g", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 8, 8])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 4, 8, 8])], [w])
    path = tmp_path / "m.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    assert activation_bytes(path) == 2 * 4 * 8 * 8 * 4
