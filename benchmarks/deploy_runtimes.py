"""One backend per comparison: PyTorch, ONNX Runtime and OpenVINO (fp32, bf16, INT8) side by side, the goals of
issue 10, and the roofs of this CPU — the "Runtimes" section of docs/BENCHMARKS.md.

    python benchmarks/deploy_runtimes.py                      # the goal models, about 5 minutes on 2 cores
    python benchmarks/deploy_runtimes.py --models all --json benchmarks/results/deploy_runtimes_all.json
    python benchmarks/deploy_runtimes.py --from-json benchmarks/results/deploy_runtimes.json   # re-render only

How it measures:

* **Artifacts** (in the parent, one thread): SPEED is the shipped model (``assets/models/speed_synth_indoor``,
  trained: its REL is meaningful); the other models have random weights with BatchNorm statistics set from
  rendered frames (latency does not depend on weight values; Depth Anything V2 Small is built from its real
  architecture config, ``create_model(..., weights=None)``). Each is exported to ONNX (verified against
  PyTorch), quantized for ONNX Runtime (static QDQ INT8, percentile calibration) and for OpenVINO (NNCF
  post-training INT8), both on ``--calib`` rendered frames.
* **Accuracy**: every path's mean relative deviation from the fp32 PyTorch model on rendered frames, and for
  SPEED its REL (abs_rel) on a freshly rendered synthetic test set (seed 1000, 4 × 8 frames, protocol none) —
  the "REL changes ≤ 1 %" condition of the goals.
* **Latency**: one fresh worker process per model × thread count loads every path, warms each up, then times
  them **interleaved** in ``--rounds`` rounds (A B C … A B C …), so that load changes on a shared machine hit
  every path alike; per-call wall time → median and p90, with the process CPU time per call beside it.
  Paths: PyTorch eager fp32, PyTorch bf16 (autocast), ORT fp32, ORT INT8, OpenVINO fp32, OpenVINO bf16
  (``INFERENCE_PRECISION_HINT``; reported as what the compiled model actually uses), OpenVINO INT8.
* **Roofs**: ``torch.mm`` GFLOP/s of 2048² fp32 and 1024² bf16 matrices in the same worker, before and
  after the latency rounds; achieved GFLOP/s = 2 · MACs / median latency.

Raw results go to ``--json`` (default ``benchmarks/results/deploy_runtimes.json``, or ``…_all.json`` for
``--models all``); the section between ``<!-- runtimes:begin -->`` and ``<!-- runtimes:end -->`` of ``--out`` is
regenerated from every results file present, with the goal rows ✅/❌ as measured.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
BEGIN, END = "<!-- runtimes:begin -->", "<!-- runtimes:end -->"
SHIPPED = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
DA_NAME = "depth_anything_v2_small"
GOAL_MODELS = ("speed", "fastdepth", "emtnet_s", DA_NAME)
SPEED_GOALS_MS = {1: 2.5, 2: 1.8}  # issue 10: fastest SPEED path with REL change <= 1 %
KERAS_REF_MS = {1: 15.9, 2: 21.4}  # the reference Keras implementation (NOTES.md)
REALTIME_MS = 33.0
MAX_CALL_S = 10.0  # a path slower than this per call is reported, not timed (keeps the run within minutes)
REL_TOL = 0.01
PATHS = ("torch_fp32", "torch_bf16", "ort_fp32", "ort_int8", "ov_fp32", "ov_bf16", "ov_int8")
LABELS = {"torch_fp32": "PyTorch fp32", "torch_bf16": "PyTorch bf16", "ort_fp32": "ORT fp32",
          "ort_int8": "ORT INT8", "ov_fp32": "OpenVINO fp32", "ov_bf16": "OpenVINO bf16", "ov_int8": "OpenVINO INT8"}


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


# --- artifacts and accuracy (parent process) -------------------------------------------------------------------
def _lively(model: Any, images: Any) -> Any:
    import torch

    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.momentum = None
    if bns:
        model.train()
        with torch.no_grad():
            model(images)
    return model.eval()


def _rel_of(runtime: Any, test_set: list) -> float:
    from rtdepth.engine import evaluate

    return float(evaluate(runtime, test_set, protocol="none", batch_size=4, progress=False)["abs_rel"])


def build(name: str, work: Path, calib: int) -> dict[str, Any]:
    """Model folder, ONNX fp32, ORT INT8 and OpenVINO INT8 of ``name`` under ``work/name``, and the accuracy
    of every path (deviation from fp32 PyTorch; REL for the trained SPEED)."""
    import numpy as np
    import torch

    from rtdepth.deploy import export_onnx, load_runtime, verification_samples
    from rtdepth.deploy.quantize import quantize_int8
    from rtdepth.models import count_macs, count_parameters, create_model, load_model

    out = work / name
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    t0 = time.perf_counter()
    if name == "speed":
        model = load_model(SHIPPED)
    elif name == DA_NAME:
        model = create_model(name, weights=None)  # the published architecture, random weights
    else:
        model = create_model(name)
    metric = model.output_kind == "metric"
    frames, _ = verification_samples(model.input_size, max(calib, 4), max_depth=model.max_depth if metric else None)
    if name not in ("speed", DA_NAME):
        model = _lively(model, torch.stack(frames[:4]))
    model.save_pretrained(out / "model")
    info: dict[str, Any] = {"name": name, "input_size": list(model.input_size), "params": count_parameters(model),
                            "macs": count_macs(model, model.input_size), "notes": [], "weights":
                            "shipped (trained)" if name == "speed" else "random", "paths": {}}
    from rtdepth.deploy.bench import cpu_isa

    files = {"torch_fp32": str(out / "model"), "torch_bf16": str(out / "model")}
    h, w = model.input_size
    if not set(cpu_isa()) & {"avx512_bf16", "amx_bf16"} and h * w > 256 * 256:
        del files["torch_bf16"]  # emulated bf16: minutes per frame at this size (the worker skips it too)
        info["notes"].append("PyTorch bf16 not run: this CPU has no native bf16 and PyTorch emulates it")
    try:
        rep = export_onnx(model, out / "fp32.onnx", num_samples=1)
        info["exporter"] = rep.exporter
        files.update({"ort_fp32": str(out / "fp32.onnx"), "ov_fp32": str(out / "fp32.onnx"),
                      "ov_bf16": str(out / "fp32.onnx")})
    except Exception as err:  # noqa: BLE001 - the PyTorch paths still mean something
        info["exporter"] = None
        info["notes"].append(f"ONNX export failed ({type(err).__name__}: {str(err).splitlines()[0]}): "
                             f"PyTorch paths only")
    calib_imgs = np.stack([f.numpy() for f in frames[:calib]]).astype(np.float32)
    n_cal = calib if name != DA_NAME else min(calib, 2)
    if info["exporter"] is None:
        pass
    elif name == DA_NAME:
        info["notes"].append("INT8 not built: ONNX Runtime's calibrator needs > 23 GB for this ViT at 518²; "
                             "NNCF was not tried on it in the time budget")
    else:
        try:
            quantize_int8(out / "fp32.onnx", out / "ort_int8.onnx", calib_imgs[:n_cal])
            files["ort_int8"] = str(out / "ort_int8.onnx")
        except Exception as err:  # report and go on
            info["notes"].append(f"ORT INT8 failed: {type(err).__name__}: {err}")
        try:
            from rtdepth.deploy.ov_quantize import quantize_ov_int8

            quantize_ov_int8(out / "fp32.onnx", out / "ov_int8" / "model.xml", calib_imgs[:n_cal])
            files["ov_int8"] = str(out / "ov_int8" / "model.xml")
        except ImportError as err:
            info["notes"].append(f"OpenVINO INT8 not built: {err}")
        except Exception as err:
            info["notes"].append(f"OpenVINO INT8 failed: {type(err).__name__}: {err}")
    info["files"] = files
    info["build_s"] = time.perf_counter() - t0
    # accuracy of every path, in this process at one thread
    test_frames = torch.stack(frames[:4])
    ref = model(test_frames).detach()
    test_set = None
    if name == "speed":
        from rtdepth.deploy.compress import EVAL_SEED, render_synthetic

        test_set, desc = render_synthetic(model, EVAL_SEED)
        info["test_set"] = desc
    for path, f in files.items():
        try:
            rt = _make_runtime(path, f, threads=1)
            d = rt.forward(test_frames)
            acc = {"deviation": float((d - ref).abs().mean() / ref.abs().mean().clamp_min(1e-12)),
                   "precision": rt.precision, "notes": list(getattr(rt, "notes", []))}
            if test_set is not None:
                acc["rel"] = _rel_of(rt, test_set)
            info["paths"][path] = acc
        except Exception as err:  # noqa: BLE001 - a path that cannot run here is a result
            info["paths"][path] = {"error": f"{type(err).__name__}: {str(err).splitlines()[0]}"}
    if test_set is not None and "torch_fp32" in info["paths"]:
        base = info["paths"]["torch_fp32"]["rel"]
        for acc in info["paths"].values():
            if "rel" in acc:
                acc["rel_change"] = (acc["rel"] - base) / base
    log(f"  {name}: built in {info['build_s']:.0f} s ({info['exporter']} export); deviations "
        + ", ".join(f"{k} {v.get('deviation', float('nan')):.4f}" for k, v in info["paths"].items()))
    return info


def _make_runtime(path: str, file: str, threads: int) -> Any:
    from rtdepth.deploy import load_runtime

    if path == "torch_fp32":
        return load_runtime(file, threads=threads, backend="torch")
    if path == "torch_bf16":
        return load_runtime(file, threads=threads, backend="torch", precision="bf16")
    if path in ("ort_fp32", "ort_int8"):
        return load_runtime(file, threads=threads, backend="onnxruntime")
    if path == "ov_bf16":
        return load_runtime(file, threads=threads, backend="openvino", precision="bf16")
    return load_runtime(file, threads=threads, backend="openvino")


# --- latency (worker process) ----------------------------------------------------------------------------------
def roofs() -> dict[str, float]:
    import torch

    from rtdepth.deploy.bench import gemm_roof

    return {"fp32": gemm_roof(n=2048, runs=5), "bf16": gemm_roof(n=1024, runs=5, dtype=torch.bfloat16)}


def worker(spec_json: str) -> None:
    """Time every path of one model at one thread count, interleaved; print the JSON result."""
    import numpy as np
    import torch

    spec = json.loads(spec_json)
    threads = spec["threads"]
    torch.set_num_threads(threads)
    res: dict[str, Any] = {"threads": threads, "paths": {}, "errors": {}, "load_start": _load()}
    res["roof_before"] = roofs()
    from rtdepth.deploy.bench import cpu_isa

    native_bf16 = bool(set(cpu_isa()) & {"avx512_bf16", "amx_bf16"})
    h, w = spec["input_size"]
    rts = {}
    for path, f in spec["files"].items():
        if path == "torch_bf16" and not native_bf16 and h * w > 256 * 256:
            res["errors"][path] = ("not timed: this CPU has no native bf16, PyTorch emulates it (seconds per call "
                                   "already at SPEED's size)")
            continue
        try:
            rts[path] = _make_runtime(path, f, threads)
        except Exception as err:  # noqa: BLE001
            res["errors"][path] = f"{type(err).__name__}: {str(err).splitlines()[0]}"
    # accuracy where it is timed: relative L1 error against fp32 PyTorch on two rendered frames,
    # mean |d − d_ref| / mean d_ref (robust where a random-weight model predicts depths near zero)
    from rtdepth.deploy import verification_samples

    imgs, _ = verification_samples(tuple(spec["input_size"]), 2)
    xa = torch.stack(imgs)
    res["accuracy"] = {}
    if "torch_fp32" in rts:
        ref = rts["torch_fp32"].forward(xa)
        for path, rt in rts.items():
            d = rt.forward(xa)
            res["accuracy"][path] = float((d - ref).abs().mean() / ref.abs().mean().clamp_min(1e-12))
    x = torch.rand(1, 3, *spec["input_size"], generator=torch.Generator().manual_seed(0))
    per_call: dict[str, float] = {}
    for path, rt in list(rts.items()):  # warm up, and size the calls per round from one call's time
        rt.forward(x)
        t = time.perf_counter()
        rt.forward(x)
        per_call[path] = time.perf_counter() - t
        if per_call[path] > MAX_CALL_S:  # e.g. emulated bf16, or 2 PyTorch threads on a busy machine
            res["errors"][path] = f"not timed: one call took {per_call[path]:.1f} s (> {MAX_CALL_S:g} s)"
            del rts[path]
    times = {p: [] for p in rts}
    cpu = {p: [] for p in rts}
    for _ in range(spec["rounds"]):
        for path, rt in rts.items():
            n = max(1, min(spec["max_calls"], int(spec["budget_s"] / spec["rounds"] / max(per_call[path], 1e-4))))
            for _ in range(n):
                c = time.process_time_ns()
                t = time.perf_counter_ns()
                rt.forward(x)
                times[path].append((time.perf_counter_ns() - t) / 1e6)
                cpu[path].append((time.process_time_ns() - c) / 1e6)
    for path, rt in rts.items():
        ts = np.asarray(times[path])
        res["paths"][path] = {"p50_ms": float(np.median(ts)), "p90_ms": float(np.percentile(ts, 90)),
                              "min_ms": float(ts.min()), "calls": int(ts.size),
                              "cpu_p50_ms": float(np.median(cpu[path])), "name": rt.name,
                              "precision": rt.precision}
    res["roof_after"] = roofs()
    res["load_end"] = _load()
    print(json.dumps(res))


def measure(info: dict[str, Any], threads: int, args: argparse.Namespace) -> dict[str, Any]:
    spec = {"files": info["files"], "input_size": info["input_size"], "threads": threads, "rounds": args.rounds,
            "budget_s": args.budget_s if info["name"] != DA_NAME else args.budget_s * 3, "max_calls": args.max_calls}
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    proc = subprocess.run([sys.executable, __file__, "--worker", json.dumps(spec)], env=env, capture_output=True,
                          text=True)
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
        return {"threads": threads, "error": lines[-1] if lines else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# --- rendering ---------------------------------------------------------------------------------------------
def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "—" if v is None else format(v, spec)


def _fastest(lat: dict[str, Any], ok: set[str] | None = None, prefix: str = "") -> tuple[str | None, dict | None]:
    cands = [(k, v) for k, v in lat.get("paths", {}).items() if k.startswith(prefix) and (ok is None or k in ok)]
    return min(cands, key=lambda kv: kv[1]["p50_ms"]) if cands else (None, None)


def _deviation(info: dict[str, Any], path: str, lat: dict[str, Any] | None = None) -> float | None:
    """The relative L1 error of ``path`` against fp32 PyTorch (the worker's measurement where it made one)."""
    if lat and path in lat.get("accuracy", {}):
        return lat["accuracy"][path]
    return info["paths"].get(path, {}).get("deviation")


def _accurate(info: dict[str, Any], lat: dict[str, Any] | None = None) -> set[str]:
    """Paths whose REL changes by at most 1 % (SPEED, the trained model) or, for random-weight models, whose
    relative L1 error against fp32 PyTorch is at most 1 %."""
    ok = set()
    for k, a in info["paths"].items():
        if "error" in a:
            continue
        change = abs(a["rel_change"]) if "rel_change" in a else _deviation(info, k, lat)
        if change is not None and change <= REL_TOL:
            ok.add(k)
    return ok


def _cell(lat: dict[str, Any], path: str) -> str:
    v = lat.get("paths", {}).get(path)
    if v is None:
        return "—"
    shown = {"torch_bf16": "bf16", "ov_bf16": "bf16"}
    cell = f"{v['p50_ms']:.1f} [{v['p90_ms']:.1f}]"
    if path in shown and v.get("precision") != shown[path]:
        cell += f" (ran {v['precision']})"
    return cell


def render(results: list[dict[str, Any]]) -> str:
    L = [BEGIN, "", "## Runtimes: PyTorch, ONNX Runtime, OpenVINO side by side (`benchmarks/deploy_runtimes.py`)", ""]
    for res in results:
        meta = res["meta"]
        L += [f"**Run {meta['date']}** — `{meta['command']}` ({meta['wall_s']:.0f} s): {meta['cpu']}, "
              f"{meta['cores']} cores visible, ISA {', '.join(meta['isa']) or 'none of the AVX-512/AMX flags'}; "
              f"OpenVINO CPU capabilities {meta.get('ov_capabilities')}; torch {meta['torch']}, onnxruntime "
              f"{meta['onnxruntime']}, openvino {meta['openvino']}, nncf {meta.get('nncf')}. Load average (1/5/15 "
              f"min) at start / end: {meta['load_start']} / {meta['load_end']}"
              + (" — **the machine was shared with other jobs**: absolute times are noisy, ratios within a row "
                 "were measured interleaved and are fair." if meta.get("shared") else "."), ""]
    L += ["Batch 1, native input size. Cells: median [p90] wall ms of calls interleaved over rounds in one fresh "
          "process per model × thread count (the CPU time per call is in the JSON; on an oversubscribed machine it "
          "is closer to what an idle core would take). *bf16* cells say `(ran fp32)` where the CPU has no bf16 and the runtime "
          "computed in fp32 (OpenVINO falls back silently; the runtime reads the precision back). Models other "
          "than SPEED have random weights (latency does not depend on weight values); Depth Anything V2 Small is "
          "its published architecture at 518×518.", ""]
    models: dict[str, dict[str, Any]] = {}
    for res in results:
        models.update(res["models"])
    L += ["### Latency (ms)", "", "| model | input (WxH) | thr | " + " | ".join(LABELS[p] for p in PATHS) + " |",
          "|---|---|---|" + "---|" * len(PATHS)]
    for name, m in models.items():
        info = m["info"]
        for lat in m["latency"]:
            if "error" in lat:
                L.append(f"| {name} | — | {lat['threads']} | worker failed: {lat['error']} |")
                continue
            h, w = info["input_size"]
            L.append(f"| {name} | {w}x{h} | {lat['threads']} | " + " | ".join(_cell(lat, p) for p in PATHS) + " |")
    L += ["", "### Process CPU ms per call (median)", "",
          "The same calls' CPU time (all threads of the worker). At 1 thread it is what the call costs an idle core, "
          "whatever else the machine ran: read it, not the wall time above, when the runs were shared. At 2 "
          "threads it adds both threads' work and any spinning of idle pool threads.", "",
          "| model | thr | " + " | ".join(LABELS[p] for p in PATHS) + " |", "|---|---|" + "---|" * len(PATHS)]
    for name, m in models.items():
        for lat in m["latency"]:
            if "error" in lat:
                continue
            cells = [f"{lat['paths'][p]['cpu_p50_ms']:.1f}" if "cpu_p50_ms" in lat["paths"].get(p, {}) else "—"
                     for p in PATHS]
            L.append(f"| {name} | {lat['threads']} | " + " | ".join(cells) + " |")
    L += ["", "### Accuracy of each path: relative L1 error against fp32 PyTorch on rendered frames", "",
          "mean |d − d_fp32| / mean d_fp32 (robust to random-weight models that predict depths near zero).", "",
          "| model | " + " | ".join(LABELS[p] for p in PATHS) + " |", "|---|" + "---|" * len(PATHS)]
    for name, m in models.items():
        lat = next((x for x in m["latency"] if x.get("accuracy")), None)
        row = []
        for p in PATHS:
            a = m["info"]["paths"].get(p)
            dev = _deviation(m["info"], p, lat)
            row.append("—" if a is None else ("error" if "error" in a else
                                                ("—" if dev is None else f"{dev:.4f}")))
        L.append(f"| {name} | " + " | ".join(row) + " |")
    sp = models.get("speed")
    if sp and any("rel" in a for a in sp["info"]["paths"].values()):
        L += ["", f"SPEED (shipped model) REL on {sp['info'].get('test_set')}: " + ", ".join(
            f"{LABELS[p]} {a['rel']:.4f} ({a['rel_change']:+.2%})" for p, a in sp["info"]["paths"].items()
            if "rel" in a) + "."]
    # --- the goals
    L += ["", "### Goals (issue 10), as measured", "",
          "| goal | measured | met |", "|---|---|---|"]
    if sp:
        ok = _accurate(sp["info"])
        for lat in sp["latency"]:
            t = lat["threads"]
            if "error" in lat or t not in SPEED_GOALS_MS:
                continue
            k, v = _fastest(lat, ok)
            if v is None:
                continue
            L.append(f"| SPEED 256×192, {t} thread(s): fastest path with REL change ≤ 1 % ≤ {SPEED_GOALS_MS[t]} ms "
                     f"(Keras reference {KERAS_REF_MS[t]} ms) | {LABELS[k]} {v['p50_ms']:.2f} ms "
                     f"({v['precision']}; CPU time {v['cpu_p50_ms']:.2f} ms per call) | "
                     f"{'✅' if v['p50_ms'] <= SPEED_GOALS_MS[t] else '❌'} |")
    for name, m in models.items():
        info = m["info"]
        for lat in m["latency"]:
            if "error" in lat:
                continue
            for rt, f32, i8 in (("OpenVINO", "ov_fp32", "ov_int8"), ("ONNX Runtime", "ort_fp32", "ort_int8")):
                a, b = lat["paths"].get(f32), lat["paths"].get(i8)
                if not a or not b:
                    continue
                speedup = a["p50_ms"] / b["p50_ms"]
                change = info["paths"].get(i8, {}).get("rel_change")
                dev = _deviation(info, i8, lat)
                what = f"REL {change:+.2%}" if change is not None else f"L1 error {dev if dev is not None else 1:.2%}"
                good = speedup >= 2.0 and abs(change if change is not None else (dev or 1.0)) <= REL_TOL
                if name in ("speed", "fastdepth"):
                    L.append(f"| {name}, {lat['threads']} thr: INT8 ≥ 2× fp32 on {rt}, REL change ≤ 1 % | "
                             f"{speedup:.2f}× ({b['p50_ms']:.1f} vs {a['p50_ms']:.1f} ms), {what} | "
                             f"{'✅' if good else '❌'} |")
    for name in ("emtnet_s", "fastdepth"):
        m = models.get(name)
        if not m:
            continue
        for lat in m["latency"]:
            if "error" in lat:
                continue
            k, v = _fastest(lat, _accurate(m["info"], lat))
            if v is not None:
                h, w = m["info"]["input_size"]
                L.append(f"| {name} ({h}×{w}) real-time (≤ {REALTIME_MS:g} ms), {lat['threads']} thr | "
                         f"{LABELS[k]} {v['p50_ms']:.1f} ms | {'✅' if v['p50_ms'] <= REALTIME_MS else '❌'} |")
    da = models.get(DA_NAME)
    if da and sp:
        for lat_da in da["latency"]:
            lat_sp = next((x for x in sp["latency"] if x["threads"] == lat_da["threads"] and "error" not in x), None)
            if "error" in lat_da or lat_sp is None:
                continue
            kd, vd = _fastest(lat_da, _accurate(da["info"], lat_da))
            ks, vs = _fastest(lat_sp, _accurate(sp["info"], lat_sp))
            if vd and vs:
                L.append(f"| Depth Anything V2 Small 518×518, {lat_da['threads']} thr: fastest path; SPEED/DA-V2 "
                         f"latency ratio | {LABELS[kd]} {vd['p50_ms']:.0f} ms; SPEED {vs['p50_ms']:.2f} ms = "
                         f"1/{vd['p50_ms'] / vs['p50_ms']:.0f} | (reported) |")
    # --- roofs
    L += ["", "### Achieved compute against this CPU's matmul roofs", "",
          "Roofs: `torch.mm` of 2048² fp32 / 1024² bf16 matrices in the same worker, before / after the latency "
          "rounds. Achieved = 2 · MACs / median latency of the fastest path within 1 %.", "",
          "| model | thr | fp32 roof GFLOP/s | bf16 roof GFLOP/s | fastest path | ms | GFLOP/s | % fp32 roof | "
          "% bf16 roof |", "|---|---|---|---|---|---|---|---|---|"]
    for name, m in models.items():
        for lat in m["latency"]:
            if "error" in lat:
                continue
            k, v = _fastest(lat, _accurate(m["info"], lat))
            if v is None:
                continue
            rf = (lat["roof_before"]["fp32"] + lat["roof_after"]["fp32"]) / 2
            rb = (lat["roof_before"]["bf16"] + lat["roof_after"]["bf16"]) / 2
            g = 2 * m["info"]["macs"] / (v["p50_ms"] * 1e6)
            L.append(f"| {name} | {lat['threads']} | {lat['roof_before']['fp32']:.0f} / {lat['roof_after']['fp32']:.0f} "
                     f"| {lat['roof_before']['bf16']:.3g} / {lat['roof_after']['bf16']:.3g} | {LABELS[k]} | "
                     f"{v['p50_ms']:.1f} | {g:.1f} | {100 * g / rf:.0f}% | {100 * g / rb:.0f}% |")
    isa = set(results[-1]["meta"]["isa"]) if results else set()
    if results and not isa & {"avx512_bf16", "amx_bf16"}:
        L += ["", "This CPU has no native bf16 (neither AVX-512-BF16 nor AMX): PyTorch's bf16 matmul is emulated "
              "(the bf16 roof above is far below the fp32 one) and OpenVINO runs bf16 requests in fp32. The bf16 "
              "goals of issue 10 were stated for a Xeon with AMX; rerun there for them."]
    notes = [f"- {name}: {n}" for name, m in models.items() for n in m["info"].get("notes", [])]
    notes += [f"- {name}, {lat['threads']} thr: {p} not measured: {e}" for name, m in models.items()
              for lat in m["latency"] for p, e in lat.get("errors", {}).items()]
    notes += [f"- {name}: {p}: {n}" for name, m in models.items() for p, a in m["info"]["paths"].items()
              for n in a.get("notes", [])[:1]]
    missing = [m for m in GOAL_MODELS if m not in models]
    if missing:
        notes.append(f"- not in the results: {', '.join(missing)} (the run was stopped before them; "
                     f"`python benchmarks/deploy_runtimes.py` measures every goal model)")
    if notes:
        L += ["", "### Notes", ""] + sorted(set(notes))
    L += ["", "GPU rows: no GPU was lent to this work; the CUDA / TensorRT providers and PyTorch CUDA bf16/fp16 "
          "are implemented (`--provider cuda|tensorrt`, `--precision`) but unmeasured.", "", END]
    return "\n".join(L)


def write_section(path: Path, section: str) -> None:
    from doc_sections import write_section as write

    write(path, section, BEGIN, END, before="<!-- compress:begin -->")  # after the deploy section


def all_results(paths: list[Path]) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in paths if p.is_file()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default=",".join(GOAL_MODELS), help="comma list, or 'all' (every real-time model "
                                                                    f"+ {DA_NAME})")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--budget-s", type=float, default=2.5, help="seconds of timed calls per path and worker")
    ap.add_argument("--max-calls", type=int, default=60, help="calls per path and round at most")
    ap.add_argument("--calib", type=int, default=16, help="INT8 calibration frames")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=str(REPO / "docs" / "BENCHMARKS.md"))
    ap.add_argument("--from-json", nargs="*", default=None, help="re-render from results files, no measuring")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.worker)
        return
    default_files = [RESULTS / "deploy_runtimes.json", RESULTS / "deploy_runtimes_all.json"]
    if args.from_json is not None:
        write_section(Path(args.out), render(all_results([Path(p) for p in args.from_json] or default_files)))
        log(f"wrote {args.out}")
        return
    import torch

    from rtdepth.deploy.bench import host_info
    from rtdepth.models import list_models

    torch.set_num_threads(1)
    names = (list_models(tag="realtime") + [DA_NAME]) if args.models == "all" else args.models.split(",")
    json_path = Path(args.json) if args.json else default_files[1 if args.models == "all" else 0]
    threads = [int(t) for t in args.threads.split(",")]
    host = host_info()
    try:
        import nncf
        import openvino as ov

        caps = [str(c) for c in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")]
        nncf_v = nncf.__version__
    except ImportError:
        caps, nncf_v = None, None
    t_start = time.perf_counter()
    load_start = _load()
    results: dict[str, Any] = {"meta": {
        "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python benchmarks/deploy_runtimes.py" + ("" if len(sys.argv) == 1 else " " + " ".join(sys.argv[1:])),
        "cpu": host["cpu"], "cores": host["cores"], "isa": host["isa"], "torch": host["torch"],
        "onnxruntime": host["onnxruntime"], "openvino": host["openvino"], "nncf": nncf_v, "ov_capabilities": caps,
        "threads": threads, "load_start": load_start, "shared": load_start == "n/a" or float(load_start.split()[0]) > 0.5},
        "models": {}}
    with tempfile.TemporaryDirectory(prefix="rtdepth-runtimes-") as tmp:
        for name in names:
            log(f"{name}: building artifacts (load {_load()})")
            try:
                info = build(name, Path(tmp), args.calib)
            except Exception as err:  # noqa: BLE001 - one model failing does not stop the others
                log(f"{name}: FAILED to build: {type(err).__name__}: {err}")
                continue
            lat = []
            for t in threads:
                log(f"{name}: timing {len(info['files'])} paths at {t} thread(s) (load {_load()})")
                lat.append(measure(info, t, args))
            results["models"][name] = {"info": info, "latency": lat}
            results["meta"]["load_end"] = _load()
            results["meta"]["wall_s"] = time.perf_counter() - t_start
            json_path.parent.mkdir(parents=True, exist_ok=True)
            json_path.write_text(json.dumps(results, indent=1))  # after each model: an interruption keeps it
    shared = json_path.resolve() in [f.resolve() for f in default_files]  # the docs table merges both files
    write_section(Path(args.out), render(all_results(default_files if shared else [json_path])))
    log(f"wrote {json_path} and {args.out} in {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
