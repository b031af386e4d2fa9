"""The training-evidence plan: the recipe, the runs of every experiment and where their results live — shared
by ``train_evidence.py`` (which trains and evaluates the runs) and ``train_tables.py`` (which tabulates them).
A helper module, not a script."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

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


SHIPPED = ROOT / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"


def reference_path() -> Path:
    return RESULTS / "ref_speed_synth_indoor.json"
