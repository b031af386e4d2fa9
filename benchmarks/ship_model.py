"""Ship a training run's best model into ``src/rtdepth/assets/models/NAME`` with its ``training.json``.

    python benchmarks/ship_model.py RUN NAME --command "rtdepth train ..." --wall-s 1500 [--set key=json ...]

``training.json`` records the command, the resolved config's data and model blocks, the validation metrics
of every epoch (from ``RUN/log.csv``) and of the best epoch, the epochs done (a run stopped before its last
epoch is shipped as it is, and says so), the wall time, the training set's median depth (the constant
baseline) and any ``--set`` fields (e.g. ``real_sets_seen``, ``train_camera_fx_over_width``).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from rtdepth.utils import write_json_atomic  # noqa: E402

ASSETS = REPO / "src" / "rtdepth" / "assets" / "models"


def val_rows(run: Path) -> list[dict[str, float]]:
    rows = []
    with open(run / "log.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            if r["phase"] == "val":
                rows.append({"epoch": int(r["epoch"]), **{k[4:]: round(float(v), 4) for k, v in r.items()
                                                         if k.startswith("val_") and v}})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("name")
    ap.add_argument("--command", required=True)
    ap.add_argument("--wall-s", type=float, required=True)
    ap.add_argument("--median", type=float, default=None, help="training-set median depth (default: computed)")
    ap.add_argument("--set", action="append", default=[], help="key=JSON value added to training.json")
    ap.add_argument("--machine", default="2-core x86_64 shared with other jobs, 1 torch thread, nice 10",
                    help="the machine the run trained on, as recorded in training.json")
    args = ap.parse_args()
    cfg = yaml.safe_load((args.run / "config.yaml").read_text())
    rows = val_rows(args.run)
    best = min(rows, key=lambda r: r["abs_rel"])
    median = args.median
    if median is None:
        from torch.utils.data import ConcatDataset

        from rtdepth.engine.config import validate_config
        from rtdepth.engine.data import open_mix, open_split
        from rtdepth.engine.finetune import median_depth

        rc = validate_config(cfg)
        sources = [open_split(rc.data, rc.data.train_split)]  # with data.mix: the median over every source
        sources += [open_mix(m, f"data.mix[{i}]") for i, m in enumerate(rc.data.mix) for _ in range(m.repeat)]
        median = median_depth(ConcatDataset(sources))
    info = {
        "model": cfg["model"]["name"], "command": args.command, "config": {k: cfg[k] for k in ("model", "data", "train")},
        "epochs_planned": cfg["train"]["epochs"], "epochs_done": max(r["epoch"] for r in rows),
        "train_wall_s": args.wall_s, "train_median_depth": round(float(median), 4),
        "machine": args.machine,
        "val_per_epoch": rows, "val": best, "best_epoch": best["epoch"],
    }
    for item in args.set:
        key, value = item.split("=", 1)
        info[key] = json.loads(value)
    dest = ASSETS / args.name
    tmp = ASSETS / f".{args.name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(args.run / "model", tmp)
    write_json_atomic(tmp / "training.json", info)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    print(json.dumps({k: info[k] for k in ("epochs_done", "best_epoch", "val", "train_median_depth")}))


if __name__ == "__main__":
    main()
