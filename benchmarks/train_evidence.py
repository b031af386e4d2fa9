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
from dataclasses import dataclass, field
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "train"
RUNS = ROOT / "runs" / "evidence"
DATA = ROOT / "data" / "evidence"
EVAL_VERSION = 2  # bump when a metric's definition changes: the eval phase then recomputes

MODELS = ("speed", "speed_spp", "speed_050", "fastdepth", "monodepth", "monodepth_r50", "emtnet_s", "emtnet")
INDOOR = {"scene": "indoor", "sequences": 40, "frames": 4, "size": "128x96", "seed": 0}
OUTDOOR = {"scene": "outdoor", "sequences": 40, "frames": 4, "size": "128x96", "seed": 0}
RMS_RECIPES = ("ori", "ori+flip", "ori+mask", "ori+flip+mask+cutflip")
#: the one deviation from the shared recipe: full-width EMTNet's output saturates at max_depth within a few
#: steps at a peak lr of 2e-3 (Adam; the sigmoid's gradient then vanishes), so it trains at 3e-4
LR = {"emtnet": ("optim.lr=3e-4",), "emtnet_sa": ("optim.lr=3e-4",)}
RMS_RECIPE = ("loss.name=sig", "loss.options={warm_iter: 20}", "optim.lr=3e-3")


@dataclass(frozen=True)
class Run:
    """One training run; ``rid`` names its JSON and run folder (runs shared by experiments train once)."""

    rid: str
    model: str
    seed: int = 0
    scene: str = "indoor"
    options: dict = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    #: another synthetic set than the scene's shared one: its folder name under DATA and its render arguments
    dataset: str | None = None
    synthetic: dict = field(default_factory=dict)
    #: the model's input (H, W), the schedule (epochs × at most steps_per_epoch) and how often to validate
    input_size: tuple[int, int] = (64, 96)
    epochs: int = 8
    steps_per_epoch: int | None = 17  # None: whole epochs
    val_every: int = 8

    @property
    def root(self) -> Path:
        return DATA / (self.dataset or self.scene)

    def config_overrides(self) -> list[str]:
        syn = {**(INDOOR if self.scene == "indoor" else OUTDOOR), **self.synthetic}
        lo, hi = (0.1, 10.0) if self.scene == "indoor" else (0.5, 80.0)
        h, w = self.input_size
        opts = {"input_size": [h, w], "min_depth": lo, "max_depth": hi, **self.options}
        root = self.root
        return [
            f"model.name={self.model}", f"model.options={json.dumps(opts)}",
            f"data.root={root}", f"data.synthetic={json.dumps(syn)}", "data.train_split=train",
            "data.val_split=test", f"data.size={w}x{h}", "data.augment=ori+flip",
            "loss.name=speed", "optim.name=adam", "optim.lr=2e-3", "optim.amsgrad=true",
            "sched.name=onecycle", "sched.pct_start=0.2", "train.grad_clip=1.0",
            f"train.epochs={self.epochs}",
            f"train.max_steps_per_epoch={'null' if self.steps_per_epoch is None else self.steps_per_epoch}",
            "train.batch_size=8", "train.num_workers=0", f"train.val_every={self.val_every}",
            "train.val_at_start=true",
            f"train.seed={self.seed}", "train.tensorboard=false", "train.log_every=5",
            f"out={RUNS / self.rid}", *self.overrides,
        ]


#: the models table's recipe: 80 rooms × 6 frames rendered at 128×96 (71 train rooms = 426 frames; the last 8
#: rooms = 48 frames held out as test), the render size as input, 8 epochs × 25 steps = 200 steps
RECIPE_96 = {"dataset": "indoor80x6", "synthetic": {"sequences": 80, "frames": 6}, "input_size": (96, 128),
             "epochs": 8, "steps_per_epoch": 25, "val_every": 2}


def models_run(model: str) -> Run:
    """``model`` trained with the models table's recipe (run id ``r96_MODEL_s0``)."""
    return Run(f"r96_{model}_s0", model, 0, overrides=LR.get(model, ()), **RECIPE_96)


def models400_run(model: str) -> Run:
    """``model`` with the models table's recipe at twice its steps (run id ``r96_MODEL_400steps_s0``)."""
    return Run(f"r96_{model}_400steps_s0", model, 0, overrides=LR.get(model, ()),
               **{**RECIPE_96, "steps_per_epoch": 50})


#: the models table's recipe on 2.5× as many rooms (200 rooms × 4 frames: 179 train rooms = 716 frames, the last
#: 20 rooms = 80 test frames): the scale learned from 71 rooms drifts on 8 test rooms (docs/BENCHMARKS.md).
#: ``rooms200_run(m)``: 8 epochs × 50 steps = 400 steps; ``rooms200_run(m, full=True)``: 8 whole epochs of 89 steps
RECIPE_ROOMS200 = {**RECIPE_96, "dataset": "indoor200x4", "synthetic": {"sequences": 200, "frames": 4},
                   "steps_per_epoch": 50}


def rooms200_run(model: str, seed: int = 0, full: bool = False) -> Run:
    """``model`` with ``RECIPE_ROOMS200`` (run id ``r96_MODEL_rooms200_sSEED``, ``r96_MODEL_rooms200_8ep_sSEED``
    for whole epochs)."""
    return Run(f"r96_{model}_rooms200{'_8ep' if full else ''}_s{seed}", model, seed, overrides=LR.get(model, ()),
               **{**RECIPE_ROOMS200, "steps_per_epoch": None if full else 50})


def experiments() -> dict[str, list[Run]]:
    """Experiment name → its runs (``Run.rid`` is shared where two experiments need the same run)."""
    seeds = (0, 1)
    base = {"input_size": [64, 96], "min_depth": 0.1, "max_depth": 10.0}
    emt_s_widths = {"widths": [24, 48, 96, 192], "decoder_width": 64}  # emtnet_s's widths, for the ablation
    return {
        # every real-time model, one recipe (RECIPE_96): the ≥ 30 % goal against the constant
        "models": [models_run(m) for m in MODELS],
        # the same recipe with twice the steps (8 epochs × 50 = 400 steps), every model
        "models400": [models400_run(m) for m in MODELS],
        # does a moving average of the weights stop the 400-step drift? (16 epochs × 25 steps, validated each)
        "ema": [Run(f"r96_{m}_400steps{tag}_16x25_s0", m, 0, overrides=(*LR.get(m, ()), *ov),
                    **{**RECIPE_96, "epochs": 16, "steps_per_epoch": 25, "val_every": 1})
                for m in ("emtnet_s", "fastdepth") for tag, ov in (("", ()), ("_ema99", ("train.ema=0.99",)))],
        # the two models short of −30 % at 400 steps, on 200 rooms × 4 frames (a test set of 20 rooms)
        "rooms200": [rooms200_run(m) for m in ("emtnet_s", "fastdepth")],
        # ... for 8 whole epochs (712 steps), two seeds: the ≥ 30 % table; the slowest first, so that two
        # workers end together
        "rooms200_8ep": [rooms200_run(m, s, full=True) for s in (0, 1)
                         for m in ("monodepth_r50", "emtnet", "monodepth", "emtnet_s", "fastdepth", "speed",
                                   "speed_spp", "speed_050")],
        # the first shared recipe (64×96, 136 steps, 35 rooms × 4 frames) for the models it was run for
        "models_first": [Run(f"{m}_s0", m, 0, overrides=LR.get(m, ()))
                         for m in ("speed", "speed_spp", "speed_050", "fastdepth", "emtnet_s")],
        "rasenet": [Run(f"speed050{tag}_s{s}", "speed_050", s, options={"refine": refine})
                    for tag, refine in (("", []), ("_simam", ["simam"]), ("_seu", ["seu"]),
                                        ("_simam_seu", ["simam", "seu"]))
                    for s in seeds],
        "dspp": [Run(f"{m}_s{s}", m, s) for m in ("speed", "speed_spp") for s in seeds],
        "emtnet": ([Run(f"speed_s{s}", "speed", s) for s in seeds]
                   + [Run(f"emtnet_s_s{s}", "emtnet_s", s) for s in seeds]
                   + [Run(f"emtnet_sa_narrow_s{s}", "emtnet_sa", s, options=emt_s_widths) for s in seeds]),
        "rms": [Run(f"rms_{r.replace('+', '-')}_s{s}", "speed_050", s, scene="outdoor",
                    overrides=(*RMS_RECIPE, f"data.augment={r}", "data.augment_mode=expand"))
                for r in RMS_RECIPES for s in seeds],
        # the output parametrization on 0.5–80 m streets in the RMS recipe (where fastdepth/monodepth failed)
        "depth_map": [Run(f"map_{m}_{init}_s{s}", "speed_050", s, scene="outdoor", options={"depth_map": m},
                          overrides=(*RMS_RECIPE, f"model.init_depth={init}"))
                      for m, init in (("sigmoid", "range"), ("log_sigmoid", "range"), ("log_sigmoid", "data"))
                      for s in seeds]
                     + [Run(f"map_{net}_{m}_{init}_s0", net, 0, scene="outdoor", options={"depth_map": m},
                            overrides=(*RMS_RECIPE, f"model.init_depth={init}"))
                        for net in ("monodepth", "fastdepth")
                        for m, init in (("sigmoid", "range"), ("log_sigmoid", "data"))],
        # what the shared recipe lacks to reach −30 % against the constant: more steps, more rooms, the focal
        "probe": [Run("probe_speed_544steps_s0", "speed", 0, overrides=("train.epochs=32", "train.val_every=5")),
                  Run("probe_speed_rooms200x2_s0", "speed", 0, dataset="indoor200x2",
                      synthetic={"sequences": 200, "frames": 2}, overrides=("train.val_every=1",)),
                  Run("probe_speed_canonical_s0", "speed", 0,
                      overrides=(f"model.options={json.dumps({**base, 'canonical_focal': 72.0})}",
                                 "train.val_every=1")),
                  # the models table's recipe with twice its steps (8 epochs × 50 = 400 steps)
                  *(models400_run(m) for m in ("speed", "fastdepth"))],
    }


def result_path(rid: str) -> Path:
    return RESULTS / f"{rid}.json"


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


SHIPPED = ROOT / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"


def reference_path() -> Path:
    return RESULTS / "ref_speed_synth_indoor.json"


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
