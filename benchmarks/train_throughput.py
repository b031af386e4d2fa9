"""Training throughput (samples/s) of SPEED and FastDepth on the synthetic scenes, and whether data loading
keeps up: the time each step waits on the DataLoader versus the time it computes, with 0/1/2 workers.

Runs the real :class:`rtdepth.engine.Trainer` (its epoch timers), for two epochs of ``--steps`` steps each;
the second epoch is reported (the first pays one-off costs: imports, allocator warm-up). With workers the
wait includes the workers' start-up at the beginning of the epoch (they are not persistent).

    python benchmarks/train_throughput.py                       # speed, fastdepth × 0/1/2 workers
    python benchmarks/train_throughput.py --models speed --workers 0,2 --steps 20 --batch-size 16 --json t.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table

from rtdepth.data.synthetic import render_dataset
from rtdepth.engine import Trainer, load_config


def run_one(model: str, workers: int, data: Path, steps: int, batch: int, size: str, device: str) -> dict:
    with tempfile.TemporaryDirectory() as out:
        cfg = load_config(None, [
            f"model.name={model}", f"data.root={data}", "data.val_split=null", f"data.size={size}",
            "data.augment=ori+flip", "loss.name=l1" if model == "fastdepth" else "loss.name=speed",
            "train.epochs=2", f"train.max_steps_per_epoch={steps}", f"train.batch_size={batch}",
            f"train.num_workers={workers}", "train.tensorboard=false", "train.save_last=false",
            f"train.device={device}", f"out={out}/run",
        ])
        trainer = Trainer(cfg, progress=False, verbose=False)
        trainer.train()
        s = trainer.epoch_stats[-1]
    total = s["data_time"] + s["compute_time"]
    return {"model": model, "workers": workers, "batch": batch, "steps": s["steps"], "size": size,
            "samples_per_s": s["samples"] / total, "compute_samples_per_s": s["samples"] / s["compute_time"],
            "data_wait_ms_per_step": 1000 * s["data_time"] / s["steps"],
            "compute_ms_per_step": 1000 * s["compute_time"] / s["steps"],
            "data_wait_fraction": s["data_time"] / total}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="speed,fastdepth")
    ap.add_argument("--workers", default="0,1,2")
    ap.add_argument("--steps", type=int, default=10, help="steps per epoch (2 epochs; the 2nd is reported)")
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--size", default="256x192", help="training size WxH (divisible by 32)")
    ap.add_argument("--data", type=Path, default=None, help="synthetic folder (rendered there if missing)")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads of the main process")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    tmp = None
    data = args.data
    if data is None:
        tmp = tempfile.TemporaryDirectory()
        data = Path(tmp.name) / "synth"
    if not data.exists():
        w, h = (int(v) for v in args.size.lower().split("x"))
        render_dataset(data, scene="indoor", sequences=6, frames=16, size=(h, w), seed=0, progress=False)
    rows = [run_one(m, int(w), data, args.steps, args.batch_size, args.size, args.device)
            for m in args.models.split(",") for w in args.workers.split(",")]
    table = Table(title=f"training throughput, batch {args.batch_size} at {args.size}, "
                        f"{torch.get_num_threads()} torch thread(s), device {args.device}")
    for col in ("model", "workers", "samples/s", "compute-only samples/s", "wait ms/step", "compute ms/step",
                "wait %"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["model"], str(r["workers"]), f"{r['samples_per_s']:.1f}", f"{r['compute_samples_per_s']:.1f}",
                      f"{r['data_wait_ms_per_step']:.1f}", f"{r['compute_ms_per_step']:.1f}",
                      f"{100 * r['data_wait_fraction']:.1f}")
    Console(width=140).print(table)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
