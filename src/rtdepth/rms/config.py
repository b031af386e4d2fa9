"""The RMS search configuration: a validated pydantic model, YAML files, presets and dotted overrides.

A search is described by one :class:`SearchConfig`; every section forbids unknown keys, so a typo is an error
that names the key (``budgets.gama: extra inputs are not permitted``). A YAML file may start from a packaged
preset (``preset: quick``, see :mod:`rtdepth.rms.presets`): the file's keys are merged over the preset's
(mappings recursively, lists and values replaced), then ``dotted.key=value`` overrides are applied, then the
result is validated:

>>> cfg = load_search_config(preset="quick", overrides=["budgets.gamma=0.2", "executor.kind=process"])
>>> cfg.budgets.gamma, cfg.executor.kind
(0.2, 'process')

The fields follow the paper's notation (§5.2, Table 2): ``candidates`` are the base models B, ``recipes`` the
datasets D (augmentation recipes such as ``ori+flip+mask+cutflip``), ``losses`` the loss functions L,
``schemes`` the compression schemes Q, ``budgets.gamma`` the REL threshold γ and ``budgets.tau_ms`` the latency
threshold τ; ``budgets.size_mb`` adds an optional cap on the artifact's size in step 3.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

from pydantic import Field, ValidationError, field_validator, model_validator

from ..config import (ConfigError, Section, apply_overrides, config_to_dict, deep_merge, format_errors, read_yaml,
                      validate)
from ..engine.config import OptimConfig, SchedConfig, SizeText, SyntheticConfig
from .trials import canonical_json

__all__ = [
    "BudgetConfig",
    "CandidateConfig",
    "ConfigError",
    "EvalSpec",
    "ExecutorConfig",
    "LossSpec",
    "SearchConfig",
    "SearchDataConfig",
    "TargetConfig",
    "TrainingConfig",
    "check_scheme",
    "config_to_dict",
    "list_presets",
    "load_search_config",
    "preset_dict",
    "validate_search_config",
]

PRESET_DIR = Path(__file__).with_name("presets")


def check_scheme(text: str) -> str:
    """Parse a compression scheme with :func:`rtdepth.deploy.compress.parse_scheme` (``fp32``, ``fp16``,
    ``int8[:method]``, ``prune:R``, ``sprune:R`` and ``+`` combinations such as ``prune:0.1+fp16``) and return
    its canonical text, so that two spellings of one scheme are one trial."""
    from ..deploy.compress import format_scheme, parse_scheme

    return format_scheme(parse_scheme(text))


class CandidateConfig(Section):
    """A base model B: ``create_model(name, **options)``, optionally starting from ``pretrained`` weights.

    ``train: false`` evaluates the model as it is (a foundation expert, or weights trained elsewhere), with
    ``align`` for relative-depth models (``median``/``lstsq``/``scale_shift``); such a candidate, if chosen as
    B*, is not retrained in step 2. ``pretrained`` is a model folder or a training run folder; with
    ``train: true`` training starts from its weights. ``label`` names the candidate in tables (default: name).
    """

    name: str
    options: dict[str, Any] = Field(default_factory=dict)
    pretrained: str | None = None
    train: bool = True
    align: Literal["median", "lstsq", "scale_shift"] | None = None
    label: str | None = None

    @field_validator("name")
    @classmethod
    def _registered(cls, v: str) -> str:
        from ..models import list_models

        known = list_models()
        if v not in known:
            import difflib

            close = difflib.get_close_matches(v, known, n=3)
            hint = f"; did you mean {close}?" if close else ""
            raise ValueError(f"unknown model {v!r}{hint} (registered: {known})")
        return v

    @model_validator(mode="after")
    def _align_needs_eval(self) -> "CandidateConfig":
        if self.align is not None and self.train:
            raise ValueError(f"candidate {self.name!r}: align={self.align!r} is for models evaluated without "
                             f"training (train: false); a trained model predicts metres")
        return self

    @property
    def display(self) -> str:
        return self.label or self.name


class SearchDataConfig(Section):
    """The data every trial trains and validates on.

    ``root: null`` means ``OUT/data``, rendered from ``synthetic`` (``rtdepth.data.synthetic.render_dataset``)
    when it does not exist; a ``root`` that does not exist is rendered too when ``synthetic`` is given.
    ``size`` (WxH) is the training input size (``null``: each model's native size), ``fit`` how samples are
    brought to it; ``augment_options`` are the technique parameters of the recipes (``rotate_degrees``, …).
    """

    kind: str = "folder"
    root: str | None = None
    train_split: str = "train"
    val_split: str = "val"
    size: SizeText | None = None
    fit: Literal["resize", "crop"] = "resize"
    options: dict[str, Any] = Field(default_factory=dict)
    augment_options: dict[str, Any] = Field(default_factory=dict)
    synthetic: SyntheticConfig | None = None

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: str) -> str:
        from ..data.readers import DATASET_KINDS

        if v not in DATASET_KINDS:
            raise ValueError(f"unknown dataset kind {v!r}; choose one of {sorted(DATASET_KINDS)}")
        return v

    @model_validator(mode="after")
    def _root_or_synthetic(self) -> "SearchDataConfig":
        if self.root is None and self.synthetic is None:
            raise ValueError("give data.root (an existing dataset) or a data.synthetic block to render one")
        if self.synthetic is not None and self.kind != "folder":
            raise ValueError(f"data.synthetic renders the folder layout; data.kind must be 'folder', not {self.kind!r}")
        return self


_BUDGET_KEYS = ("epochs", "batch_size", "max_steps_per_epoch", "num_workers", "device", "grad_clip", "val_every",
                "cpu_bf16", "optim", "sched")


class TrainingConfig(Section):
    """The training budget shared by every training trial (defaults: the paper's 20 epochs, batch 4).

    ``max_steps_per_epoch`` caps the steps of an epoch (an expanded recipe has more samples than the original).
    ``step1`` / ``step2`` override any of these keys for the trials of that step only, e.g.
    ``step2: {epochs: 5}``; the merged budget of a step is what its trials hash.
    """

    epochs: int = Field(20, ge=1)
    batch_size: int = Field(4, ge=1)
    max_steps_per_epoch: int | None = Field(None, ge=1)
    num_workers: int = Field(0, ge=0)
    device: str = "auto"
    grad_clip: float | None = Field(None, gt=0.0)
    val_every: int = Field(1, ge=1)
    cpu_bf16: bool = False
    optim: OptimConfig = Field(default_factory=OptimConfig)
    sched: SchedConfig = Field(default_factory=SchedConfig)
    step1: dict[str, Any] | None = None
    step2: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _check_step_overrides(self) -> "TrainingConfig":
        for step in ("step1", "step2"):
            over = getattr(self, step)
            if over is None:
                continue
            bad = sorted(set(over) - set(_BUDGET_KEYS))
            if bad:
                raise ValueError(f"training.{step}: unknown key(s) {bad}; allowed: {list(_BUDGET_KEYS)}")
            try:
                self.for_step(step)
            except ValidationError as err:
                raise ValueError(f"training.{step}: {format_errors(err)}") from None
        return self

    def for_step(self, step: str) -> "TrainingConfig":
        """The budget of ``step`` (``"step1"`` or ``"step2"``): the shared keys with that step's overrides."""
        base = self.model_dump(mode="json", exclude={"step1", "step2"})
        over = getattr(self, step) or {}
        merged = deep_merge(base, over)
        return TrainingConfig.model_validate(merged)

    def budget_dict(self, step: str) -> dict[str, Any]:
        """``for_step(step)`` as plain JSON (without the per-step override blocks): part of a trial's hash."""
        return self.for_step(step).model_dump(mode="json", exclude={"step1", "step2"})


class LossSpec(Section):
    """A loss function L: ``create_loss(name, **options)``; ``label`` names it in tables (SigL, BerhuL, …)."""

    name: str
    options: dict[str, Any] = Field(default_factory=dict)
    label: str | None = None

    @field_validator("name")
    @classmethod
    def _known(cls, v: str) -> str:
        from ..losses import LOSSES

        if v not in LOSSES:
            raise ValueError(f"unknown loss {v!r}; choose from {sorted(LOSSES)}")
        return v

    @property
    def display(self) -> str:
        return self.label or self.name


class BudgetConfig(Section):
    """γ (REL threshold, steps 1 and 3), τ (latency threshold in ms, step 3), optional size cap (MB, step 3).

    ``tau_ms: null`` or ``size_mb: null`` means no such budget, and is reported as such.
    """

    gamma: float = Field(..., gt=0.0)
    tau_ms: float | None = Field(..., gt=0.0)
    size_mb: float | None = Field(None, gt=0.0)


class TargetConfig(Section):
    """Where latency is measured: ``backend`` ``torch`` (eager), ``jit`` (TorchScript, frozen) or
    ``onnxruntime``; ``threads`` intra-op threads; ``runs``/``warmup`` timed and untimed runs (batch 1);
    ``provider`` the ONNX Runtime execution provider (or ``cuda`` for PyTorch); ``fresh_process`` measures each
    model in a new Python process (``rtdepth.deploy.bench.benchmark_subprocess``; slower, exact peak memory)."""

    backend: Literal["torch", "jit", "onnxruntime"] = "torch"
    threads: int = Field(1, ge=1)
    runs: int = Field(50, ge=1)
    warmup: int = Field(5, ge=0)
    provider: str | None = None
    fresh_process: bool = False


class EvalSpec(Section):
    """How REL is measured on the validation split (``rtdepth.engine.evaluate``)."""

    protocol: Literal["none", "nyu", "kitti_eigen", "kitti_kb"] = "none"
    batch_size: int = Field(4, ge=1)
    min_depth: float | None = Field(None, gt=0.0)
    max_depth: float | None = Field(None, gt=0.0)


class FinetuneConfig(Section):
    """Fine-tuning between pruning steps (``rtdepth.deploy.compress.Finetune``) on the training split."""

    epochs: float = Field(1.0, ge=0.0)
    lr: float = Field(1e-4, gt=0.0)
    batch_size: int = Field(4, ge=1)
    loss: str = "sig"


class CompressionSettings(Section):
    """Step 3's inputs beside the schemes: ``calib_samples`` INT8 calibration images from ``calib_split``;
    ``finetune`` to recover accuracy after pruning (``null``: prune without fine-tuning, as the paper)."""

    calib_split: str = "train"
    calib_samples: int = Field(16, ge=1)
    finetune: FinetuneConfig | None = None


class ExecutorConfig(Section):
    """Where training and compression trials run: ``local`` (in this process, one at a time), ``process``
    (a spawn process pool of ``workers``, default CPUs / threads), ``ray`` (a Ray cluster at ``address``;
    ``null`` starts a local one). ``threads`` is the torch thread count of each trial (``null``: the process's
    current count for ``local``, 1 for ``process`` and ``ray``); latency is always measured in the driver, alone."""

    kind: Literal["local", "process", "ray"] = "local"
    workers: int | None = Field(None, ge=1)
    threads: int | None = Field(None, ge=1)
    address: str | None = None

    @model_validator(mode="after")
    def _address_for_ray(self) -> "ExecutorConfig":
        if self.address is not None and self.kind != "ray":
            raise ValueError(f"executor.address applies to the ray executor, not {self.kind!r}")
        return self


class SearchConfig(Section):
    """The whole search (see the module docstring)."""

    name: str = "rms"
    candidates: list[CandidateConfig] = Field(..., min_length=1)
    data: SearchDataConfig
    training: TrainingConfig = Field(default_factory=TrainingConfig)
    recipes: list[str] = Field(default_factory=lambda: ["ori", "ori+flip", "ori+flip+mask+cutflip"], min_length=1)
    losses: list[LossSpec] = Field(default_factory=lambda: [LossSpec(name="sig", label="SigL"),
                                                            LossSpec(name="berhu", label="BerhuL")], min_length=1)
    schemes: list[str] = Field(default_factory=lambda: ["fp32", "fp16", "prune:0.05", "prune:0.1"], min_length=1)
    step2_init: Literal["scratch", "step1"] = "scratch"
    step2_models: Literal["best", "all"] = "best"
    compression: CompressionSettings = Field(default_factory=CompressionSettings)
    budgets: BudgetConfig
    target: TargetConfig = Field(default_factory=TargetConfig)
    eval: EvalSpec = Field(default_factory=EvalSpec)
    seed: int = Field(0, ge=0)
    executor: ExecutorConfig = Field(default_factory=ExecutorConfig)

    @field_validator("losses", mode="before")
    @classmethod
    def _loss_names(cls, v: Any) -> Any:
        if isinstance(v, list):
            return [{"name": x} if isinstance(x, str) else x for x in v]
        return v

    @field_validator("recipes")
    @classmethod
    def _recipes(cls, v: list[str]) -> list[str]:
        from ..data.augment import parse_recipe

        out = []
        for i, text in enumerate(v):
            try:
                canon = "+".join(parse_recipe(text))
            except (TypeError, ValueError) as err:
                raise ValueError(f"recipe {i} ({text!r}): {err}") from None
            if canon in out:
                raise ValueError(f"recipe {i} ({text!r}) repeats recipe {out.index(canon)} ({canon!r})")
            out.append(canon)
        return out

    @field_validator("schemes")
    @classmethod
    def _schemes(cls, v: list[str]) -> list[str]:
        out = []
        for i, text in enumerate(v):
            try:
                s = check_scheme(text)
            except ValueError as err:  # SchemeError names the scheme and the bad step
                raise ValueError(f"scheme {i}: {err}") from None
            if s in out:
                raise ValueError(f"scheme {i} ({text!r}) is listed twice")
            out.append(s)
        return out

    @model_validator(mode="after")
    def _unique(self) -> "SearchConfig":
        for what, items in (("candidates", self.candidates), ("losses", self.losses)):
            labels = [c.display for c in items]
            dup = sorted({x for x in labels if labels.count(x) > 1})
            if dup:
                raise ValueError(f"{what}: {dup} appear(s) more than once; give each a distinct 'label'")
            # items equal but for their label would be one trial under two names
            seen: dict[str, int] = {}
            for i, c in enumerate(items):
                key = canonical_json(c.model_dump(mode="json", exclude={"label"}))
                if key in seen:
                    raise ValueError(f"{what} {seen[key]} and {i} are the same configuration under two labels")
                seen[key] = i
        return self


# --- loading -----------------------------------------------------------------------------------------------
def list_presets() -> list[str]:
    """Names of the packaged presets (``src/rtdepth/rms/presets/*.yaml``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def preset_dict(name: str) -> dict[str, Any]:
    """The raw mapping of preset ``name`` (a preset may itself start from another with ``preset:``)."""
    if name not in list_presets():
        raise ConfigError(f"unknown preset {name!r}; choose one of {list_presets()}")
    data = read_yaml(PRESET_DIR / f"{name}.yaml", "preset")
    parent = data.pop("preset", None)
    if parent is not None:
        if parent == name:
            raise ConfigError(f"preset {name!r} names itself as its preset")
        data = deep_merge(preset_dict(parent), data)
    return data


def validate_search_config(data: Mapping[str, Any], source: str = "search config") -> SearchConfig:
    """Validate a plain mapping (``preset:`` already resolved) into a :class:`SearchConfig`; errors name
    ``source`` and each offending key."""
    if isinstance(data, Mapping) and "preset" in data:
        raise ConfigError(f"{source}: 'preset' must be resolved first (use load_search_config)")
    return validate(SearchConfig, data, source)


def load_search_config(path: str | os.PathLike | None = None, *, preset: str | None = None,
                       overrides: Sequence[str] = ()) -> SearchConfig:
    """Read a search config: ``preset`` (or the file's ``preset:`` key), then the file over it, then the
    ``dotted.key=value`` overrides; validate. Either ``path`` or ``preset`` must be given."""
    if path is None and preset is None:
        raise ConfigError("give a search config file or a preset (choose one of " f"{list_presets()})")
    data: dict[str, Any] = {}
    source = f"preset {preset!r}" if path is None else str(path)
    if path is not None:
        data = read_yaml(path, "search config")
    file_preset = data.pop("preset", None)
    if preset is not None and file_preset is not None and preset != file_preset:
        raise ConfigError(f"{path}: names preset {file_preset!r} but {preset!r} was asked for; choose one")
    name = preset or file_preset
    if name is not None:
        data = deep_merge(preset_dict(name), data)
    data = apply_overrides(data, overrides)
    return validate_search_config(data, source=source)
