"""Artifacts and the runtime: metadata round trips and errors, PyTorch folder vs ONNX file vs artifact folder
giving the same predictions, PyTorch modes, provider errors, and ``load_any`` opening ONNX artifacts."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from rtdepth.deploy import (ArtifactError, OnnxRuntime, RuntimeConfigError, TorchRuntime, export_onnx,
                            load_runtime, read_artifact, verification_samples, write_artifact, write_sidecar)
from rtdepth.deploy.artifact import safetensors_precision
from rtdepth.models import create_model

TOL = 1e-3  # of the depth range, as the export's verification


def lively(model, images):
    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.momentum = None
    model.train()
    with torch.no_grad():
        model(torch.stack(images))
    return model.eval()


@pytest.fixture(scope="module")
def speed_files(tmp_path_factory):
    """SPEED at its native 192×256 with frame statistics: a model folder, its ONNX export, the model."""
    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("rt")
    model = create_model("speed")
    imgs, _ = verification_samples(model.input_size, 2)
    model = lively(model, imgs)
    model.save_pretrained(root / "model")
    export_onnx(model, root / "speed.onnx", num_samples=1)
    return root, model


@pytest.fixture(scope="module")
def frames():
    imgs, _ = verification_samples((150, 200), 2)  # not the native size: predict resizes both ways
    return torch.stack(imgs)


def test_torch_folder_and_onnx_predict_the_same(speed_files, frames):
    root, model = speed_files
    rt_torch = load_runtime(root / "model", threads=1)
    rt_onnx = load_runtime(root / "speed.onnx", threads=1)
    assert isinstance(rt_torch, TorchRuntime) and isinstance(rt_onnx, OnnxRuntime)
    assert rt_torch.backend == "torch" and rt_onnx.backend == "onnxruntime"
    assert rt_torch.input_size == rt_onnx.input_size == (192, 256)
    assert rt_torch.threads == rt_onnx.threads == 1
    assert rt_torch.precision == rt_onnx.precision == "fp32"
    assert (rt_onnx.min_depth, rt_onnx.max_depth) == (model.min_depth, model.max_depth)
    d_ref = model.predict(frames)
    d_torch = rt_torch.predict(frames)
    d_onnx = rt_onnx.predict(frames)
    assert d_torch.shape == d_onnx.shape == (2, 1, 150, 200)
    assert torch.equal(d_torch, d_ref)  # eager is the model itself
    rng = model.max_depth - model.min_depth
    assert float((d_onnx - d_torch).abs().max()) <= TOL * rng
    assert float(d_torch.std()) > 1e-3  # a non-constant map, so the comparison means something
    # [3,H,W] input and native-size forward
    assert torch.equal(rt_onnx.predict(frames[0]), d_onnx[:1])
    native = torch.nn.functional.interpolate(frames, size=(192, 256), mode="bilinear", align_corners=False)
    out = rt_onnx.forward(native)
    assert out.shape == (2, 1, 48, 64) and out.dtype == torch.float32  # static batch 1: looped over the batch
    assert float((out - model(native).detach()).abs().max()) <= TOL * rng
    assert rt_onnx.files() == [root / "speed.onnx"]
    assert rt_onnx.model_name == rt_torch.model_name == "speed"


def test_artifact_folders_load_like_their_files(speed_files, frames, tmp_path):
    import shutil

    root, model = speed_files
    onnx_dir, torch_dir = tmp_path / "a_onnx", tmp_path / "a_torch"
    onnx_dir.mkdir()
    shutil.copy(root / "speed.onnx", onnx_dir / "model.onnx")
    info = write_artifact(onnx_dir, format="onnx", scheme="fp32", model=model, calibration={"samples": 0})
    assert info.file == onnx_dir / "model.onnx" and info.input_size == (192, 256)
    shutil.copytree(root / "model", torch_dir / "model")
    write_artifact(torch_dir, format="torch", scheme="prune:0.0", source_model=root / "model", model=model)
    a = load_runtime(onnx_dir, threads=1)
    b = load_runtime(torch_dir, threads=1)
    assert a.backend == "onnxruntime" and b.backend == "torch" and b.info.scheme == "prune:0.0"
    ref = load_runtime(root / "speed.onnx", threads=1).predict(frames)
    assert torch.equal(a.predict(frames), ref)
    assert torch.equal(b.predict(frames), model.predict(frames))
    assert b.files() == [torch_dir / "model" / "config.json", torch_dir / "model" / "model.safetensors"]


def test_load_any_opens_onnx_files_and_artifact_folders(speed_files, frames, tmp_path):
    import shutil

    from rtdepth.engine import infer_images, load_any

    root, model = speed_files
    rt = load_any(root / "speed.onnx")
    assert isinstance(rt, OnnxRuntime)
    preds = infer_images(rt, [frames[0], frames[1]])  # a batch of 2 through the static-batch graph
    assert [p.shape for p in preds] == [(1, 150, 200)] * 2
    assert torch.allclose(torch.stack(preds), rt.predict(frames), atol=1e-6)
    shutil.copy(root / "speed.onnx", tmp_path / "model.onnx")
    write_artifact(tmp_path, format="onnx", model=model)
    assert isinstance(load_any(tmp_path), OnnxRuntime)


@pytest.mark.parametrize("mode,tol", [("channels_last", 1e-5), ("jit", 1e-4), ("bf16", 0.02), ("jit_bf16", 0.02)])
def test_torch_modes_agree_with_eager(speed_files, frames, mode, tol):
    root, model = speed_files
    rt = load_runtime(root / "model", threads=1, mode=mode)
    assert rt.mode == mode and rt.name == f"torch/{mode}"
    d = rt.predict(frames)
    ref = model.predict(frames)
    assert float((d - ref).abs().max()) <= tol * (model.max_depth - model.min_depth)
    assert d.dtype == torch.float32


def test_runtime_input_checks(speed_files):
    root, _ = speed_files
    rt = load_runtime(root / "speed.onnx", threads=1)
    with pytest.raises(ValueError, match=r"native size 256x192"):
        rt.forward(torch.rand(1, 3, 96, 128))
    with pytest.raises(ValueError, match=r"\[B,3,H,W\]"):
        rt.predict(torch.rand(1, 1, 96, 128))
    with pytest.raises(TypeError, match="torch.Tensor"):
        rt.predict(np.zeros((3, 96, 128), np.float32))


def test_provider_and_mode_errors(speed_files):
    import onnxruntime as ort

    root, _ = speed_files
    if "TensorrtExecutionProvider" not in ort.get_available_providers():
        with pytest.raises(RuntimeConfigError, match=r"TensorrtExecutionProvider.*not available.*CPUExecutionProvider"):
            load_runtime(root / "speed.onnx", provider="tensorrt")
    with pytest.raises(RuntimeConfigError, match="not available"):
        load_runtime(root / "speed.onnx", provider="NoSuchExecutionProvider")
    with pytest.raises(RuntimeConfigError, match="applies to PyTorch"):
        load_runtime(root / "speed.onnx", mode="jit")
    with pytest.raises(RuntimeConfigError, match="unknown PyTorch mode"):
        load_runtime(root / "model", mode="turbo")
    with pytest.raises(RuntimeConfigError, match="does not apply to a PyTorch model"):
        load_runtime(root / "model", provider="tensorrt")
    with pytest.raises(RuntimeConfigError, match="threads"):
        load_runtime(root / "speed.onnx", threads=0)
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeConfigError, match="CUDA is not available"):
            load_runtime(root / "model", provider="cuda")
    rt = load_runtime(root / "speed.onnx", provider="cpu", threads=2)
    assert rt.provider == "CPUExecutionProvider" and rt.threads == 2
    assert rt.session.get_session_options().intra_op_num_threads == 2
    rt = load_runtime(root / "speed.onnx", threads=1, session_config={"session.intra_op.allow_spinning": "0"})
    assert rt.session.get_session_options().get_session_config_entry("session.intra_op.allow_spinning") == "0"
    with pytest.raises(RuntimeConfigError, match="optimization"):
        load_runtime(root / "speed.onnx", optimization="max")
    with pytest.raises(RuntimeConfigError, match="apply to ONNX Runtime"):
        load_runtime(root / "model", optimization="all")


# --- artifact metadata ----------------------------------------------------------------------------------
def test_artifact_round_trip_and_sidecar(speed_files, tmp_path):
    import shutil

    root, model = speed_files
    shutil.copy(root / "speed.onnx", tmp_path / "m.onnx")
    info = write_sidecar(tmp_path / "m.onnx", scheme="int8", precision="int8", calibration="folder:x",
                         model=model, extra={"note": "hand-written"})
    meta = json.loads((tmp_path / "m.onnx.json").read_text())
    assert meta == {"scheme": "int8", "source_model": None, "calibration": "folder:x", "format": "onnx",
                    "file": "m.onnx", "input_size": [192, 256], "min_depth": 0.1, "max_depth": 10.0,
                    "output_kind": "metric", "precision": "int8", "note": "hand-written"}
    back = read_artifact(tmp_path / "m.onnx")
    assert back.precision == "int8" and back.extra == {"note": "hand-written"}
    assert back.to_dict() == meta == info.to_dict()
    assert read_artifact(tmp_path / "m.onnx.json").file == tmp_path / "m.onnx"


def test_artifact_errors(speed_files, tmp_path):
    root, model = speed_files
    with pytest.raises(ArtifactError, match="write the model"):
        write_artifact(tmp_path, format="onnx", model=model)
    with pytest.raises(ArtifactError, match="'format'"):
        write_artifact(tmp_path, format="tflite", model=model)
    (tmp_path / "model.onnx").write_bytes((root / "speed.onnx").read_bytes())
    with pytest.raises(ArtifactError, match="'precision'"):
        write_artifact(tmp_path, format="onnx", precision="int4", model=model)
    with pytest.raises(ArtifactError, match="min_depth < max_depth"):
        write_artifact(tmp_path, format="onnx", min_depth=5.0, max_depth=1.0)
    write_artifact(tmp_path, format="onnx", model=model)
    meta_path = tmp_path / "artifact.json"
    meta = json.loads(meta_path.read_text())
    for key, value, match in [("input_size", [192], "input_size"), ("format", None, "missing 'format'"),
                              ("file", "nope.onnx", "nope.onnx")]:
        bad = dict(meta)
        if value is None:
            bad.pop(key)
        else:
            bad[key] = value
        meta_path.write_text(json.dumps(bad))
        with pytest.raises(ArtifactError, match=match):
            read_artifact(tmp_path)
    meta_path.write_text("{not json")
    with pytest.raises(ArtifactError, match="artifact.json: not valid JSON"):
        read_artifact(tmp_path)
    meta_path.write_text(json.dumps({**meta, "input_size": [96, 128]}))
    with pytest.raises(ValueError, match=r"disagrees with the graph's input \[192, 256\]"):
        load_runtime(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such artifact"):
        read_artifact(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ArtifactError, match="neither artifact.json nor config.json"):
        read_artifact(tmp_path / "empty")


def test_plain_folder_precision_from_safetensors_header(speed_files, tmp_path):
    root, model = speed_files
    info = read_artifact(root / "model")
    assert info.format == "torch" and info.precision == "fp32" and info.extra["model_name"] == "speed"
    half = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    save_file({k: v.contiguous() for k, v in half.items()}, str(tmp_path / "w.safetensors"))
    assert safetensors_precision(tmp_path / "w.safetensors") == "fp16"
    assert safetensors_precision(root / "model" / "model.safetensors") == "fp32"


_COMPILE_SCRIPT = """
import sys, torch
from rtdepth.deploy import load_runtime
torch.set_num_threads(1)
frames = torch.load(sys.argv[2])
rt = load_runtime(sys.argv[1], threads=1, mode="compile")
torch.save(rt.predict(frames), sys.argv[3])
"""


@pytest.mark.slow
def test_compile_mode_agrees_with_eager(speed_files, frames, tmp_path):
    """torch.compile (Inductor, freezing) compiles for a minute or more on this machine. It runs in a fresh
    interpreter: Inductor's compiled kernels crash (SIGSEGV) in a process that has loaded OpenVINO's runtime
    (its own oneDNN/TBB), which the OpenVINO tests before this one do."""
    import subprocess
    import sys

    root, model = speed_files
    torch.save(frames, tmp_path / "frames.pt")
    res = subprocess.run([sys.executable, "-c", _COMPILE_SCRIPT, str(root / "model"), str(tmp_path / "frames.pt"),
                          str(tmp_path / "depth.pt")], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    d = torch.load(tmp_path / "depth.pt")
    assert float((d - model.predict(frames)).abs().max()) <= 1e-4 * (model.max_depth - model.min_depth)
