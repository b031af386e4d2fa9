"""Depth routing (MAV-SLAM §4.3): depth experts, PolicyNet, GRPO training, and the router that acts as a model.

``from rtdepth.route import load_router, Router, RouteDecision``; ``router = load_router(path_or_asset_name)``;
``router(image [B,3,H,W]) → depth [B,1,H,W]``; ``router.decide(image) → list[RouteDecision]``;
``router.experts`` (names). Router folders (``router.json``) are a model format of
:func:`rtdepth.engine.load_any` (declared as an entry point in ``pyproject.toml``), so ``predict``, ``eval``,
``serve``, ``slam`` and the agents accept a router wherever they accept a model.

Modules: ``grpo`` (Eqs. 1–8, pure functions), ``experts`` (references → models), ``embed`` (CLIP / built-in
encoder embeddings), ``policy`` (PolicyNet), ``router`` (the router, its folder format), ``cache`` (expert
predictions summarised once per frame), ``config`` (the validated YAML of ``rtdepth route train``),
``train`` (the GRPO loop), ``evaluate`` (the Table-3 comparison).
"""

from .grpo import (
    lstsq_scale,
    normalize_rewards,
    policy_loss,
    probability_ratio,
    rank_reward_table,
    rank_rewards,
    rmse,
    scale_loss,
    total_loss,
)
from .router import RouteDecision, Router, load_router

__all__ = [
    "RouteDecision",
    "Router",
    "load_router",
    "lstsq_scale",
    "normalize_rewards",
    "policy_loss",
    "probability_ratio",
    "rank_reward_table",
    "rank_rewards",
    "rmse",
    "scale_loss",
    "total_loss",
]
