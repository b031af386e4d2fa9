"""The backend table and the OpenVINO backend: OpenVINO fp32 equals PyTorch (as the ONNX export does), bf16
and NNCF INT8 stay within stated tolerances on rendered frames, IR artifacts round-trip through
``load_runtime``, the IR's MAC count equals the ONNX graph's, ``backend="auto"`` picks a runtime within its
tolerance, and ``rtdepth bench`` fails on bad targets with one line. Skips cleanly without openvino / nncf."""

from __future__ import annotations

import json

import pytest
import torch

from rtdepth.deploy import RuntimeConfigError, export_onnx, load_runtime, read_artifact, verification_samples
from rtdepth.deploy.backends import available_backends, get_backend, list_backends
from rtdepth.models import create_model

SIZE = (64, 96)
TOL = 1e-3  # of the depth range: the ONNX export's verification tolerance
BF16_TOL = 0.02  # mean relative deviation from fp32 (bf16 keeps 8 mantissa bits: ~0.4 % per rounding)
INT8_TOL = 0.05  # mean relative deviation of the NNCF INT8 model from fp32 on rendered frames


def _mean_rel(a: torch.Tensor, ref: torch.Tensor) -> float:
    return float(((a - ref).abs() / ref.clamp_min(1e-6)).mean())


def _lively(model, images):
    """Set BatchNorm statistics from rendered frames, so activations (and INT8 ranges) are those of images."""
    for m in model.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.momentum = None
    model.train()
    with torch.no_grad():
        model(images)
    return model.eval()


@pytest.fixture(scope="module")
def frames():
    imgs, _ = verification_samples(SIZE, 4)
    return torch.stack(imgs)


@pytest.fixture(scope="module")
def speed(tmp_path_factory, frames):
    """A width-0.5 SPEED at 64×96 with frame statistics: the model, its folder and its ONNX export."""
    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("ov")
    model = _lively(create_model("speed", input_size=SIZE, width=0.5), frames)
    folder = model.save_pretrained(root / "model")
    export_onnx(model, root / "speed.onnx", num_samples=1)
    return model, folder, root / "speed.onnx"


# --- the table (no openvino needed) ------------------------------------------------------------------------
def test_backend_table_errors_name_the_problem(speed, frames):
    model, folder, onnx = speed
    assert list_backends() == ["torch", "onnxruntime", "openvino"]
    assert "torch" in available_backends()
    with pytest.raises(RuntimeConfigError, match=r"unknown backend 'tflite'.*torch"):
        load_runtime(onnx, backend="tflite")
    with pytest.raises(RuntimeConfigError, match="PyTorch cannot run a 'onnx' artifact"):
        load_runtime(onnx, backend="torch")
    with pytest.raises(RuntimeConfigError, match="bf16 needs --backend openvino"):
        load_runtime(onnx, backend="onnxruntime", precision="bf16")
    with pytest.raises(RuntimeConfigError, match="fp16' on PyTorch needs CUDA"):
        load_runtime(folder, precision="fp16")
    with pytest.raises(RuntimeConfigError, match="INT8 artifacts run on onnxruntime or openvino"):
        load_runtime(folder, precision="int8")
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeConfigError, match="CUDA is not available"):
            load_runtime(folder, provider="cuda", precision="bf16")
    # the torch backend's bf16 precision is autocast: close to fp32, not equal
    rt = load_runtime(folder, precision="bf16")
    assert rt.precision == "bf16" and rt.autocast
    ref = model(frames).detach()
    assert 0 < _mean_rel(rt.forward(frames), ref) <= BF16_TOL


def test_onnxruntime_backend_runs_a_pytorch_folder_through_a_verified_export(speed, frames):
    model, folder, _ = speed
    rt = load_runtime(folder, backend="onnxruntime", threads=1)
    assert rt.backend == "onnxruntime" and rt.info.format == "onnx" and rt.files()[0].is_file()
    rng = model.max_depth - model.min_depth
    assert float((rt.forward(frames) - model(frames).detach()).abs().max()) <= TOL * rng
    tmp = rt.files()[0]
    rt.close()
    assert not tmp.exists()  # the temporary export goes with the runtime


# --- OpenVINO ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ov():
    return pytest.importorskip("openvino")


def test_openvino_fp32_matches_pytorch(ov, speed, frames):
    model, folder, onnx = speed
    ref = model(frames).detach()
    rng = model.max_depth - model.min_depth
    for source in (onnx, folder):  # the ONNX file as is, the PyTorch folder exported on load
        rt = load_runtime(source, backend="openvino", precision="fp32", threads=1)
        assert rt.backend == "openvino" and rt.name == "openvino/CPU" and rt.precision == "fp32"
        assert rt.input_size == SIZE and rt.threads == 1
        out = rt.forward(frames)  # static batch 1: looped over the 4 frames
        assert out.shape == ref.shape and out.dtype == torch.float32
        assert float((out - ref).abs().max()) <= TOL * rng
        assert float(ref.std()) > 1e-3  # a non-constant map, so the comparison means something
    big = torch.rand(1, 3, 100, 150)
    assert rt.predict(big).shape == (1, 1, 100, 150)
    with pytest.raises(RuntimeConfigError, match="INT8 needs a quantized one"):
        load_runtime(onnx, backend="openvino", precision="int8")
    with pytest.raises(RuntimeConfigError, match="not present"):
        load_runtime(onnx, backend="openvino", provider="NPU9")


def test_openvino_bf16_within_tolerance_and_reports_what_runs(ov, speed, frames):
    from rtdepth.deploy.backends.openvino import native_precisions

    model, _, onnx = speed
    rt = load_runtime(onnx, backend="openvino", precision="bf16", threads=1)
    assert rt.requested_precision == "bf16"
    if "bf16" in native_precisions("CPU"):
        assert rt.precision == "bf16" and not rt.notes
    else:  # OpenVINO runs f32 on a CPU without bf16, and the runtime says so instead of claiming bf16
        assert rt.precision == "fp32" and "does not compute in it natively" in rt.notes[0]
    assert _mean_rel(rt.forward(frames), model(frames).detach()) <= BF16_TOL


def test_ir_counts_equal_the_onnx_graph(ov, speed, tmp_path):
    from rtdepth.deploy.backends.openvino import ir_counts
    from rtdepth.deploy.bench import onnx_macs
    from rtdepth.deploy.ov_quantize import read_ov_model, save_ir
    from rtdepth.models import count_macs

    model, _, onnx = speed
    ir = save_ir(read_ov_model(onnx), tmp_path / "m.xml")
    params, macs = ir_counts(read_ov_model(ir))
    assert macs == onnx_macs(onnx) == count_macs(model, SIZE)
    conv_weights = sum(m.weight.numel() for m in model.modules()
                       if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d, torch.nn.Linear)))
    assert params == conv_weights


@pytest.fixture(scope="module")
def ov_artifacts(ov, speed, tmp_path_factory, frames):
    pytest.importorskip("nncf")
    from rtdepth.deploy.compress import compress

    _, folder, _ = speed
    root = tmp_path_factory.mktemp("ov_art")
    # the rendered frames with the fp32 model's depth as ground truth: calibration and evaluation set in one
    with torch.no_grad():
        gt = speed[0](frames)
    gt = torch.nn.functional.interpolate(gt, size=SIZE, mode="bilinear", align_corners=False)
    data = [{"image": f, "depth": d, "meta": {"name": f"f{i}", "min_depth": 0.1, "max_depth": 10.0}}
            for i, (f, d) in enumerate(zip(frames, gt))]
    reps = {s: compress(folder, s, root / s.replace(":", "_"), calib=data, calib_samples=4, eval_data=data)
            for s in ("ov_int8", "ov_bf16", "fp32")}
    return root, reps


@pytest.mark.slow
def test_ov_int8_artifact_round_trips_through_load_runtime(ov_artifacts, speed, frames):
    root, reps = ov_artifacts
    model = speed[0]
    rep = reps["ov_int8"]
    out = root / "ov_int8"
    assert rep.format == "openvino" and rep.precision == "int8"
    assert {p.name for p in out.iterdir()} >= {"artifact.json", "model.xml", "model.bin"}
    meta = json.loads((out / "artifact.json").read_text())
    assert meta["format"] == "openvino" and meta["scheme"] == "ov_int8" and meta["file"] == "model.xml"
    assert meta["calibration"]["samples"] == 4 and meta["calibration"]["method"].startswith("nncf")
    assert meta["calibration"]["fake_quantize"] > 0 and "/head/Conv" in meta["calibration"]["ops_excluded"]
    rt = load_runtime(out, threads=1)
    assert rt.backend == "openvino" and rt.precision == "int8" and rt.input_size == SIZE
    assert sorted(p.name for p in rt.files()) == ["model.bin", "model.xml"]
    d = rt.forward(frames)
    dev = _mean_rel(d, model(frames).detach())
    assert 1e-5 < dev <= INT8_TOL  # quantized: close, not equal
    assert rep.rel_before < 0.05 and abs(rep.rel_after - rep.rel_before) <= INT8_TOL  # GT = the fp32 model
    # the bare IR carries the same metadata in its rt_info
    bare = read_artifact(out / "model.xml")
    assert (bare.format, bare.precision, bare.input_size, bare.scheme) == ("openvino", "int8", SIZE, "ov_int8")
    assert (bare.min_depth, bare.max_depth) == (model.min_depth, model.max_depth)
    assert torch.equal(load_runtime(out / "model.xml", threads=1).forward(frames), d)
    # the same artifact runs on ONNX Runtime? No: an IR is OpenVINO's only
    with pytest.raises(RuntimeConfigError, match="cannot run a 'openvino' artifact"):
        load_runtime(out, backend="onnxruntime")


@pytest.mark.slow
def test_ov_bf16_and_fp32_artifacts(ov_artifacts, speed, frames):
    root, reps = ov_artifacts
    model = speed[0]
    assert reps["ov_bf16"].precision == "bf16" and reps["ov_bf16"].format == "openvino"
    rt = load_runtime(root / "ov_bf16", threads=1)
    assert rt.requested_precision == "bf16" and rt.info.precision == "bf16"
    assert _mean_rel(rt.forward(frames), model(frames).detach()) <= BF16_TOL
    assert reps["ov_bf16"].steps["runtime"]["precision"] == rt.precision
    # fp32 ONNX artifact, run on OpenVINO: the deviation equals fp32 rounding
    fp32 = load_runtime(root / "fp32", backend="openvino", threads=1)
    rng = model.max_depth - model.min_depth
    assert float((fp32.forward(frames) - model(frames).detach()).abs().max()) <= TOL * rng


def test_ov_scheme_grammar():
    from rtdepth.deploy.compress import CompressOptions, SchemeError, Step, parse_scheme, plan_compression

    assert parse_scheme("sprune:0.3+ov_int8:performance") == [Step("sprune", 0.3), Step("ov_int8", method="performance")]
    plan = plan_compression("prune:0.1+ov_bf16", CompressOptions())
    assert plan.format == "openvino" and plan.precision == "bf16"
    with pytest.raises(SchemeError, match="both precision steps"):
        parse_scheme("int8+ov_int8")
    with pytest.raises(SchemeError, match="NNCF preset"):
        parse_scheme("ov_int8:fast")
    with pytest.raises(ValueError, match="writes an OpenVINO IR"):
        plan_compression("ov_int8", CompressOptions(format="torch"))
    with pytest.raises(ValueError, match="ONNX Runtime schemes"):
        plan_compression("int8", CompressOptions(format="openvino"))


def test_backend_auto_picks_a_runtime_within_tolerance(ov, speed, frames):
    from rtdepth.deploy.auto import select_runtime

    model, folder, _ = speed
    rt, why = select_runtime(folder, threads=1)
    assert why.startswith("backend auto: ") and rt.name in why and "also tried" in why
    assert rt.backend in available_backends()
    assert _mean_rel(rt.forward(frames), model(frames).detach()) <= 0.01
    named, why2 = select_runtime(folder, backend="torch")
    assert named.backend == "torch" and why2 == "runtime torch/eager (fp32)"
    with pytest.raises(ValueError, match="named backend"):
        select_runtime(folder, precision="bf16")


# --- rtdepth bench on bad input: one line, non-zero exit -------------------------------------------------
def test_bench_cli_bad_targets_fail_with_one_line(tmp_path, speed):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    runner = CliRunner()
    (tmp_path / "empty.onnx").write_bytes(b"")
    bad = tmp_path / "bad_model"
    bad.mkdir()
    (bad / "config.json").write_text("{")
    trunc = tmp_path / "trunc"
    trunc.mkdir()
    folder = speed[1]
    (trunc / "config.json").write_text((folder / "config.json").read_text())
    (trunc / "model.safetensors").write_bytes((folder / "model.safetensors").read_bytes()[:5000])
    cases = [([str(tmp_path / "empty.onnx")], "the file is empty"), ([str(bad)], "not valid JSON"),
             ([str(trunc)], "model.safetensors"),
             ([str(speed[2]), "--json", str(tmp_path)], "is a folder"),
             ([str(speed[2]), "--backend", "tflite"], "unknown backend"),
             ([str(speed[2]), "--mode", "jit"], "--mode applies to the torch backend")]
    for args, msg in cases:
        res = runner.invoke(app, ["bench", *args, "--threads", "1", "--runs", "2", "--warmup", "0"])
        assert res.exit_code in (1, 2), (args, res.output)
        assert msg in res.output and "Traceback" not in res.output, (args, res.output)
        assert sum(line.startswith("error:") for line in res.output.splitlines()) == 1


def test_bench_names_the_backend_it_runs(tmp_path, speed, ov):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    out = tmp_path / "b.json"
    res = CliRunner().invoke(app, ["bench", str(speed[2]), "--backend", "onnxruntime,openvino", "--threads", "1",
                                   "--runs", "3", "--warmup", "1", "--in-process", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "eager" not in res.output and "benchmarking" in res.output
    rows = json.loads(out.read_text())
    assert [r["backend"] for r in rows] == ["onnxruntime", "openvino"]
    assert rows[1]["name"] == "openvino/CPU" and rows[1]["macs"] == rows[0]["macs"] > 0
    assert rows[1]["host"]["openvino"] and isinstance(rows[1]["host"]["isa"], list)


# --- predict / eval take a backend ---------------------------------------------------------------------------
def test_predict_and_eval_run_on_the_named_backend(tmp_path, speed, ov):
    import numpy as np
    from typer.testing import CliRunner

    from rtdepth.cli import app
    from rtdepth.data.synthetic import render_dataset

    root = tmp_path / "data"
    render_dataset(root, scene="indoor", sequences=1, frames=2, size=SIZE, seed=5, progress=False)
    folder = speed[1]
    runner = CliRunner()
    outs = {}
    for backend in ("torch", "openvino"):
        res = runner.invoke(app, ["predict", str(folder), str(root / "rgb"), "--out", str(tmp_path / backend),
                                  "--save", "npy", "--backend", backend, "--no-progress"])
        assert res.exit_code == 0, res.output
        assert f"runtime {'torch/eager' if backend == 'torch' else 'openvino/CPU'} (fp32)" in res.output
        outs[backend] = sorted((tmp_path / backend).glob("*.npy"))
    assert len(outs["torch"]) == 2
    rng = speed[0].max_depth - speed[0].min_depth
    for a, b in zip(outs["torch"], outs["openvino"]):
        assert float(np.abs(np.load(a) - np.load(b)).max()) <= TOL * rng
    res = runner.invoke(app, ["eval", str(folder), "--data", f"folder:{root}", "--split", "", "--backend", "auto",
                              "--no-progress", "--no-structure"])
    assert res.exit_code == 0, res.output
    assert "backend auto: " in res.output and "abs_rel" in res.output
    res = runner.invoke(app, ["eval", str(folder), "--data", f"folder:{root}", "--precision", "bf16"])
    assert res.exit_code != 0 and "--precision needs --backend" in res.output


def test_open_data_empty_split_is_the_whole_dataset(tmp_path):
    """``compress --calib-split ''`` follows ``eval --split ''``: the whole dataset, not a split named ''."""
    from rtdepth.data.synthetic import render_dataset
    from rtdepth.deploy.finetune import open_data

    root = tmp_path / "d"
    render_dataset(root, scene="indoor", sequences=1, frames=3, size=SIZE, seed=1, progress=False)
    whole, desc = open_data(f"folder:{root}", "", "calibration")
    assert len(whole) == 3 and "[" not in desc
    assert len(open_data(f"folder:{root}", None, "calibration")[0]) == 3


def test_rms_step3_measures_every_scheme_on_the_target_backend():
    from rtdepth.rms.config import TargetConfig
    from rtdepth.rms.jobs import RUNS_FORMATS, artifact_format

    for backend in ("torch", "jit", "onnxruntime", "openvino"):
        for scheme in ("fp32", "fp16", "int8", "prune:0.1", "sprune:0.3+int8", "ov_int8", "ov_bf16"):
            fmt = artifact_format(scheme, backend)
            runs_here = fmt in RUNS_FORMATS[backend]
            # an ONNX / OpenVINO target runs every scheme but the other's own (ov_* is OpenVINO's); a PyTorch
            # target runs every scheme that can stay a PyTorch model
            if scheme.startswith("ov_"):
                assert runs_here == (backend == "openvino"), (backend, scheme)
            elif backend in ("onnxruntime", "openvino") or "int8" not in scheme and "sprune" not in scheme:
                assert runs_here, (backend, scheme)
    assert artifact_format("ov_int8", "onnxruntime") == "openvino"
    assert artifact_format("fp32", "openvino") == "openvino" and artifact_format("int8", "openvino") == "onnx"
    t = TargetConfig(backend="openvino", precision="bf16")
    assert (t.backend, t.precision) == ("openvino", "bf16")
