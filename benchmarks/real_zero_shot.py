"""Zero-shot accuracy of depth models on real RGB-D frames no training saw, beside the baselines.

For every model × real set: the model's metric depth as it is (no scaling), the same with per-image median
scaling (``align=median``: the scale-free quality), the constant baseline (every pixel at the model's
training-set median depth) and the flat oracle (every pixel at the frame's own ground-truth median: what
perfect scale with no structure at all scores; a model whose median-scaled figures do not beat it has
learned no depth structure on that set). Models with a canonical camera (``canonical_focal``) are also run *as if without
the transform*: every test image is given the training camera's focal length (scaled to its width), which is
exactly what a model trained on that one camera without the transform would predict (for a single training
camera the transform is a fixed rescaling of the labels).

Real sets (``../shared/data/real`` and ``../shared/fixtures/real``; absent ones are skipped with a reason):
7-Scenes frames 320-399 (the validation split of the real model: its scene, frames it did not see), TUM
fr3/cabinet key frames, TUM fr1/desk (fixture), NYU-like (5 frames, probably NYU v2 raw), NYU v2 (1 fixture
frame), ICL-NUIM (5 photoreal synthetic frames) and KITTI (1 fixture frame, for the outdoor model).

    python benchmarks/real_zero_shot.py            # every shipped depth model → benchmarks/results/real_zero_shot.json
    python benchmarks/real_zero_shot.py --markdown # also rewrite the tables in docs/REAL.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch

from common import MODELS, REPO, host, host_line
from real_data import real_sets, set_metrics, write_doc

from rtdepth.engine.inference import load_any
from rtdepth.models.assets import shipped_models
from rtdepth.utils import write_json_atomic

OUT = REPO / "benchmarks" / "results" / "real_zero_shot.json"
#: the models measured by default: every shipped depth model (the assets folder also holds routers and perception
#: models), indoor ones first in this order, then the rest by name
FIRST = ("speed_synth_indoor", "speed_real_indoor", "fastdepth_nyu", "fastdepth_nyu_metric")


def default_models() -> list[str]:
    names = shipped_models("depth")
    return [n for n in FIRST if n in names] + [n for n in names if n not in FIRST]


def constant_depth(info: dict[str, Any], model: Any) -> float | None:
    """The constant baseline's depth: the training set's median (``training.json``), else the geometric mean of
    a trained range (``min_depth`` ≥ 0.1 m: e.g. 0.5–80 m → 6.3 m); None for an imported model whose range is
    no training range (``fastdepth_nyu``'s 1 mm is its ReLU's stand-in) and whose training median is unknown."""
    if info.get("train_median_depth") is not None:
        return float(info["train_median_depth"])
    if model.min_depth >= 0.1:
        return float((model.min_depth * model.max_depth) ** 0.5)
    return None


def model_info(folder: Path) -> dict[str, Any]:
    info = json.loads((folder / "training.json").read_text()) if (folder / "training.json").is_file() else {}
    return info


def run(models: list[Path], only: list[str] | None = None) -> dict[str, Any]:
    sets = {k: v for k, v in real_sets().items() if not only or k in only}
    results: dict[str, Any] = {"sets": {n: {"kind": k, "frames": len(ds)} for n, (k, ds) in sets.items()},
                               "models": {}}
    for folder in models:
        model = load_any(folder)
        info = model_info(folder)
        scene = info.get("scene_kind", "outdoor" if model.max_depth > 20 else "indoor")
        median = constant_depth(info, model)
        train_fx = info.get("train_camera_fx_over_width")
        train_focal = (float(train_fx) * model.input_size[1]
                       if model.canonical_focal is not None and train_fx is not None else None)
        # 7-Scenes frames 320-399 are the validation split of a model trained on frames 0-299: its scene
        own_scene = "7scenes" in json.dumps(info.get("real_data", "")) or "7scenes" in json.dumps(info.get("config", {}))
        row: dict[str, Any] = {"scene_kind": scene, "canonical_focal": model.canonical_focal,
                               "train_median_depth": median, "trained_on_7scenes": own_scene, "sets": {}}
        for name, (kind, ds) in sets.items():
            if kind != scene:
                continue
            t0 = time.perf_counter()
            cell = set_metrics(model, ds, 1.0 if median is None else median, train_focal)
            if median is None:
                del cell["constant"]  # no training median to put every pixel at
            cell["seen_in_training"] = name in info.get("real_sets_seen", [])
            cell["wall_s"] = round(time.perf_counter() - t0, 1)
            row["sets"][name] = cell
            print(folder.name, name, {k: v["abs_rel"] for k, v in cell.items() if isinstance(v, dict)}, flush=True)
        results["models"][folder.name] = row
    return results


def markdown(results: dict[str, Any]) -> str:
    lines = []
    for name, row in results["models"].items():
        const = row["train_median_depth"]
        lines.append(f"**{name}** (canonical focal {row['canonical_focal']}, constant baseline "
                     + (f"{const:.2f} m)\n" if const is not None else "– : training median unknown)\n"))
        has_wo = any("without_canonical" in c for c in row["sets"].values())
        head = ("| real set | frames | abs_rel | RMSE (m) | δ1 | median-scaled abs_rel / δ1 | constant abs_rel / δ1 |"
                " flat at each frame's median abs_rel / δ1 |")
        head += " without canonical abs_rel / δ1 |" if has_wo else ""
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for s, c in row["sets"].items():
            m, ms, k, o = c["model"], c["median_scaled"], c.get("constant"), c.get("oracle_constant")
            seen = (" (**in its training data**: not zero-shot)" if c.get("seen_in_training")
                    else " (its scene: frames not trained on)" if s == "7scenes_val" and row.get("trained_on_7scenes")
                    else "")
            cells = [f"{s}{seen}", str(m["count"]), f"{m['abs_rel']:.3f}", f"{m['rmse']:.3f}", f"{m['d1']:.3f}",
                     f"{ms['abs_rel']:.3f} / {ms['d1']:.3f}", f"{k['abs_rel']:.3f} / {k['d1']:.3f}" if k else "–",
                     f"{o['abs_rel']:.3f} / {o['d1']:.3f}" if o else "–"]
            if has_wo:
                w = c.get("without_canonical")
                cells.append(f"{w['abs_rel']:.3f} / {w['d1']:.3f}" if w else "–")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="*", type=Path, help="model folders (default: every shipped depth model)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", action="store_true", help="rewrite the tables in docs/REAL.md")
    ap.add_argument("--sets", nargs="*", default=None, help="only these real sets (default: all)")
    ap.add_argument("--update", action="store_true", help="keep the other models already in --out (add or replace these)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    models = args.models or [MODELS / n for n in default_models()]
    results = run(models, args.sets)
    if args.update and args.out.is_file():
        old = json.loads(args.out.read_text())
        results["models"] = {**old.get("models", {}), **results["models"]}
        results["sets"] = {**old.get("sets", {}), **results["sets"]}
    results["command"] = "python benchmarks/real_zero_shot.py " + " ".join(sys.argv[1:])
    results["machine"] = host_line(1, "shared with other jobs")
    results["host"] = host(1)
    write_json_atomic(args.out, results)
    text = markdown(results)
    print(text)
    if args.markdown:
        write_doc("real_zero_shot", text)


if __name__ == "__main__":
    main()
