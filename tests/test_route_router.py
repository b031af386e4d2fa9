"""The router as a depth model: save/load round trip, load_any, `rtdepth predict` / `eval` / `route train` /
`route eval`, embeddings (built-in encoder; CLIP from a tiny random config), config validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.io import write_rgb
from rtdepth.data.synthetic import render_dataset
from rtdepth.engine import load_any
from rtdepth.config import ConfigError
from rtdepth.models import create_model
from rtdepth.route import RouteDecision, Router, load_router
from rtdepth.route.config import load_route_config, validate_route_config
from rtdepth.route.embed import CLIPEmbedder, EncoderEmbedder, build_embedder, image_statistics
from rtdepth.route.experts import load_expert
from rtdepth.route.policy import PolicyNet


@pytest.fixture(scope="module")
def experts_dir(tmp_path_factory) -> Path:
    """Two tiny SPEED-0.5 experts (64×64 and 32×64 native) with different depth ranges, random weights."""
    root = tmp_path_factory.mktemp("experts")
    torch.manual_seed(0)
    create_model("speed_050", input_size=(64, 64), min_depth=0.1, max_depth=10.0).save_pretrained(root / "near")
    create_model("speed_050", input_size=(32, 64), min_depth=0.5, max_depth=80.0).save_pretrained(root / "far")
    return root


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("route_data")
    render_dataset(root / "indoor", "indoor", 1, 3, (48, 64), 5, split="test", progress=False)
    render_dataset(root / "outdoor", "outdoor", 1, 3, (48, 64), 6, split="test", progress=False)
    return root


def _router(experts_dir: Path) -> Router:
    experts = [load_expert(experts_dir / "near"), load_expert(experts_dir / "far")]
    emb = EncoderEmbedder(str(experts_dir / "far"))
    torch.manual_seed(1)
    policy = PolicyNet(emb.dim, 2, (8,))
    with torch.no_grad():  # a policy that prefers "far" on bright frames, with distinct scales
        policy.head.weight.normal_(0, 0.5)
        policy.head.bias[:2] = torch.tensor([0.0, 0.1])
    return Router(experts, emb, policy.eval())


def test_router_honours_the_depth_model_contract_and_runs_only_the_chosen_expert(experts_dir):
    r = _router(experts_dir)
    assert r.experts == ["near", "far"] and r.input_size == (64, 64)
    assert (r.min_depth, r.max_depth) == (0.1, 80.0)
    x = torch.rand(4, 3, 64, 64)
    x[2:] *= 0.2  # two dark frames
    depth, decisions = r.route(x)
    assert depth.shape == (4, 1, 64, 64) and bool((depth >= 0.1).all() and (depth <= 80).all())
    for b, d in enumerate(decisions):
        assert isinstance(d, RouteDecision) and d.expert == r.experts[d.index]
        assert sum(d.probs) == pytest.approx(1.0, abs=1e-5) and d.scale > 0
        # routed depth = scale · the chosen expert's depth, resized to the input
        e = r.expert_list[d.index]
        ref = torch.nn.functional.interpolate(e(x[b:b + 1]), size=(64, 64), mode="bilinear", align_corners=False)
        assert torch.allclose(depth[b:b + 1], (d.scale * ref).clamp(0.1, 80.0), atol=1e-5)
    assert torch.allclose(r(x), depth)
    # no-scale variant: the expert's own depth
    ns = r.with_scale(False)
    assert all(d.scale == 1.0 for d in ns.decide(x))
    # predict: any size in, the same size out
    assert r.predict(torch.rand(3, 50, 70)).shape == (1, 1, 50, 70)
    with pytest.raises(ValueError, match=r"\[B,3,H,W\]"):
        r(torch.rand(2, 1, 64, 64))


def test_router_save_load_round_trip_and_load_any(experts_dir, tmp_path):
    r = _router(experts_dir)
    folder = r.save_pretrained(tmp_path / "router")
    cfg = json.loads((folder / "router.json").read_text())
    assert [e["name"] for e in cfg["experts"]] == ["near", "far"] and cfg["embedding"]["kind"] == "encoder"
    back = load_router(folder)
    x = torch.rand(3, 3, 64, 64)
    assert back.decide(x) == r.decide(x)
    assert torch.allclose(back(x), r(x))
    again = load_any(folder)  # the engine's loader (registered by importing rtdepth.route)
    assert isinstance(again, Router) and torch.allclose(again(x), r(x))
    run = tmp_path / "run"
    r.save_pretrained(run / "model")
    assert isinstance(load_any(run), Router)  # a route-train run folder
    with pytest.raises(FileNotFoundError, match="not a shipped router"):
        load_router(tmp_path / "nothing_here")
    (tmp_path / "router" / "policy.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="policy.safetensors"):
        load_router(folder)


def test_predict_and_eval_commands_accept_a_router(experts_dir, tiny_data, tmp_path):
    folder = _router(experts_dir).save_pretrained(tmp_path / "router")
    img = tmp_path / "in" / "a.png"
    img.parent.mkdir()
    write_rgb(img, (np.random.default_rng(0).random((40, 60, 3)) * 255).astype(np.uint8))
    runner = CliRunner()
    res = runner.invoke(app, ["predict", str(folder), str(img), "--out", str(tmp_path / "out"), "--save", "npy",
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    assert np.load(tmp_path / "out" / "a.npy").shape[-2:] == (40, 60)
    res = runner.invoke(app, ["eval", str(folder), "--data", f"folder:{tiny_data / 'indoor'}", "--split", "test",
                              "--no-structure", "--json", str(tmp_path / "m.json"), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "m.json").read_text())["count"] == 3


def test_route_train_and_eval_commands(experts_dir, tiny_data, tmp_path):
    cfg = {"experts": [str(experts_dir / "near"), {"ref": str(experts_dir / "far"), "name": "far"}],
           "embedding": {"kind": "encoder", "model": str(experts_dir / "far")},
           "policy": {"hidden": [8]},
           "data": {"train": [{"data": f"folder:{tiny_data / 'indoor'}", "domain": "indoor"},
                              {"data": f"folder:{tiny_data / 'outdoor'}", "domain": "outdoor"}],
                    "val": [{"data": f"folder:{tiny_data / 'outdoor'}", "domain": "outdoor", "limit": 2}]},
           "grpo": {"epochs": 3, "batch_size": 4, "log_every": 1}, "out": str(tmp_path / "run")}
    path = tmp_path / "route.yaml"
    path.write_text(json.dumps(cfg))
    runner = CliRunner()
    res = runner.invoke(app, ["route", "train", str(path), "grpo.epochs=2", "--no-progress"])
    assert res.exit_code == 0, res.output
    run = tmp_path / "run"
    assert (run / "model" / "router.json").is_file() and (run / "cache.pt").is_file()
    from rtdepth.route.cache import FrameCache
    costs = FrameCache.load(run / "cache.pt").costs
    assert costs is not None and len(costs) == 2 and min(costs) > 0  # expert times measured while caching
    assert len((run / "log.csv").read_text().strip().splitlines()) == 3  # header + 2 epochs
    res = runner.invoke(app, ["route", "train", str(path), "grpo.epochs=2", "--no-progress"])
    assert res.exit_code == 2 and "--resume" in res.output
    res = runner.invoke(app, ["route", "train", str(path), "grpo.epochs=3", "--resume", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "reused" in res.output  # the expert cache is not rebuilt
    assert len((run / "log.csv").read_text().strip().splitlines()) == 4
    assert json.loads((run / "model" / "router.json").read_text())["training"]["train_frames"] == 6
    res = runner.invoke(app, ["route", "eval", str(run), "--data", f"in={tiny_data / 'indoor'}", "--data",
                              f"out=folder:{tiny_data / 'outdoor'}", "--json", str(tmp_path / "r.json"),
                              "--no-progress"], terminal_width=200)
    assert res.exit_code == 0, res.output
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["domains"] == ["in", "out"] and result["frames"] == 6
    t = result["table"]
    # the oracle (best expert per frame with its GT scale) is never worse than a single expert's best scale...
    assert t["oracle"]["all"]["rmse"] <= min(t["near"]["all"]["rmse"], t["far"]["all"]["rmse"]) + 1e-6
    assert sum(sum(c.values()) for c in result["choices"].values()) == 6
    res = runner.invoke(app, ["route", "train", str(tmp_path / "missing.yaml")])
    assert res.exit_code == 2 and "not found" in res.output


def test_config_errors_name_the_key(tmp_path):
    base = {"experts": ["a", "b"], "embedding": {"kind": "encoder", "model": "a"},
            "data": {"train": [{"data": "folder:x", "domain": "d"}]}}
    assert validate_route_config(base).experts[1].ref == "b"
    with pytest.raises(ConfigError, match="grpo.clip_eps"):
        validate_route_config({**base, "grpo": {"clip_eps": 1.5}})
    with pytest.raises(ConfigError, match="grpo.epoch"):
        validate_route_config({**base, "grpo": {"epoch": 3}})
    with pytest.raises(ConfigError, match="at least 2 experts"):
        validate_route_config({**base, "experts": ["a"]})
    with pytest.raises(ConfigError, match="needs 'weights'"):
        validate_route_config({**base, "embedding": {"kind": "clip"}})
    with pytest.raises(ConfigError, match="strictly decreasing"):
        validate_route_config({**base, "grpo": {"rank_rewards": [1.0, 0.5, 0.5]}})
    p = tmp_path / "c.yaml"
    p.write_text(json.dumps(base))
    assert load_route_config(p, ["grpo.epochs=7", "seed=3"]).grpo.epochs == 7


def test_image_statistics_by_hand():
    x = torch.zeros(1, 3, 8, 8)
    x[:, 0] = 1.0
    st = image_statistics(x)
    assert st[0, :3].tolist() == [1.0, 0.0, 0.0] and st[0, 3:6].tolist() == [0.0, 0.0, 0.0]
    assert st[0, 6:].tolist() == pytest.approx([0.0, 0.0], abs=1e-6)  # a flat image: no gradient, no residual
    noisy = image_statistics(torch.rand(1, 3, 8, 8, generator=torch.Generator().manual_seed(0)))
    assert float(noisy[0, 7]) > 0.05


def test_clip_embedder_from_a_tiny_random_config(tmp_path):
    transformers = pytest.importorskip("transformers")
    cfg = transformers.CLIPVisionConfig(hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                                        num_attention_heads=4, image_size=32, patch_size=8, projection_dim=16)
    torch.manual_seed(0)
    model = transformers.CLIPVisionModelWithProjection(cfg).eval()
    model.save_pretrained(tmp_path / "clip")
    emb = build_embedder({"kind": "clip", "weights": str(tmp_path / "clip")})
    assert isinstance(emb, CLIPEmbedder) and emb.dim == 16
    x = torch.rand(2, 3, 48, 64)
    e = emb(x)
    assert e.shape == (2, 16) and torch.allclose(e.norm(dim=1), torch.ones(2), atol=1e-5)
    # the same as running transformers on the processor's crop: shorter side 48 → 32 (64 → 43), centre crop 32²
    ref_in = torch.nn.functional.interpolate(x, size=(32, 43), mode="bicubic", align_corners=False,
                                             antialias=True)[..., :, 5:37].clamp(0, 1)
    mean = torch.tensor([0.48145466, 0.4578275, 0.40821073]).view(1, 3, 1, 1)
    std = torch.tensor([0.26862954, 0.26130258, 0.27577711]).view(1, 3, 1, 1)
    with torch.no_grad():
        ref = model(pixel_values=(ref_in - mean) / std).image_embeds
    assert torch.allclose(e, torch.nn.functional.normalize(ref, dim=-1), atol=1e-5)
    with pytest.raises(FileNotFoundError, match="clip weights"):
        CLIPEmbedder(str(tmp_path / "no_such_clip"))


@pytest.mark.parametrize("name", ["router_indoor_outdoor", "router_indoor_outdoor_fast"])
def test_shipped_router_references_shipped_experts_and_routes_a_street_to_the_outdoor_expert(tmp_path, name):
    from rtdepth.route.experts import asset_path
    from rtdepth.route.router import read_router_config

    folder = asset_path(name)
    assert folder is not None
    cfg = read_router_config(folder)
    refs = [e["ref"] for e in cfg["experts"]] + [cfg["embedding"]["model"]]
    assert all(asset_path(r) is not None for r in refs)  # works from a fresh install
    r = load_router(name)
    assert r.experts == ["indoor", "outdoor", "robust"]
    ds = render_dataset(tmp_path / "street", "outdoor", 1, 1, (192, 256), 9200, split="test", progress=False)
    from rtdepth.data.readers import load_dataset

    sample = load_dataset("folder", str(ds))[0]
    (d,) = r.decide(sample["image"][None])
    assert d.expert == "outdoor" and 0.5 < d.scale < 2.0
