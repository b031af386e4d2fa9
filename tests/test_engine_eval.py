"""Evaluation: a perfect predictor, agreement with direct metric calls, model loading, the ``eval`` command."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import torch
from torch import nn
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.sample import make_sample
from rtdepth.engine import evaluate, infer_images, load_any, register_loader
from rtdepth.metrics import depth_metrics
from rtdepth.models import create_model
from test_engine_support import ListDataset, make_samples, tiny_model, write_folder_dataset  # noqa: F401

pytestmark = pytest.mark.usefixtures("tiny_model")


class Oracle(nn.Module):
    """Reads depth back from the image (channel 0 = depth / 10): a perfect predictor at native size."""

    input_size = (24, 32)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return 10.0 * x[:, :1]


def _oracle_dataset(n: int = 4) -> ListDataset:
    rng = np.random.default_rng(1)
    samples = []
    for i in range(n):
        depth = rng.uniform(0.5, 9.5, (24, 32)).astype(np.float32)
        depth[:4] = 0.0  # invalid rows must be ignored
        ins = np.zeros((24, 32), np.int32)
        ins[8:16, 8:20] = 1
        image = np.repeat((depth / 10.0)[..., None], 3, axis=2)
        samples.append(make_sample(image, depth, {"dataset": "oracle", "name": f"o{i}", "min_depth": 0.1,
                                                  "max_depth": 10.0}, instances=ins))
    return ListDataset(samples)


def test_perfect_predictor_gives_perfect_metrics():
    res = evaluate(Oracle(), _oracle_dataset(), batch_size=3, structure=True, per_image=True, progress=False)
    for key in ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "silog", "mae"):
        assert res[key] == pytest.approx(0.0, abs=1e-5), key
    assert res["d1"] == res["d2"] == res["d3"] == 1.0
    assert res["fg_d1"] == 1.0
    assert (res["protocol"], res["align"], res["count"], res["min_depth"], res["max_depth"]) == \
        ("none", None, 4, 0.1, 10.0)
    assert [r["name"] for r in res["per_image"]] == ["o0", "o1", "o2", "o3"]
    assert res["n_valid"] == 4 * 20 * 32  # the four zero rows are not counted


def test_evaluate_equals_direct_metric_calls_on_mixed_sizes():
    torch.manual_seed(0)
    model = create_model("engine_tiny", input_size=(24, 32)).eval()
    samples = make_samples(2, (24, 32), seed=0) + make_samples(2, (36, 48), seed=1) + make_samples(1, (30, 40), 2)
    res = evaluate(model, ListDataset(samples), batch_size=2, progress=False)
    rows = []
    for s in samples:  # the reference path: DepthModel.predict (resize in, resize out) + depth_metrics
        pred = model.predict(s["image"])[0]
        rows.append(depth_metrics(pred, s["depth"], min_depth=0.1, max_depth=10.0))
    for key in ("abs_rel", "rmse", "silog", "d1"):
        expected = math.fsum(r[key] for r in rows) / len(rows)
        assert res[key] == pytest.approx(expected, rel=1e-6), key
    # infer_images batches images of different sizes and returns each at its own size
    outs = infer_images(model, [s["image"] for s in samples])
    assert [tuple(o.shape) for o in outs] == [(1, 24, 32)] * 2 + [(1, 36, 48)] * 2 + [(1, 30, 40)]
    assert torch.allclose(outs[2], model.predict(samples[2]["image"])[0], atol=1e-6)


def test_evaluate_protocol_and_alignment_options():
    ds = _oracle_dataset(2)
    half = type("Half", (Oracle,), {"forward": lambda self, x: 5.0 * x[:, :1]})()  # right up to a scale of 2
    assert evaluate(half, ds, progress=False)["abs_rel"] == pytest.approx(0.5, abs=1e-6)
    aligned = evaluate(half, ds, align="median", progress=False)
    assert aligned["abs_rel"] == pytest.approx(0.0, abs=1e-5) and aligned["align"] == "median"
    assert aligned["scale"] == pytest.approx(2.0, rel=1e-5)
    relative = Oracle()
    relative.output_kind = "relative_inverse"
    with pytest.raises(ValueError, match="relative_inverse depth.*pass align="):
        evaluate(relative, ds, progress=False)
    with pytest.raises(ValueError, match="protocol must be one of"):
        evaluate(Oracle(), ds, protocol="eigen", progress=False)
    with pytest.raises(ValueError, match="none of the 2 images has valid ground truth"):
        evaluate(Oracle(), ds, min_depth=20.0, max_depth=30.0, progress=False)


def test_load_any_folders_files_and_errors(tmp_path):
    model = create_model("engine_tiny")
    model.save_pretrained(tmp_path / "m")
    (tmp_path / "run").mkdir()
    model.save_pretrained(tmp_path / "run" / "model")
    x = torch.rand(1, 3, 24, 32)
    for path in (tmp_path / "m", tmp_path / "run", str(tmp_path / "m")):
        loaded = load_any(path)
        assert not loaded.training and torch.allclose(loaded(x), model.eval()(x))
    assert load_any(model) is model
    with pytest.raises(FileNotFoundError, match="no such model folder or file"):
        load_any(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="neither a model folder"):
        load_any(tmp_path / "empty")
    (tmp_path / "m.xyz").write_bytes(b"\x00")
    with pytest.raises(ValueError, match=r"m.xyz: cannot load a model from a .xyz file"):
        load_any(tmp_path / "m.xyz")
    register_loader(".fake", lambda p: Oracle())
    try:
        (tmp_path / "m.fake").write_bytes(b"")
        assert isinstance(load_any(tmp_path / "m.fake"), Oracle)
    finally:
        from rtdepth.engine import inference

        inference._LOADERS.pop(".fake")


def test_eval_command_writes_json_csv_and_names_the_protocol(tmp_path):
    root = write_folder_dataset(tmp_path / "tiny", n_train=2, n_val=3)
    create_model("engine_tiny").save_pretrained(tmp_path / "m")
    runner = CliRunner()
    res = runner.invoke(app, ["eval", str(tmp_path / "m"), "--data", f"folder:{root}", "--split", "val",
                              "--json", str(tmp_path / "r.json"), "--csv", str(tmp_path / "r.csv"),
                              "--batch-size", "2", "--no-progress"], terminal_width=200)
    assert res.exit_code == 0, res.output
    assert "protocol none" in res.output and "align none" in res.output and "abs_rel" in res.output
    result = json.loads((tmp_path / "r.json").read_text())
    assert (result["protocol"], result["align"], result["count"], result["split"]) == ("none", None, 3, "val")
    assert {"fg_d1", "edge_acc", "dbe_acc"} <= set(result)  # structure metrics by default
    with (tmp_path / "r.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in rows] == ["f002", "f003", "f004"]
    mean = sum(float(r["abs_rel"]) for r in rows) / 3
    assert mean == pytest.approx(result["abs_rel"], rel=1e-6)
    res = runner.invoke(app, ["eval", str(tmp_path / "m"), "--data", f"folder:{root}", "--protocol", "eigen"])
    assert res.exit_code == 2 and "--protocol must be one of" in res.output
    res = runner.invoke(app, ["eval", str(tmp_path / "nope"), "--data", f"folder:{root}", "--no-progress"])
    assert res.exit_code == 2 and "no such model folder" in res.output  # bad input: the usage exit code


# --- issue 9: unknown kinds, datasets without splits, images without ground truth ---------------------------
def test_one_split_rule_for_every_kind(tmp_path):
    from rtdepth.data.readers import parse_data_spec, resolve_split

    root = write_folder_dataset(tmp_path / "tiny", n_train=2, n_val=1)
    assert resolve_split("folder", root, "") == (None, None) and resolve_split("folder", root, None) == (None, None)
    assert resolve_split("folder", root, "test") == ("test", None)  # has splits: the reader names the ones it has
    for p in root.glob("*.txt"):
        p.unlink()
    split, notice = resolve_split("folder", root, "test")
    assert split is None and "has no splits" in notice and "using the whole dataset" in notice
    seq = tmp_path / "tum_seq"  # one TUM sequence: no splits; a folder of sequences: splits are sequences
    seq.mkdir()
    (seq / "rgb.txt").write_text("# timestamp filename\n")
    assert resolve_split("tum", seq, "test")[0] is None
    assert resolve_split("tum", tmp_path, "tum_seq") == ("tum_seq", None)
    (tmp_path / "eigen.txt").touch()  # KITTI given as its list file: that file is the whole dataset
    assert resolve_split("kitti", tmp_path / "eigen.txt", "test")[0] is None
    assert resolve_split("kitti", tmp_path, "test") == ("test", None)
    (tmp_path / "diml").mkdir()
    assert resolve_split("diml", tmp_path / "diml", "test")[0] is None
    (tmp_path / "diml" / "test").mkdir()
    assert resolve_split("diml", tmp_path / "diml", "test") == ("test", None)
    with pytest.raises(ValueError, match=r"unknown dataset kind 'foo' in 'foo:/x'; valid kinds: 7scenes, diml, folder, frames, kitti"):
        parse_data_spec("foo:/x")
    assert parse_data_spec("nyu:/d") == ("nyu", "/d") and parse_data_spec("/d/x") == ("folder", "/d/x")


def test_eval_command_falls_back_to_the_whole_dataset_and_counts_images_without_ground_truth(tmp_path):
    root = write_folder_dataset(tmp_path / "tiny", n_train=3, n_val=0)
    (root / "train.txt").unlink()
    (root / "val.txt").unlink()
    from rtdepth.data.io import write_depth_png

    write_depth_png(root / "depth" / "f001.png", np.zeros((24, 32), np.float32), 1000.0)  # no valid pixel
    create_model("engine_tiny").save_pretrained(tmp_path / "m")
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "m"), "--data", f"folder:{root}", "--no-progress",
                                   "--json", str(tmp_path / "r.json")], terminal_width=200)
    assert res.exit_code == 0, res.output
    assert "has no splits" in res.output and "using the whole dataset" in res.output
    assert "1 of 3 images have no valid ground truth" in res.output
    result = json.loads((tmp_path / "r.json").read_text())
    assert (result["count"], result["n_empty"], result["split"]) == (3, 1, None)
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "m"), "--data", f"foo:{root}", "--no-progress"])
    assert res.exit_code == 2 and "unknown dataset kind 'foo'" in res.output and "tum" in res.output


def test_eval_on_one_real_tum_sequence_with_the_default_split(tmp_path, real_fixtures):
    create_model("engine_tiny").save_pretrained(tmp_path / "m")
    res = CliRunner().invoke(app, ["eval", str(tmp_path / "m"), "--data", f"tum:{real_fixtures / 'tum_fr1_desk'}",
                                   "--no-structure", "--no-progress", "--json", str(tmp_path / "r.json")],
                             terminal_width=240)
    assert res.exit_code == 0, res.output
    assert "split 'test' is not defined; using the whole dataset" in res.output
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["split"] is None and result["count"] == 9
