"""The configuration of ``rtdepth route train``: validated YAML with dotted overrides, as the trainer's.

Sections (unknown keys are errors that name the key)::

    experts:   [speed_synth_indoor, {name: outdoor, ref: runs/x/model}, …]   N >= 2 references (experts.py)
    embedding: {kind: encoder, model: speed_050_synth_robust, image_stats: true}  or  {kind: clip, weights: DIR}
    policy:    {hidden: [128], dropout: 0.0}
    data:      {train: [SOURCE, …], val: [SOURCE, …]}     SOURCE = {data: KIND:ROOT, split, domain, limit, every}
    grpo:      {epochs, batch_size, samples_per_frame, inner_steps, lr, weight_decay, clip_eps, rank_rewards,
                rank_by, scale_weight, grad_clip}
    router:    {default_expert: null | auto | NAME, margin: τ | [τ, …], scale: all | none | without_focal}
    seed, cache, out

GRPO defaults are the paper's where it gives them (ε = 0.2, rewards 1.0 / 0.5 / 0.2, scale loss weight 1/N
inside Eq. 8); the rest (epochs, batch, learning rate, samples per frame, inner steps) are this implementation's.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal, Sequence

from pydantic import Field, field_validator, model_validator

from ..config import ConfigError, Section, apply_overrides, config_to_dict, read_yaml, save_yaml, validate




class ExpertRef(Section):
    """An expert: ``ref`` (asset name or path) and an optional display ``name``."""

    ref: str
    name: str | None = None


class EmbeddingConfig(Section):
    kind: Literal["encoder", "clip"] = "encoder"
    model: str | None = None  # encoder: an rtdepth model folder or asset name
    input_size: tuple[int, int] | None = None
    image_stats: bool = True
    weights: str | None = None  # clip: a local folder or a hub id

    @model_validator(mode="after")
    def _needs(self) -> "EmbeddingConfig":
        if self.kind == "encoder" and not self.model:
            raise ValueError("kind encoder needs 'model' (an rtdepth model folder or asset name)")
        if self.kind == "clip" and not self.weights:
            raise ValueError("kind clip needs 'weights' (a local CLIP folder or a hub id)")
        return self

    def spec(self) -> dict[str, Any]:
        if self.kind == "clip":
            return {"kind": "clip", "weights": self.weights}
        return {"kind": "encoder", "model": self.model,
                "input_size": list(self.input_size) if self.input_size else None, "image_stats": self.image_stats}


class PolicyConfig(Section):
    hidden: list[int] = Field(default_factory=lambda: [128])
    dropout: float = Field(0.0, ge=0.0, lt=1.0)

    @field_validator("hidden")
    @classmethod
    def _hidden(cls, v: list[int]) -> list[int]:
        if any(h < 1 for h in v):
            raise ValueError(f"hidden sizes must be >= 1, got {v}")
        return v


class SourceConfig(Section):
    """Frames of one dataset: ``data`` is ``KIND:ROOT`` (a bare path = folder), ``split`` a split name or null
    (every frame), ``domain`` the label reported in the routing tables, ``start`` skips the first frames,
    ``every`` keeps every k-th frame from there, ``limit`` the first n kept (frames start, start + every, …)."""

    data: str
    split: str | None = None
    domain: str
    start: int = Field(0, ge=0)
    every: int = Field(1, ge=1)
    limit: int | None = Field(None, ge=1)
    options: dict[str, Any] = Field(default_factory=dict)


class DataSection(Section):
    train: list[SourceConfig]
    val: list[SourceConfig] = Field(default_factory=list)

    @field_validator("train")
    @classmethod
    def _train(cls, v: list[SourceConfig]) -> list[SourceConfig]:
        if not v:
            raise ValueError("at least one training source is needed")
        return v


class GRPOConfig(Section):
    epochs: int = Field(150, ge=1)
    batch_size: int = Field(64, ge=2)
    samples_per_frame: int = Field(4, ge=1)  # actions sampled per frame; Eq. 3 normalises over all of them
    inner_steps: int = Field(4, ge=1)  # updates of π_new per rollout of π_old
    lr: float = Field(3e-3, gt=0.0)
    weight_decay: float = Field(1e-4, ge=0.0)
    clip_eps: float = Field(0.2, ge=0.0, lt=1.0)
    rank_rewards: list[float] = Field(default_factory=lambda: [1.0, 0.5, 0.2])
    # rank the experts by the RMSE of s_gt·D (the oracle's), of D as predicted, or of ŝ·D with the policy's scale
    # (or by the abs_rel of D as predicted, "abs_rel": the real-frame goal's metric; not in the paper)
    rank_by: Literal["gt_scaled", "raw", "policy_scaled", "abs_rel"] = "gt_scaled"
    scale_weight: float = Field(1.0, ge=0.0)  # multiplies the 1/N Σ L_scale term of Eq. 8 (paper: 1)
    # Eq. 7's two candidates: "rollout" — s_current = π_old's scale (no gradient), s_new = π_new's; "perturbed" —
    # s_current = π_new's scale, s_new = s_current·exp(scale_noise·ξ), ξ ~ N(0, 1) drawn once per rollout
    scale_candidate: Literal["rollout", "perturbed"] = "perturbed"
    scale_noise: float = Field(0.05, gt=0.0)
    entropy_coef: float = Field(0.0, ge=0.0)  # β of an optional −β·H(π) term (not in the paper; 0 = Eq. 8 as is)
    # λ of an optional cost-aware ranking (not in the paper): expert k ranks by (1 + λ·t_k / max t)·RMSE_k, with t
    # its median time per frame measured while caching; 0 = the paper's ranking by RMSE alone
    cost_weight: float = Field(0.0, ge=0.0)
    grad_clip: float | None = Field(None, gt=0.0)
    log_every: int = Field(5, ge=1)

    @field_validator("rank_rewards")
    @classmethod
    def _rewards(cls, v: list[float]) -> list[float]:
        if not v or any(not x > 0 for x in v) or any(b >= a for a, b in zip(v, v[1:])):
            raise ValueError(f"rank rewards must be positive and strictly decreasing, got {v}")
        return v


ScaleMode = Literal["all", "none", "without_focal"]


class RouterOptions(Section):
    """How the trained router chooses (not in the paper; defaults = the paper's argmax with every scale):
    ``default_expert`` (an expert name, or ``auto``: the expert with the best mean rank reward over the
    training frames) with ``margin`` τ — the argmax replaces the default only when ``log π(a) − log π(d) ≥ τ``;
    a list of margins is a choice made on the validation frames (lowest mean abs_rel of the chosen expert's
    raw prediction; the first one without validation sources); ``scale``: apply the predicted scale to every
    expert (``all``), to none, or only to experts without a focal-length input (``without_focal``: a
    canonical-camera expert's metric scale comes from the camera); a list of them is a choice made on the
    validation frames (lowest RMSE of the chosen experts, each domain weighing the same)."""

    default_expert: str | None = None
    margin: float | list[float] = 0.0
    scale: ScaleMode | list[ScaleMode] = "all"

    @field_validator("margin")
    @classmethod
    def _margin(cls, v: float | list[float]) -> float | list[float]:
        vals = v if isinstance(v, list) else [v]
        if not vals or any(not m >= 0 for m in vals):
            raise ValueError(f"margins must be >= 0 (and at least one), got {v}")
        return v

    @field_validator("scale")
    @classmethod
    def _scale(cls, v: Any) -> Any:
        if isinstance(v, list) and not v:
            raise ValueError("scale: give a mode or a non-empty list of modes")
        return v


class RouteConfig(Section):
    experts: list[ExpertRef]
    embedding: EmbeddingConfig
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    data: DataSection
    grpo: GRPOConfig = Field(default_factory=GRPOConfig)
    router: RouterOptions = Field(default_factory=RouterOptions)
    seed: int = 0
    batch_size: int = Field(8, ge=1)  # frames per expert call while building the cache
    cache: str | None = None  # default: OUT/cache.pt
    out: str = "runs/route"

    @field_validator("experts", mode="before")
    @classmethod
    def _expert_refs(cls, v: Any) -> Any:
        if isinstance(v, list):
            return [{"ref": e} if isinstance(e, str) else e for e in v]
        return v

    @field_validator("experts")
    @classmethod
    def _two(cls, v: list[ExpertRef]) -> list[ExpertRef]:
        if len(v) < 2:
            raise ValueError(f"a router needs at least 2 experts, got {len(v)}")
        return v

    @property
    def cache_path(self) -> Path:
        return Path(self.cache) if self.cache else Path(self.out) / "cache.pt"


def validate_route_config(data: Any, source: str = "config") -> RouteConfig:
    """Validate a plain mapping into a :class:`RouteConfig`; errors name ``source`` and each offending key."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {type(data).__name__}")
    return validate(RouteConfig, data, source)


def load_route_config(path: str | os.PathLike, overrides: Sequence[str] = ()) -> RouteConfig:
    """Read a YAML route config, apply ``dotted.key=value`` overrides, validate."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    return validate_route_config(apply_overrides(data, overrides), source=str(path))


def route_config_dict(cfg: RouteConfig) -> dict[str, Any]:
    return config_to_dict(cfg)


def save_route_config(cfg: RouteConfig, path: str | os.PathLike) -> None:
    save_yaml(cfg, path)
