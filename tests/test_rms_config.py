"""The search config: presets validate and build, errors name the key, preset + file + override merging."""

from __future__ import annotations

import pytest
import yaml
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.models import create_model, model_tags
from rtdepth.rms import ConfigError, list_presets, load_search_config, preset_dict, validate_search_config
from rtdepth.rms.config import check_scheme

APPLICATION_PRESETS = ("car", "outdoor_robot", "indoor_robot", "edge_cpu")


def test_the_application_presets_exist_with_the_papers_car_budgets():
    names = list_presets()
    assert set(APPLICATION_PRESETS) | {"quick", "micro"} <= set(names)
    car = load_search_config(preset="car")
    assert car.budgets.gamma == 0.05 and car.budgets.tau_ms == 100.0  # §6: gamma 0.05, tau 100 ms
    assert car.training.epochs == 20 and car.training.batch_size == 4  # §6: 20 epochs, batch 4
    assert len(car.recipes) == 17 and car.recipes[12] == "ori+flip+mask+cutflip"  # Table 3's rows
    assert {"fp32", "fp16", "prune:0.05", "prune:0.1", "prune:0.15", "prune:0.1+fp16"} <= set(car.schemes)
    # an application preset inherits from another and overrides its budgets
    robot = load_search_config(preset="outdoor_robot")
    assert robot.recipes == car.recipes and robot.budgets.tau_ms < car.budgets.tau_ms
    quick = load_search_config(preset="quick")
    assert len(quick.candidates) == 3 and len(quick.recipes) == 3 and len(quick.losses) == 2
    assert quick.schemes == ["fp32", "fp16", "prune:0.1", "int8"]


@pytest.mark.parametrize("name", sorted(set(list_presets()) - {"car", "outdoor_robot"}))
def test_every_preset_validates_and_its_realtime_candidates_build(name):
    cfg = load_search_config(preset=name)
    for c in cfg.candidates:
        if "realtime" in model_tags(c.name):
            m = create_model(c.name, **c.options)
            assert m.max_depth == c.options.get("max_depth", m.max_depth)
    for step in ("step1", "step2"):
        assert cfg.training.for_step(step).epochs >= 1


def test_kitti_presets_build_their_candidates():
    for name in ("car", "outdoor_robot"):
        for c in load_search_config(preset=name).candidates:
            assert tuple(create_model(c.name, **c.options).input_size) == (192, 640)


def _minimal(**extra):
    d = {"candidates": [{"name": "speed_050"}], "data": {"root": "/nowhere"},
         "budgets": {"gamma": 0.1, "tau_ms": 50}}
    d.update(extra)
    return d


@pytest.mark.parametrize("data, message", [
    (_minimal(budgets={"gamma": 0.1, "tau_ms": 50, "gama": 1}), "budgets.gama: extra inputs are not permitted"),
    (_minimal(budgets={"gamma": 0.1}), "budgets.tau_ms: field required"),
    (_minimal(budgets={"gamma": -1, "tau_ms": 5}), "budgets.gamma: input should be greater than 0"),
    (_minimal(candidates=[{"name": "speeed"}]), "unknown model 'speeed'; did you mean"),
    (_minimal(candidates=[]), "candidates: list should have at least 1 item"),
    (_minimal(candidates=[{"name": "speed"}, {"name": "speed"}]), "['speed'] appear(s) more than once"),
    (_minimal(candidates=[{"name": "speed", "align": "median"}]), "align='median' is for models evaluated without"),
    (_minimal(candidates=[{"name": "speed"}, {"name": "speed", "label": "b"}]), "candidates 0 and 1 are the same"),
    (_minimal(losses=["sig", {"name": "sig", "label": "S"}]), "losses 0 and 1 are the same configuration"),
    (_minimal(recipes=["ori+flipp"]), "recipe 0 ('ori+flipp'): unknown augmentation 'flipp'"),
    (_minimal(recipes=["ori+flip", "Ori.+Flip"]), "recipe 1 ('Ori.+Flip') repeats recipe 0"),
    (_minimal(schemes=["fp16", "int4"]), "scheme 1: scheme 'int4': unknown step"),
    (_minimal(schemes=["prune:1.5"]), "ratio must lie strictly between 0 and 1"),
    (_minimal(schemes=["fp16+int8"]), "are both precision steps"),
    (_minimal(losses=["sig", "l2"]), "unknown loss 'l2'"),
    (_minimal(training={"step2": {"epoch": 3}}), "training.step2: unknown key(s) ['epoch']"),
    (_minimal(training={"step1": {"epochs": 0}}), "training.step1: epochs: input should be greater than or equal"),
    (_minimal(data={"kind": "kittti", "root": "/x"}), "unknown dataset kind 'kittti'"),
    (_minimal(data={}), "give data.root (an existing dataset) or a data.synthetic block"),
    (_minimal(executor={"kind": "process", "address": "ray://x"}), "executor.address applies to the ray executor"),
    (_minimal(compression={"finetune": {"epochs": 1, "lr": 0}}), "compression.finetune.lr: input should be greater"),
])
def test_errors_name_the_offending_key(data, message):
    with pytest.raises(ConfigError) as err:
        validate_search_config(data, source="my.yaml")
    assert str(err.value).startswith("my.yaml: ")
    assert message in str(err.value)


def test_schemes_and_recipes_are_canonicalised():
    cfg = validate_search_config(_minimal(recipes=["Ori.+Flip+Mask+CF"], schemes=[" Prune:0.10+FP16 ", "int8"]))
    assert cfg.recipes == ["ori+flip+mask+cutflip"]
    assert cfg.schemes == ["prune:0.1+fp16", "int8"]
    assert check_scheme("sprune:0.25+int8") == "sprune:0.25+int8"
    cfg = validate_search_config(_minimal(losses=["sig", {"name": "berhu", "label": "BerhuL"}]))
    assert [l.display for l in cfg.losses] == ["sig", "BerhuL"]


def test_file_over_preset_then_overrides(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"preset": "quick", "budgets": {"gamma": 0.3}, "recipes": ["ori"],
                                    "training": {"epochs": 3}}))
    cfg = load_search_config(path, overrides=["budgets.tau_ms=20", "training.step2.epochs=5"])
    q = preset_dict("quick")
    assert cfg.budgets.gamma == 0.3 and cfg.budgets.tau_ms == 20.0  # file, then override
    assert cfg.budgets.size_mb == q["budgets"]["size_mb"]  # mappings merge: the preset's size budget stays
    assert cfg.recipes == ["ori"]  # lists are replaced
    assert cfg.training.epochs == 3 and cfg.training.batch_size == q["training"]["batch_size"]
    assert cfg.training.for_step("step2").epochs == 5 and cfg.training.for_step("step1").epochs == 3
    with pytest.raises(ConfigError, match="names preset 'quick' but 'car' was asked for"):
        load_search_config(path, preset="car")
    with pytest.raises(ConfigError, match="unknown preset 'lorry'"):
        load_search_config(preset="lorry")
    with pytest.raises(ConfigError, match="config file not found|search config not found"):
        load_search_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="give a search config file or a preset"):
        load_search_config()


def test_cli_lists_presets_and_reports_config_errors(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["rms", "--list-presets"])
    assert res.exit_code == 0
    for name in APPLICATION_PRESETS:
        assert name in res.output
    assert "gamma=0.05 tau_ms=100.0" in res.output
    res = runner.invoke(app, ["rms", "--preset", "quick", "--out", str(tmp_path / "o"), "budgets.gama=1"])
    assert res.exit_code == 2 and "budgets.gama: extra inputs are not permitted" in res.output
    res = runner.invoke(app, ["rms", "--preset", "quick"])
    assert res.exit_code == 2 and "--out DIR is required" in res.output
