"""Flicker and accuracy of video depth with and without temporal filtering (docs/SERVE.md).

Renders synthetic indoor sequences with exact depth, K and camera poses (``rtdepth.data.synthetic``, seeds
disjoint from the shipped model's training seed 0), predicts every frame with the shipped SPEED model, and
applies each temporal filter (:mod:`rtdepth.engine.temporal`) to the same raw predictions. Reports the
flicker (mean relative temporal warp error with ground-truth poses, :mod:`rtdepth.metrics.temporal`), the
per-image abs_rel / RMSE / δ1 against the ground truth (protocol ``none``, 0.1–10 m), and the filter's own
cost per frame (median ms, one thread).

    python benchmarks/serve_temporal.py [--sequences 4 --frames 30 --size 256x192 --seed 1000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from common import host, host_line

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
VARIANTS = [("off", {}), ("ema", {"alpha": 0.5}), ("ema", {"alpha": 0.3}), ("ema", {"alpha": 0.15}),
            ("flow", {"alpha": 0.5}), ("flow", {"alpha": 0.3})]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", default="256x192")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks" / "results" / "serve_temporal.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    from rtdepth.data.synthetic import SequenceRenderer
    from rtdepth.engine.inference import load_any
    from rtdepth.engine.temporal import StreamPredictor, TemporalFilter
    from rtdepth.metrics import depth_metrics
    from rtdepth.metrics.temporal import finalize_flicker, flicker_sums, merge_flicker_sums
    from rtdepth.utils import parse_size, write_json_atomic

    H, W = parse_size(args.size)
    model = load_any(MODEL)
    raw_stream = StreamPredictor(model, "off")
    results = {f"{m}" + (f"(alpha={o['alpha']})" if o else ""): {"flicker_sums": [], "abs_rel": [], "rmse": [],
                                                              "d1": [], "filter_ms": [], "reset": []}
               for m, o in VARIANTS}
    gt_sums = []
    t0 = time.perf_counter()
    for s in range(args.sequences):
        r = SequenceRenderer("indoor", args.frames, (H, W), seed=args.seed + s)
        frames = [r.frame(i) for i in range(args.frames)]
        raw = [raw_stream.raw(f.rgb) for f in frames]
        gt_sums += [flicker_sums(p.depth, f.depth, p.depth, f.depth, f.K, p.pose, f.pose)
                    for p, f in zip(frames[:-1], frames[1:])]
        for (mode, opts), key in zip(VARIANTS, results):
            flt = TemporalFilter(mode, **opts)
            outs = []
            for f, d in zip(frames, raw):
                t = time.perf_counter()
                outs.append(flt(d, f.rgb))
                results[key]["filter_ms"].append((time.perf_counter() - t) * 1e3)
                if len(outs) > 1 and mode != "off":
                    results[key]["reset"].append(flt.last["reset_fraction"])
            for i, (f, d) in enumerate(zip(frames, outs)):
                m = depth_metrics(d, f.depth, min_depth=0.1, max_depth=10.0)
                for k in ("abs_rel", "rmse", "d1"):
                    results[key][k].append(m[k])
                if i:
                    p = frames[i - 1]
                    results[key]["flicker_sums"].append(
                        flicker_sums(outs[i - 1], d, p.depth, f.depth, f.K, p.pose, f.pose))
        print(f"sequence {s + 1}/{args.sequences} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    table = {}
    for key, r in results.items():
        fl = finalize_flicker(merge_flicker_sums(r["flicker_sums"]))
        table[key] = {"flicker": fl["flicker"], "pairs": fl["pairs"], "abs_rel": float(np.mean(r["abs_rel"])),
                      "rmse": float(np.mean(r["rmse"])), "d1": float(np.mean(r["d1"])),
                      "filter_ms_median": float(np.median(r["filter_ms"])),
                      "reset_fraction": float(np.mean(r["reset"])) if r["reset"] else 0.0}
    gt_ref = finalize_flicker(merge_flicker_sums(gt_sums))["flicker"]  # the metric's floor (interpolation)
    out = {"command": "python benchmarks/serve_temporal.py " + " ".join(sys.argv[1:]),
           "model": "speed_synth_indoor (shipped)", "scene": "indoor", "sequences": args.sequences,
           "frames": args.frames, "size": args.size, "seed": args.seed, "protocol": "none, 0.1-10 m",
           "machine": host_line(1, "shared CPU"), "host": host(1),
           "results": table, "gt_flicker": gt_ref}
    write_json_atomic(args.json, out)
    print("| filter | flicker ↓ | abs_rel ↓ | RMSE (m) ↓ | δ1 ↑ | pixels reset | filter cost (ms/frame) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for key, r in table.items():
        print(f"| {key} | {r['flicker']:.4f} | {r['abs_rel']:.4f} | {r['rmse']:.3f} | {r['d1']:.3f} | "
              f"{100 * r['reset_fraction']:.1f} % | {r['filter_ms_median']:.2f} |")
    print(f"| ground truth (floor of the metric) | {gt_ref:.4f} | 0 | 0 | 1 | - | - |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
