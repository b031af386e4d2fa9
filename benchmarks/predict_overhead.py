"""What ``predict`` costs per frame on top of the model, on real 640×480 frames (goal: ≤ 20 % overhead).

    python benchmarks/predict_overhead.py [--model DIR] [--frames 64] [--repeats 5] [--threads 1] [--batch-size 4]
    python benchmarks/predict_overhead.py --from-json benchmarks/results/predict_overhead.json   # docs only

Frames: the first ``--frames`` colour JPEGs of ``../shared/data/real/7scenes_400`` (640×480; the script
exits cleanly, writing nothing, when they are absent). In each repeat, side by side in one process:

- ``model``: the model's forward alone on the frames already decoded and resized to its native size, in
  batches of ``--batch-size`` (the cost no prediction tool can avoid);
- ``infer``: :func:`rtdepth.engine.infer_images` on decoded frames (adds the resize in and out);
- ``predict``: :func:`rtdepth.engine.predict_paths` from the JPEG files to the default outputs
  (colour PNG + 16-bit PNG + ``predictions.json``) with the prefetch thread and the async writer;
- ``predict_serial``: the same with ``overlap=False`` (decode, infer, write one after the other).

Reports, as medians over repeats: wall ms/frame and ``overhead = predict / model − 1``; the calling
thread's CPU ms/frame (``time.thread_time``: the critical path when the helper threads have a core of their
own) and the other threads' CPU ms/frame (process minus calling thread: decoding, encoding, OpenCV's pool).
On a machine with no idle core the wall figure includes the helper threads' work; the main-thread figure
is what remains once they run beside inference. Raw numbers go to ``benchmarks/results/predict_overhead.json``;
the table replaces the text between ``<!-- predict-overhead:begin -->`` and ``<!-- predict-overhead:end -->``
in ``--docs`` (default ``docs/BENCHMARKS.md``; ``--docs ''`` leaves the docs alone).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from common import host

from rtdepth.data.io import read_rgb
from rtdepth.engine import infer_images, load_any, predict_paths

REPO = Path(__file__).resolve().parents[1]
FRAMES = REPO.parent / "shared" / "data" / "real" / "7scenes_400" / "data"
DEFAULT_MODEL = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
RESULTS = REPO / "benchmarks" / "results" / "predict_overhead.json"
DOCS = REPO / "docs" / "BENCHMARKS.md"
BEGIN, END = "<!-- predict-overhead:begin -->", "<!-- predict-overhead:end -->"
LABELS = {"model": "model alone (native-size batches)", "infer": "`infer_images` (+ resize in and out)",
          "predict": "`predict` (prefetch thread + async writer)",
          "predict_serial": "`predict`, serial (`overlap=False`)"}


def render_markdown(r: dict) -> str:
    """The docs table of one result JSON."""
    wall, main, other = (r["median_ms_per_frame"], r["median_main_thread_cpu_ms_per_frame"],
                         r["median_other_threads_cpu_ms_per_frame"])
    load = r["machine"].get("load_average_1_5_15")
    lines = [f"`{r['command'].strip()}` — `{r['model']}` ({r['model_input_size'][0]}×{r['model_input_size'][1]}), "
             f"{r['frames']} frames of 640×480, batch {r['batch_size']}, {r['threads']} PyTorch thread(s), "
             f"outputs {' + '.join(r['outputs'])} + `predictions.json`; medians of {r['repeats']} interleaved "
             f"repeats" + (f"; load average {load[0]:.1f} on {r['machine']['cpu_count']} cores at the end" if load
                           else "") + ".", "",
             "| case | wall ms/frame | vs model | calling thread CPU ms/frame | vs model "
             "| other threads CPU ms/frame |",
             "|---|---:|---:|---:|---:|---:|"]
    for k, label in LABELS.items():
        lines.append(f"| {label} | {wall[k]:.1f} | {wall[k] / wall['model'] - 1:+.0%} | {main[k]:.1f} | "
                     f"{main[k] / main['model'] - 1:+.0%} | {other[k]:.1f} |")
    ow, om = wall["predict"] / wall["model"] - 1, main["predict"] / main["model"] - 1
    hidden = other["predict"] < main["model"]
    quiet = bool(load) and load[0] < r["machine"]["cpu_count"] - 0.5  # a core was free for the helper threads
    lines += ["", f"Goal: `predict` within 20 % of the model. Wall time: {ow:+.0%} "
              f"({'met' if ow <= 0.2 else 'not met'}; serial {wall['predict_serial'] / wall['model'] - 1:+.0%}). "
              f"Calling thread (inference, hand-off, bookkeeping): {om:+.0%} ({'met' if om <= 0.2 else 'not met'}; "
              f"serial {main['predict_serial'] / main['model'] - 1:+.0%}). The decode and write threads spend "
              f"{other['predict']:.1f} ms of CPU per frame, "
              + (("less than the model's: with a core of their own they fit within the model's time"
                  + (", as this run on a quiet machine shows (the wall overhead is close to the calling thread's)."
                     if quiet else ", which leaves the calling thread's overhead as the expected wall overhead on an "
                     "idle machine (inferred from these CPU times: this run's machine had no idle core).")) if hidden else
                 "more than the model's: they, not inference, bound the wall time even with a core of their own.")]
    return "\n".join(lines)


def update_docs(path: Path, table: str) -> None:
    text = path.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{path}: no {BEGIN} ... {END} block to replace")
    head, rest = text.split(BEGIN, 1)
    path.write_text(f"{head}{BEGIN}\n{table}\n{END}{rest.split(END, 1)[1]}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--docs", default=str(DOCS),
                    help="Markdown file whose predict-overhead block is replaced ('' = none)")
    ap.add_argument("--from-json", type=Path, default=None, help="render the docs from this result, measure nothing")
    args = ap.parse_args()
    if args.from_json is not None:
        if args.docs:
            update_docs(Path(args.docs), render_markdown(json.loads(args.from_json.read_text())))
        return 0
    files = sorted(FRAMES.glob("*.color.jpg"))[: args.frames]
    if len(files) < args.frames:
        print(f"skipped: need {args.frames} colour frames in {FRAMES}, found {len(files)}", file=sys.stderr)
        return 0
    torch.set_num_threads(args.threads)
    model = load_any(args.model)
    images = [torch.from_numpy(read_rgb(f)).permute(2, 0, 1).float().div_(255.0) for f in files]
    size = tuple(model.input_size)
    native = [F.interpolate(x[None], size=size, mode="bilinear", align_corners=False) for x in images]
    bs = args.batch_size
    batches = [torch.cat(native[i:i + bs]) for i in range(0, len(native), bs)]

    def run_model() -> None:
        with torch.no_grad():
            for b in batches:
                model(b)

    def run_infer() -> None:
        for i in range(0, len(images), bs):
            infer_images(model, images[i:i + bs])

    def run_predict(overlap: bool) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            res = predict_paths(model, files, Path(tmp) / "out", batch_size=bs, progress=False, overlap=overlap)
            assert res["processed"] == len(files), res

    cases = {"model": run_model, "infer": run_infer, "predict": lambda: run_predict(True),
             "predict_serial": lambda: run_predict(False)}
    run_model()  # warm-up (allocator, first-call costs)
    run_predict(True)
    times: dict[str, list[float]] = {k: [] for k in cases}
    main_cpu: dict[str, list[float]] = {k: [] for k in cases}
    other_cpu: dict[str, list[float]] = {k: [] for k in cases}
    n = len(files)
    for _ in range(args.repeats):
        for name, fn in cases.items():  # interleaved, so that machine load hits every case alike
            t0, p0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
            fn()
            wall, proc, main = time.perf_counter() - t0, time.process_time() - p0, time.thread_time() - m0
            times[name].append(wall * 1000.0 / n)
            main_cpu[name].append(main * 1000.0 / n)
            other_cpu[name].append(max(proc - main, 0.0) * 1000.0 / n)
    med = {k: statistics.median(v) for k, v in times.items()}
    med_main = {k: statistics.median(v) for k, v in main_cpu.items()}
    med_other = {k: statistics.median(v) for k, v in other_cpu.items()}
    result = {
        "command": "python benchmarks/predict_overhead.py " + " ".join(sys.argv[1:]),
        "model": str(args.model.relative_to(REPO) if args.model.is_relative_to(REPO) else args.model),
        "model_input_size": list(size), "frames": n, "frame_size": [640, 480], "batch_size": bs,
        "threads": args.threads, "repeats": args.repeats, "outputs": ["color", "png16"],
        "machine": {**host(args.threads), "cpu_count": os.cpu_count(), "load_average_1_5_15": list(os.getloadavg())},
        "median_ms_per_frame": {k: round(v, 2) for k, v in med.items()},
        "median_main_thread_cpu_ms_per_frame": {k: round(v, 2) for k, v in med_main.items()},
        "median_other_threads_cpu_ms_per_frame": {k: round(v, 2) for k, v in med_other.items()},
        "ms_per_frame_each_repeat": {k: [round(x, 2) for x in v] for k, v in times.items()},
        "overhead_vs_model": {"predict": round(med["predict"] / med["model"] - 1.0, 3),
                              "predict_serial": round(med["predict_serial"] / med["model"] - 1.0, 3),
                              "infer": round(med["infer"] / med["model"] - 1.0, 3)},
        "main_thread_overhead_vs_model": {"predict": round(med_main["predict"] / med_main["model"] - 1.0, 3),
                                          "predict_serial": round(med_main["predict_serial"] / med_main["model"]
                                                                  - 1.0, 3)},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"{'case':16s} wall ms/frame, main-thread CPU, other threads' CPU (median of {args.repeats}, {n} "
          f"frames 640x480, {args.threads} torch thread, load {os.getloadavg()[0]:.1f})")
    for k, v in med.items():
        print(f"{k:16s} {v:8.2f} ({v / med['model'] - 1.0:+.0%})  {med_main[k]:8.2f} "
              f"({med_main[k] / med_main['model'] - 1.0:+.0%})  {med_other[k]:8.2f}")
    if args.docs:
        update_docs(Path(args.docs), render_markdown(result))
    print(f"-> {args.out}" + (f", {args.docs}" if args.docs else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
