"""Configs: validation errors name the key, dotted overrides, the shipped YAML files, optimisers and schedules."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
import torch

from rtdepth.engine.config import (ConfigError, RunConfig, apply_overrides, load_config, parse_override,
                                   save_config, validate_config)
from rtdepth.engine.optim import build_optimizer, build_scheduler
from rtdepth.engine.config import OptimConfig, SchedConfig

_ALL_CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml"))
#: training-run configs; ``route_*.yaml`` are router-training configs (``rtdepth route train``) and ``rms_*.yaml``
#: search configs (``rtdepth rms``), checked below
CONFIGS = [p for p in _ALL_CONFIGS if not p.name.startswith(("route_", "rms_"))]
ROUTE_CONFIGS = [p for p in _ALL_CONFIGS if p.name.startswith("route_")]
RMS_CONFIGS = [p for p in _ALL_CONFIGS if p.name.startswith("rms_")]


def test_defaults_are_speeds_recipe():
    cfg = RunConfig()
    assert (cfg.optim.name, cfg.optim.lr, cfg.optim.amsgrad, cfg.optim.betas) == ("adam", 1e-4, True, (0.9, 0.999))
    assert (cfg.train.batch_size, cfg.train.epochs, cfg.model.name, cfg.loss.name) == (16, 25, "speed", "speed")


@pytest.mark.parametrize("override, message", [
    ("optim.lr=abc", "optim.lr: input should be a valid number"),
    ("train.epochs=2.5", "train.epochs: input should be a valid integer"),
    ("train.epoch=3", "train.epoch: extra inputs are not permitted"),
    ("optim.name=rmsprop", "optim.name: input should be 'adam', 'adamw' or 'sgd'"),
    ("data.size=256by192", "data.size: value error, size '256by192' is not of the form WIDTHxHEIGHT"),
    ("train.batch_size=0", "train.batch_size: input should be greater than or equal to 1"),
    ("bogus.key=1", "bogus: extra inputs are not permitted"),
    ("data.synthetic.frames=x", "data.synthetic.frames: input should be a valid integer"),
    ("train.best_metric=d1", "train.best_mode: d1 is higher-is-better"),
])
def test_validation_errors_name_the_key(override, message):
    with pytest.raises(ConfigError) as info:
        load_config(None, [override])
    assert message in str(info.value)


def test_best_mode_direction_check_knows_which_metrics_are_distances():
    """dbe_acc / dbe_comp are boundary distances in pixels (lower is better): minimising them is valid,
    maximising the edge F1 or δ1 is required."""
    for metric in ("abs_rel", "rmse", "dbe_acc", "dbe_comp", "grad_mae"):
        assert load_config(None, [f"train.best_metric={metric}"]).train.best_mode == "min"
    for metric in ("d1", "d2", "d3", "fg_d1", "edge_acc"):
        with pytest.raises(ConfigError, match=f"{metric} is higher-is-better"):
            load_config(None, [f"train.best_metric={metric}"])
        assert load_config(None, [f"train.best_metric={metric}", "train.best_mode=max"]).train.best_mode == "max"


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml: config file not found"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: {epochs: [1, 2}\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML"):
        load_config(bad)
    typo = tmp_path / "typo.yaml"
    typo.write_text("optim:\n  lr: fast\n")
    with pytest.raises(ConfigError, match=r"typo.yaml: optim.lr: input should be a valid number"):
        load_config(typo)


def test_dotted_overrides_parse_yaml_values_and_create_sections():
    assert parse_override("optim.lr=1e-4") == (["optim", "lr"], 1e-4)  # YAML 1.1 would read a string
    assert parse_override("data.root=/x/y") == (["data", "root"], "/x/y")
    assert parse_override("model.options.refine=[simam, seu]") == (["model", "options", "refine"], ["simam", "seu"])
    assert parse_override("train.grad_clip=null") == (["train", "grad_clip"], None)
    cfg = load_config(None, ["train.epochs=3", "model.name=fastdepth", "data.root=/x",
                             "model.options.max_depth=80", "data.synthetic.frames=4"])
    assert (cfg.train.epochs, cfg.model.name, cfg.data.root) == (3, "fastdepth", "/x")
    assert cfg.model.options == {"max_depth": 80} and cfg.data.synthetic.frames == 4
    with pytest.raises(ConfigError, match="not of the form dotted.key=value"):
        parse_override("train.epochs")
    with pytest.raises(ConfigError, match="train.epochs is a value"):
        apply_overrides({"train": {"epochs": 3}}, ["train.epochs.x=1"])
    original = {"train": {"epochs": 3}}
    apply_overrides(original, ["train.epochs=5"])
    assert original == {"train": {"epochs": 3}}  # overrides copy, never mutate


def test_override_beats_file_and_saved_config_round_trips(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("train: {epochs: 7, batch_size: 4}\noptim: {lr: 2.0e-4}\n")
    cfg = load_config(path, ["train.epochs=2"])
    assert (cfg.train.epochs, cfg.train.batch_size, cfg.optim.lr) == (2, 4, 2e-4)
    save_config(cfg, tmp_path / "resolved.yaml")
    assert load_config(tmp_path / "resolved.yaml") == cfg


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_shipped_configs_validate_and_name_real_components(path):
    from rtdepth.data import DATASET_KINDS
    from rtdepth.losses import create_loss
    from rtdepth.models import list_models
    from rtdepth.models.registry import _ENTRY_POINTS

    cfg = load_config(path)
    assert cfg.model.name in list_models()
    from rtdepth.models.base import DepthModel

    params = set(inspect.signature(_ENTRY_POINTS[cfg.model.name]).parameters)
    params |= set(inspect.signature(DepthModel.__init__).parameters) | {"canonical_focal", "depth_map"}  # create_model takes them for every model
    assert set(cfg.model.options) <= params, f"{path.name}: unknown model options"
    create_loss(cfg.loss.name, **cfg.loss.options)
    assert cfg.data.kind in DATASET_KINDS
    if cfg.data.augment:
        from rtdepth.data.augment import option_names, parse_recipe

        parse_recipe(cfg.data.augment)
        assert set(cfg.data.augment_options) <= set(option_names())
    if "synth" in path.name:
        assert cfg.data.synthetic is not None, "synthetic configs must run on a fresh clone"


@pytest.mark.parametrize("path", ROUTE_CONFIGS, ids=lambda p: p.name)
def test_shipped_route_configs_validate(path):
    from rtdepth.route.config import load_route_config

    cfg = load_route_config(path)
    assert len(cfg.experts) >= 2


@pytest.mark.parametrize("path", RMS_CONFIGS, ids=lambda p: p.name)
def test_shipped_rms_configs_validate(path):
    from rtdepth.rms import load_search_config

    cfg = load_search_config(path)
    assert cfg.candidates and cfg.schemes


def test_paper_recipes_in_configs():
    emt = load_config(Path(CONFIGS[0]).parent / "emtnet_kitti.yaml")
    assert (emt.optim.name, emt.optim.weight_decay, emt.optim.lr) == ("adamw", 0.1, 3.75e-4)
    assert (emt.sched.name, emt.sched.pct_start, emt.train.epochs, emt.train.batch_size) == ("onecycle", 0.3, 200, 10)
    assert (emt.data.size, emt.data.fit, emt.eval.protocol) == ("1056x320", "crop", "kitti_eigen")
    sp = load_config(Path(CONFIGS[0]).parent / "speed_nyu.yaml")
    assert (sp.optim.name, sp.optim.amsgrad, sp.optim.lr, sp.train.batch_size, sp.train.epochs) == \
        ("adam", True, 1e-4, 16, 25)
    assert (sp.data.size, sp.eval.protocol) == ("256x192", "nyu")


# --- optimisers and schedules ---------------------------------------------------------------------------
def _opt(name="adam", lr=1.0, **kw):
    p = torch.nn.Parameter(torch.zeros(2))
    return build_optimizer([p], OptimConfig(name=name, lr=lr, **kw))


def _lrs(opt, sched, n):
    out = []
    for _ in range(n):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out


def test_optimizer_kinds_and_options():
    a = _opt("adam", amsgrad=True, betas=(0.8, 0.9))
    assert isinstance(a, torch.optim.Adam) and a.defaults["amsgrad"] and a.defaults["betas"] == (0.8, 0.9)
    w = _opt("adamw", weight_decay=0.1, amsgrad=False)
    assert isinstance(w, torch.optim.AdamW) and w.defaults["weight_decay"] == 0.1
    s = _opt("sgd", momentum=0.5)
    assert isinstance(s, torch.optim.SGD) and s.defaults["momentum"] == 0.5
    with pytest.raises(ValueError, match="no trainable parameters"):
        build_optimizer([], OptimConfig())


def test_onecycle_matches_emtnet_description():
    opt = _opt(lr=1.0)
    sched = build_scheduler(opt, SchedConfig(name="onecycle", pct_start=0.3, div_factor=25, final_div_factor=4),
                            total_steps=100, steps_per_epoch=10)
    lrs = _lrs(opt, sched, 100)
    assert lrs[0] == pytest.approx(1 / 25)           # warm-up starts at max_lr / 25
    assert max(lrs) == pytest.approx(1.0) and int(torch.tensor(lrs).argmax()) == 29  # peak after 30 % of steps
    assert lrs[-1] == pytest.approx(1 / 100, rel=1e-6)  # annealed to max_lr / 100


def test_cosine_step_poly_values():
    opt = _opt(lr=2.0)
    lrs = _lrs(opt, build_scheduler(opt, SchedConfig(name="cosine", min_lr=0.0), 10, 5), 11)
    assert lrs[0] == pytest.approx(2.0) and lrs[5] == pytest.approx(1.0) and lrs[10] == pytest.approx(0.0, abs=1e-12)
    opt = _opt(lr=1.0)
    lrs = _lrs(opt, build_scheduler(opt, SchedConfig(name="step", step_epochs=2, gamma=0.5), 40, 4), 20)
    assert lrs[7] == 1.0 and lrs[8] == 0.5 and lrs[16] == 0.25   # halves every 2 epochs of 4 steps
    opt = _opt(lr=1.0)
    lrs = _lrs(opt, build_scheduler(opt, SchedConfig(name="poly", power=2.0), 10, 5), 10)
    assert lrs[5] == pytest.approx(0.25) and lrs[9] == pytest.approx(0.01)
    assert build_scheduler(_opt(), SchedConfig(name="none"), 10, 5) is None


def test_a_progress_function_drives_cosine_and_poly():
    """``progress`` (a time budget's fraction spent) replaces ``step / T``; it is clipped to [0, 1]."""
    def done(step: int) -> float:  # e.g. 0 s, half the budget, then past it
        return (0.0, 0.5)[step] if step < 2 else 1.5

    opt = _opt(lr=2.0)
    lrs = _lrs(opt, build_scheduler(opt, SchedConfig(name="cosine", min_lr=0.0), 1000, 5, progress=done), 3)
    assert lrs == pytest.approx([2.0, 1.0, 0.0], abs=1e-12)
    opt = _opt(lr=1.0)
    lrs = _lrs(opt, build_scheduler(opt, SchedConfig(name="poly", power=2.0, min_lr=0.1), 1000, 5,
                                    progress=done), 3)
    assert lrs == pytest.approx([1.0, 0.1 + 0.9 * 0.25, 0.1])
    with pytest.raises(ValueError, match="onecycle"):
        build_scheduler(_opt(), SchedConfig(name="onecycle"), 10, 5, progress=done)
