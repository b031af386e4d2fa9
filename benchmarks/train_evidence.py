"""Training evidence: every real-time model trained with one recipe, and the papers' training claims with seeds.

One resumable script: each run trains with the real :class:`rtdepth.engine.Trainer`, writes
``benchmarks/results/train/RUN.json`` (its curve, wall and CPU time) and keeps its final model under
``runs/evidence/RUN/last``; a finished run is skipped when the script is started again. The ``eval`` phase
(re-)evaluates every finished model on the held-out test rooms with the structure metrics and writes the
metrics into the same JSON (so a change of a metric's definition needs no retraining). Tables for
``docs/BENCHMARKS.md`` are generated from the JSON by ``benchmarks/train_tables.py``.

Recipe (the same for every run unless the experiment varies it): synthetic scenes rendered at 128×96
(indoor 0.1–10 m, outdoor 0.5–80 m), 40 rooms / streets × 4 frames split by sequence (35 train = 140 frames,
4 held-out test = 16 frames), a 64×96 input for every model (SPEED's native 192×256 and the KITTI sizes of
MonoDepth/EMTNet are far too slow for this 2-core machine shared by 8 jobs), SPEED's loss, Adam (AMSGrad)
with a one-cycle schedule (warm-up over 20 % of the steps from 8e-5 to 2e-3, cosine down to 8e-9), gradients
clipped at norm 1 (EMTNet's attention diverges at 2e-3 without the warm-up), batch 8, 8 epochs of 17 steps
(136 steps), ``ori+flip``, the head's bias at the training set's median depth, one thread; validation (the
test rooms) before and after training. The RMS experiments (outdoor) use the RMS ``synth_outdoor`` preset's
loss and peak learning rate instead: SigLoss (warm-up 20 steps), lr 3e-3. The ``models`` experiment (every
real-time model against the constant, the ≥ 30 % goal) uses a larger recipe, ``RECIPE_96``: 80 rooms × 6 frames
(71 train rooms = 426 frames, the last 8 rooms = 48 test frames), a 96×128 input, 8 epochs × 25 steps = 200
steps; its eval phase also scores the shipped ``speed_synth_indoor`` on the same test rooms (the reference row).
The ≥ 30 % table itself is ``rooms200_8ep``: ``RECIPE_ROOMS200`` (200 rooms × 4 frames, 179 train rooms, 20 test
rooms = 80 frames, 96×128) for 8 whole epochs (712 steps), seeds 0 and 1; ``ema`` and ``rooms200`` are the
ablations that led to it (docs/BENCHMARKS.md). Two processes may run the script at once: a run is claimed with a lock file, so each trains once.

    nice -n 10 python benchmarks/train_evidence.py                 # all experiments, then eval
    python benchmarks/train_evidence.py --only rooms200_8ep --phase train
    python benchmarks/train_evidence.py --phase eval
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import torch

from train_plan import (DATA, EVAL_VERSION, RESULTS, ROOT, RUNS, SHIPPED, Run, experiments, models_run, reference_path,
                        result_path)


def train_run(run: Run) -> dict:
    from rtdepth.engine import Trainer, load_config

    path = result_path(run.rid)
    if path.is_file() and json.loads(path.read_text()).get("done"):
        return json.loads(path.read_text())
    if not _claim(run.rid):
        return {"rid": run.rid, "claimed_elsewhere": True}
    out = RUNS / run.rid
    if out.exists():  # an interrupted run: start it again (runs are short)
        shutil.rmtree(out)
    cfg = load_config(None, run.config_overrides())
    trainer = Trainer(cfg, progress=False, verbose=False)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    summary = trainer.train()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    curve = _curve(out / "log.csv")
    record = {"rid": run.rid, "model": run.model, "seed": run.seed, "scene": run.scene, "options": run.options,
              "data_root": str(run.root.relative_to(ROOT)),
              "overrides": list(run.overrides), "config": run.config_overrides(), "steps": summary["steps"],
              "wall_s": wall, "cpu_s": cpu, "init_depth": summary.get("init_depth"), "curve": curve,
              "final_val": summary["final"]["metrics"], "threads": torch.get_num_threads(), "done": True}
    from rtdepth.utils import write_json_atomic

    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, _jsonable(record))
    (RESULTS / f"{run.rid}.lock").unlink(missing_ok=True)
    return record


def _claim(rid: str) -> bool:
    """Create ``RESULTS/RID.lock`` atomically; False when another process holds it (it trains that run)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    lock = RESULTS / f"{rid}.lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        try:  # a stale lock of a dead process is taken over
            pid = int(lock.read_text() or 0)
            if pid <= 0:
                raise ValueError(pid)
            os.kill(pid, 0)
            return False
        except (ValueError, ProcessLookupError, PermissionError):
            lock.unlink(missing_ok=True)
            return _claim(rid)
    with os.fdopen(fd, "w") as f:
        f.write(str(os.getpid()))
    return True


def _curve(log_csv: Path) -> list[dict]:
    import csv

    with log_csv.open(newline="") as f:
        return [{"epoch": int(r["epoch"]), "step": int(r["step"]), "abs_rel": float(r["val_abs_rel"]),
                 "silog": float(r["val_silog"]) if r.get("val_silog") else None}
                for r in csv.DictReader(f) if r["phase"] == "val"]


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def eval_run(rid: str) -> None:
    """Test-set metrics (with the structure metrics) of the run's final model and of the constant baseline, and
    the same after per-image median scaling (``test_median``: what is left once the global scale is given)."""
    from rtdepth.data import load_dataset
    from rtdepth.engine import evaluate, load_any
    from rtdepth.engine.baseline import ConstantDepth
    from rtdepth.engine.finetune import median_depth
    from rtdepth.utils import write_json_atomic

    path = result_path(rid)
    rec = json.loads(path.read_text())
    fresh = rec.get("eval_version") == EVAL_VERSION
    model_dir = RUNS / rid / "last"
    if fresh and ("test_median" in rec or not model_dir.is_dir()):  # finished (or its model is gone)
        return
    root = ROOT / rec.get("data_root", DATA / rec["scene"])
    test = load_dataset("folder", root, split="test")
    model = load_any(model_dir)
    median = median_depth(load_dataset("folder", root, split="train"))
    base = ConstantDepth(median, input_size=tuple(model.input_size))
    if not fresh:
        rec["test"] = evaluate(model, test, structure=True, progress=False)
        rec["baseline"] = {"value": median, "metrics": evaluate(base, test, structure=True, progress=False)}
        rec["eval_version"] = EVAL_VERSION
    rec["test_median"] = evaluate(model, test, align="median", progress=False)
    rec["baseline"]["metrics_median"] = evaluate(base, test, align="median", progress=False)
    write_json_atomic(path, _jsonable(rec))


def eval_reference() -> None:
    """The shipped SPEED model (192×256, trained by ``configs/speed_synth.yaml`` on rooms that are among the models
    recipe's training rooms, never its test rooms) on the models table's test rooms, beside the same constant:
    how far a longer, larger-input training gets on this split."""
    import math

    import yaml

    from rtdepth.data import load_dataset
    from rtdepth.engine import evaluate, load_any
    from rtdepth.engine.baseline import ConstantDepth
    from rtdepth.engine.finetune import median_depth
    from rtdepth.utils import write_json_atomic

    path = reference_path()
    if path.is_file() and json.loads(path.read_text()).get("eval_version") == EVAL_VERSION:
        return
    root = models_run("speed").root
    test = load_dataset("folder", root, split="test")
    model = load_any(SHIPPED)
    info = json.loads((SHIPPED / "training.json").read_text())
    batch = yaml.safe_load((ROOT / "configs" / "speed_synth.yaml").read_text())["train"]["batch_size"]
    steps = math.ceil(info["data"]["train_samples"] / batch) * info["epochs"]
    from rtdepth.data.synthetic import split_sequences

    rooms = split_sequences(info["data"]["sequences"])["train"]
    median = median_depth(load_dataset("folder", root, split="train"))
    base = ConstantDepth(median, input_size=tuple(model.input_size))
    h, w = model.input_size
    rec = {"model_dir": str(SHIPPED.relative_to(ROOT)), "command": info["command"], "input": f"{h}×{w}",
           "steps": steps, "data_root": str(root.relative_to(ROOT)),
           "about": (f"{info['data']['train_samples']} frames = {len(rooms)} rooms × {info['data']['frames']} views "
                     f"at {info['data']['size'].replace('x', '×')}, rooms {rooms[0]}–{rooms[-1]} of seed "
                     f"{info['data']['seed']}, {info['epochs']} epochs of batch {batch}"),
           "test": evaluate(model, test, structure=True, progress=False),
           "test_median": evaluate(model, test, align="median", progress=False),
           "baseline": {"value": median, "metrics": evaluate(base, test, structure=True, progress=False),
                        "metrics_median": evaluate(base, test, align="median", progress=False)},
           "eval_version": EVAL_VERSION}
    write_json_atomic(path, _jsonable(rec))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated experiments (default: all)")
    ap.add_argument("--runs", default=None, help="comma-separated run ids within those experiments (default: all)")
    ap.add_argument("--phase", choices=("train", "eval", "all"), default="all")
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    exps = experiments()
    names = args.only.split(",") if args.only else list(exps)
    unknown = sorted(set(names) - set(exps))
    if unknown:
        print(f"unknown experiment(s) {unknown}; known: {sorted(exps)}", file=sys.stderr)
        return 2
    runs: dict[str, Run] = {}
    for n in names:
        for r in exps[n]:
            runs.setdefault(r.rid, r)
    if args.runs:
        wanted = args.runs.split(",")
        missing = sorted(set(wanted) - set(runs))
        if missing:
            print(f"unknown run(s) {missing}", file=sys.stderr)
            return 2
        runs = {k: runs[k] for k in wanted}
    failed = 0
    if args.phase in ("train", "all"):
        for i, run in enumerate(runs.values(), 1):
            t0 = time.perf_counter()
            try:
                rec = train_run(run)
            except Exception as err:  # one failed run must not stop the rest; reported and counted
                failed += 1
                print(f"[{i}/{len(runs)}] {run.rid}: FAILED {type(err).__name__}: {err}", flush=True)
                continue
            if rec.get("claimed_elsewhere"):
                print(f"[{i}/{len(runs)}] {run.rid}: trained by another process", flush=True)
                continue
            print(f"[{i}/{len(runs)}] {run.rid}: val abs_rel {rec['curve'][0]['abs_rel']:.3f} → "
                  f"{rec['curve'][-1]['abs_rel']:.3f}, {rec['cpu_s']:.0f} s CPU "
                  f"({time.perf_counter() - t0:.0f} s now)", flush=True)
    if args.phase in ("eval", "all"):
        for rid in runs:
            if result_path(rid).is_file():
                try:
                    eval_run(rid)
                except Exception as err:
                    failed += 1
                    print(f"eval {rid}: FAILED {type(err).__name__}: {err}", flush=True)
        if "models" in names and models_run("speed").root.is_dir():
            try:
                eval_reference()
            except Exception as err:
                failed += 1
                print(f"eval reference: FAILED {type(err).__name__}: {err}", flush=True)
        print("eval done", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
