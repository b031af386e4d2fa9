"""ONNX export: every real-time model exports and verifies against PyTorch on rendered frames; a perturbed
graph fails verification; the command line exits non-zero when the tolerance is exceeded."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch
from onnx import numpy_helper
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.deploy import ExportError, export_onnx, read_artifact, verification_samples, verify_onnx
from rtdepth.models import create_model, list_models

# SPEED and FastDepth at their native size (the sizes the speed goals are stated at), the rest small
NATIVE = {"speed", "fastdepth", "fastdepth_nyu", "speed_96x128"}
SMALL = {"emtnet": (64, 128), "monodepth": (64, 128), "speed": (96, 128)}


def _small_size(name: str) -> tuple[int, int]:
    return next(v for k, v in SMALL.items() if name.startswith(k))


def lively(model: torch.nn.Module, images: list[torch.Tensor]) -> torch.nn.Module:
    """Set BatchNorm statistics from real frames (a random-init model in eval mode with unit statistics
    predicts an almost constant map, which would make the comparison weak)."""
    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.momentum = None  # cumulative average: one pass sets the statistics of the batch
    model.train()
    with torch.no_grad():
        model(torch.stack(images))
    return model.eval()


# EMTNet's 26 transformer/conv blocks take ~8 s to trace on a busy core: the fast tests use one block per
# stage (the same LB/MTB/MoSA code); the full depths are exported in the slow test below.
SHALLOW = {"depths": (1, 1, 1, 1)}


def build(name: str, full: bool = False) -> torch.nn.Module:
    torch.manual_seed(0)
    if name in NATIVE:
        model = create_model(name)
    else:
        extra = SHALLOW if name.startswith("emtnet") and not full else {}
        model = create_model(name, input_size=_small_size(name), **extra)
    imgs, _ = verification_samples(model.input_size, 2, max_depth=model.max_depth)
    return lively(model, imgs)


@pytest.mark.parametrize("name", list_models(tag="realtime"))
def test_every_realtime_model_exports_and_verifies(name, tmp_path):
    model = build(name)
    path = tmp_path / f"{name}.onnx"
    report = export_onnx(model, path, num_samples=2)
    v = report.verification
    assert report.passed and v is not None and v.passed
    assert v.samples == 2 and v.source.startswith("synthetic:")
    assert v.max_rel <= 1e-3 and v.max_abs == pytest.approx(v.max_rel * (model.max_depth - model.min_depth))
    assert v.mean_abs <= v.max_abs
    # the graph: input 'image' raw RGB at the export size, output 'depth' at the model's output stride
    proto = onnx.load(str(path))
    assert [i.name for i in proto.graph.input] == ["image"]
    assert [o.name for o in proto.graph.output] == ["depth"]
    dims = [d.dim_value for d in proto.graph.input[0].type.tensor_type.shape.dim]
    assert dims == [1, 3, *model.input_size]
    with torch.no_grad():
        ref = model(torch.rand(1, 3, *model.input_size))
    assert report.output_size == tuple(ref.shape[-2:])
    assert report.size_bytes == path.stat().st_size
    info = read_artifact(path)  # the bare file describes itself through its metadata
    assert info.format == "onnx" and info.precision == "fp32"
    assert info.input_size == model.input_size
    assert (info.min_depth, info.max_depth) == (model.min_depth, model.max_depth)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in list_models(tag="realtime") if n.startswith("emtnet")])
def test_full_depth_emtnet_exports_and_verifies(name, tmp_path):
    model = build(name, full=True)
    report = export_onnx(model, tmp_path / f"{name}.onnx", num_samples=2)
    assert report.passed and report.verification.max_rel <= 1e-3


def _perturb(src, dst, scale: float = 0.5, seed: int = 0) -> None:
    """Add Gaussian noise of ``scale`` × each Conv weight's std to every Conv weight initializer."""
    proto = onnx.load(str(src))
    conv_weights = {n.input[1] for n in proto.graph.node if n.op_type == "Conv"}
    rng = np.random.default_rng(seed)
    for i, init in enumerate(proto.graph.initializer):
        if init.name in conv_weights:
            w = numpy_helper.to_array(init).astype(np.float32)
            w = w + rng.normal(0, scale * (w.std() + 1e-8), w.shape).astype(np.float32)
            proto.graph.initializer[i].CopyFrom(numpy_helper.from_array(w, init.name))
    onnx.save(proto, str(dst))


def test_perturbed_onnx_fails_verification(tmp_path):
    model = build("fastdepth")
    good = tmp_path / "good.onnx"
    export_onnx(model, good, num_samples=2)
    bad = tmp_path / "bad.onnx"
    _perturb(good, bad)
    v_good = verify_onnx(good, model, num_samples=2)
    v_bad = verify_onnx(bad, model, num_samples=2)
    assert v_good.passed
    assert not v_bad.passed
    assert v_bad.max_rel > 1e-3 and v_bad.max_abs > 100 * v_good.max_abs


def test_export_raises_when_tolerance_exceeded(tmp_path):
    model = build("speed_96x128")
    with pytest.raises(ExportError) as err:
        export_onnx(model, tmp_path / "m.onnx", num_samples=1, tol=1e-15)
    assert err.value.report is not None and not err.value.report.passed
    assert "tol 1e-15" in str(err.value)
    assert (tmp_path / "m.onnx").is_file()  # kept for inspection


def test_export_other_size_batch_and_dataset_samples(tmp_path):
    from rtdepth.data.synthetic import render_dataset
    from rtdepth.data.readers import load_dataset

    render_dataset(tmp_path / "data", scene="indoor", sequences=1, frames=2, size=(48, 64), seed=3)
    ds = load_dataset("folder", str(tmp_path / "data"))
    model = build("speed_96x128")
    report = export_onnx(model, tmp_path / "m.onnx", size=(64, 96), batch=2, samples=ds, num_samples=3)
    assert report.input_size == (64, 96) and report.batch == 2
    assert report.output_size == (16, 24)  # output stride 4
    assert report.verification.source.startswith("dataset") and report.verification.samples == 2
    assert report.verification.passed
    proto = onnx.load(str(tmp_path / "m.onnx"))
    assert [d.dim_value for d in proto.graph.input[0].type.tensor_type.shape.dim] == [2, 3, 64, 96]
    assert read_artifact(tmp_path / "m.onnx").input_size == (64, 96)


def test_verification_samples_are_real_frames():
    imgs, source = verification_samples((48, 64), 3, max_depth=80.0)
    assert source.startswith("synthetic:outdoor") and len(imgs) == 3
    assert all(i.shape == (3, 48, 64) and i.dtype == torch.float32 for i in imgs)
    assert all(0 <= float(i.min()) and float(i.max()) <= 1 and float(i.std()) > 0.01 for i in imgs)
    assert not torch.equal(imgs[0], imgs[2])  # the camera moves


def test_export_bad_arguments(tmp_path):
    model = create_model("speed_96x128")
    with pytest.raises(ValueError, match=r"\.onnx"):
        export_onnx(model, tmp_path / "m.bin", verify=False)
    with pytest.raises(ValueError, match="exporter"):
        export_onnx(model, tmp_path / "m.onnx", exporter="tflite", verify=False)
    with pytest.raises(TypeError, match="DepthModel"):
        export_onnx(torch.nn.Conv2d(3, 1, 1), tmp_path / "m.onnx", verify=False)
    with pytest.raises(ExportError, match="cannot export"):
        export_onnx(model, tmp_path / "m.onnx", size=(100, 130), exporter="legacy", verify=False)


def test_cli_export(tmp_path):
    model = build("speed_96x128")
    model.save_pretrained(tmp_path / "model")
    runner = CliRunner()
    out = tmp_path / "m.onnx"
    res = runner.invoke(app, ["export", str(tmp_path / "model"), "--format", "onnx", "--out", str(out),
                              "--samples", "1"])
    assert res.exit_code == 0, res.output
    assert "verified on 1 samples" in res.output
    side = json.loads((tmp_path / "m.onnx.json").read_text())
    assert side["format"] == "onnx" and side["input_size"] == [96, 128] and side["verification"]["passed"]
    assert side["source_model"] == str(tmp_path / "model")
    # a tolerance no float computation meets: the command must fail
    res = runner.invoke(app, ["export", str(tmp_path / "model"), "--out", str(tmp_path / "x.onnx"),
                              "--samples", "1", "--tol", "1e-15"])
    assert res.exit_code == 1
    assert "disagrees" in res.output
    res = runner.invoke(app, ["export", str(tmp_path / "model"), "--out", str(out), "--format", "tflite"])
    assert res.exit_code == 2
