"""The compression table of docs/BENCHMARKS.md: every scheme × model — REL before/after, size on disk (dense and
sparse), parameters, MACs, and ONNX Runtime latency at 1 and 2 threads — measured in one run.

    python benchmarks/compress_table.py \\
        --models speed=runs/ship_speed_indoor/model,fastdepth=runs/ship_fastdepth_indoor/model \\
        --finetune-data folder:data/ship_indoor --finetune-split train    # about 40 min on 2 busy cores

How it measures:

* Each scheme is applied with :func:`rtdepth.deploy.compress.compress` (calibration: a rendered synthetic set,
  seed 2000; REL: abs_rel on a freshly rendered synthetic test set, seed 1000, 4 scenes × 8 frames at the model's
  input size — scenes disjoint from the training set). Schemes marked "+ft" fine-tune between pruning steps on
  ``--finetune-data``.
* Latency: for each thread count, one fresh worker process loads every artifact with
  :func:`rtdepth.deploy.load_runtime` (``threads`` = ONNX Runtime's intra-op pool, or torch's threads), warms each
  up, then times them **interleaved** in ``--rounds`` rounds of ``--block`` calls each (A A A B B B … A A A …,
  one untimed call before each block wakes that session's thread pool) so that a load change on the shared
  machine hits every column alike; ONNX Runtime and PyTorch artifacts run in separate workers (their thread
  pools would compete inside one process). Reported: the median wall time per call and the median CPU time of the
  process per call (all threads; on a busy machine the time the work itself took).

The table replaces the text between ``<!-- compress:begin -->`` and ``<!-- compress:end -->`` in ``--out``
(the file is created if missing; the rest of it is kept). Raw results go to ``--json``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from common import host_line

BEGIN, END = "<!-- compress:begin -->", "<!-- compress:end -->"
# label -> (scheme, compress options, fine-tune?)
SCHEMES: dict[str, tuple[str, dict, bool]] = {
    "fp32": ("fp32", {}, False),
    "fp16": ("fp16", {}, False),
    "fp16 (torch)": ("fp16", {"format": "torch"}, False),
    "int8": ("int8", {}, False),
    "int8 head not excluded": ("int8", {"exclude": "none"}, False),
    "int8 s8s8": ("int8", {"activation_type": "qint8"}, False),
    "int8:minmax": ("int8:minmax", {}, False),
    "int8:entropy": ("int8:entropy", {}, False),
    "prune:0.05": ("prune:0.05", {}, False),
    "prune:0.1": ("prune:0.1", {}, False),
    "prune:0.15": ("prune:0.15", {}, False),
    "prune:0.3": ("prune:0.3", {}, False),
    "prune:0.3 +ft": ("prune:0.3", {}, True),
    "prune:0.1+fp16": ("prune:0.1+fp16", {}, False),
    "prune:0.1+fp16 (torch)": ("prune:0.1+fp16", {"format": "torch"}, False),
    "sprune:0.3": ("sprune:0.3", {}, False),
    "sprune:0.3 unaligned": ("sprune:0.3", {"round_to": None}, False),
    "sprune:0.3 +ft": ("sprune:0.3", {}, True),
    "sprune:0.3+int8 +ft": ("sprune:0.3+int8", {}, True),
    "sprune:0.5 +ft": ("sprune:0.5", {}, True),
}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --- latency worker (a fresh process per thread count and backend) ------------------------------------------
def _worker(paths: dict[str, str], threads: int, rounds: int, warmup: int, block: int) -> dict[str, dict]:
    import numpy as np
    import torch

    from rtdepth.deploy import load_runtime

    torch.set_num_threads(threads)
    runtimes, inputs = {}, {}
    for label, path in paths.items():
        rt = load_runtime(path, threads=threads)
        runtimes[label] = rt
        inputs[label] = torch.rand(1, 3, *rt.input_size)
        for _ in range(warmup):
            rt(inputs[label])
    wall: dict[str, list[float]] = {k: [] for k in runtimes}
    cpu: dict[str, list[float]] = {k: [] for k in runtimes}
    for _ in range(rounds):
        for label, rt in runtimes.items():
            rt(inputs[label])  # untimed: wakes this session's thread pool after the others ran
            for _ in range(block):
                c0, t0 = time.process_time(), time.perf_counter()
                rt(inputs[label])
                wall[label].append((time.perf_counter() - t0) * 1e3)
                cpu[label].append((time.process_time() - c0) * 1e3)
    return {k: {"p50_ms": float(np.median(wall[k])), "p90_ms": float(np.percentile(wall[k], 90)),
                "cpu_p50_ms": float(np.median(cpu[k])), "runtime": runtimes[k].name, "calls": len(wall[k])}
            for k in runtimes}


def measure_latency(paths: dict[str, str], threads: int, rounds: int, warmup: int, block: int) -> dict[str, dict]:
    """Artifacts run by ONNX Runtime and by PyTorch are timed in separate workers (their thread pools would
    compete for the cores inside one process)."""
    from rtdepth.deploy.artifact import read_artifact

    groups: dict[str, dict[str, str]] = {}
    for label, path in paths.items():
        groups.setdefault(read_artifact(path).format, {})[label] = path
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    out: dict[str, dict] = {}
    for group in groups.values():
        payload = json.dumps({"paths": group, "threads": threads, "rounds": rounds, "warmup": warmup,
                              "block": block})
        proc = subprocess.run([sys.executable, __file__, "--worker", payload], env=env, capture_output=True,
                              text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"latency worker ({threads} threads) failed:\n{proc.stderr[-3000:]}")
        out.update(json.loads(proc.stdout.strip().splitlines()[-1]))
    return out


# --- why INT8 is not faster: an operator profile and a GEMM probe ---------------------------------------------
def _profile_worker(paths: dict[str, str], runs: int) -> dict:
    """ONNX Runtime's per-node profiler (1 thread) per artifact, summed by operator type (convolutions split
    into depthwise and dense), and a 1024³ GEMM in fp32 (MatMul) vs u8×s8 (MatMulInteger)."""
    import numpy as np
    import onnxruntime as ort
    from onnx import TensorProto, helper, numpy_helper

    from rtdepth.deploy.bench import ort_op_profile

    out: dict = {"ops": {}}
    for label, path in paths.items():
        prof = ort_op_profile(path, threads=1, runs=runs, warmup=0, split_conv=True)
        out["ops"][label] = {op: ms for op, ms, _ in prof["ops"]}
    n = 1024
    rng = np.random.default_rng(0)
    gemm = {}
    for kind in ("fp32", "u8s8"):
        if kind == "fp32":
            w, a = rng.standard_normal((n, n)).astype(np.float32), rng.random((n, n), dtype=np.float32)
            node, ti, to = "MatMul", TensorProto.FLOAT, TensorProto.FLOAT
        else:
            w, a = rng.integers(-127, 127, (n, n)).astype(np.int8), rng.integers(0, 255, (n, n)).astype(np.uint8)
            node, ti, to = "MatMulInteger", TensorProto.UINT8, TensorProto.INT32
        g = helper.make_graph([helper.make_node(node, ["A", "W"], ["Y"])], "g",
                              [helper.make_tensor_value_info("A", ti, [n, n])],
                              [helper.make_tensor_value_info("Y", to, [n, n])], [numpy_helper.from_array(w, "W")])
        proto = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        sess = ort.InferenceSession(proto.SerializeToString(), so, providers=["CPUExecutionProvider"])
        for _ in range(3):
            sess.run(None, {"A": a})
        ts = []
        for _ in range(10):
            t0 = time.perf_counter()
            sess.run(None, {"A": a})
            ts.append(time.perf_counter() - t0)
        gemm[kind] = {"ms": min(ts) * 1e3, "gops": 2 * n ** 3 / min(ts) / 1e9}
    out["gemm"] = gemm
    return out


def profile(paths: dict[str, str], runs: int = 30) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, __file__, "--profile-worker", json.dumps({"paths": paths, "runs": runs})],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"profile worker failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def render_findings(results: dict, threads: list[int]) -> list[str]:
    """Findings computed from the measurements (every number is quoted from the results)."""
    lines = ["### Findings", ""]
    models = results["models"]

    def lat(row: dict, t: int) -> float | None:
        return row.get("latency", {}).get(str(t), {}).get("p50_ms")

    def get(model: str, label: str) -> dict | None:
        r = models[model]["schemes"].get(label)
        return None if r is None or "error" in r else r

    for model, rows in models.items():
        fp32 = get(model, "fp32") or {}
        parts = []
        for label in ("int8", "fp16", "sprune:0.3", "sprune:0.3+int8 +ft", "sprune:0.5 +ft"):
            r = get(model, label)
            if r is None or lat(fp32, 1) is None or lat(r, 1) is None:
                continue
            ratios = ", ".join(f"×{lat(fp32, t) / lat(r, t):.2f} at {t} thread{'s' if t > 1 else ''}"
                               for t in threads if lat(r, t) and lat(fp32, t))
            size = r["size_bytes"] / fp32["size_bytes"]
            parts.append(f"`{label}` {ratios} (REL {r['rel_change']:+.1%}, size ×{size:.2f})")
        if parts:
            lines.append(f"- **{model}**, speed-up over the fp32 ONNX model: " + "; ".join(parts) + ".")
    prof = results.get("profile")
    if prof:
        g = prof["gemm"]
        lines.append(f"- The INT8 engine itself is fast: a 1024³ GEMM takes {g['fp32']['ms']:.1f} ms in fp32 (MatMul, "
                     f"{g['fp32']['gops']:.0f} GFLOP/s) and {g['u8s8']['ms']:.1f} ms in u8×s8 (MatMulInteger, "
                     f"{g['u8s8']['gops']:.0f} GOP/s, AMX-INT8), one thread: "
                     f"×{g['fp32']['ms'] / g['u8s8']['ms']:.0f}.")
        ops = prof["ops"]
        if "fp32" in ops and "int8" in ops:
            f, q = ops["fp32"], ops["int8"]
            pairs = [("dense convolutions", f.get("Conv dense", 0), q.get("QLinearConv dense", 0)),
                     ("depthwise convolutions", f.get("Conv depthwise", 0), q.get("QLinearConv depthwise", 0)),
                     ("transposed convolutions (no INT8 kernel in ORT's CPU provider: fp32 behind "
                      "DequantizeLinear)", f.get("ConvTranspose", 0), q.get("ConvTranspose", 0)),
                     ("average pooling", f.get("AveragePool", 0), q.get("QLinearAveragePool", 0)),
                     ("concatenations", f.get("Concat", 0), q.get("QLinearConcat", 0))]
            extra = q.get("QuantizeLinear", 0) + q.get("DequantizeLinear", 0) + q.get("Transpose", 0)
            tot_f, tot_q = sum(f.values()), sum(q.values())
            first = next(iter(models))
            lines.append(
                f"- Where {first}'s time goes (ORT's per-node profiler, 1 thread, ms per frame, fp32 → int8; total "
                f"{tot_f:.1f} → {tot_q:.1f}): " + ", ".join(f"{n} {a:.1f} → {b:.1f}" for n, a, b in pairs)
                + f"; Quantize/DequantizeLinear and layout Transposes add {extra:.1f}. Only the dense (GEMM) part "
                f"gains; a network of depthwise-separable blocks at 0.42 GMACs spends the rest in operators that "
                f"INT8 does not speed up, so the ≥ 2× goal for SPEED is not reached.")
    lines.append(
        "- fp16 on ONNX Runtime's CPU provider halves the file but is slower than fp32: ORT has no fp16 kernels "
        "for most of these operators and runs them in fp32 between inserted Casts. The PyTorch fp16 folder "
        "(`--format torch`) is stored in half precision and loaded into an fp32 model by `load_model`, so its "
        "latency is PyTorch eager fp32 (not comparable with the ONNX rows).")
    prune = []
    for model in models:
        vals = [get(model, f"prune:{r}") for r in ("0.05", "0.1", "0.15")]
        if all(vals):
            prune.append(f"{model} " + " / ".join(f"{v['rel_change']:+.1%}" for v in vals))
    lines.append(
        "- Unstructured (magnitude) pruning changes neither latency nor the dense file; only the sparse file "
        "shrinks (bit mask + non-zeros: a tensor is stored sparsely above 1/32 sparsity in fp32, 1/16 in fp16). "
        "REL change without fine-tuning at R = 0.05 / 0.1 / 0.15: " + "; ".join(prune)
        + " (the RMS paper's IEBins, Table 5: +0.2 % / +4.5 % / +10.6 %).")
    lines.append(
        "- Structured pruning really removes channels (parameters and MACs shrink) but pays in latency only when "
        "the channel counts stay multiples of 16 (ORT's AVX-512 NCHWc blocking; `round_to`, default 16 — compare "
        "the *unaligned* rows), and it costs REL that a 2-epoch fine-tune only partly recovers. `+ft` rows also "
        "train the model further on its training split, so a fine-tuned row can beat the source model's REL "
        "(these models are not trained to convergence).")
    cal = []
    for model in models:
        rows = [(m, get(model, lab)) for m, lab in (("percentile", "int8"), ("minmax", "int8:minmax"),
                                                     ("entropy", "int8:entropy"))]
        if all(r for _, r in rows):
            cal.append(f"{model}: " + ", ".join(f"{m} ΔREL {r['rel_change']:+.1%} dev {r['deviation']:.2%}"
                                               for m, r in rows))
    if cal:
        lines.append("- Calibration methods (" + "; ".join(cal) + "). Entropy moves the predictions most: it clips "
                     "activation ranges and shifts the output, whichever way that moves REL. Percentile is the "
                     "default: on SPEED it keeps REL and the predictions closest; MinMax is a close second.")
    two = []
    for model in models:
        fp32 = get(model, "fp32") or {}
        if lat(fp32, 1) and lat(fp32, 2):
            two.append(f"{model} fp32 {lat(fp32, 1):.1f} → {lat(fp32, 2):.1f} ms")
    if two:
        lines.append("- One → two threads: " + "; ".join(two) + ". The machine is shared: when the second core is "
                     "busy, two threads are slower than one (the CPU time per call shows the second thread "
                     "waiting and spinning); the 2-thread columns depend on that load.")
    lines.append("")
    return lines


# --- the table ----------------------------------------------------------------------------------------------
def _mb(n: int | None) -> str:
    return "—" if n is None else f"{n / 1e6:.2f}"


def render_table(results: dict, threads: list[int], args: argparse.Namespace) -> str:
    host = host_line(None)
    lines = [BEGIN, "", "## Compression", "",
             f"Measured {dt.datetime.now(dt.timezone.utc):%Y-%m-%d} with `python benchmarks/compress_table.py` "
             f"on {host} (shared by other jobs: latencies are medians of {args.rounds} interleaved rounds × "
             f"{args.block} calls; ONNX and PyTorch artifacts in separate workers; `cpu` is the median CPU time "
             f"per call of the worker process, all threads). ONNX Runtime "
             f"{results['versions'].get('onnxruntime')}, torch {results['versions'].get('torch')}.", "",
             "REL = abs_rel on a freshly rendered synthetic indoor test set (seed 1000, 4 scenes × 8 frames at the "
             "model's input size, protocol `none`), disjoint from the training scenes; *before* is the fp32 "
             "PyTorch model, *after* the artifact as `load_runtime` runs it. Size = the file(s) the runtime loads; "
             "*sparse* = the pruned weights as bit mask + non-zeros (`weights.sparse.safetensors`). "
             "INT8 calibration: 32 rendered frames (seed 2000), Percentile (99.999) unless named. *dev* = mean "
             "|d_artifact − d_fp32| / d_fp32 over the test pixels (how far the artifact is from the original). "
             "`+ft` = fine-tuned between "
             f"pruning steps ({args.finetune_epochs:g} epochs of `{args.finetune_data}`"
             f"{' [' + args.finetune_split + ']' if args.finetune_split else ''}, SigLoss, Adam 1e-4).", ""]
    sources = ", ".join(f"{m} `{r['source']}` (REL {r['schemes']['fp32']['rel_before']:.3f})"
                        for m, r in results["models"].items() if "rel_before" in r["schemes"].get("fp32", {}))
    lines += [f"Trained source models and their fp32 REL on this test set: {sources}. A weakly trained model (high "
              f"REL) shows larger and noisier REL changes than a converged one would.", ""]
    for model, rows in results["models"].items():
        lines += [f"### {model} ({rows['source']}, {rows['input']})", ""]
        head = "| scheme | format | REL before | REL after | ΔREL | dev | size MB | sparse MB | params | GMACs |"
        sep = "|---|---|---|---|---|---|---|---|---|---|"
        for t in threads:
            head += f" {t} thr ms | cpu ms |"
            sep += "---|---|"
        lines += [head, sep]
        base = {t: rows["schemes"].get("fp32", {}).get("latency", {}).get(str(t), {}).get("p50_ms") for t in threads}
        for label, r in rows["schemes"].items():
            if "error" in r:
                lines.append(f"| {label} | failed: {r['error'][:120]} |")
                continue
            cells = [label, f"{r['format']} {r['precision']}", f"{r['rel_before']:.4f}", f"{r['rel_after']:.4f}",
                     f"{r['rel_change']:+.1%}", f"{r['deviation']:.2%}", _mb(r["size_bytes"]),
                     _mb(r.get("sparse_size_bytes")),
                     f"{r['params_after'] / 1e6:.2f} M", f"{r['macs_after'] / 1e9:.3f}"]
            for t in threads:
                lat = r.get("latency", {}).get(str(t))
                if lat is None:
                    cells += ["—", "—"]
                    continue
                speed = f" (×{base[t] / lat['p50_ms']:.2f})" if base[t] else ""
                cells += [f"{lat['p50_ms']:.1f}{speed}", f"{lat['cpu_p50_ms']:.1f}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += render_findings(results, threads)
    lines += results.get("notes", [])
    lines += ["", END]
    return "\n".join(lines)


def write_section(path: Path, text: str) -> None:
    from doc_sections import write_section as write

    write(path, text, BEGIN, END)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--profile-worker", help=argparse.SUPPRESS)
    ap.add_argument("--models", default="speed=src/rtdepth/assets/models/speed_synth_indoor,"
                                        "fastdepth=runs/ship_fastdepth_indoor/model",
                    help="NAME=MODEL_FOLDER,… (trained weights; random weights make REL meaningless)")
    ap.add_argument("--schemes", default=",".join(SCHEMES), help=f"labels from {list(SCHEMES)}")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--block", type=int, default=5, help="timed calls per artifact per round")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--finetune-data", default="folder:data/ship_indoor")
    ap.add_argument("--finetune-split", default="train")
    ap.add_argument("--finetune-epochs", type=float, default=2.0)
    ap.add_argument("--work", default="runs/compress_table", help="artifact folders")
    ap.add_argument("--out", default="docs/BENCHMARKS.md")
    ap.add_argument("--json", default=None)
    ap.add_argument("--reuse", action="store_true", help="keep the models already in --json (measure the others)")
    ap.add_argument("--latency-only", action="store_true", help="with --reuse: re-measure the latency of the "
                                                                 "reused models' artifacts")
    args = ap.parse_args(argv)
    if args.profile_worker:
        spec = json.loads(args.profile_worker)
        print(json.dumps(_profile_worker(spec["paths"], spec["runs"])))
        return 0
    if args.worker:
        spec = json.loads(args.worker)
        print(json.dumps(_worker(spec["paths"], spec["threads"], spec["rounds"], spec["warmup"], spec["block"])))
        return 0

    import onnxruntime
    import torch

    from rtdepth.deploy.compress import Finetune, compress

    threads = [int(t) for t in args.threads.split(",")]
    labels = [s.strip() for s in args.schemes.split(",") if s.strip()]
    unknown = [s for s in labels if s not in SCHEMES]
    if unknown:
        ap.error(f"unknown schemes {unknown}; choose from {list(SCHEMES)}")
    results: dict = {"versions": {"onnxruntime": onnxruntime.__version__, "torch": torch.__version__},
                     "models": {}, "notes": []}
    if args.reuse and args.json and Path(args.json).is_file():
        results["models"] = json.loads(Path(args.json).read_text()).get("models", {})
    for item in args.models.split(","):
        name, _, path = item.partition("=")
        if name in results["models"]:
            log(f"{name}: reusing the results in {args.json}")
            if args.latency_only:
                rows = results["models"][name]
                paths = {k: v["out"] for k, v in rows["schemes"].items() if "out" in v and k in labels}
                _latency(rows, paths, threads, args)
            continue
        rows: dict = {"source": path, "schemes": {}}
        paths: dict[str, str] = {}
        for label in labels:
            scheme, opts, ft = SCHEMES[label]
            out = Path(args.work) / name / label.replace(" ", "_").replace(":", "-").replace("(", "").replace(")", "")
            finetune = Finetune(data=args.finetune_data, split=args.finetune_split or None,
                                epochs=args.finetune_epochs) if ft else None
            t0 = time.perf_counter()
            try:
                rep = compress(path, scheme, out, finetune=finetune, overwrite=True, **opts)
            except Exception as err:  # keep going: one failing scheme must not hide the others
                log(f"{name} {label}: FAILED {type(err).__name__}: {err}")
                rows["schemes"][label] = {"error": f"{type(err).__name__}: {err}"}
                continue
            d = rep.to_dict()
            H, W = _input_size(out)
            rows["input"] = f"{W}x{H}"
            rows["schemes"][label] = d
            paths[label] = str(out)
            log(f"{name} {label}: REL {rep.rel_before:.4f} -> {rep.rel_after:.4f}, {rep.size_bytes / 1e6:.2f} MB"
                f"{'' if rep.sparse_size_bytes is None else f' (sparse {rep.sparse_size_bytes / 1e6:.2f} MB)'}, "
                f"{time.perf_counter() - t0:.0f} s")
        _latency(rows, paths, threads, args)
        results["models"][name] = rows
        if args.json:  # after every model, so that an interruption keeps what was measured
            Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    first = next(iter(results["models"].values()), None)
    if first is not None:
        paths = {k: first["schemes"][k]["out"] + "/model.onnx" for k in ("fp32", "int8")
                 if "out" in first["schemes"].get(k, {})}
        if len(paths) == 2:
            log("profile: ORT operators of the first model's fp32 and int8 artifacts, GEMM probe")
            results["profile"] = profile(paths)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    write_section(Path(args.out), render_table(results, threads, args))
    log(f"wrote {args.out}")
    return 0


def _latency(rows: dict, paths: dict[str, str], threads: list[int], args: argparse.Namespace) -> None:
    for t in threads:
        log(f"latency, {t} thread(s), {len(paths)} artifacts × {args.rounds} rounds × {args.block} calls")
        for label, v in measure_latency(paths, t, args.rounds, args.warmup, args.block).items():
            rows["schemes"][label].setdefault("latency", {})[str(t)] = v


def _input_size(artifact: Path) -> list[int]:
    from rtdepth.deploy.artifact import read_artifact

    return list(read_artifact(artifact).input_size)


if __name__ == "__main__":
    sys.exit(main())
