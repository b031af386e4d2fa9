"""Training configuration: small pydantic models, YAML files and dotted command-line overrides.

A run is described by one :class:`RunConfig` with the sections ``model``, ``data``, ``loss``, ``optim``,
``sched``, ``train``, ``eval`` and ``out``. Every section forbids unknown keys, so a typo is an error that
names the key (``train.lr: extra inputs are not permitted``), and so is an ill-typed value
(``train.epochs: input should be a valid integer``). Defaults are SPEED's recipe (Adam + AMSGrad,
lr 1e-4, β = (0.9, 0.999), batch 16, 25 epochs, 192×256 input).

Overrides are ``dotted.key=value`` strings; the value is parsed as YAML (``3`` → int, ``[a, b]`` → list,
``null`` → None, ``/x`` → string)::

    cfg = load_config("configs/speed_synth.yaml", ["train.epochs=3", "model.name=fastdepth"])
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Literal, Sequence

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..utils import parse_size, write_bytes_atomic


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-4`` as a float (YAML 1.2; PyYAML's 1.1 rules need ``1.0e-4``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*\.?[0-9_]*|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


#: validation metrics for which a larger value is better (``train.best_mode`` must be ``max``)
HIGHER_IS_BETTER = ("d1", "d2", "d3", "fg_d1", "edge_acc")


class ConfigError(ValueError):
    """A configuration file or override is malformed; the message names the file and the key."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


def _check_size(value: str | None) -> str | None:
    if value is not None:
        parse_size(value)  # raises ValueError with the offending text
    return value


class ModelConfig(_Section):
    """``create_model(name, **options)``, optionally starting from a trained model.

    ``init``: a model folder or a run folder to fine-tune (``rtdepth.engine.finetune``): ``name`` defaults to
    the source's, ``options`` are the source's with these on top; the output range must stay the source's.
    ``init_depth`` (without ``init``): the head's bias starts so that the network outputs the training set's
    median depth (``data``), the range's median (``range``) or this many metres.
    """

    name: str = "speed"
    options: dict[str, Any] = Field(default_factory=dict)
    init: str | None = None
    init_depth: Literal["data", "range"] | float = "data"

    @field_validator("init_depth")
    @classmethod
    def _init_depth(cls, v: Any) -> Any:
        if isinstance(v, float) and not v > 0:
            raise ValueError(f"must be data, range or a positive depth in metres, got {v}")
        return v


class SyntheticConfig(_Section):
    """Arguments of ``rtdepth.data.synthetic.render_dataset`` used when ``data.root`` does not exist."""

    scene: Literal["indoor", "outdoor"] = "indoor"
    sequences: int = Field(1, ge=1)
    frames: int = Field(8, ge=1)
    size: str = "256x192"
    seed: int = 0
    split: Literal["train", "val", "test"] | None = None  # None: split by sequence (train / val / test)

    @field_validator("size")
    @classmethod
    def _size(cls, v: str) -> str:
        return _check_size(v)


class DataConfig(_Section):
    """Which dataset, which splits, how samples are brought to the training size, and augmentation.

    ``size`` (WxH) is the training input size; ``None`` means the model's native ``input_size``.
    ``fit="resize"`` resizes every training sample to it (bilinear image, nearest depth/instances, K scaled);
    ``fit="crop"`` takes a random crop of it (the papers' random crops), seeded by (seed, epoch, index).
    ``augment`` is a recipe such as ``ori+flip+mask+cutflip`` (``rtdepth.data.augment``), ``augment_options``
    the technique parameters (``rotate_degrees``, ``brightness_range``, …), ``options`` the reader's options.
    Validation images are resized to the model's input by :func:`rtdepth.engine.evaluate`, as at test time.
    """

    kind: str = "folder"
    root: str = "data/synth_indoor"
    train_split: str | None = "train"
    val_split: str | None = "val"
    size: str | None = None
    fit: Literal["resize", "crop"] = "resize"
    augment: str | None = None
    augment_mode: Literal["random", "expand"] = "random"
    augment_p: float = Field(0.5, ge=0.0, le=1.0)
    augment_options: dict[str, Any] = Field(default_factory=dict)
    options: dict[str, Any] = Field(default_factory=dict)
    synthetic: SyntheticConfig | None = None

    @field_validator("size")
    @classmethod
    def _size(cls, v: str | None) -> str | None:
        return _check_size(v)


class LossConfig(_Section):
    """``create_loss(name, **options)``."""

    name: str = "speed"
    options: dict[str, Any] = Field(default_factory=dict)


class OptimConfig(_Section):
    name: Literal["adam", "adamw", "sgd"] = "adam"
    lr: float = Field(1e-4, gt=0.0)
    weight_decay: float = Field(0.0, ge=0.0)
    amsgrad: bool = True
    betas: tuple[float, float] = (0.9, 0.999)
    momentum: float = Field(0.9, ge=0.0)
    nesterov: bool = False


class SchedConfig(_Section):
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


class TrainConfig(_Section):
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
    tensorboard: bool = True
    save_last: bool = True
    drop_last: bool = True
    find_unused_parameters: bool = False  # DDP: set for models with parameters unused in some steps

    @field_validator("device")
    @classmethod
    def _device(cls, v: str) -> str:
        if v != "auto" and not (v == "cpu" or v == "cuda" or v.startswith("cuda:") or v == "mps"):
            raise ValueError(f"device must be auto, cpu, cuda, cuda:N or mps, got {v!r}")
        return v


class EvalConfig(_Section):
    protocol: Literal["none", "nyu", "kitti_eigen", "kitti_kb"] = "none"
    align: Literal["median", "lstsq", "scale_shift"] | None = None
    structure: bool = False
    batch_size: int | None = Field(None, ge=1)
    min_depth: float | None = Field(None, gt=0.0)
    max_depth: float | None = Field(None, gt=0.0)


class RunConfig(_Section):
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
        return self


# --- errors ------------------------------------------------------------------------------------------
def _format_errors(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        msg = msg[0].lower() + msg[1:] if msg else msg
        lines.append(f"{key}: {msg}")
    return "; ".join(lines)


def validate_config(data: dict[str, Any], source: str = "config") -> RunConfig:
    """Validate a plain dict into a :class:`RunConfig`; errors name ``source`` and each offending key."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return RunConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(f"{source}: {_format_errors(err)}") from None


# --- overrides ---------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[list[str], Any]:
    """``"train.lr=3e-4"`` → ``(["train", "lr"], 0.0003)``; the value is parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} is not of the form dotted.key=value")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(p.strip() for p in parts):
        raise ConfigError(f"override {text!r}: empty key component in {key!r}")
    try:
        value = yaml.load(raw, Loader=_Loader) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({err})") from None
    return [p.strip() for p in parts], value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``dotted.key=value`` override applied (creating sub-mappings)."""
    import copy

    out = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for i, p in enumerate(parts[:-1]):
            child = node.get(p)
            if child is None:
                child = node[p] = {}
            elif not isinstance(child, dict):
                where = ".".join(parts[: i + 1])
                raise ConfigError(f"override {text!r}: {where} is a value ({child!r}), not a section")
            node = child
        node[parts[-1]] = value
    return out


# --- files -------------------------------------------------------------------------------------------
def read_yaml(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    return {} if data is None else data


def load_config(path: str | os.PathLike | None, overrides: Sequence[str] = ()) -> RunConfig:
    """Read a YAML config (or start from the defaults when ``path`` is None), apply overrides, validate."""
    data = read_yaml(path) if path is not None else {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    data = apply_overrides(data, overrides)
    return validate_config(data, source=str(path) if path is not None else "config")


def config_to_dict(cfg: RunConfig) -> dict[str, Any]:
    """The resolved config as plain Python (tuples as lists), ready for YAML or JSON."""
    return cfg.model_dump(mode="json")


def save_config(cfg: RunConfig, path: str | os.PathLike) -> None:
    """Write the resolved config as YAML, atomically."""
    text = yaml.safe_dump(config_to_dict(cfg), sort_keys=False, default_flow_style=None)
    write_bytes_atomic(path, text.encode())
