"""Training configuration: small pydantic models, YAML files and dotted command-line overrides.

A run is described by one :class:`RunConfig` with the sections ``model``, ``data``, ``loss``, ``optim``,
``sched``, ``train``, ``eval`` and ``out``. Every section forbids unknown keys, so a typo is an error that
names the key (``train.lr: extra inputs are not permitted``), and so is an ill-typed value
(``train.epochs: input should be a valid integer``). Defaults are SPEED's recipe (Adam + AMSGrad,
lr 1e-4, β = (0.9, 0.999), batch 16, 25 epochs, 192×256 input).

Overrides are ``dotted.key=value`` strings; the value is parsed as YAML (``3`` → int, ``[a, b]`` → list,
``null`` → None, ``/x`` → string). ``load_config(path, overrides)`` reads a file first; without one it starts
from the defaults:

>>> cfg = load_config(None, ["train.epochs=3", "model.name=fastdepth", "optim.lr=3e-4"])
>>> cfg.train.epochs, cfg.model.name, cfg.optim.lr, cfg.train.batch_size
(3, 'fastdepth', 0.0003, 16)
>>> load_config(None, ["train.epochz=3"])
Traceback (most recent call last):
    ...
rtdepth.config.ConfigError: config: train.epochz: extra inputs are not permitted
"""

from __future__ import annotations

import os
from typing import Annotated, Any, Literal, Sequence

from pydantic import AfterValidator, Field, field_validator, model_validator

from ..config import (ConfigError, Section, apply_overrides, config_to_dict, parse_override, read_yaml, save_yaml,
                      validate)
from ..utils import parse_size

__all__ = ["ConfigError", "DataConfig", "EvalConfig", "LossConfig", "MixConfig", "ModelConfig", "OptimConfig", "RunConfig",
           "SchedConfig", "SizeText", "SyntheticConfig", "TrainConfig", "apply_overrides", "config_to_dict",
           "load_config", "parse_override", "read_yaml", "save_config", "validate_config"]


#: validation metrics for which a larger value is better (``train.best_mode`` must be ``max``)
HIGHER_IS_BETTER = ("d1", "d2", "d3", "fg_d1", "edge_acc")


def _check_size(value: str) -> str:
    parse_size(value)  # raises ValueError with the offending text
    return value


#: an image size ``WxH`` such as ``256x192``, checked when the config is validated
SizeText = Annotated[str, AfterValidator(_check_size)]


class ModelConfig(Section):
    """``create_model(name, **options)``, optionally starting from a trained model.

    ``init``: a model folder or a run folder to fine-tune (``rtdepth.engine.finetune``): ``name`` defaults to
    the source's, ``options`` are the source's with these on top; the output range must stay the source's.
    ``init_depth`` (without ``init``): the head's bias starts so that the network outputs the training set's
    median depth (``data``), the range's median (``range``) or this many metres. ``init_encoder`` (without
    ``init``): copy a FastDepth's MobileNet encoder in where the shapes allow (:mod:`rtdepth.models.transfer`).
    """

    name: str = "speed"
    options: dict[str, Any] = Field(default_factory=dict)
    init: str | None = None
    init_depth: Literal["data", "range"] | float = "data"
    # a FastDepth (shipped name, model or run folder) whose MobileNet encoder starts this model's where the
    # shapes allow (rtdepth.models.transfer; the report lands in metrics.json); not with ``init``
    init_encoder: str | None = None

    @field_validator("init_depth")
    @classmethod
    def _init_depth(cls, v: Any) -> Any:
        if isinstance(v, float) and not v > 0:
            raise ValueError(f"must be data, range or a positive depth in metres, got {v}")
        return v

    @model_validator(mode="after")
    def _one_start(self) -> "ModelConfig":
        if self.init is not None and self.init_encoder is not None:
            raise ValueError("give model.init (the whole model) or model.init_encoder (its encoder), not both")
        return self


class SyntheticConfig(Section):
    """Arguments of ``rtdepth.data.synthetic.render_dataset`` used when ``data.root`` does not exist."""

    scene: Literal["indoor", "outdoor"] = "indoor"
    sequences: int = Field(1, ge=1)
    frames: int = Field(8, ge=1)
    size: SizeText = "256x192"
    seed: int = 0
    split: Literal["train", "val", "test"] | None = None  # None: split by sequence (train / val / test)
    world: Literal["basic", "rich"] = "basic"  # rich: varied fields of view and camera effects
    # rich only: keep just these of its changes (fov, photos, blur, vignette, exposure, noise, tone, jpeg); None: all
    rich_parts: list[str] | None = None
    # indoor only: the same rooms with plain floors and the camera pitched 25-45 deg down (docs/REAL.md)
    floor_views: bool = False


class MixConfig(Section):
    """One more training source mixed into ``data``'s training split (``data.mix``).

    ``load_dataset(kind, root, split, **options)``, rendered from ``synthetic`` when ``root`` does not exist,
    augmented with ``data.augment`` and fitted to ``data.size`` like the main split; ``repeat`` lists it that
    many times in each epoch (oversampling a small source). Validation stays on ``data.val_split`` only.
    """

    kind: str = "folder"
    root: str
    split: str | None = "train"
    options: dict[str, Any] = Field(default_factory=dict)
    synthetic: SyntheticConfig | None = None
    repeat: int = Field(1, ge=1)
    # false: this source's depth is not used; its frames are learned from train.teacher alone (RGB without GT)
    ground_truth: bool = True


class DataConfig(Section):
    """Which dataset, which splits, how samples are brought to the training size, and augmentation.

    ``size`` (WxH) is the training input size; ``None`` means the model's native ``input_size``.
    ``fit="resize"`` resizes every training sample to it (bilinear image, nearest depth/instances, K scaled);
    ``fit="crop"`` takes a random crop of it (the papers' random crops), seeded by (seed, epoch, index).
    ``augment`` is a recipe such as ``ori+flip+mask+cutflip`` (``rtdepth.data.augment``), ``augment_options``
    the technique parameters (``rotate_degrees``, ``brightness_range``, …), ``options`` the reader's options.
    Validation images are resized to the model's input by :func:`rtdepth.engine.evaluate`, as at test time.
    ``mix`` lists more training sources (:class:`MixConfig`), e.g. synthetic frames beside real ones.
    """

    kind: str = "folder"
    root: str = "data/synth_indoor"
    train_split: str | None = "train"
    val_split: str | None = "val"
    size: SizeText | None = None
    fit: Literal["resize", "crop"] = "resize"
    augment: str | None = None
    augment_mode: Literal["random", "expand"] = "random"
    augment_p: float = Field(0.5, ge=0.0, le=1.0)
    augment_options: dict[str, Any] = Field(default_factory=dict)
    options: dict[str, Any] = Field(default_factory=dict)
    synthetic: SyntheticConfig | None = None
    mix: list[MixConfig] = Field(default_factory=list)


class LossConfig(Section):
    """``create_loss(name, **options)``."""

    name: str = "speed"
    options: dict[str, Any] = Field(default_factory=dict)


class OptimConfig(Section):
    name: Literal["adam", "adamw", "sgd"] = "adam"
    lr: float = Field(1e-4, gt=0.0)
    weight_decay: float = Field(0.0, ge=0.0)
    amsgrad: bool = True
    betas: tuple[float, float] = (0.9, 0.999)
    momentum: float = Field(0.9, ge=0.0)
    nesterov: bool = False
    encoder_lr_mult: float = Field(1.0, gt=0.0)  # lr of model.encoder = lr × this (fine-tuning a pretrained encoder)


class SchedConfig(Section):
    """Learning-rate schedule, stepped once per optimisation step.

    - ``onecycle``: warm-up from lr/div_factor to lr over ``pct_start`` of the steps, then cosine annealing
      to lr/(div_factor·final_div_factor) (torch's OneCycleLR; EMTNet: 25 and 4 → max_lr/100).
    - ``cosine``: cosine from lr to ``min_lr`` over all steps.
    - ``step``: lr·gamma^⌊epoch/step_epochs⌋.
    - ``poly``: lr·(1 − t/T)^power (+ min_lr).
    """

    name: Literal["none", "onecycle", "cosine", "step", "poly"] = "none"
    pct_start: float = Field(0.3, gt=0.0, lt=1.0)
    div_factor: float = Field(25.0, gt=0.0)
    final_div_factor: float = Field(1e4, gt=0.0)
    anneal: Literal["cos", "linear"] = "cos"
    min_lr: float = Field(0.0, ge=0.0)
    step_epochs: int = Field(10, ge=1)
    gamma: float = Field(0.1, gt=0.0)
    power: float = Field(0.9, gt=0.0)


class TrainConfig(Section):
    epochs: int = Field(25, ge=1)
    batch_size: int = Field(16, ge=1)  # global: divided across DDP processes
    num_workers: int = Field(2, ge=0)
    grad_clip: float | None = Field(None, gt=0.0)
    amp: bool = True  # mixed precision on CUDA (autocast + GradScaler for float16)
    amp_dtype: Literal["float16", "bfloat16"] = "float16"
    cpu_bf16: bool = False  # bfloat16 autocast on CPU (AMX / AVX-512 bf16)
    channels_last: bool = False  # NHWC memory format for the model and the input batches
    seed: int = 0
    val_every: int = Field(1, ge=1)
    val_at_start: bool | None = None  # validate before the first step (epoch 0); None: when model.init is set
    best_metric: str = "abs_rel"
    best_mode: Literal["min", "max"] = "min"
    log_every: int = Field(10, ge=1)
    device: str = "auto"
    max_steps_per_epoch: int | None = Field(None, ge=1)
    max_steps: int | None = Field(None, ge=1)  # stop after this many steps; epochs = ceil(max_steps / per epoch)
    # a budget in seconds of training (data + compute, summed over resumed sessions): no step starts that would end
    # beyond it (the last step's time predicts the next), and cosine/poly decay over the fraction of it spent
    max_time_s: float | None = Field(None, gt=0.0)
    tensorboard: bool = True
    save_last: bool = True
    drop_last: bool = True
    freeze_bn: bool = False  # BatchNorm layers keep their running statistics (eval mode) while training
    # exponential moving average of the weights (and BatchNorm statistics): validate, select and save the average
    # θ̄ ← β_t θ̄ + (1 − β_t) θ after every step, β_t = min(ema, (1 + t) / (10 + t)); None: off
    ema: float | None = Field(None, gt=0.0, lt=1.0)
    find_unused_parameters: bool = False  # DDP: set for models with parameters unused in some steps
    # distillation (rtdepth.engine.distill): a depth model (shipped name, model or run folder) labels every training
    # batch through the predict contract with each sample's K; loss = w·L(pred, teacher) + (1 − w)·L(pred, GT)
    teacher: str | None = None
    teacher_weight: float = Field(0.5, ge=0.0, le=1.0)

    @field_validator("device")
    @classmethod
    def _device(cls, v: str) -> str:
        if v != "auto" and not (v == "cpu" or v == "cuda" or v.startswith("cuda:") or v == "mps"):
            raise ValueError(f"device must be auto, cpu, cuda, cuda:N or mps, got {v!r}")
        return v


class EvalConfig(Section):
    protocol: Literal["none", "nyu", "kitti_eigen", "kitti_kb"] = "none"
    align: Literal["median", "lstsq", "scale_shift"] | None = None
    structure: bool = False
    batch_size: int | None = Field(None, ge=1)
    min_depth: float | None = Field(None, gt=0.0)
    max_depth: float | None = Field(None, gt=0.0)


class RunConfig(Section):
    model: ModelConfig = Field(default_factory=ModelConfig)
    data: DataConfig = Field(default_factory=DataConfig)
    loss: LossConfig = Field(default_factory=LossConfig)
    optim: OptimConfig = Field(default_factory=OptimConfig)
    sched: SchedConfig = Field(default_factory=SchedConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    out: str = "runs/run"

    @model_validator(mode="after")
    def _best_metric_direction(self) -> "RunConfig":
        # δ accuracies and the edge F1 are "higher is better"; a config asking to minimise them is almost surely
        # a mistake (dbe_acc / dbe_comp are distances in pixels: lower is better, like the errors)
        m = self.train.best_metric
        if m in HIGHER_IS_BETTER and self.train.best_mode == "min":
            raise ValueError(f"train.best_mode: {m} is higher-is-better; set train.best_mode=max")
        no_gt = [i for i, mix in enumerate(self.data.mix) if not mix.ground_truth]
        if no_gt and self.train.teacher is None:
            raise ValueError(f"data.mix[{no_gt[0]}].ground_truth: false needs train.teacher (a source without ground "
                             f"truth is learned from the teacher's depth only)")
        return self


# --- validation and files ----------------------------------------------------------------------------
def validate_config(data: dict[str, Any], source: str = "config") -> RunConfig:
    """Validate a plain dict into a :class:`RunConfig`; errors name ``source`` and each offending key."""
    return validate(RunConfig, data, source)


def load_config(path: str | os.PathLike | None, overrides: Sequence[str] = ()) -> RunConfig:
    """Read a YAML config (or start from the defaults when ``path`` is None), apply overrides, validate."""
    data = read_yaml(path) if path is not None else {}
    data = apply_overrides(data, overrides)
    return validate_config(data, source=str(path) if path is not None else "config")


def save_config(cfg: RunConfig, path: str | os.PathLike) -> None:
    """Write the resolved config as YAML, atomically."""
    save_yaml(cfg, path)
