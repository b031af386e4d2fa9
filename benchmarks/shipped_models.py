"""Accuracy of trained models on a freshly rendered synthetic test set (seeds never used in training).

    python benchmarks/shipped_models.py MODEL_DIR [MODEL_DIR ...] [--scene indoor] [--sequences 4] [--frames 8]
    python benchmarks/shipped_models.py MODEL_DIR ... --scene outdoor --json benchmarks/results/synthetic_test_outdoor.json
    python benchmarks/shipped_models.py --markdown     # re-render docs/REAL.md's synthetic tables from the JSON

Prints a Markdown table (standard + structure-aware metrics, protocol none, per-image mean) with a
constant-depth baseline (the training set's median depth, from the first model's training.json) first.
``--update`` keeps the rows of ``--json`` for models not measured now (the test set is the same: same scene,
seed and size); ``--markdown`` rewrites the tables between ``<!-- synthetic_tables:begin/end -->`` in
docs/REAL.md from ``benchmarks/results/synthetic_test_{indoor,outdoor}.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch
from common import DOCS, write_named

from rtdepth.data import load_dataset
from rtdepth.data.synthetic import render_dataset
from rtdepth.engine import evaluate, load_any
from rtdepth.engine.baseline import ConstantDepth

RESULTS = Path(__file__).resolve().parent / "results"
DOC = DOCS / "REAL.md"
ASSETS_PREFIX = "src/rtdepth/assets/models/"
DOC_COLUMNS = ("abs_rel", "rmse", "d1", "silog", "fg_d1")
COLUMNS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "silog", "d1", "d2", "d3", "fg_d1", "grad_mae", "edge_mae")


def doc_tables() -> str:
    """The docs' synthetic tables (abs_rel, RMSE, δ1, SILog, foreground δ1) from the stored JSON files."""
    parts = []
    for scene in ("indoor", "outdoor"):
        path = RESULTS / f"synthetic_test_{scene}.json"
        if not path.is_file():
            continue
        r = json.loads(path.read_text())
        parts.append(f"{r['images']} synthetic {scene} test images (seed {r['seed']}), protocol none, per-image mean:\n")
        parts.append("| model | " + " | ".join(DOC_COLUMNS) + " |")
        parts.append("|---|" + "---:|" * len(DOC_COLUMNS))
        for row in r["rows"]:
            label = row["model"].replace(ASSETS_PREFIX, "")
            parts.append(f"| {label} | " + " | ".join(f"{row[c]:.3f}" for c in DOC_COLUMNS) + " |")
        parts.append("")
    return "\n".join(parts).rstrip()


def write_doc(text: str) -> None:
    """``text`` between the ``synthetic_tables`` markers of docs/REAL.md (atomically, :mod:`doc_sections`)."""
    write_named(DOC, "synthetic_tables", text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="*", type=Path)
    ap.add_argument("--scene", default="indoor")
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--seed", type=int, default=90_000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    ap.add_argument("--median-scaled", action="store_true", help="also a per-image median-scaled row per model")
    ap.add_argument("--update", action="store_true", help="keep --json's rows of models not measured now")
    ap.add_argument("--markdown", action="store_true", help="rewrite docs/REAL.md's synthetic tables from the JSON")
    args = ap.parse_args()
    if not args.models:
        if not args.markdown:
            ap.error("give model folders to measure (or --markdown alone to re-render the docs' tables)")
        write_doc(doc_tables())
        print(doc_tables())
        return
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
            if args.median_scaled:  # per-image median scaling: the scale-free quality
                rows.append((f"{model.model_name} ({path}), median-scaled",
                             evaluate(model, ds, align="median", structure=True, progress=False)))
    print(f"{len(ds)} synthetic {args.scene} test images, 256x192, renderer seed {args.seed}, "
          f"{args.sequences} sequences x {args.frames} frames; protocol none, per-image mean\n")
    print("| model | " + " | ".join(COLUMNS) + " |")
    print("|---|" + "---:|" * len(COLUMNS))
    for name, m in rows:
        print(f"| {name} | " + " | ".join(f"{m[c]:.3f}" for c in COLUMNS) + " |")
    if args.json is not None:
        from rtdepth.utils import write_json_atomic

        new = [{"model": n, **{c: float(m[c]) for c in COLUMNS}} for n, m in rows]
        info = {"scene": args.scene, "seed": args.seed, "sequences": args.sequences, "frames": args.frames,
                "images": len(ds), "command": "python " + " ".join(sys.argv), "rows": new}
        if args.update and args.json.is_file():
            old = json.loads(args.json.read_text())
            same = {k: old.get(k) for k in ("scene", "seed", "sequences", "frames")}
            if same != {k: info[k] for k in same}:
                sys.exit(f"error: {args.json} holds another test set ({same}); --update needs the same one")
            fresh = {r["model"]: r for r in new}
            merged = [fresh.pop(r["model"], r) for r in old["rows"]]  # old order, measured rows replaced
            info["rows"] = merged + list(fresh.values())
            info["commands"] = old.get("commands", [old.get("command")]) + [info["command"]]
        write_json_atomic(args.json, info)
    if args.markdown:
        write_doc(doc_tables())


if __name__ == "__main__":
    main()
