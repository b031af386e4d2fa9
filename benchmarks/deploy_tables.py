"""Deployment tables of docs/BENCHMARKS.md: every real-time model (and Depth Anything V2 Small, the model users
would otherwise pick) × {PyTorch eager, the best PyTorch CPU path, ONNX Runtime fp32 / fp16 / INT8} × threads,
batch 1 at the native size, measured in one run.

    python benchmarks/deploy_tables.py                       # everything (about an hour on 2 busy cores)
    python benchmarks/deploy_tables.py --models speed,fastdepth --runs 50 --no-memory   # a quick look

How it measures (see ``rtdepth.deploy.bench`` for the harness):

* Artifacts are built first, from random weights (latency does not depend on weight values; BatchNorm
  statistics are set from rendered frames so that activations, and the INT8 calibration ranges, are those of
  real images): the PyTorch model folder, the ONNX fp32 export (verified against PyTorch on rendered frames),
  and with the compression layer (``rtdepth.deploy.quantize``) its fp16 conversion and its INT8 QDQ
  quantisation calibrated on rendered frames. A missing compression function leaves its column empty, said so.
* Latency: for each model and thread count, **one fresh worker process** (``OMP_NUM_THREADS`` set, torch and
  ONNX Runtime pools sized to it) loads every configuration, warms each up, then measures them **interleaved**
  in ``--rounds`` rounds (A B C … A B C …), so that a load change on a shared machine hits every column alike:
  ratios within a row are fair even when absolute numbers are noisy. Per-call wall time (``perf_counter_ns``)
  → median, p90, p99; CPU time of the process per call is kept too. The fp32 GEMM roof (``torch.mm`` 2048²) is
  measured in the same worker before and after.
* Peak memory: a separate fresh process per configuration (``benchmark_subprocess``, first thread count only),
  the RSS high-water mark ``VmHWM`` of /proc/self/status, with the interpreter + libraries baseline beside it.
* The SPEED profile: ``torch.profiler`` (self CPU time by operator) of the best fp32 PyTorch path and ONNX
  Runtime's own per-node profiler, one thread.

The tables replace the text between ``<!-- deploy:begin -->`` and ``<!-- deploy:end -->`` in ``--out``;
everything else in that file is kept. The "What limits SPEED" findings are generated from the results
(:func:`generated_analysis`), so the prose always agrees with the tables. Raw results go to ``--json``.
"""

from __future__ import annotations

import argparse
import collections
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- deploy:begin -->", "<!-- deploy:end -->"
TORCH_FP32_MODES = ("channels_last", "jit", "compile")
TORCH_BF16_MODES = ("bf16", "jit_bf16")
DA_NAME = "depth_anything_v2_small"
SPEED_GOALS = {1: 10.0, 2: 7.0}  # ms, fp32, SPEED at 192×256, batch 1


# --- artifacts ---------------------------------------------------------------------------------------------
def _lively(model: Any, images: list) -> Any:
    import torch

    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    if not bns:
        return model.eval()
    for m in bns:
        m.momentum = None
    model.train()
    with torch.no_grad():
        model(torch.stack(images))
    return model.eval()


def build_artifacts(name: str, work: Path, calib: int, log, calib_expert: int = 2) -> dict[str, Any]:
    """Model folder + ONNX fp32/fp16/INT8 for ``name`` under ``work/name``; returns what was built."""
    import numpy as np
    import torch

    from rtdepth.deploy import export_onnx, verification_samples
    from rtdepth.models import count_macs, count_parameters, create_model

    out = work / name
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    model = create_model(name, weights=None) if name == DA_NAME else create_model(name)
    frames, _ = verification_samples(model.input_size, max(calib, 2),
                                     max_depth=model.max_depth if model.output_kind == "metric" else None)
    if name != DA_NAME:
        model = _lively(model, frames[:4])
    model.save_pretrained(out / "model")
    info: dict[str, Any] = {"name": name, "input_size": list(model.input_size), "params": count_parameters(model),
                            "macs": count_macs(model, model.input_size), "notes": [],
                            "targets": {"torch": str(out / "model")}}
    t = time.perf_counter()
    try:
        rep = export_onnx(model, out / "fp32.onnx", num_samples=2)
        info["targets"]["onnx_fp32"] = str(out / "fp32.onnx")
        info["export"] = rep.to_dict()
        log(f"  {name}: ONNX fp32 ({rep.exporter}, {time.perf_counter() - t:.0f} s, verified max rel "
            f"{rep.verification.max_rel:.1e})")
    except Exception as err:  # report and go on: the other columns still mean something
        info["notes"].append(f"ONNX export failed: {type(err).__name__}: {err}")
        log(f"  {name}: ONNX export FAILED: {err}")
        return info
    try:
        from rtdepth.deploy.quantize import convert_fp16
    except ImportError as err:
        info["notes"].append(f"fp16: rtdepth.deploy.quantize.convert_fp16 not available ({err})")
    else:
        try:
            convert_fp16(out / "fp32.onnx", out / "fp16.onnx")
            info["targets"]["onnx_fp16"] = str(out / "fp16.onnx")
        except Exception as err:
            info["notes"].append(f"fp16 conversion failed: {type(err).__name__}: {err}")
    try:
        from rtdepth.deploy.quantize import quantize_int8  # noqa: F401
    except ImportError as err:
        info["notes"].append(f"int8: rtdepth.deploy.quantize.quantize_int8 not available ({err})")
        return info
    n_cal = calib if name != DA_NAME else min(calib, calib_expert)
    if n_cal < 1:
        info["notes"].append("INT8 not built (--calib-expert 0)")
        return info
    t = time.perf_counter()
    np.save(out / "calib.npy", np.stack([f.numpy() for f in frames[:n_cal]]).astype(np.float32))
    # in its own process: ONNX Runtime's calibrator keeps every intermediate output of every frame, and a
    # ViT at 518² with 16 frames needed more than 23 GB here (killed by the OOM killer)
    code = ("import numpy as np; from rtdepth.deploy.quantize import quantize_int8; "
            f"quantize_int8({str(out / 'fp32.onnx')!r}, {str(out / 'int8.onnx')!r}, "
            f"np.load({str(out / 'calib.npy')!r}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if proc.returncode == 0:
        info["targets"]["onnx_int8"] = str(out / "int8.onnx")
        log(f"  {name}: INT8 ({n_cal} calibration frames, {time.perf_counter() - t:.0f} s)")
        if n_cal != calib:
            info["notes"].append(f"INT8 calibrated on {n_cal} frames (not {calib}): calibration memory")
    else:
        why = "killed (out of memory?)" if proc.returncode < 0 else (proc.stderr.strip().splitlines() or ["?"])[-1]
        info["notes"].append(f"INT8 quantisation with {n_cal} calibration frames failed: {why}")
        log(f"  {name}: INT8 FAILED: {why}")
    return info


def configurations(info: dict[str, Any], compile_models: set[str]) -> list[dict[str, Any]]:
    """(key, target, mode) of every column measured for one model."""
    t = info["targets"]
    modes = ["eager", "channels_last", "jit", "bf16", "jit_bf16"]
    if info["name"] in compile_models:
        modes.append("compile")
    cfgs = [{"key": f"torch/{m}", "target": t["torch"], "mode": m} for m in modes]
    for k in ("onnx_fp32", "onnx_fp16", "onnx_int8"):
        if k in t:
            cfgs.append({"key": k, "target": t[k], "mode": "eager"})
    return cfgs


# --- the worker (one process per model × thread count) -----------------------------------------------------
def worker(spec_path: str, out_path: str) -> None:
    import numpy as np
    import torch

    from rtdepth.deploy import gemm_roof, load_runtime
    from rtdepth.deploy.bench import latency_stats

    spec = json.loads(Path(spec_path).read_text())
    threads = int(spec["threads"])
    torch.set_num_threads(threads)
    res: dict[str, Any] = {"threads": threads, "configs": {}, "errors": {}}
    res["roof_before"] = gemm_roof(threads)
    runtimes = {}
    for cfg in spec["configs"]:
        t0 = time.perf_counter()
        try:
            runtimes[cfg["key"]] = load_runtime(cfg["target"], threads=threads, mode=cfg["mode"])
        except Exception as err:
            res["errors"][cfg["key"]] = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            continue
        res["configs"][cfg["key"]] = {"load_s": time.perf_counter() - t0}
    gen = torch.Generator().manual_seed(0)
    size = next(iter(runtimes.values())).input_size if runtimes else None
    x = torch.rand(1, 3, *size, generator=gen) if size else None
    est = {}
    for key, rt in runtimes.items():
        t = time.perf_counter()
        rt.forward(x)  # the first call (allocations, kernel selection) is never timed
        first = time.perf_counter() - t
        # warm-up calls: --warmup, but no more than a quarter of the cell's time budget for slow models
        for _ in range(max(1, min(spec["warmup"], int(spec["budget_s"] / (4 * max(first, 1e-6)))))):
            t = time.perf_counter()
            rt.forward(x)
            est[key] = time.perf_counter() - t
    runs = {k: int(min(spec["runs"], max(spec["min_runs"], spec["budget_s"] / max(est[k], 1e-6))))
            for k in runtimes}
    rounds = spec["rounds"]
    wall = collections.defaultdict(list)
    cpu = collections.defaultdict(list)
    for r in range(rounds):
        for key, rt in runtimes.items():
            n = max(1, runs[key] // rounds + (1 if r < runs[key] % rounds else 0))
            rt.forward(x)  # untimed: the previous configuration's thread pool may still be spinning
            for _ in range(n):
                c = time.process_time_ns()
                t = time.perf_counter_ns()
                rt.forward(x)
                wall[key].append((time.perf_counter_ns() - t) / 1e6)
                cpu[key].append((time.process_time_ns() - c) / 1e6)
    for key, rt in runtimes.items():
        d = res["configs"][key]
        d.update(latency_stats(wall[key]))
        d["runs"] = len(wall[key])
        d["cpu_p50_ms"] = float(np.median(cpu[key]))
        d["name"] = rt.name
        d["precision"] = "bf16" if getattr(rt, "mode", "") in TORCH_BF16_MODES else rt.precision
        d["size_bytes"] = sum(p.stat().st_size for p in rt.files())
    res["roof_after"] = gemm_roof(threads)
    Path(out_path).write_text(json.dumps(res))


def run_worker(configs: list[dict[str, Any]], threads: int, args: argparse.Namespace, tmp: Path) -> dict[str, Any]:
    spec = {"threads": threads, "configs": configs, "runs": args.runs, "warmup": args.warmup, "rounds": args.rounds,
            "budget_s": args.budget_s, "min_runs": args.min_runs}
    spec_path, out_path = tmp / f"spec_{threads}.json", tmp / f"out_{threads}.json"
    spec_path.write_text(json.dumps(spec))
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[var] = str(threads)
    proc = subprocess.run([sys.executable, __file__, "--worker", str(spec_path), str(out_path)], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"worker ({threads} threads) failed: {proc.stderr.strip().splitlines()[-3:]}")
    return json.loads(out_path.read_text())


# --- SPEED profile -----------------------------------------------------------------------------------------
def profile_speed(info: dict[str, Any], best_mode: str, threads: int = 1, runs: int = 30) -> dict[str, Any]:
    """Top operators (self CPU time) of SPEED under torch.profiler in ``best_mode`` and under ONNX Runtime's
    profiler, in a fresh process with ``threads`` threads."""
    code = f"""
import json, collections, time, numpy as np, torch
from torch.profiler import profile, ProfilerActivity
from rtdepth.deploy import load_runtime
torch.set_num_threads({threads})
out = {{}}
rt = load_runtime({info['targets']['torch']!r}, threads={threads}, mode={best_mode!r})
x = torch.rand(1, 3, *rt.input_size)
for _ in range(10): rt.forward(x)
with profile(activities=[ProfilerActivity.CPU]) as prof:
    for _ in range({runs}): rt.forward(x)
rows = []
for e in prof.key_averages():
    rows.append((e.key, e.self_cpu_time_total / {runs} / 1000.0, e.count // {runs}))
rows.sort(key=lambda r: -r[1])
out["torch"] = {{"mode": {best_mode!r}, "total_ms": sum(r[1] for r in rows), "ops": rows[:12]}}
if {('onnx_fp32' in info['targets'])!r}:
    from rtdepth.deploy.bench import ort_op_profile
    prof = ort_op_profile({info['targets'].get('onnx_fp32')!r}, threads={threads}, runs={runs})
    out["onnxruntime"] = {{"total_ms": prof["total_ms"], "ops": prof["ops"][:12]}}
print(json.dumps(out))
"""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# --- tables ------------------------------------------------------------------------------------------------
def _cell(d: dict[str, Any] | None, mode: str | None = None) -> str:
    if not d:
        return "—"
    s = f"{d['p50_ms']:.1f} [{d['p90_ms']:.1f}]"
    return f"{s} ({mode})" if mode else s


def _cpu(d: dict[str, Any] | None) -> str:
    return f"{d['cpu_p50_ms']:.1f}" if d and "cpu_p50_ms" in d else "—"


def best_of(configs: dict[str, Any], modes: tuple[str, ...]) -> tuple[str | None, dict[str, Any] | None]:
    cands = [(k.split("/", 1)[1], v) for k, v in configs.items() if k.startswith("torch/") and
             k.split("/", 1)[1] in modes]
    if not cands:
        return None, None
    return min(cands, key=lambda kv: kv[1]["p50_ms"])


def render(results: dict[str, Any]) -> str:
    meta = results["meta"]
    threads = meta["threads"]
    L = [BEGIN, "", "## Deployment: latency, size, memory (`benchmarks/deploy_tables.py`)", "",
         f"Measured {meta['date']} on {meta['cpu']} ({meta['cores']} cores visible), torch {meta['torch']}, "
         f"onnxruntime {meta['onnxruntime']}, Python {meta['python']}. Load average at start / end: "
         f"{meta['load_start']} / {meta.get('load_end', 'n/a')}"
         + (" — **the machine was shared while measuring: absolute numbers are noisy; ratios within a row "
            "(measured interleaved in one process) are the reliable part. Re-measure on an idle machine.**"
            if meta.get("shared", True) else ".")
         + (" Per model, the start of the run that measured it (1/5/15-min load): " + "; ".join(
             f"{n} {m['measured']['date'][11:16]} ({m['measured']['load']})"
             for n, m in results["models"].items() if "measured" in m) + "." if meta.get("earlier_runs") else ""),
         "",
         f"Batch 1, native input size, random weights (latency does not depend on them). Cells: median [p90] in "
         f"ms over {meta['runs']} calls (fewer for slow models: about {meta['budget_s']:.0f} s per cell, at "
         f"least {meta['min_runs']}), measured interleaved in {meta['rounds']} rounds in one fresh process per "
         f"model × thread count. *Best PyTorch fp32* is the fastest of channels_last, frozen TorchScript "
         f"(`jit`: trace + freeze, channels_last; `optimize_for_inference` measured slower and is not used) and torch.compile (where measured); "
         f"*PyTorch bf16* the faster of eager and frozen TorchScript under CPU bf16 autocast (AMX). Torch at 2 threads "
         f"on oversubscribed cores collapses (OpenMP barriers wait for a descheduled thread: seconds per call); "
         f"ONNX Runtime's own pool degrades gracefully. ONNX Runtime: CPU "
         f"provider, ORT_ENABLE_ALL; fp16 and INT8 (QDQ, static, calibrated on {meta['calib']} rendered frames) "
         f"from `rtdepth.deploy.quantize`.", ""]
    L += ["### Latency (ms)", "",
          "| model | input (WxH) | threads | PyTorch eager | best PyTorch fp32 | PyTorch bf16 | ORT fp32 | ORT fp16 "
          "| ORT INT8 |", "|---|---|---|---|---|---|---|---|---|"]
    for name, m in results["models"].items():
        h, w = m["info"]["input_size"]
        for t in threads:
            c = m["latency"].get(str(t), {}).get("configs", {})
            bm, bd = best_of(c, TORCH_FP32_MODES)
            hm, hd = best_of(c, TORCH_BF16_MODES)
            L.append(f"| {name} | {w}x{h} | {t} | {_cell(c.get('torch/eager'))} | {_cell(bd, bm)} | "
                     f"{_cell(hd, hm)} | {_cell(c.get('onnx_fp32'))} | {_cell(c.get('onnx_fp16'))} | "
                     f"{_cell(c.get('onnx_int8'))} |")
    L += [""]
    # every PyTorch mode, for the models where it matters most
    L += ["### Every PyTorch mode (median ms)", "", "| model | threads | " + " | ".join(
        ["eager", "channels_last", "jit", "compile", "bf16", "jit_bf16"]) + " |", "|---|---|" + "---|" * 6]
    for name, m in results["models"].items():
        for t in threads:
            c = m["latency"].get(str(t), {}).get("configs", {})
            cells = [f"{c[f'torch/{k}']['p50_ms']:.1f}" if f"torch/{k}" in c else "—"
                     for k in ("eager", "channels_last", "jit", "compile", "bf16", "jit_bf16")]
            L.append(f"| {name} | {t} | " + " | ".join(cells) + " |")
    L += ["", "### Size, parameters, compute, peak memory", "",
          "Size on disk of the files each runtime loads. Peak RSS: VmHWM of a fresh process running the "
          f"benchmark ({threads[0]} thread{'s' if threads[0] > 1 else ''}); the interpreter with torch and "
          "onnxruntime imported accounts for the baseline in brackets.", "",
          "| model | params (M) | GMACs | PyTorch MiB | ONNX fp32 MiB | fp16 MiB | INT8 MiB | peak RSS MiB: eager "
          "/ ORT fp32 / ORT INT8 [baseline] |", "|---|---|---|---|---|---|---|---|"]
    for name, m in results["models"].items():
        info = m["info"]
        sizes = {k: v / 2**20 for k, v in info.get("sizes", {}).items()}
        mem = m.get("memory", {})

        def rss(k: str) -> str:
            return f"{mem[k]['peak_rss_mb']:.0f}" if k in mem and "peak_rss_mb" in mem[k] else "—"

        base = next((f"{v['baseline_rss_mb']:.0f}" for v in mem.values() if v.get("baseline_rss_mb")), "—")
        L.append(f"| {name} | {info['params'] / 1e6:.2f} | {info['macs'] / 1e9:.3f} | "
                 + " | ".join(f"{sizes[k]:.1f}" if k in sizes else "—"
                              for k in ("torch", "onnx_fp32", "onnx_fp16", "onnx_int8"))
                 + f" | {rss('torch/eager')} / {rss('onnx_fp32')} / {rss('onnx_int8')} [{base}] |")
    L += ["", "### Achieved compute vs the fp32 GEMM roof", "",
          "Roof: `torch.mm` of two 2048×2048 fp32 matrices in the same worker process, before and after the "
          "latency runs (median of 10). Achieved = 2·MACs / median latency of the fastest fp32 path.", "",
          "| model | threads | roof GFLOP/s (before / after) | fastest fp32 path | ms | GFLOP/s | % of roof |",
          "|---|---|---|---|---|---|---|"]
    for name, m in results["models"].items():
        for t in threads:
            lat = m["latency"].get(str(t))
            if not lat:
                continue
            c = lat["configs"]
            fp32 = {k: v for k, v in c.items() if v.get("precision") == "fp32"}
            if not fp32:
                continue
            k, v = min(fp32.items(), key=lambda kv: kv[1]["p50_ms"])
            roof = (lat["roof_before"] + lat["roof_after"]) / 2
            g = 2 * m["info"]["macs"] / (v["p50_ms"] * 1e6)
            L.append(f"| {name} | {t} | {lat['roof_before']:.0f} / {lat['roof_after']:.0f} | {k} | "
                     f"{v['p50_ms']:.1f} | {g:.1f} | {100 * g / roof:.0f}% |")
    sp = results["models"].get("speed")
    if sp:
        L += ["", "### SPEED at 256x192: the goals", "",
              "Wall-clock median [p90] ms; *CPU ms* is the process CPU time per call (all threads), which on a "
              "shared machine approximates the single-thread latency of an idle core (it excludes time spent "
              "waiting for a core, not cache and memory-bandwidth contention).", "",
              "| threads | goal fp32 | fastest fp32 (path) | ORT fp32 | best PyTorch fp32 | PyTorch bf16 | ORT INT8 "
              "| CPU ms: ORT fp32 / best PyTorch fp32 / ORT INT8 | NOTES.md reference (Keras / eager / "
              "jit+channels_last) |", "|---|---|---|---|---|---|---|---|---|"]
        ref = {1: "15.9 / 29 / 15.4", 2: "21.4 / 20 / 10.3"}
        for t in threads:
            c = sp["latency"].get(str(t), {}).get("configs", {})
            fp32 = {k: v for k, v in c.items() if v.get("precision") == "fp32"}
            if not fp32:
                continue
            k, v = min(fp32.items(), key=lambda kv: kv[1]["p50_ms"])
            goal = SPEED_GOALS.get(t)
            met = "" if goal is None else (" ✅" if v["p50_ms"] <= goal else " ❌")
            bm, bd = best_of(c, TORCH_FP32_MODES)
            hm, hd = best_of(c, TORCH_BF16_MODES)
            L.append(f"| {t} | {'≤ %g ms' % goal if goal else '—'} | {v['p50_ms']:.1f} ({k}){met} | "
                     f"{_cell(c.get('onnx_fp32'))} | {_cell(bd, bm)} | {_cell(hd, hm)} | "
                     f"{_cell(c.get('onnx_int8'))} | {_cpu(c.get('onnx_fp32'))} / {_cpu(bd)} / "
                     f"{_cpu(c.get('onnx_int8'))} | {ref.get(t, '—')} |")
        prof = sp.get("profile", {})
        if "torch" in prof:
            L += ["", f"### SPEED profile, 1 thread: PyTorch `{prof['torch']['mode']}` (self CPU ms per call, "
                      f"total {prof['torch']['total_ms']:.1f})", "", "| operator | ms | calls |", "|---|---|---|"]
            L += [f"| `{op}` | {ms:.2f} | {n} |" for op, ms, n in prof["torch"]["ops"]]
        if "onnxruntime" in prof:
            L += ["", f"### SPEED profile, 1 thread: ONNX Runtime fp32 by op type (ms per call, total "
                      f"{prof['onnxruntime']['total_ms']:.1f})", "", "| op | ms | nodes |", "|---|---|---|"]
            L += [f"| {op} | {ms:.2f} | {n} |" for op, ms, n in prof["onnxruntime"]["ops"]]
    notes = [f"- {name}: {n}" for name, m in results["models"].items() for n in m["info"].get("notes", [])]
    notes += [f"- {name}, {t} thread(s): {k} not measured: {e}" for name, m in results["models"].items()
              for t, lat in m["latency"].items() for k, e in lat.get("errors", {}).items()]
    if notes:
        L += ["", "### Not measured", ""] + notes
    analysis = generated_analysis(results)
    if analysis:
        L += ["", ANALYSIS_HEAD, "", *analysis]
    L += ["", END]
    return "\n".join(L)


ANALYSIS_HEAD = "### What limits SPEED"


def generated_analysis(results: dict[str, Any]) -> list[str]:
    """The "What limits SPEED" findings, every number computed from ``results`` (so the prose cannot disagree
    with the tables above it)."""
    sp = results["models"].get("speed")
    if not sp:
        return []
    out: list[str] = []
    macs = sp["info"].get("macs")
    for t in results["meta"]["threads"]:
        lat = sp["latency"].get(str(t), {})
        c = lat.get("configs", {})
        ort32, ort8 = c.get("onnx_fp32"), c.get("onnx_int8")
        bm, bd = best_of(c, TORCH_FP32_MODES)
        parts = []
        if ort32 and bd:
            parts.append(f"ONNX Runtime fp32 {ort32['p50_ms']:.1f} ms is {bd['p50_ms'] / ort32['p50_ms']:.1f}x "
                         f"faster than the best PyTorch fp32 path ({bm}, {bd['p50_ms']:.1f} ms)")
        if ort32 and ort8:
            parts.append(f"ORT INT8 {ort8['p50_ms']:.1f} ms is {ort32['p50_ms'] / ort8['p50_ms']:.2f}x ORT fp32")
        if ort32 and macs and lat.get("roof_before"):
            roof = (lat["roof_before"] + lat["roof_after"]) / 2
            g = 2 * macs / (ort32["p50_ms"] * 1e6)
            parts.append(f"ORT fp32 achieves {g:.0f} GFLOP/s, {100 * g / roof:.0f} % of the fp32 GEMM roof "
                         f"({roof:.0f} GFLOP/s): at the roof it would take {2 * macs / roof / 1e6:.1f} ms")
        if parts:
            out.append(f"- **{t} thread(s)**: " + "; ".join(parts) + ".")
    prof = sp.get("profile", {}).get("onnxruntime")
    if prof and prof.get("ops"):
        conv = sum(ms for op, ms, _ in prof["ops"] if "Conv" in op)
        tconv = sum(ms for op, ms, _ in prof["ops"] if op == "ConvTranspose")
        out.append(f"- **Where ONNX Runtime's time goes** (profile above, 1 thread): convolutions "
                   f"{conv:.1f} of {prof['total_ms']:.1f} ms ({100 * conv / prof['total_ms']:.0f} %), of which "
                   f"the transposed convolutions {tconv:.1f} ms; everything else (layout reorders, concatenation, "
                   f"resize, pooling) {prof['total_ms'] - conv:.1f} ms.")
    tp = sp.get("profile", {}).get("torch")
    if tp and tp.get("ops"):
        top = tp["ops"][0]
        out.append(f"- **PyTorch `{tp['mode']}`**: its largest operator is `{top[0]}` ({top[1]:.1f} of "
                   f"{tp['total_ms']:.1f} ms per call, {top[2]} calls).")
    out.append("- The OpenVINO runtimes (bf16, NNCF INT8) are measured in the next section "
               "(`benchmarks/deploy_runtimes.py`).")
    return out


def write_section(path: Path, section: str) -> None:
    from doc_sections import write_section as write

    write(path, section, BEGIN, END)


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default=None, help="comma list (default: every realtime model + "
                                                   f"{DA_NAME})")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--runs", type=int, default=100, help="calls per cell (capped by --budget-s)")
    ap.add_argument("--min-runs", type=int, default=10)
    ap.add_argument("--budget-s", type=float, default=8.0, help="about this many seconds of calls per cell")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calib", type=int, default=16, help="INT8 calibration frames")
    ap.add_argument("--calib-expert", type=int, default=2, help=f"INT8 calibration frames for {DA_NAME} "
                                                                "(calibration memory grows with frames)")
    ap.add_argument("--merge", action="store_true", help="keep the models of an existing --json, "
                                                         "replacing those measured now")
    ap.add_argument("--compile", default="speed", help="models to also run with torch.compile (comma list; "
                                                       "'' for none): compiling takes minutes each")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak-memory processes")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--work", default=None, help="artifact folder (default: a temporary one)")
    ap.add_argument("--out", default=str(REPO / "docs" / "BENCHMARKS.md"))
    ap.add_argument("--json", default=None, help="also write the raw results here (written after each model, "
                                                 "so an interrupted run keeps what it measured)")
    ap.add_argument("--from-json", default=None, help="re-render --out from a results JSON of an earlier run "
                                                      "without measuring")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    if args.from_json:
        results = json.loads(Path(args.from_json).read_text())
        results.pop("analysis", None)  # findings are generated from the results now
        write_section(Path(args.out), render(results))
        print(f"wrote {args.out}", file=sys.stderr)
        return

    import torch

    from rtdepth.deploy import benchmark_subprocess
    from rtdepth.deploy.bench import host_info
    from rtdepth.models import list_models

    names = args.models.split(",") if args.models else list_models(tag="realtime") + [DA_NAME]
    threads = [int(t) for t in args.threads.split(",")]
    compile_models = {m for m in args.compile.split(",") if m}
    host = host_info()
    load_start = _load()
    results: dict[str, Any] = {"meta": {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), **host, "threads": threads,
        "runs": args.runs, "min_runs": args.min_runs, "budget_s": args.budget_s, "rounds": args.rounds,
        "calib": args.calib, "load_start": load_start}, "models": {}}
    if args.merge and not args.json:
        ap.error("--merge needs --json (the results file to merge into)")
    if args.merge and Path(args.json).is_file():
        old = json.loads(Path(args.json).read_text())
        results["models"] = old.get("models", {})
        results["meta"]["earlier_runs"] = old["meta"].get("earlier_runs", []) + [
            {k: old["meta"].get(k) for k in ("date", "load_start", "load_end")}]

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="rtdepth-deploy-") as tmp_s:
        tmp = Path(tmp_s)
        work = Path(args.work) if args.work else tmp / "artifacts"
        for name in names:
            log(f"{name}: building artifacts …")
            torch.set_num_threads(max(threads))
            try:
                info = build_artifacts(name, work, args.calib, log, args.calib_expert)
            except Exception as err:
                log(f"{name}: FAILED to build: {err}\n{traceback.format_exc()}")
                continue
            from rtdepth.deploy import read_artifact

            info["sizes"] = {k: read_artifact(v).size_bytes for k, v in info["targets"].items()}
            entry: dict[str, Any] = {"info": info, "latency": {}, "memory": {}, "measured": {
                "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "load": _load()}}
            cfgs = configurations(info, compile_models)
            for t in threads:
                log(f"{name}: latency, {t} thread(s), {len(cfgs)} configurations interleaved …")
                try:
                    entry["latency"][str(t)] = run_worker(cfgs, t, args, tmp)
                except RuntimeError as err:
                    log(f"  {err}")
            if not args.no_memory:
                for cfg in cfgs:
                    if cfg["mode"] in ("compile",):
                        continue
                    try:
                        r = benchmark_subprocess(cfg["target"], threads=threads[0], runs=3, warmup=1, mode=cfg["mode"])
                        entry["memory"][cfg["key"]] = {"peak_rss_mb": r.peak_rss_mb,
                                                       "baseline_rss_mb": r.baseline_rss_mb,
                                                       "rss_source": r.rss_source}
                    except RuntimeError as err:
                        entry["memory"][cfg["key"]] = {"error": str(err)}
            if name == "speed" and not args.no_profile and "1" in entry["latency"]:
                c = entry["latency"]["1"]["configs"]
                bm, _ = best_of(c, TORCH_FP32_MODES)
                log("speed: profiling …")
                entry["profile"] = profile_speed(info, "jit" if bm in (None, "compile") else bm)
            results["models"][name] = entry
            if args.json:
                Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                Path(args.json).write_text(json.dumps(results, indent=1))
    load_end = _load()
    results["meta"]["load_end"] = load_end
    # before anything of ours ran: a 1-minute load above 0.5 means other work shared the cores
    results["meta"]["shared"] = load_start == "n/a" or float(load_start.split()[0]) > 0.5
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    write_section(Path(args.out), render(results))
    log(f"wrote {args.out}" + (f" and {args.json}" if args.json else ""))


if __name__ == "__main__":
    main()
