"""Training runs compared on real frames: what the data of each run buys zero-shot (docs/REAL.md).

For each ``NAME=RUN`` (a training run folder): its validation curve (``RUN/log.csv``), the epoch that model
selection picked (``RUN/model``: the best ``train.best_metric`` on the run's own validation split, never a
test set), the optimisation steps, and the zero-shot accuracy of that model on the real sets of
``real_zero_shot.py`` (unscaled, median-scaled, constant baseline = the run's training-set median).

    python benchmarks/real_runs.py --group real_mix real_only=runs/real_a real_mix=runs/real_b \\
        --sets 7scenes_val tum_fr3_cabinet tum_fr1_desk nyu_like_5 icl_nuim_5 --markdown
    python benchmarks/real_runs.py --group rich_world basic=runs/synth_basic rich=runs/synth_rich --markdown
    python benchmarks/real_runs.py --group rich_long shipped=src/rtdepth/assets/models/speed_synth_indoor \\
        rich_long=runs/synth_rich_long --markdown   # a shipped model folder (no log.csv) as the reference row
    python benchmarks/real_runs.py --group real_recipes --tta flip A=runs/real_aug ...   # + rows NAME+flip
    python benchmarks/real_runs.py --group real_ema --final ema=runs/real_aug_ema ...     # RUN/last, not RUN/model

Raw results: ``benchmarks/results/real_runs.json`` (one entry per group); ``--markdown`` rewrites the
group's table in docs/REAL.md between ``<!-- real_runs:GROUP:begin/end -->`` (``--from-json`` re-renders a
stored group without measuring).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch
import yaml
from real_data import real_sets, set_metrics, write_doc

from common import host, host_line

from rtdepth.engine.inference import load_any
from rtdepth.utils import write_json_atomic

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "real_runs.json"


def val_curve(run: Path) -> list[dict[str, float]]:
    """``(epoch, step, abs_rel, d1)`` of every validation row of ``RUN/log.csv``."""
    rows = []
    with open(run / "log.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            if r["phase"] == "val":
                rows.append({"epoch": int(r["epoch"]), "step": int(r["step"]),
                             "abs_rel": round(float(r["val_abs_rel"]), 4), "d1": round(float(r["val_d1"]), 4)})
    return rows


def training_median(cfg: dict[str, Any]) -> float:
    """The median ground-truth depth over every training source of the run's config (``data.mix`` too)."""
    from torch.utils.data import ConcatDataset

    from rtdepth.engine.config import validate_config
    from rtdepth.engine.data import open_mix, open_split
    from rtdepth.engine.finetune import median_depth

    rc = validate_config(cfg)
    sources = [open_split(rc.data, rc.data.train_split)]
    sources += [open_mix(m, f"data.mix[{i}]") for i, m in enumerate(rc.data.mix) for _ in range(m.repeat)]
    return median_depth(ConcatDataset(sources))


def measure(name: str, run: Path, sets: dict[str, Any], tta: str | None = None,
            final: bool = False) -> dict[str, Any]:
    """Zero-shot metrics of the run's selected model (``RUN/model``), or of its final weights (``RUN/last``: with
    ``train.ema`` the final average) when ``final``; a shipped model folder is measured as it is."""
    if not (run / "log.csv").is_file():  # a shipped model folder: its training.json has the median
        info = json.loads((run / "training.json").read_text())
        model = load_any(run)
        median = float(info["train_median_depth"])
        row = {"run": str(run), "shipped": True, "val_curve": [], "picked": None, "steps_done": None,
               "batch_size": None, "train_median_depth": round(median, 4), "mix": [], "tta": tta or "none",
               "sets": {}}
        return _measure_sets(name, model, median, row, sets, tta)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    curve = val_curve(run)
    metric = cfg["train"].get("best_metric", "abs_rel")
    picked = min((r for r in curve), key=lambda r: r["abs_rel"]) if metric == "abs_rel" else None
    if final:
        picked = curve[-1]
    model = load_any(run / ("last" if final else "model"))
    median = training_median(cfg)
    row: dict[str, Any] = {"run": str(run), "val_split": cfg["data"]["val_split"], "val_curve": curve,
                           "picked": picked, "steps_done": max(r["step"] for r in curve),
                           "batch_size": cfg["train"]["batch_size"], "train_median_depth": round(median, 4),
                           "final": final, "ema": cfg["train"].get("ema"),
                           "mix": [m["root"] for m in cfg["data"].get("mix") or []], "tta": tta or "none",
                           "sets": {}}
    return _measure_sets(name, model, median, row, sets, tta)


def _measure_sets(name: str, model: Any, median: float, row: dict[str, Any], sets: dict[str, Any],
                  tta: str | None = None) -> dict[str, Any]:
    for set_name, (kind, ds) in sets.items():
        if kind != "indoor":
            continue
        t0 = time.perf_counter()
        cell = set_metrics(model, ds, median, None, tta)
        cell["wall_s"] = round(time.perf_counter() - t0, 1)
        row["sets"][set_name] = cell
        print(name, set_name, cell["model"], flush=True)
    return row


def markdown(group: dict[str, Any]) -> str:
    runs = group["runs"]
    set_names = list(next(iter(runs.values()))["sets"])
    head = "| run | steps × batch | model (val abs_rel / δ1, step) | " + " | ".join(
        f"{s} abs_rel / δ1 (median-scaled)" for s in set_names) + " |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, r in runs.items():
        p = r["picked"]
        if r.get("shipped"):
            cells = [f"{name} (`{r['run']}`, as shipped)", "—", "—"]
        else:
            how = "final" + (f" (EMA {r['ema']})" if r.get("ema") else "") if r.get("final") else "picked"
            cells = [f"{name} (`{r['run']}`)", f"{r['steps_done']} × {r['batch_size']}",
                     f"{how}: {p['abs_rel']:.3f} / {p['d1']:.3f}, step {p['step']}"]
        for s in set_names:
            c = r["sets"][s]
            cells.append(f"{c['model']['abs_rel']:.3f} / {c['model']['d1']:.3f} "
                         f"({c['median_scaled']['abs_rel']:.3f} / {c['median_scaled']['d1']:.3f})")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Validation curves (abs_rel by step): " + "; ".join(
        f"{name}: " + ", ".join(f"{v['step']}: {v['abs_rel']:.3f}" for v in r["val_curve"])
        for name, r in runs.items() if r["val_curve"] and not name.endswith("+flip")) + ".")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="*", help="NAME=RUN_FOLDER")
    ap.add_argument("--group", required=True, help="the comparison's name (its key in the JSON and the doc)")
    ap.add_argument("--sets", nargs="*", default=None, help="only these real sets (default: all indoor ones)")
    ap.add_argument("--tta", choices=("none", "flip"), default="none",
                    help="flip: also measure every run with horizontal-flip test-time augmentation (rows NAME+flip)")
    ap.add_argument("--final", action="store_true", help="measure each run's final weights (RUN/last; with "
                                                         "train.ema the average) instead of its selected RUN/model")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", action="store_true", help="rewrite the group's table in docs/REAL.md")
    ap.add_argument("--update", action="store_true", help="add these runs to the stored group (keep its others)")
    ap.add_argument("--from-json", action="store_true", help="measure nothing: print (and --markdown) the group "
                                                             "as stored in --out")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.from_json:
        stored = json.loads(args.out.read_text()) if args.out.is_file() else {}
        if args.group not in stored:
            sys.exit(f"error: {args.out} has no group {args.group!r} (it has {sorted(stored)})")
        text = markdown(stored[args.group])
        print(text)
        if args.markdown:
            write_doc(f"real_runs:{args.group}", text)
        return
    if not args.runs:
        sys.exit("error: give NAME=RUN folders to measure (or --from-json)")
    pairs = []
    for item in args.runs:
        name, sep, folder = item.partition("=")
        run_ok = ((Path(folder) / "log.csv").is_file()
                  and (Path(folder) / ("last" if args.final else "model")).is_dir())
        shipped_ok = (Path(folder) / "config.json").is_file() and (Path(folder) / "training.json").is_file()
        if not sep or not (run_ok or shipped_ok):
            sub = "last" if args.final else "model"
            sys.exit(f"error: {item!r} is not NAME=RUN with RUN/log.csv and RUN/{sub} (or NAME=MODEL_DIR with "
                     f"config.json and training.json)")
        pairs.append((name, Path(folder)))
    sets = {k: v for k, v in real_sets().items() if not args.sets or k in args.sets}
    group = {"command": "python benchmarks/real_runs.py " + " ".join(sys.argv[1:]),
             "machine": host_line(1, "shared with other jobs"), "host": host(1),
             "runs": {}}
    for name, run in pairs:
        group["runs"][name] = measure(name, run, sets, final=args.final)
        if args.tta == "flip":
            group["runs"][f"{name}+flip"] = measure(f"{name}+flip", run, sets, "flip", final=args.final)
    results = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if args.update and args.group in results:  # keep the group's other runs (same sets)
        old = results[args.group]
        group["runs"] = {**old["runs"], **group["runs"]}
        group["command"] = old["command"] + "; then " + group["command"]
    results[args.group] = group
    write_json_atomic(args.out, results)
    text = markdown(group)
    print(text)
    if args.markdown:
        write_doc(f"real_runs:{args.group}", text)


if __name__ == "__main__":
    main()
