"""``rtdepth adapt``: fine-tune a depth model to the camera of one RGB-D recording, with a before/after report.

A robot team records a few minutes with an RGB-D camera and wants a monocular model for that camera. The
recording's own depth sensor gives the metric scale; its last part in time is held out to measure the result.
The steps, each a small function:

1. :func:`open_recording` — the reader (auto-detected layout: 7-Scenes, TUM, ``frames``, ``folder``), its
   intrinsics (the reader's, or ``--fx/--fy/--cx/--cy``); refuses too few frames, no intrinsics.
2. :func:`time_split` — the reader's order is the recording's time order: the last ``held_out`` fraction is
   the held-out part, ``gap`` frames before it are dropped (near-duplicates of the first held-out frames),
   the rest trains. Held-out frames are never trained on, and no choice below looks at them.
3. :func:`check_depth` — some valid depth on the training frames, else a refusal.
4. :func:`probe_models` — every candidate start model on a handful of training frames through the predict
   contract with the recording's camera: unscaled abs_rel, the recording's global scale
   ``s = median_i(median(gt_i) / median(pred_i))`` and the abs_rel after that one scale. The start model is
   the one with the lowest scaled abs_rel (one scale per recording is what the sensor fixes; the per-frame
   median is not available at test time).
5. :func:`calibrate_scale` — fold ``s`` into the model exactly: a canonical-camera model predicts
   ``d = d_c · f / f_c``, so ``f_c ← f_c / s`` multiplies every output by ``s`` (a fixed-camera model becomes a
   canonical one with ``f_c = f_rec / s``, ``f_rec`` the recording's focal length at the network input). The
   fine-tune then starts metric for this sensor and spends its steps on structure. Always applied: ``s`` is
   the sensor's measurement, not a choice.
6. the schedule from the time budget — the training gets what is left of ``--minutes`` after the evaluations
   (``train.max_time_s``): no step starts that would end beyond it and the cosine decays over the fraction of
   that time spent, so a change of load moves the step count, not the wall time. The seconds per step
   measured on the first steps (:func:`time_steps`) only size the checkpoints and bound the steps
   (:func:`plan_steps` × :data:`STEP_CAP_FACTOR`); ``--max-steps`` fixes the steps instead.
7. :func:`train_recording` — :class:`~rtdepth.engine.trainer.Trainer` in the run folder ``OUT.run/``
   (config.yaml, log.csv, checkpoint.pt every few tens of seconds), so ``--resume`` continues an
   interrupted run exactly (weights, optimiser, RNG and the training clock: it trains for the rest of the
   time budget).
8. :func:`training_scale` — the final calibration: the saved (EMA) weights' scale ``s'`` on
   :data:`CALIBRATION_FRAMES` training frames, folded in with :func:`calibrate_scale` like the start's.
   The fine-tune's loss (L1 in metres plus gradient terms, under focal zoom) has its own scale optimum, not
   the per-frame median the sensor fixes; this makes the saved model metric on the frames it has.
9. :func:`evaluate_frames` — held-out metrics of the start model as shipped, after the scale calibration,
   after the fine-tune (before and after the final calibration), and the flat baseline (each frame at its
   own ground-truth median: perfect scale, no structure); the median ratio ``median(pred)/median(gt)`` says
   whether the output is metric.
10. :func:`write_outputs` — ``OUT/`` (``save_pretrained`` + ``adapt.json``: provenance and metrics) and
   ``OUT/report.md`` with ``report.png`` (RGB | ground truth | before | after | error, held-out frames).

:func:`adapt` runs them; :class:`AdaptError` is a refusal with a one-line message (exit 2 on the CLI).
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, Subset

from ..data.camera import Camera, camera_from_K, make_camera
from ..models.canonical import input_focal
from ..utils import write_bytes_atomic, write_json_atomic

__all__ = [
    "CANDIDATES",
    "MIN_FRAMES",
    "RECIPE",
    "AdaptError",
    "AdaptPlan",
    "AdaptResult",
    "Recording",
    "adapt",
    "calibrate_scale",
    "check_depth",
    "training_scale",
    "detect_kind",
    "evaluate_frames",
    "open_recording",
    "plan_steps",
    "probe_models",
    "time_split",
]

#: start models probed when ``--start`` is not given (canonical-camera models first: the output must be metric)
CANDIDATES = ("fastdepth_nyu_metric", "speed_real_indoor", "speed_synth_indoor")
#: fewer frames than this cannot give a training part and a held-out part worth the name
MIN_FRAMES = 20
MIN_TRAIN = 10
MIN_HELD_OUT = 3
PROBE_FRAMES = 8
SECONDS_PER_CHECKPOINT = 30.0
#: training frames (evenly spread in time) the fine-tuned model's scale is measured on before it is saved
CALIBRATION_FRAMES = 32
#: with a time budget the step count is a bound, not the schedule: the run ends by time unless its steps get
#: this many times faster than the ones measured at the start
STEP_CAP_FACTOR = 4
#: the fine-tuning recipe (issue 11/12's short fine-tunes on little real data: docs/REAL.md): dotted overrides
#: of the run config. Focal-length zoom for the canonical camera, mild photometric jitter, frozen BatchNorm
#: statistics (a few hundred frames of one room must not rewrite them), a moving average of the weights
#: (the saved model is the average, no checkpoint picking), Adam with a cosine decay.
RECIPE: dict[str, Any] = {
    "data.augment": "ori+flip+focal+brightness+gamma+color",
    "data.augment_options": {"focal_range": [1.0, 1.2], "brightness_range": [0.8, 1.2],
                             "gamma_range": [0.85, 1.2], "color_range": [0.92, 1.08]},
    "data.fit": "resize",
    "loss.name": "speed",
    "optim.name": "adam", "optim.lr": 2.0e-4, "optim.amsgrad": True,
    "sched.name": "cosine", "sched.min_lr": 1.0e-5,
    "train.batch_size": 8, "train.ema": 0.98, "train.freeze_bn": True, "train.num_workers": 0,
    "train.seed": 0, "train.log_every": 5, "train.tensorboard": False, "train.val_at_start": False,
    "train.device": "cpu",
}
#: reader options that adapt sets by default (7-Scenes: depth registered onto the colour camera)
READER_DEFAULTS: dict[str, dict[str, Any]] = {"7scenes": {"register": True}}
RUN_SUFFIX = ".run"
PLAN_NAME = "plan.json"


class AdaptError(ValueError):
    """A recording or option adapt cannot work with; the message is one line saying what and where."""


# --- 1. the recording ---------------------------------------------------------------------------------------
def detect_kind(root: Path) -> str:
    """The reader of ``root``'s layout: ``tum`` (rgb.txt + depth.txt), ``7scenes`` (frame-N.color.*), ``frames``
    (color/ + depth/), ``folder`` (dataset.json); :class:`AdaptError` when none fits."""
    if not root.is_dir():
        raise AdaptError(f"{root}: no such recording folder")

    def sevenscenes(d: Path) -> bool:
        return any(d.glob("frame-*.color.*"))

    if (root / "rgb.txt").is_file() and (root / "depth.txt").is_file():
        return "tum"
    if sevenscenes(root) or any(sevenscenes(d) for d in root.iterdir() if d.is_dir()):
        return "7scenes"
    if (root / "color").is_dir() and (root / "depth").is_dir():
        return "frames"
    if (root / "dataset.json").is_file():
        return "folder"
    raise AdaptError(f"{root}: not a recording layout adapt knows (TUM rgb.txt + depth.txt, 7-Scenes "
                     f"frame-N.color/.depth files, frames color/ + depth/, or a folder with dataset.json); "
                     f"pass --kind")


class _WithCamera(Dataset):
    """``base`` with every sample's ``K`` replaced by ``camera`` at the sample's size (``--fx`` given)."""

    def __init__(self, base: Dataset, camera: Camera) -> None:
        self.base, self.camera = base, camera

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, i: int) -> dict[str, Any]:
        s = dict(self.base[i])
        H, W = s["image"].shape[-2:]
        s["K"] = torch.as_tensor(self.camera.K(W, H), dtype=torch.float32)
        return s


@dataclass
class Recording:
    """An opened recording: the reader, its options and frames, and where the intrinsics came from."""

    root: str
    kind: str
    options: dict[str, Any]
    dataset: Any = field(repr=False)
    camera_source: str  # "reader" or "options"
    fx: float = 0.0  # at the frames' own resolution
    size: tuple[int, int] = (0, 0)  # (H, W) of the frames
    K: list[float] = field(default_factory=list)  # fx, fy, cx, cy of the first frame

    def __len__(self) -> int:
        return len(self.dataset)

    def describe(self) -> dict[str, Any]:
        return {"root": self.root, "kind": self.kind, "options": self.options, "frames": len(self),
                "camera": {"source": self.camera_source, "fx": self.fx, "K": self.K, "size_hw": list(self.size)}}


def _image_size(path: Path) -> tuple[int, int]:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise AdaptError(f"{path}: cannot read the image")
    return int(img.shape[0]), int(img.shape[1])


def _frames_options(root: Path, camera: Camera | None, depth_scale: float | None) -> dict[str, Any]:
    if camera is None or camera.fx is None:
        raise AdaptError(f"{root}: the frames layout has no intrinsics; pass --fx (and --fy/--cx/--cy)")
    colours = sorted(p for p in (root / "color").iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not colours:
        raise AdaptError(f"{root / 'color'}: no colour images")
    H, W = _image_size(colours[0])
    K = camera.K(W, H)
    opts: dict[str, Any] = {"intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}
    if depth_scale is not None:
        opts["depth_scale"] = float(depth_scale)
    return opts


def open_recording(root: str | Path, kind: str | None = None, camera: Camera | None = None,
                   depth_scale: float | None = None, options: dict[str, Any] | None = None) -> Recording:
    """Open ``root`` with reader ``kind`` (auto-detected when None); ``camera`` (from ``--fx`` …) replaces the
    reader's intrinsics or supplies them. Refuses (:class:`AdaptError`) an unknown layout, fewer than
    :data:`MIN_FRAMES` frames and a recording without intrinsics."""
    from ..data import load_dataset
    from ..data.readers import DATASET_KINDS

    root = Path(root)
    kind = kind or detect_kind(root)
    if kind not in DATASET_KINDS:
        raise AdaptError(f"--kind {kind!r}: unknown reader; choose one of {', '.join(sorted(DATASET_KINDS))}")
    opts = {**READER_DEFAULTS.get(kind, {}), **(options or {})}
    if kind == "frames" and "intrinsics" not in opts:  # (a resumed run's options hold them already)
        opts = {**_frames_options(root, camera, depth_scale), **opts}
    elif depth_scale is not None:
        if kind not in ("tum",):
            raise AdaptError(f"--depth-scale applies to the frames and tum layouts; the {kind} reader knows its scale")
        opts["depth_scale"] = float(depth_scale)
    try:
        ds = load_dataset(kind, str(root), split=None, **opts)
    except (OSError, ValueError, TypeError) as err:
        raise AdaptError(f"{root}: cannot read it as a {kind} recording ({str(err).splitlines()[0]})") from None
    n = len(ds)
    if n < MIN_FRAMES:
        raise AdaptError(f"{root}: {n} frame(s); adapt needs at least {MIN_FRAMES} (a training part and a "
                         f"held-out part)")
    first = ds[0]
    H, W = (int(v) for v in first["image"].shape[-2:])
    source = "reader"
    if camera is not None and camera.fx is not None and kind != "frames":
        ds, source = _WithCamera(ds, camera), "options"
    elif kind == "frames":
        source = "options"
    elif "K" not in first:
        raise AdaptError(f"{root}: the {kind} reader found no intrinsics for these frames; pass --fx "
                         f"(and --fy/--cx/--cy) in pixels of the {W}x{H} frames")
    K = ds[0]["K"]
    return Recording(str(root), kind, opts, ds, source, float(K[0, 0]), (H, W),
                     [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])])


# --- 2. the time split --------------------------------------------------------------------------------------
def time_split(n: int, held_out: float = 0.25, gap: int = 5) -> tuple[list[int], list[int]]:
    """``(train, held_out)`` frame indices of a recording of ``n`` frames in time order: the last
    ``ceil(held_out · n)`` frames are held out, the ``gap`` frames before them are dropped, the rest trains.

    >>> train, test = time_split(40, 0.25, 2)
    >>> (train[0], train[-1], test[0], test[-1])
    (0, 27, 30, 39)
    """
    if not 0.0 < held_out < 1.0:
        raise AdaptError(f"--held-out must lie in (0, 1), got {held_out}")
    if gap < 0:
        raise AdaptError(f"--gap must be >= 0 frames, got {gap}")
    n_test = max(MIN_HELD_OUT, math.ceil(held_out * n))
    n_train = n - n_test - gap
    if n_train < MIN_TRAIN:
        raise AdaptError(f"{n} frames leave {max(n_train, 0)} for training after {n_test} held out and a gap of "
                         f"{gap}; adapt needs at least {MIN_TRAIN} training frames (record longer or lower "
                         f"--held-out / --gap)")
    return list(range(n_train)), list(range(n - n_test, n))


# --- 3. depth present ---------------------------------------------------------------------------------------
def _valid(sample: dict[str, Any]) -> np.ndarray:
    d = np.asarray(sample["depth"], dtype=np.float32)[0]
    meta = sample.get("meta", {})
    lo, hi = float(meta.get("min_depth", 0.0)), float(meta.get("max_depth", math.inf))
    return (d > 0) & (d >= lo) & (d <= hi)


def check_depth(dataset: Any, indices: Sequence[int], root: str, probes: int = 8) -> float:
    """The mean fraction of valid depth pixels on ``probes`` evenly spaced frames; :class:`AdaptError` when
    none of them has a valid pixel."""
    picks = _spread(indices, probes)
    fractions = [float(_valid(dataset[i]).mean()) for i in picks]
    if max(fractions) == 0.0:
        raise AdaptError(f"{root}: no valid depth on {len(picks)} training frames checked (every pixel 0 or "
                         f"outside the reader's range); is the depth scale right?")
    return float(np.mean(fractions))


def _spread(indices: Sequence[int], k: int) -> list[int]:
    idx = list(indices)
    if len(idx) <= k:
        return idx
    return [idx[int(round(j))] for j in np.linspace(0, len(idx) - 1, k)]


# --- 4. probe the start models ------------------------------------------------------------------------------
def _predict(model: Any, sample: dict[str, Any]) -> np.ndarray:
    from ..models.predict import predict_depth

    depth = predict_depth(model, sample["image"], camera_from_K(sample["K"]))[0]
    return depth.detach().cpu().numpy().reshape(sample["depth"].shape[-2:])


def _abs_rel(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> float:
    return float(np.mean(np.abs(pred[valid] - gt[valid]) / gt[valid]))


@dataclass
class ProbeResult:
    """One candidate on the probe frames: unscaled abs_rel, the recording's scale and the scaled abs_rel."""

    name: str
    abs_rel: float
    scale: float
    scaled_abs_rel: float
    seconds: float

    @property
    def rank(self) -> float:
        """What the start model is chosen by: the abs_rel after the scale :func:`calibrate_scale` applies."""
        return self.scaled_abs_rel


def recording_scale(preds: Sequence[np.ndarray], gts: Sequence[np.ndarray], valids: Sequence[np.ndarray]) -> float:
    """``s = median_i(median(gt_i) / median(pred_i))`` over frames with valid depth: the one factor that
    brings a model's output to the recording's sensor scale (robust to frames where the model is far off).

    >>> float(recording_scale([np.full((2, 2), 2.0)], [np.ones((2, 2))], [np.ones((2, 2), bool)]))
    0.5
    """
    ratios = [float(np.median(g[v]) / max(np.median(p[v]), 1e-9)) for p, g, v in zip(preds, gts, valids) if v.any()]
    if not ratios:
        raise AdaptError("no frame with valid depth to measure the recording's scale on")
    return float(np.median(ratios))


def training_roots(name: str) -> list[Path]:
    """The data roots a shipped model was trained on (its ``training.json``: ``data.root`` and ``data.mix``),
    resolved against the repository root as the training commands were run; [] when unknown."""
    from ..models.assets import ASSETS, shipped_path

    folder = shipped_path(name) if not Path(name).exists() else Path(name)
    path = folder / "training.json" if folder is not None else None
    if path is None or not path.is_file():
        return []
    try:
        data = (json.loads(path.read_text()).get("config") or {}).get("data") or {}
    except (OSError, json.JSONDecodeError, AttributeError):
        return []
    repo = ASSETS.parents[3]
    roots = [data.get("root")] + [m.get("root") for m in data.get("mix") or [] if isinstance(m, dict)]
    return [(repo / r).resolve() if not Path(r).is_absolute() else Path(r) for r in roots if isinstance(r, str)]


def trained_on(name: str, root: str | Path) -> bool:
    """Whether the shipped model ``name`` was trained on (a folder holding, or inside) the recording ``root``:
    its probe on these frames would not be a zero-shot probe."""
    rec = Path(root).resolve()
    return any(rec == r or r in rec.parents or rec in r.parents for r in training_roots(name))


def probe_models(candidates: Sequence[str], dataset: Any, indices: Sequence[int],
                 progress: bool = True) -> list[ProbeResult]:
    """Each candidate (shipped name or model folder) on ``indices``, best (:attr:`ProbeResult.rank`) first."""
    from ..models import load_model
    from .progress import make_progress

    samples = [dataset[i] for i in indices]
    gts = [np.asarray(s["depth"], dtype=np.float32)[0] for s in samples]
    valids = [_valid(s) for s in samples]
    results = []
    with make_progress(progress) as bar:
        task = bar.add_task("probe start models", total=len(candidates) * len(samples))
        for name in candidates:
            t0 = time.perf_counter()
            try:
                model = load_model(name)
            except (FileNotFoundError, ValueError) as err:
                raise AdaptError(f"--start {name}: {str(err).splitlines()[0]}") from None
            preds = []
            for s in samples:
                preds.append(_predict(model, s))
                bar.advance(task)
            scale = recording_scale(preds, gts, valids)
            ok = [v.any() for v in valids]
            raw = float(np.mean([_abs_rel(p, g, v) for p, g, v, o in zip(preds, gts, valids, ok) if o]))
            scaled = float(np.mean([_abs_rel(scale * p, g, v) for p, g, v, o in zip(preds, gts, valids, ok) if o]))
            results.append(ProbeResult(str(name), raw, scale, scaled, time.perf_counter() - t0))
    return sorted(results, key=lambda r: r.rank)


# --- 5. scale calibration -----------------------------------------------------------------------------------
def calibrate_scale(model: Any, scale: float, focal_at_input: float) -> float:
    """Multiply every output of ``model`` by ``scale`` (exactly) by setting its canonical focal length:
    ``f_c ← f_c / s`` for a canonical-camera model, ``f_c = f_rec / s`` for a fixed-camera one (which then
    uses the focal length it is given); returns the new ``f_c``. The model's config records it."""
    if not (math.isfinite(scale) and scale > 0):
        raise AdaptError(f"the recording's scale {scale} is not a positive number")
    if not hasattr(model, "canonical_focal"):
        raise AdaptError(f"{getattr(model, 'model_name', type(model).__name__)}: a model with its own output "
                         f"(no canonical camera) cannot be calibrated; choose another --start")
    base = model.canonical_focal if model.canonical_focal is not None else float(focal_at_input)
    new = float(base) / float(scale)
    model.canonical_focal = new
    model.model_config["canonical_focal"] = new
    return new


def training_scale(model: Any, dataset: Any, indices: Sequence[int], progress: bool = True
                   ) -> tuple[float, list[float]]:
    """The scale that makes ``model`` metric on the training frames ``indices``: :func:`recording_scale` of
    its predictions, and each frame's ratio ``median(pred)/median(gt)`` before it (nan without valid depth).

    The fine-tune's output is not exactly metric on the frames it trained on: the weights are an average
    that lags the last ones, the focal zoom trains on cameras the test never sees, BatchNorm keeps the
    start's statistics. Folding this one factor into the model (:func:`calibrate_scale`) is the start's
    calibration again, measured on the weights that are saved."""
    from .progress import make_progress

    preds, gts, valids, ratios = [], [], [], []
    with make_progress(progress) as bar:
        task = bar.add_task("scale on training frames", total=len(indices))
        for i in indices:
            sample = dataset[i]
            p, g, v = _predict(model, sample), np.asarray(sample["depth"], dtype=np.float32)[0], _valid(sample)
            preds.append(p), gts.append(g), valids.append(v)
            ratios.append(float(np.median(p[v]) / np.median(g[v])) if v.any() else float("nan"))
            bar.advance(task)
    return recording_scale(preds, gts, valids), ratios


# --- 6. the schedule ----------------------------------------------------------------------------------------
def plan_steps(budget_s: float, elapsed_s: float, seconds_per_step: float, reserve_s: float,
               min_steps: int = 1) -> int:
    """Steps that fit the budget: ``⌊(budget − elapsed − reserve) / seconds per step⌋`` (at least ``min_steps``).

    >>> plan_steps(600, 100, 2.0, 100)
    200
    """
    if seconds_per_step <= 0:
        raise ValueError(f"seconds_per_step must be positive, got {seconds_per_step}")
    return max(int(min_steps), int((budget_s - elapsed_s - reserve_s) // seconds_per_step))


# --- 7. training --------------------------------------------------------------------------------------------
def run_config(start_folder: Path, run_dir: Path, recording: Recording, steps: int, steps_per_epoch: int,
               recipe: dict[str, Any], max_time_s: float | None = None) -> Any:
    """The run config: the recipe on top of the defaults, the calibrated start model, the step budget (with
    ``max_time_s``, ``steps`` only bounds the run: it stops, and the schedule ends, on the training time)."""
    from .config import validate_config

    data: dict[str, Any] = {}

    def put(key: str, value: Any) -> None:
        node = data
        *parents, last = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value

    for k, v in recipe.items():
        put(k, v)
    put("model.init", str(start_folder))
    put("data.kind", recording.kind)
    put("data.root", recording.root)
    put("data.options", {k: v for k, v in recording.options.items()})
    put("data.train_split", None)
    put("data.val_split", None)
    put("train.max_steps", int(steps))
    put("train.max_steps_per_epoch", int(steps_per_epoch))
    put("train.max_time_s", None if max_time_s is None else float(max_time_s))
    put("out", str(run_dir))
    return validate_config(data, source="adapt")


def time_steps(cfg: Any, model: Any, train_set: Dataset, steps: int = 4) -> float:
    """Seconds per optimisation step of this recipe, measured on a copy of ``model`` (no files written): the
    median of steps 2…``steps`` (the first pays for allocations)."""
    from .trainer import TrainCallback, Trainer

    cfg = cfg.model_copy(deep=True)
    cfg.train.max_steps, cfg.train.max_steps_per_epoch = int(steps), int(steps)
    times: list[float] = []

    class Clock(TrainCallback):
        def __init__(self) -> None:
            self.t = time.perf_counter()

        def after_step(self, trainer: Any) -> None:
            now = time.perf_counter()
            times.append(now - self.t)
            self.t = now

    trainer = Trainer(cfg, model=copy.deepcopy(model), train_set=train_set, files=False, progress=False,
                      verbose=False, callbacks=[Clock()])
    trainer.train()
    return float(np.median(times[1:] if len(times) > 1 else times))


def train_recording(cfg: Any, train_set: Dataset, resume: bool, progress: bool,
                    stop_after_epoch: int | None = None) -> dict[str, Any]:
    """Train in ``cfg.out`` (checkpoint after every epoch of ``max_steps_per_epoch`` steps); returns the summary."""
    from .trainer import Trainer

    trainer = Trainer(cfg, resume=resume, progress=progress, train_set=train_set)
    return trainer.train(stop_after_epoch=stop_after_epoch)


# --- 8. held-out evaluation ---------------------------------------------------------------------------------
def evaluate_frames(predictors: dict[str, Callable[[dict[str, Any]], np.ndarray]], dataset: Any,
                    indices: Sequence[int], progress: bool = True, description: str = "held-out",
                    keep: Sequence[int] = ()) -> tuple[dict[str, dict[str, float]], dict[int, dict[str, np.ndarray]]]:
    """Metrics of each predictor (sample → depth at the sample's size) on ``indices`` (protocol ``none``, the
    reader's depth range, per-image means) plus ``median_ratio`` = median over frames of
    ``median(pred)/median(gt)``; the predictions of the frames in ``keep`` are returned for the report."""
    from ..metrics import MetricAccumulator
    from .progress import make_progress

    accs = {k: MetricAccumulator("none") for k in predictors}
    ratios: dict[str, list[float]] = {k: [] for k in predictors}
    kept: dict[int, dict[str, np.ndarray]] = {}
    with make_progress(progress) as bar:
        task = bar.add_task(description, total=len(indices))
        for i in indices:
            s = dataset[i]
            gt = np.asarray(s["depth"], dtype=np.float32)[0]
            valid = _valid(s)
            gt_eval = np.where(valid, gt, 0.0).astype(np.float32)
            if i in keep:
                kept[i] = {"image": s["image"].permute(1, 2, 0).numpy(), "gt": gt_eval}
            for k, fn in predictors.items():
                pred = fn(s)
                accs[k].update(pred, gt_eval, name=str(i))
                if valid.any():
                    ratios[k].append(float(np.median(pred[valid]) / np.median(gt[valid])))
                if i in keep:
                    kept[i][k] = pred
            bar.advance(task)
    out = {}
    for k, acc in accs.items():
        m = acc.compute()
        out[k] = {key: float(m[key]) for key in ("abs_rel", "sq_rel", "rmse", "rmse_log", "d1", "d2", "d3")}
        out[k]["median_ratio"] = float(np.median(ratios[k])) if ratios[k] else float("nan")
        out[k]["frames"] = int(m["count"])
    return out, kept


def flat_at_median(sample: dict[str, Any]) -> np.ndarray:
    """The flat baseline: every pixel at the frame's own ground-truth median (perfect scale, no structure)."""
    gt = np.asarray(sample["depth"], dtype=np.float32)[0]
    v = _valid(sample)
    return np.full(gt.shape, float(np.median(gt[v])) if v.any() else 1.0, dtype=np.float32)


# --- the plan (what a resume needs) ------------------------------------------------------------------------
@dataclass
class AdaptPlan:
    """Everything decided before training, written to ``OUT.run/plan.json`` so ``--resume`` repeats none of it."""

    recording: dict[str, Any]
    train_frames: list[int]
    held_out_frames: list[int]
    gap: int
    start: str
    probe: list[dict[str, Any]]
    scale: float
    canonical_focal: float | None
    recipe: dict[str, Any]
    budget_s: float
    seconds_per_step: float
    steps: int
    steps_per_epoch: int
    before: dict[str, dict[str, float]]
    seconds_before_training: float
    valid_fraction: float
    train_budget_s: float | None  # seconds of training (the schedule's length); None: ``steps`` fixed
    calibration_frames: list[int]  # training frames the final calibration measures the scale on

    def save(self, path: Path) -> None:
        write_json_atomic(path, asdict(self))

    @classmethod
    def load(cls, path: Path) -> AdaptPlan:
        try:
            return cls(**json.loads(path.read_text()))
        except (OSError, TypeError, json.JSONDecodeError) as err:
            raise AdaptError(f"{path}: cannot read the adapt plan ({err}); start again without --resume") from None


@dataclass
class AdaptResult:
    out: Path
    plan: AdaptPlan
    after: dict[str, float]
    seconds: float
    summary: dict[str, Any]
    final: dict[str, Any]  # the final calibration: scale, frames, their ratios before it, held-out before it


# --- 9. outputs ---------------------------------------------------------------------------------------------
def _tile(img: np.ndarray, text: str) -> np.ndarray:
    from .visualize import label_tile

    return label_tile(img, text)


def report_picture(kept: dict[int, dict[str, np.ndarray]], columns: Sequence[tuple[str, str]]) -> np.ndarray:
    """uint8 RGB rows, one per kept frame: RGB | ground truth | each (key, label) column | error of the last."""
    from .colormap import colorize
    from .visualize import error_map

    rows = []
    for i in sorted(kept):
        k = kept[i]
        gt = k["gt"]
        v = gt > 0
        lo, hi = (np.percentile(gt[v], [2, 98]) if v.any() else (0.0, 1.0))
        tiles = [_tile((np.clip(k["image"], 0, 1) * 255).round().astype(np.uint8), f"RGB (frame {i})"),
                 _tile(colorize(gt, "turbo", vmin=lo, vmax=hi), "ground truth")]
        tiles += [_tile(colorize(k[key], "turbo", vmin=lo, vmax=hi), label) for key, label in columns]
        tiles.append(_tile(error_map(k[columns[-1][0]], gt), f"|error|/gt {columns[-1][1]}"))
        rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


ROWS = (("flat", "flat at each frame's median (oracle scale, no structure)"),
        ("start", "start model as shipped"),
        ("calibrated", "start model × the recording's scale"),
        ("fine_tuned", "fine-tuned, before the final calibration"),
        ("adapted", "adapted (fine-tuned × the final scale)"))


def report_markdown(plan: AdaptPlan, after: dict[str, float], seconds: float, summary: dict[str, Any],
                    picture: str | None, final: dict[str, Any]) -> str:
    """``report.md``: the recording, the split, the choices, the held-out table and the picture."""
    rec = plan.recording
    metrics = {**plan.before, "fine_tuned": final["fine_tuned"], "adapted": after}
    ratios = [r for r in final["ratios"] if math.isfinite(r)]
    schedule = (f"{summary.get('steps', plan.steps)} steps of batch {plan.recipe['train.batch_size']} in "
                f"{float(summary.get('train_time_s') or 0.0):.0f} s of training (budget "
                f"{plan.train_budget_s:.0f} s of the command's {plan.budget_s / 60:.1f} min; "
                f"{plan.seconds_per_step:.2f} s per step measured at the start)" if plan.train_budget_s is not None
                else f"{summary.get('steps', plan.steps)} steps of batch {plan.recipe['train.batch_size']} (fixed)")
    lines = [
        "# rtdepth adapt report", "",
        f"Recording `{rec['root']}` (reader `{rec['kind']}`, {rec['frames']} frames, camera fx "
        f"{rec['camera']['fx']:.1f} px at {rec['camera']['size_hw'][1]}x{rec['camera']['size_hw'][0]}, "
        f"intrinsics from the {rec['camera']['source']}).",
        f"Training frames {plan.train_frames[0]}–{plan.train_frames[-1]} ({len(plan.train_frames)}), held out "
        f"{plan.held_out_frames[0]}–{plan.held_out_frames[-1]} ({len(plan.held_out_frames)}, the last part in "
        f"time, never trained on; a gap of {plan.gap} frames between them). Valid depth on training frames: "
        f"{100 * plan.valid_fraction:.0f} %.", "",
        "## Start model (probe on training frames)", "",
        "| candidate | abs_rel unscaled | recording scale s | abs_rel × s |", "|---|---:|---:|---:|",
        *[f"| `{p['name']}`{' (chosen)' if p['name'] == plan.start else ''} | {p['abs_rel']:.3f} | "
          f"{p['scale']:.3f} | {p['scaled_abs_rel']:.3f} |" for p in plan.probe],
        "", f"Scale calibration: outputs × {plan.scale:.4f} (canonical focal length now {plan.canonical_focal:.2f} "
            f"px at the network input).", "",
        "## Training", "",
        f"{schedule}, recipe: "
        + ", ".join(f"`{k}={v}`" for k, v in plan.recipe.items() if not k.startswith("train.num_workers")) + ".",
        f"Final calibration on {len(final['frames'])} training frames: the fine-tuned model's median ratio "
        f"pred/gt there was {float(np.median(ratios)) if ratios else float('nan'):.3f}; outputs × "
        f"{final['scale']:.4f} (folded into the saved model's canonical focal length).",
        f"Whole command: {seconds:.0f} s wall.", "",
        "## Held-out frames (unscaled, metres from the recording's sensor)", "",
        "| predictor | abs_rel | rmse (m) | δ1 | median ratio pred/gt |", "|---|---:|---:|---:|---:|",
    ]
    for key, label in ROWS:
        if key in metrics:
            m = metrics[key]
            lines.append(f"| {label} | {m['abs_rel']:.3f} | {m['rmse']:.3f} | {m['d1']:.3f} | "
                         f"{m['median_ratio']:.3f} |")
    if picture:
        lines += ["", f"![held-out frames: RGB, ground truth, start, adapted, error]({picture})"]
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, model: Any, plan: AdaptPlan, after: dict[str, float], seconds: float,
                  summary: dict[str, Any], kept: dict[int, dict[str, np.ndarray]], final: dict[str, Any]) -> None:
    """``OUT/`` = the model folder, ``adapt.json``, ``report.md`` and ``report.png``."""
    import cv2

    model.save_pretrained(out)
    record = {"recording": plan.recording, "train_frames": [plan.train_frames[0], plan.train_frames[-1]],
              "held_out_frames": [plan.held_out_frames[0], plan.held_out_frames[-1]], "gap": plan.gap,
              "start": plan.start, "probe": plan.probe, "scale": plan.scale,
              "canonical_focal": plan.canonical_focal, "recipe": plan.recipe, "steps": summary.get("steps"),
              "seconds_per_step": plan.seconds_per_step, "train_seconds": summary.get("train_time_s"),
              "train_budget_s": plan.train_budget_s, "seconds": seconds, "budget_s": plan.budget_s,
              "final_calibration": {k: final[k] for k in ("scale", "frames", "ratios")},
              "held_out": {**plan.before, "fine_tuned": final["fine_tuned"], "adapted": after},
              "run": str(run_dir_of(out))}
    write_json_atomic(out / "adapt.json", record)
    picture = None
    if kept:
        img = report_picture(kept, [("start", "start"), ("adapted", "adapted")])
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if ok:
            write_bytes_atomic(out / "report.png", buf.tobytes())
            picture = "report.png"
    write_bytes_atomic(out / "report.md", report_markdown(plan, after, seconds, summary, picture, final).encode("utf-8"))


def run_dir_of(out: Path) -> Path:
    return out.parent / (out.name + RUN_SUFFIX)


# --- the whole command -------------------------------------------------------------------------------------
def adapt(recording: str | Path, out: str | Path, *, kind: str | None = None, camera: Camera | None = None,
          depth_scale: float | None = None, minutes: float = 10.0, start: str | None = None,
          held_out: float = 0.25, gap: int = 5, resume: bool = False, progress: bool = True,
          max_steps: int | None = None, candidates: Sequence[str] = CANDIDATES,
          recipe: dict[str, Any] | None = None, checkpoint_steps: int | None = None,
          stop_after_epoch: int | None = None, log: Callable[[str], None] = print) -> AdaptResult | None:
    """Adapt a model to ``recording``'s camera and write ``out`` (see the module docstring).

    ``minutes`` is the whole command's wall-clock budget; ``max_steps`` fixes the step count instead (tests);
    ``recipe`` replaces :data:`RECIPE`; ``checkpoint_steps`` fixes the steps between checkpoints (default:
    about :data:`SECONDS_PER_CHECKPOINT` seconds of steps).
    ``stop_after_epoch`` stops after that many checkpointed epochs, as an interruption would (returns None).
    """
    t_start = time.perf_counter()
    out = Path(out)
    run_dir = run_dir_of(out)
    plan_path = run_dir / PLAN_NAME
    if resume:
        if not plan_path.is_file():
            raise AdaptError(f"--resume: {plan_path} not found (no interrupted adapt run for --out {out})")
        plan = AdaptPlan.load(plan_path)
        rec = open_recording(plan.recording["root"], plan.recording["kind"], camera=_plan_camera(plan),
                             options=plan.recording["options"])
        from .config import load_config

        cfg = load_config(run_dir / "config.yaml")
        log(f"resuming {run_dir} (" + (f"{plan.steps} steps planned)" if plan.train_budget_s is None else
                                       f"{plan.train_budget_s:.0f} s of training planned)"))
        t_before = plan.seconds_before_training
    else:
        if (out / "adapt.json").is_file() or (run_dir / "checkpoint.pt").is_file():
            raise AdaptError(f"{out} already holds an adapted model or a run ({run_dir}); pass --resume to "
                             f"continue it or choose another --out")
        if minutes <= 0:
            raise AdaptError(f"--minutes must be positive, got {minutes}")
        rec = open_recording(recording, kind, camera=camera, depth_scale=depth_scale)
        train_idx, test_idx = time_split(len(rec), held_out, gap)
        valid_fraction = check_depth(rec.dataset, train_idx, rec.root)
        log(f"{rec.root}: {len(rec)} frames ({rec.kind}), fx {rec.fx:.1f} px at {rec.size[1]}x{rec.size[0]}; "
            f"training {train_idx[0]}–{train_idx[-1]}, held out {test_idx[0]}–{test_idx[-1]}")
        names = [start] if start else [c for c in candidates if not trained_on(c, rec.root)]
        for c in [] if start else [c for c in candidates if c not in names]:
            log(f"{c} was trained on this recording ({rec.root}): not probed (its probe would not be zero-shot)")
        if not names:
            raise AdaptError(f"every candidate start model was trained on {rec.root}; pass --start MODEL")
        probe = probe_models(names, rec.dataset,
                             _spread(train_idx, PROBE_FRAMES), progress)
        best = probe[0]
        log("probe (training frames): " + ", ".join(f"{p.name} {p.abs_rel:.3f} (×{p.scale:.2f}: "
                                                     f"{p.scaled_abs_rel:.3f})" for p in probe)
            + f" -> start from {best.name}")
        from ..models import load_model

        shipped = load_model(best.name)
        model = load_model(best.name)
        scale = best.scale
        f_c = calibrate_scale(model, scale, input_focal(rec.fx, rec.size[1], model.input_size[1]))
        run_dir.mkdir(parents=True, exist_ok=True)
        start_folder = model.save_pretrained(run_dir / "start")
        t_eval = time.perf_counter()
        before, _ = evaluate_frames({"flat": flat_at_median, **_and_scaled(shipped, "start", "calibrated", scale)},
                                    rec.dataset, test_idx, progress, "held-out (before)")
        seconds_per_frame = (time.perf_counter() - t_eval) / len(test_idx)  # a read and a forward pass
        calib_idx = _spread(train_idx, CALIBRATION_FRAMES)
        the_recipe = dict(RECIPE if recipe is None else recipe)
        train_set = Subset(rec.dataset, train_idx)
        cfg = run_config(start_folder, run_dir, rec, 1, 1, the_recipe)
        sps = time_steps(cfg, model, train_set)
        elapsed = time.perf_counter() - t_start
        # reserve: the final calibration and the held-out evaluation (a read and a forward pass per frame, as
        # measured, with a quarter more for a change of load), the outputs, and the checkpoints the training
        # clock does not count (2 % of it)
        reserve = 1.25 * seconds_per_frame * (len(test_idx) + len(calib_idx) + 3) + 10.0
        if max_steps is not None:
            steps, train_budget = int(max_steps), None
        else:
            train_budget = max(sps, 0.98 * (60.0 * minutes - elapsed - reserve))
            steps = plan_steps(train_budget, 0.0, sps, 0.0)
        per_epoch = (int(checkpoint_steps) if checkpoint_steps is not None
                     else max(1, min(steps, int(SECONDS_PER_CHECKPOINT // sps) or 1)))
        cap = steps if train_budget is None else STEP_CAP_FACTOR * steps
        cfg = run_config(start_folder, run_dir, rec, cap, per_epoch, the_recipe, max_time_s=train_budget)
        plan = AdaptPlan(recording=rec.describe(), train_frames=train_idx, held_out_frames=test_idx, gap=gap,
                         start=best.name, probe=[asdict(p) for p in probe], scale=scale, canonical_focal=f_c,
                         recipe=the_recipe, budget_s=60.0 * minutes, seconds_per_step=sps, steps=steps,
                         steps_per_epoch=per_epoch, before=before, seconds_before_training=elapsed,
                         valid_fraction=valid_fraction, train_budget_s=train_budget, calibration_frames=calib_idx)
        plan.save(plan_path)
        log(f"{sps:.2f} s per step -> " + (f"{steps} steps" if train_budget is None else
                                            f"{train_budget:.0f} s of training (~{steps} steps at that rate)")
            + f" of batch {cfg.train.batch_size} (checkpoint every {per_epoch}); run folder {run_dir}")
        t_before = elapsed
    train_set = Subset(rec.dataset, plan.train_frames)
    resume = resume and (run_dir / "checkpoint.pt").is_file()  # interrupted before the first checkpoint: start it
    try:
        summary = train_recording(cfg, train_set, resume=resume, progress=progress, stop_after_epoch=stop_after_epoch)
    except KeyboardInterrupt:
        log(f"interrupted: the last checkpoint is in {run_dir}; continue with rtdepth adapt "
            f"{plan.recording['root']} --out {out} --resume")
        raise
    if not summary["finished"]:
        log(f"stopped after {summary['steps']} steps ({summary['train_time_s']:.0f} s of training); continue "
            f"with --resume")
        return None
    from ..models import load_model

    adapted = load_model(run_dir / "model")
    t_after = time.perf_counter()
    final_scale, train_ratios = training_scale(adapted, rec.dataset, plan.calibration_frames, progress)
    calibrate_scale(adapted, final_scale, input_focal(plan.recording["camera"]["fx"],
                                                      plan.recording["camera"]["size_hw"][1], adapted.input_size[1]))
    keep = _spread(plan.held_out_frames, 3)
    after, kept = evaluate_frames(_and_scaled(adapted, "adapted", "fine_tuned", 1.0 / final_scale), rec.dataset, plan.held_out_frames,
                                  progress, "held-out (after)", keep=keep)
    shipped = load_model(plan.start)
    for i in kept:  # the start model's view of the pictured frames
        kept[i]["start"] = _predict(shipped, rec.dataset[i])
    seconds = t_before + float(summary.get("train_time_s") or 0.0) + (time.perf_counter() - t_after)
    final = {"scale": final_scale, "frames": plan.calibration_frames, "ratios": train_ratios,
             "fine_tuned": after["fine_tuned"]}
    write_outputs(out, adapted, plan, after["adapted"], seconds, summary, kept, final)
    return AdaptResult(out, plan, after["adapted"], seconds, summary, final)


def _and_scaled(model: Any, name: str, scaled: str, factor: float) -> dict[str, Callable[[dict[str, Any]], np.ndarray]]:
    """Predictors ``name`` (``model``) and ``scaled`` (its output × ``factor``, which is what a calibration by
    ``factor`` predicts, exactly) for :func:`evaluate_frames`, with one forward pass per frame (it calls them in
    this order)."""
    last: dict[str, np.ndarray] = {}

    def first(sample: dict[str, Any]) -> np.ndarray:
        last["depth"] = _predict(model, sample)
        return last["depth"]

    return {name: first, scaled: lambda sample: factor * last["depth"]}


def _plan_camera(plan: AdaptPlan) -> Camera | None:
    cam = plan.recording["camera"]
    if cam["source"] != "options" or plan.recording["kind"] == "frames":
        return None
    fx, fy, cx, cy = cam["K"]  # the recording was opened with --fx …
    return make_camera(fx=fx, fy=fy, cx=cx, cy=cy)
