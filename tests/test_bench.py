"""The benchmark harness: ONNX MAC counts against hand-computed numbers and ``count_macs``, latency
statistics on known values, the JSON schema and the sanity of a real (tiny) benchmark. No timing assertions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.deploy import BenchResult, benchmark, benchmark_subprocess, export_onnx, gemm_roof, onnx_macs
from rtdepth.deploy.bench import SCHEMA, latency_stats, onnx_params
from rtdepth.models import count_macs, count_parameters, create_model


class TinyNet(nn.Module):
    """conv 3→8 (3×3) · depthwise 3×3 s2 · pointwise 8→16 · transposed conv 16→4 (2×2 s2) · Linear 4→10 ·
    a Gram matrix (MatMul) of the transposed conv's output."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, 8, 3, padding=1)
        self.dw = nn.Conv2d(8, 8, 3, stride=2, padding=1, groups=8)
        self.pw = nn.Conv2d(8, 16, 1)
        self.up = nn.ConvTranspose2d(16, 4, 2, stride=2)
        self.fc = nn.Linear(4, 10)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.up(self.pw(self.dw(self.conv(x))))  # [1,4,16,16]
        z = y.flatten(2)  # [1,4,256]
        gram = torch.matmul(z, z.transpose(1, 2))  # [1,4,4]
        return self.fc(y.mean((2, 3))).sum() + gram.sum()


# MACs at 16×16, by hand:
HAND_MACS = (8 * 16 * 16 * 3 * 9      # conv: C_out · H·W · C_in · k²            = 55,296
             + 8 * 8 * 8 * 1 * 9      # depthwise: C · (H/2)(W/2) · 1 · k²        =  4,608
             + 16 * 8 * 8 * 8         # pointwise: C_out · H·W · C_in             =  8,192
             + 16 * 8 * 8 * 4 * 4     # transposed: C_in · H_in·W_in · C_out · k² = 16,384
             + 4 * 10                 # Linear (Gemm): in · out                   =     40
             + 4 * 4 * 256)           # Gram: output 4×4 · K = 256                =  4,096


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_onnx_macs_of_a_tiny_net_equal_the_hand_count(tmp_path):
    assert HAND_MACS == 88_616
    net = TinyNet().eval()
    path = tmp_path / "tiny.onnx"
    torch.onnx.export(net, (torch.rand(1, 3, 16, 16),), str(path), dynamo=False, opset_version=17)
    import onnx

    ops = {n.op_type for n in onnx.load(str(path)).graph.node}
    assert {"Conv", "ConvTranspose", "Gemm", "MatMul"} <= ops
    assert onnx_macs(path) == HAND_MACS
    assert count_macs(net, (16, 16)) == HAND_MACS  # the independent PyTorch count agrees
    assert onnx_params(path) == count_parameters(net)  # no BatchNorm to fold here


def test_onnx_macs_of_speed_equal_count_macs(tmp_path):
    model = create_model("speed")
    export_onnx(model, tmp_path / "speed.onnx", verify=False)
    assert onnx_macs(tmp_path / "speed.onnx") == count_macs(model, (192, 256)) == 416_708_608


def test_latency_stats_on_known_values():
    s = latency_stats(np.arange(1, 101, dtype=float))  # 1 … 100 ms
    assert s["p50_ms"] == pytest.approx(50.5)
    assert s["p90_ms"] == pytest.approx(90.1)  # linear interpolation: 1 + 0.9 · 99
    assert s["p99_ms"] == pytest.approx(99.01)
    assert s["mean_ms"] == pytest.approx(50.5) and s["min_ms"] == 1 and s["max_ms"] == 100
    assert s["std_ms"] == pytest.approx(np.sqrt((100**2 - 1) / 12))
    assert s["fps"] == pytest.approx(1000 / 50.5)
    with pytest.raises(ValueError, match="non-empty"):
        latency_stats([])
    with pytest.raises(ValueError, match="finite"):
        latency_stats([1.0, float("nan")])


def _check_sane(r: BenchResult) -> None:
    assert r.batch == 1
    assert 0 < r.min_ms <= r.p50_ms <= r.p90_ms <= r.p99_ms <= r.max_ms
    assert r.min_ms <= r.mean_ms <= r.max_ms
    assert r.fps == pytest.approx(1000.0 / r.p50_ms)
    assert r.gflops == pytest.approx(2 * r.macs / (r.p50_ms * 1e6))
    assert r.peak_rss_mb is not None and r.peak_rss_mb >= r.baseline_rss_mb > 0


def test_benchmark_in_process_torch_model():
    model = create_model("speed_96x128")
    r = benchmark(model, threads=1, runs=5, warmup=1)
    _check_sane(r)
    assert (r.backend, r.mode, r.provider, r.name) == ("torch", "eager", None, "torch/eager")
    assert r.threads == 1 and r.input_size == (96, 128) and not r.fresh_process
    assert r.macs == count_macs(model, (96, 128)) and r.macs_source == "torch"
    assert r.params == count_parameters(model)
    assert r.size_bytes is None and r.files == []  # nothing loaded from disk
    d = r.to_dict()
    assert d["schema"] == SCHEMA and list(d)[0] == "schema"
    assert json.loads(json.dumps(d)) == d  # JSON-serialisable as is
    assert BenchResult.from_dict(d) == r
    r2 = benchmark(model, threads=1, size=(64, 96), runs=2, warmup=0)  # another size: MACs follow it
    assert r2.input_size == (64, 96) and r2.macs == count_macs(model, (64, 96))
    assert model.input_size == (96, 128)  # the model itself is not changed


def test_benchmark_subprocess_onnx_file(tmp_path):
    model = create_model("speed_96x128")
    path = tmp_path / "m.onnx"
    export_onnx(model, path, verify=False)
    r = benchmark_subprocess(path, threads=1, runs=5, warmup=1)
    _check_sane(r)
    assert r.fresh_process and r.rss_source in ("VmHWM", "ru_maxrss")
    assert (r.backend, r.provider, r.mode) == ("onnxruntime", "CPUExecutionProvider", None)
    assert r.size_bytes == path.stat().st_size and r.files == [str(path)]
    assert r.macs == count_macs(model, (96, 128)) and r.macs_source == "onnx_graph"
    with pytest.raises(ValueError, match="static"):
        benchmark(path, threads=1, size=(64, 96), runs=1, warmup=0)


def test_bench_result_schema_errors():
    with pytest.raises(ValueError, match="schema"):
        BenchResult.from_dict({"schema": "other/1"})
    with pytest.raises(ValueError, match="unknown BenchResult field"):
        BenchResult.from_dict({"schema": SCHEMA, "latency": 1})


def test_cli_bench_json(tmp_path):
    create_model("speed_96x128").save_pretrained(tmp_path / "model")
    out = tmp_path / "bench.json"
    runner = CliRunner()
    res = runner.invoke(app, ["bench", str(tmp_path / "model"), "--threads", "1", "--runs", "3", "--warmup", "0",
                              "--mode", "eager,channels_last", "--json", str(out), "--in-process"])
    assert res.exit_code == 0, res.output
    rows = json.loads(out.read_text())
    assert [r["mode"] for r in rows] == ["eager", "channels_last"]
    assert all(r["schema"] == SCHEMA and r["threads"] == 1 and r["input_size"] == [96, 128] for r in rows)
    assert all(r["size_bytes"] == sum((tmp_path / "model" / f).stat().st_size
                                      for f in ("config.json", "model.safetensors")) for r in rows)
    res = runner.invoke(app, ["bench", str(tmp_path / "model"), "--threads", "0"])
    assert res.exit_code == 2 and "--threads" in res.output
    res = runner.invoke(app, ["bench", str(tmp_path / "nothing")])
    assert res.exit_code == 2 and "neither" in res.output


def test_gemm_roof_is_a_rate():
    rate = gemm_roof(threads=1, n=256, runs=3)
    assert np.isfinite(rate) and rate > 0.1  # GFLOP/s: even one slow core does > 0.1
