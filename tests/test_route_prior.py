"""The conservative router options by value: the default expert with a log-probability margin, the scale only for
some experts, the abs_rel ranking, the default expert and margin chosen from cached statistics, the router
section of the config, a source's ``start``, the raw abs_rel kept in the cache, and the TUM reader on a folder
with only an association file."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from test_engine_support import write_folder_dataset

from rtdepth.config import ConfigError
from rtdepth.data.io import write_depth_png, write_rgb
from rtdepth.data.readers import load_dataset
from rtdepth.models import create_model
from rtdepth.route import Router, load_router
from rtdepth.route.cache import (
    FrameCache,
    count_frames,
    frame_abs_rel,
    frame_stats,
    iter_sources,
)
from rtdepth.route.config import GRPOConfig, validate_route_config
from rtdepth.route.embed import EncoderEmbedder
from rtdepth.route.experts import load_expert
from rtdepth.route.policy import PolicyNet, choose_with_default
from rtdepth.route.train import default_expert_index, frame_rewards, select_margin


def test_choose_with_default_by_hand():
    # log π of row 0: softmax of (2, 0, 0) → log π(0) − log π(1) = 2; row 1: (0, 0.5, 0) → gap to 0 is 0.5
    logits = torch.tensor([[2.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 3.0]])
    assert choose_with_default(logits).tolist() == [0, 1, 2]  # plain argmax
    assert choose_with_default(logits, 1, 0.0).tolist() == [0, 1, 2]  # margin 0: argmax (gap >= 0)
    assert choose_with_default(logits, 1, 1.0).tolist() == [0, 1, 2]  # gaps 2 and 3 clear 1
    assert choose_with_default(logits, 1, 2.5).tolist() == [1, 1, 2]  # gap 2 < 2.5 → default; 3 >= 2.5 stays
    assert choose_with_default(logits, 0, 0.4).tolist() == [0, 1, 2]  # row 1: gap 0.5 >= 0.4
    assert choose_with_default(logits, 0, 0.6).tolist() == [0, 0, 2]  # row 1: gap 0.5 < 0.6 → default 0
    assert choose_with_default(logits, 0, math.inf).tolist() == [0, 0, 0]  # infinite margin: always the default


@pytest.fixture(scope="module")
def router(tmp_path_factory) -> Router:
    root = tmp_path_factory.mktemp("experts")
    torch.manual_seed(0)
    create_model("speed_050", input_size=(64, 64), min_depth=0.1, max_depth=10.0).save_pretrained(root / "near")
    create_model("speed_050", input_size=(64, 64), min_depth=0.5, max_depth=80.0).save_pretrained(root / "far")
    experts = [load_expert(root / "near"), load_expert(root / "far")]
    emb = EncoderEmbedder(str(root / "far"))
    policy = PolicyNet(emb.dim, 2, (8,))
    with torch.no_grad():  # constant output: logits (0, 1) → log π(far) − log π(near) = 1; scales (2, 3)
        policy.head.weight.zero_()
        policy.head.bias.copy_(torch.tensor([0.0, 1.0, math.log(math.expm1(2.0)), math.log(math.expm1(3.0))]))
    return Router(experts, emb, policy.eval())


def test_router_default_margin_and_scale_experts(router, tmp_path):
    x = torch.rand(2, 3, 64, 64)
    d = router.decide(x)
    assert [e.expert for e in d] == ["far", "far"] and d[0].scale == pytest.approx(3.0, rel=1e-4)
    kept = router.with_options(default_expert="near", margin=0.99)  # gap 1 >= 0.99: the argmax stays
    assert [e.expert for e in kept.decide(x)] == ["far", "far"]
    back = router.with_options(default_expert="near", margin=1.01)  # gap 1 < 1.01: the default
    dd = back.decide(x)
    assert [e.expert for e in dd] == ["near", "near"] and dd[0].scale == pytest.approx(2.0, rel=1e-4)
    assert dd[0].probs == pytest.approx([1 / (1 + math.e), math.e / (1 + math.e)], rel=1e-5)  # π unchanged
    # scale only for "near": "far" runs as predicted
    only = router.with_options(scale_experts=["near"])
    assert only.decide(x)[0].scale == pytest.approx(1.0) and only.policy_outputs(x)[1][0].tolist() == pytest.approx(
        [2.0, 1.0], rel=1e-4)
    far = router.expert_list[1]
    ref = torch.nn.functional.interpolate(far(x), size=(64, 64), mode="bilinear", align_corners=False)
    assert torch.allclose(only(x), ref.clamp(0.1, 80.0), atol=1e-5)
    # the options survive save/load; a router without them writes no keys
    back.with_options(scale_experts=["near"]).save_pretrained(tmp_path / "r")
    r2 = load_router(tmp_path / "r")
    assert (r2.default_expert, r2.margin, r2.scale_experts) == ("near", pytest.approx(1.01), ["near"])
    assert [e.expert for e in r2.decide(x)] == ["near", "near"]
    assert {"default_expert", "margin", "scale_experts"}.isdisjoint(router.config_json())
    with pytest.raises(ValueError, match=r"default_expert 'mid' is not one of the experts \['near', 'far'\]"):
        router.with_options(default_expert="mid")
    with pytest.raises(ValueError, match=r"scale_experts \['mid'\] are not experts"):
        router.with_options(scale_experts=["mid"])
    with pytest.raises(ValueError, match="margin must be >= 0"):
        router.with_options(default_expert="near", margin=-1.0)


def _cache() -> FrameCache:
    # 3 frames, 2 experts; abs_rel: expert 0 better on frames 0, 1; expert 1 on frame 2
    stats = torch.ones(3, 2, 4, dtype=torch.float64)
    rel = torch.tensor([[0.1, 0.3], [0.2, 0.4], [0.5, 0.1]], dtype=torch.float64)
    emb = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    return FrameCache(emb, stats, ["a", "b", "c"], ["x", "x", "y"], ["e0", "e1"], abs_rel=rel)


def test_rank_by_abs_rel_default_expert_and_margin_selection():
    c = _cache()
    cfg = GRPOConfig(rank_by="abs_rel", rank_rewards=[1.0, 0.5])
    assert frame_rewards(c, cfg).tolist() == [[1.0, 0.5], [1.0, 0.5], [0.5, 1.0]]
    assert default_expert_index(c, cfg) == 0  # mean reward 2.5/3 against 2/3
    with pytest.raises(ValueError, match="abs_rel in the cache"):
        frame_rewards(FrameCache(c.emb, c.stats, c.names, c.domains, c.experts), cfg)
    # a policy with logits = 2·emb (no hidden layer, identity normalisation): frames 0, 1 → logits (2, 0), e0
    # (the default); frame 2 → (0, 2), e1 with log π(e1) − log π(e0) = 2
    policy = PolicyNet(2, 2, ())
    with torch.no_grad():
        policy.head.weight.zero_()
        policy.head.weight[:2] = torch.tensor([[2.0, 0.0], [0.0, 2.0]])
    m, rows = select_margin(policy, c, 0, [0.0, 1.0, 3.0])
    assert m == 0.0  # e1 on frame 2 (0.1) beats the default there (0.5): the smallest margin that keeps it
    # each domain weighs the same: x = (0.1 + 0.2) / 2 with e0; y = 0.1 with e1, 0.5 with the default e0
    assert [r["val_abs_rel"] for r in rows] == pytest.approx([0.125, 0.125, 0.325])
    assert [r["default_share"] for r in rows] == pytest.approx([2 / 3, 2 / 3, 1.0])
    worse = FrameCache(c.emb, c.stats, c.names, c.domains, c.experts,
                       abs_rel=torch.tensor([[0.1, 0.3], [0.2, 0.4], [0.1, 0.5]], dtype=torch.float64))
    assert select_margin(policy, worse, 0, [0.0, 1.0, 3.0])[0] == 3.0  # routing away hurts: the margin that stops it
    assert select_margin(policy, None, 0, [2.0, 1.0]) == (2.0, [])  # no validation: the first margin


def test_config_router_section_and_source_start(tmp_path):
    base = {"experts": ["a", "b"], "embedding": {"kind": "encoder", "model": "a"},
            "data": {"train": [{"data": "folder:x", "domain": "d", "start": 3}]}}
    cfg = validate_route_config(base)
    assert (cfg.router.default_expert, cfg.router.margin, cfg.router.scale) == (None, 0.0, "all")
    assert cfg.data.train[0].start == 3
    cfg = validate_route_config({**base, "router": {"default_expert": "auto", "margin": [0, 1.5],
                                                    "scale": "without_focal"}})
    assert cfg.router.margin == [0.0, 1.5] and cfg.router.scale == "without_focal"
    for bad, msg in (({"margin": -1}, "margins must be >= 0"), ({"margin": []}, "margins must be >= 0"),
                     ({"scale": "some"}, "scale"), ({"prior": 1}, "prior")):
        with pytest.raises(ConfigError, match=msg):
            validate_route_config({**base, "router": bad})
    # start skips the first frames, then every / limit apply from there
    root = write_folder_dataset(tmp_path / "ds", n_train=5, n_val=2)
    src = SimpleNamespace(data=f"folder:{root}", split=None, domain="d", start=2, every=2, limit=None, options={})
    names = [s["meta"]["name"] for _, s in iter_sources([src])]
    every = [s["meta"]["name"] for _, s in iter_sources([SimpleNamespace(**{**vars(src), "start": 0, "every": 1})])]
    assert names == [every[2], every[4], every[6]] and count_frames([src]) == 3
    src.limit = 2
    assert count_frames([src]) == 2 and len(list(iter_sources([src]))) == 2


def test_frame_abs_rel_by_hand_and_cache_round_trip(tmp_path):
    pred = torch.tensor([[1.0, 3.0], [4.0, 9.0]])
    gt = torch.tensor([[2.0, 2.0], [4.0, 0.0]])
    valid = gt > 0
    assert frame_abs_rel(pred, gt, valid) == pytest.approx((0.5 + 0.5 + 0.0) / 3)
    assert math.isnan(frame_abs_rel(pred, gt, torch.zeros_like(valid)))
    st = frame_stats(pred, gt, valid)
    c = FrameCache(torch.zeros(2, 1), torch.stack([st, st])[:, None], ["a", "b"], ["d", "d"], ["e"],
                   abs_rel=torch.tensor([[0.25], [0.5]], dtype=torch.float64))
    c.save(tmp_path / "c.pt")
    d = FrameCache.load(tmp_path / "c.pt")
    assert d.abs_rel.tolist() == [[0.25], [0.5]] and c.subset([1]).abs_rel.tolist() == [[0.5]]


def test_tum_reader_on_a_folder_with_only_an_association_file(tmp_path):
    (tmp_path / "rgb").mkdir()
    (tmp_path / "depths").mkdir()
    lines = []
    for i, t in enumerate((0.5, 1.0)):
        write_rgb(tmp_path / "rgb" / f"rgb{i}.png", np.full((6, 8, 3), 40 * (i + 1), np.uint8))
        write_depth_png(tmp_path / "depths" / f"depth{i}.png", np.full((6, 8), 1.5 + i, np.float32), 1000.0)
        lines.append(f"{t} rgb/rgb{i}.png {t} depths/depth{i}.png")
    (tmp_path / "associations.txt").write_text("\n".join(lines) + "\n")
    ds = load_dataset("tum", str(tmp_path), associations="associations.txt", depth_scale=1000.0)
    assert len(ds) == 2 and ds[1]["depth"].mean().item() == pytest.approx(2.5, abs=1e-3)
    assert ds[0].get("K") is None and ds[0]["meta"]["camera"] == "unknown"
    with pytest.raises(Exception, match="no rgb.txt"):
        load_dataset("tum", str(tmp_path))  # without the association file it is not a TUM sequence


def test_scale_mode_by_hand_and_its_choice_on_validation():
    from rtdepth.route.train import scale_mask, select_scale

    assert scale_mask("all", [True, False]) == [True, True]
    assert scale_mask("none", [True, False]) == [False, False]
    assert scale_mask("without_focal", [True, False]) == [False, True]
    # one frame per domain, 2 experts; (n, ΣE², ΣEG, ΣG²) with E = 1 everywhere, G = 2: RMSE(s) = |s − 2|
    stats = torch.tensor([[[1.0, 1.0, 2.0, 4.0]] * 2] * 2, dtype=torch.float64)
    val = FrameCache(torch.zeros(2, 2), stats, ["a", "b"], ["x", "y"], ["e0", "e1"])
    policy = PolicyNet(2, 2, ())
    with torch.no_grad():  # scales softplus⁻¹ → (1.5, 3.5) on every frame
        policy.head.weight.zero_()
        policy.head.bias[2:] = torch.tensor([math.log(math.expm1(1.5 - 1e-4)), math.log(math.expm1(3.5 - 1e-4))])
    choices = torch.tensor([0, 1])  # frame a → e0 (scale 1.5: error 0.5), frame b → e1 (3.5: error 1.5)
    mode, rows = select_scale(policy, val, choices, ["none", "without_focal", "all"], [True, False])
    # none: |1 − 2| on both = 1; without_focal (e1 only scaled): (1 + 1.5) / 2; all: (0.5 + 1.5) / 2 = 1
    assert [r["val_rmse"] for r in rows] == pytest.approx([1.0, 1.25, 1.0], rel=1e-6)
    assert mode == "none"  # a tie with "all": the first listed
    assert select_scale(policy, None, None, ["all", "none"], [True, False]) == ("all", [])
    assert validate_route_config({"experts": ["a", "b"], "embedding": {"kind": "encoder", "model": "a"},
                                  "data": {"train": [{"data": "x", "domain": "d"}]},
                                  "router": {"scale": ["none", "all"]}}).router.scale == ["none", "all"]
    with pytest.raises(ConfigError, match="scale"):
        validate_route_config({"experts": ["a", "b"], "embedding": {"kind": "encoder", "model": "a"},
                               "data": {"train": [{"data": "x", "domain": "d"}]}, "router": {"scale": []}})


def test_route_train_with_router_options_writes_what_validation_chose(router, tmp_path):
    import json

    from typer.testing import CliRunner

    from rtdepth.cli import app
    from rtdepth.data.synthetic import render_dataset
    from rtdepth.route.evaluate import FLAT, ORACLE_ABS_REL, compare
    from rtdepth.route.train import (
        choice_abs_rel,
        domain_mean,
        select_margin,
        select_scale,
    )

    render_dataset(tmp_path / "indoor", "indoor", 1, 3, (48, 64), 5, split="test", progress=False)
    render_dataset(tmp_path / "outdoor", "outdoor", 1, 3, (48, 64), 6, split="test", progress=False)
    refs = [e.ref for e in router.expert_list]
    cfg = {"experts": [{"ref": refs[0], "name": "near"}, {"ref": refs[1], "name": "far"}],
           "embedding": {"kind": "encoder", "model": refs[1]}, "policy": {"hidden": [8]},
           "data": {"train": [{"data": f"folder:{tmp_path / 'indoor'}", "domain": "indoor"},
                              {"data": f"folder:{tmp_path / 'outdoor'}", "domain": "outdoor"}],
                    "val": [{"data": f"folder:{tmp_path / 'outdoor'}", "domain": "outdoor", "start": 1}]},
           "grpo": {"epochs": 2, "batch_size": 4, "rank_by": "abs_rel"},
           "router": {"default_expert": "auto", "margin": [0.0, 0.3, 50.0], "scale": ["all", "none"]},
           "out": str(tmp_path / "run")}
    (tmp_path / "route.yaml").write_text(json.dumps(cfg))
    res = CliRunner().invoke(app, ["route", "train", str(tmp_path / "route.yaml"), "--no-progress"])
    assert res.exit_code == 0, res.output
    run = tmp_path / "run"
    rj = json.loads((run / "model" / "router.json").read_text())
    train, val = FrameCache.load(run / "cache.pt"), FrameCache.load(run / "cache_val.pt")
    assert len(val) == 2 and val.abs_rel.shape == (2, 2)  # start 1: frames 1, 2 of 3
    d = default_expert_index(train, GRPOConfig(rank_by="abs_rel"))
    assert rj["default_expert"] == ["near", "far"][d]
    r = load_router(run)
    margin, rows = select_margin(r.policy, val, d, [0.0, 0.3, 50.0])
    assert r.margin == pytest.approx(margin) and len(rows) == 3
    assert rows[2]["default_share"] == 1.0  # margin 50: always the default
    choices = choice_abs_rel(r.policy, val, d, margin)[1]
    scale, _ = select_scale(r.policy, val, choices, ["all", "none"], [False, False])
    assert r.use_scale == (scale != "none") and rj["training"]["scale"] == scale
    # the evaluation's two ground-truth baselines: the per-frame best abs_rel is at most every expert's
    out = compare(r, [SimpleNamespace(data=f"folder:{tmp_path / 'indoor'}", split=None, domain="in", start=0,
                                      every=1, limit=None, options={})], progress=False)
    t = out["table"]
    assert t[ORACLE_ABS_REL]["all"]["abs_rel"] <= min(t["near"]["all"]["abs_rel"], t["far"]["all"]["abs_rel"]) + 1e-9
    assert t[FLAT]["time_ms"] is None and t[FLAT]["all"]["frames"] == 3
    assert domain_mean(torch.tensor([1.0, 3.0, 5.0]), ["a", "a", "b"]) == pytest.approx(3.5)
