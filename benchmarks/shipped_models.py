"""Accuracy of trained models on a freshly rendered synthetic test set (seeds never used in training).

    python benchmarks/shipped_models.py MODEL_DIR [MODEL_DIR ...] [--scene indoor] [--sequences 4] [--frames 8]

Prints a Markdown table (standard + structure-aware metrics, protocol none, per-image mean) with a
constant-depth baseline (the training set's median depth, from the first model's training.json) first.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch

from rtdepth.data import load_dataset
from rtdepth.data.synthetic import render_dataset
from rtdepth.engine import evaluate, load_any
from rtdepth.engine.baseline import ConstantDepth

COLUMNS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "silog", "d1", "d2", "d3", "fg_d1", "grad_mae", "edge_mae")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--scene", default="indoor")
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--seed", type=int, default=90_000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        root = render_dataset(Path(tmp) / "test", scene=args.scene, sequences=args.sequences, frames=args.frames,
                              size=(192, 256), seed=args.seed, split="test", progress=False)
        ds = load_dataset("folder", str(root), split="test")
        rows = []
        info_path = args.models[0] / "training.json"
        if info_path.is_file():
            value = json.loads(info_path.read_text())["train_median_depth"]
            rows.append((f"constant {value:.2f} m (train median)", evaluate(ConstantDepth(value), ds, structure=True,
                                                                            progress=False)))
        for path in args.models:
            model = load_any(path)
            rows.append((f"{model.model_name} ({path})", evaluate(model, ds, structure=True, progress=False)))
    print(f"{len(ds)} synthetic {args.scene} test images, 256x192, renderer seed {args.seed}, "
          f"{args.sequences} sequences x {args.frames} frames; protocol none, per-image mean\n")
    print("| model | " + " | ".join(COLUMNS) + " |")
    print("|---|" + "---:|" * len(COLUMNS))
    for name, m in rows:
        print(f"| {name} | " + " | ".join(f"{m[c]:.3f}" for c in COLUMNS) + " |")
    if args.json is not None:
        from rtdepth.utils import write_json_atomic

        write_json_atomic(args.json, {"scene": args.scene, "seed": args.seed, "sequences": args.sequences,
                                      "frames": args.frames, "images": len(ds), "command": "python " + " ".join(sys.argv),
                                      "rows": [{"model": n, **{c: float(m[c]) for c in COLUMNS}} for n, m in rows]})


if __name__ == "__main__":
    main()
