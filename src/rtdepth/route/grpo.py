"""GRPO for depth routing (MAV-SLAM §4.3, Eqs. 1–8) as pure functions of tensors; no I/O, no state.

Eq. (1), depth RMSE of one image over its N valid pixels::

    RMSE = sqrt( 1/N Σ_i (D_est,i − D_gt,i)² )

Eq. (2), the least-squares scale aligning a prediction E with the ground truth G (ε = 1e-8)::

    s = Σ_i E_i·G_i / (Σ_i E_i² + ε)          (the s minimising Σ_i (s·E_i − G_i)²)

Rank rewards: on each frame the experts are ranked by RMSE; ranks 1, 2, 3 earn 1.0, 0.5, 0.2 (the paper's
three experts). **For N experts** the table is the paper's, truncated for N < 3 (N = 2: 1.0, 0.5) and extended
for N > 3 geometrically with the ratio of its last two entries (0.2 / 0.5 = 0.4): rank 4 → 0.08, rank 5 →
0.032, … — positive, strictly decreasing, and the paper's values where they exist. Ties share the better rank
(competition ranking: two experts with equal RMSE both earn the higher reward).

Eq. (3), reward normalisation over the N rewards of a group (here: every sampled action of a batch)::

    R̂ = (R − μ_R) / (σ_R + ε),   μ_R = 1/N Σ R_i,   σ_R = sqrt(1/N Σ (R_i − μ_R)²),   ε = 1e-8

Eq. (4), probability ratio of the chosen action a under the new and the old (rollout) policy::

    r = π_new(a|s) / π_old(a|s) = exp(log π_new(a|s) − log π_old(a|s))

Eq. (5), advantage = normalised reward: ``A = R̂``.

Eq. (6), clipped policy loss (ε = 0.2, ratio bounded to [0.8, 1.2])::

    L_policy = E[ −min(r_i·A_i, clip(r_i, 1 − ε, 1 + ε)·A_i) ]

Eq. (7), scale-consistency loss of expert i on a frame::

    L_scale^(i) = min( (s_current^(i) − s_gt^(i))², (s_new^(i) − s_gt^(i))² )

The paper does not define the two candidates further; ``rtdepth.route.train`` offers two readings
(``grpo.scale_candidate``), both through this one function:

* ``perturbed`` (default): ``s_current`` is the scale the policy being updated predicts, ``s_new`` a candidate
  drawn around it, ``s_current · exp(σ·ξ)`` with ξ ~ N(0, 1) fixed per rollout (both carry gradient): the loss
  follows whichever candidate is closer to ``s_gt``, and ``s_current = s_gt`` is its stationary point.
* ``rollout``: ``s_current`` is the scale predicted when the batch was rolled out (π_old, no gradient), ``s_new``
  the updated policy's. The gradient flows through ``s_new`` while it is at least as close to ``s_gt`` as the
  rollout's scale (ties go to ``s_new``) and stops for a frame an update made worse — the scale's analogue of
  Eq. (6)'s clip. With several updates per rollout it fits the scale markedly worse (docs/ROUTING.md, ablation).

``s_gt`` is Eq. (2) for that expert and frame.

Eq. (8), total loss, generalised from the paper's 1/3 Σ_{i=0..2} to N experts (every expert's scale head is
trained on every frame, the chosen expert's or not; each L_scale^(i) is its mean over the frames)::

    L_total = L_policy + 1/N Σ_{i=0}^{N−1} L_scale^(i)
"""

from __future__ import annotations

from typing import Sequence

import torch

#: the paper's rank rewards for the 1st, 2nd and 3rd expert
PAPER_RANK_REWARDS = (1.0, 0.5, 0.2)
EPS = 1e-8
CLIP_EPS = 0.2


def _check_same(name_a: str, a: torch.Tensor, name_b: str, b: torch.Tensor) -> None:
    if not isinstance(a, torch.Tensor) or not isinstance(b, torch.Tensor):
        raise TypeError(f"{name_a} and {name_b} must be tensors, got {type(a).__name__} and {type(b).__name__}")
    if a.shape != b.shape:
        raise ValueError(f"{name_a} and {name_b} must have the same shape, got {tuple(a.shape)} and "
                         f"{tuple(b.shape)}")


def _valid(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None) -> torch.Tensor:
    _check_same("pred", pred, "gt", gt)
    if pred.ndim < 2:
        raise ValueError(f"pred must be [B, ...] (one row per image), got shape {tuple(pred.shape)}")
    mask = gt > 0 if valid is None else valid.bool()
    if mask.shape != gt.shape:
        raise ValueError(f"valid must have the shape of gt {tuple(gt.shape)}, got {tuple(mask.shape)}")
    return mask.flatten(1).to(pred.dtype)


def rmse(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. (1): per-image RMSE ``[B]`` of ``pred`` against ``gt`` (any ``[B, ...]``) over ``valid`` (default gt > 0).

    An image with no valid pixel gives NaN.

    >>> rmse(torch.tensor([[1.0, 2.0]]), torch.tensor([[1.0, 4.0]]))
    tensor([1.4142])
    """
    m = _valid(pred, gt, valid)
    e2 = ((pred - gt).flatten(1) ** 2) * m
    return torch.sqrt(e2.sum(1) / m.sum(1))


def lstsq_scale(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None,
                eps: float = EPS) -> torch.Tensor:
    """Eq. (2): per-image scale ``[B]``, ``s = Σ E·G / (Σ E² + ε)`` over ``valid`` pixels (default gt > 0).

    >>> lstsq_scale(torch.tensor([[1.0, 2.0]]), torch.tensor([[2.0, 4.0]]))
    tensor([2.])
    """
    m = _valid(pred, gt, valid)
    e, g = pred.flatten(1) * m, gt.flatten(1) * m
    return (e * g).sum(1) / ((e * e).sum(1) + eps)


def rank_reward_table(num_experts: int, table: Sequence[float] = PAPER_RANK_REWARDS) -> torch.Tensor:
    """The reward of ranks 1..N: ``table`` truncated to N, or extended geometrically by ``table[-1]/table[-2]``.

    >>> rank_reward_table(5)
    tensor([1.0000, 0.5000, 0.2000, 0.0800, 0.0320])
    """
    if num_experts < 1:
        raise ValueError(f"num_experts must be >= 1, got {num_experts}")
    vals = [float(v) for v in table]
    if len(vals) < 1 or any(not v > 0 for v in vals) or any(b >= a for a, b in zip(vals, vals[1:])):
        raise ValueError(f"rank rewards must be positive and strictly decreasing, got {list(table)}")
    ratio = vals[-1] / vals[-2] if len(vals) >= 2 else 0.5
    while len(vals) < num_experts:
        vals.append(vals[-1] * ratio)
    return torch.tensor(vals[:num_experts], dtype=torch.float32)


def rank_rewards(errors: torch.Tensor, table: Sequence[float] = PAPER_RANK_REWARDS) -> torch.Tensor:
    """Reward ``[B, N]`` of each of N experts on each of B frames from their errors ``[B, N]`` (lower = better).

    rank_k = #{j : err_j < err_k} (ties share the better rank); reward = table[rank] (see
    :func:`rank_reward_table`). A non-finite error ranks last.

    >>> rank_rewards(torch.tensor([[0.3, 0.1, 0.2]]))
    tensor([[0.2000, 1.0000, 0.5000]])
    """
    if not isinstance(errors, torch.Tensor) or errors.ndim != 2:
        raise ValueError(f"errors must be a [B, N] tensor, got "
                         f"{tuple(errors.shape) if isinstance(errors, torch.Tensor) else type(errors).__name__}")
    err = torch.where(torch.isfinite(errors), errors, torch.full_like(errors, float("inf")))
    ranks = (err[:, None, :] < err[:, :, None]).sum(-1)  # [B, N]: how many beat expert k
    return rank_reward_table(errors.shape[1], table).to(errors.device)[ranks]


def normalize_rewards(rewards: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """Eq. (3): ``(R − mean R) / (std R + ε)`` over all elements (population std, 1/N), = the advantage of Eq. (5).

    >>> normalize_rewards(torch.tensor([1.0, 0.0, 1.0, 0.0]))
    tensor([ 1., -1.,  1., -1.])
    """
    if not isinstance(rewards, torch.Tensor) or rewards.numel() == 0:
        raise ValueError("rewards must be a non-empty tensor")
    mu = rewards.mean()
    sigma = torch.sqrt(((rewards - mu) ** 2).mean())
    return (rewards - mu) / (sigma + eps)


def grpo_advantage(rewards: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """Eq. (5): the advantage is the normalised reward, ``A = R̂`` (:func:`normalize_rewards`)."""
    return normalize_rewards(rewards, eps)


def probability_ratio(logp_new: torch.Tensor, logp_old: torch.Tensor) -> torch.Tensor:
    """Eq. (4): ``r = exp(log π_new(a|s) − log π_old(a|s))`` elementwise.

    >>> probability_ratio(torch.log(torch.tensor([0.6])), torch.log(torch.tensor([0.5])))
    tensor([1.2000])
    """
    _check_same("logp_new", logp_new, "logp_old", logp_old)
    return torch.exp(logp_new - logp_old)


def policy_loss(ratio: torch.Tensor, advantage: torch.Tensor, clip_eps: float = CLIP_EPS) -> torch.Tensor:
    """Eq. (6): ``mean(−min(r·A, clip(r, 1 − ε, 1 + ε)·A))`` (a scalar).

    >>> policy_loss(torch.tensor([1.5, 0.5]), torch.tensor([1.0, -1.0]))  # (−1.2 + 0.8) / 2
    tensor(-0.2000)
    """
    _check_same("ratio", ratio, "advantage", advantage)
    if not 0 <= clip_eps < 1:
        raise ValueError(f"clip_eps must lie in [0, 1), got {clip_eps}")
    clipped = torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
    return (-torch.minimum(ratio * advantage, clipped * advantage)).mean()


def scale_loss(s_current: torch.Tensor, s_new: torch.Tensor, s_gt: torch.Tensor) -> torch.Tensor:
    """Eq. (7) elementwise: ``min((s_current − s_gt)², (s_new − s_gt)²)``; ties take the ``s_new`` term (so the
    gradient reaches ``s_new`` when the two are equal, e.g. on the first update after a rollout).

    >>> scale_loss(torch.tensor([1.0, 2.0]), torch.tensor([1.5, 3.0]), torch.tensor([2.0, 2.0]))
    tensor([0.2500, 0.0000])
    """
    _check_same("s_current", s_current, "s_new", s_new)
    _check_same("s_new", s_new, "s_gt", s_gt)
    cur = (s_current - s_gt) ** 2
    new = (s_new - s_gt) ** 2
    return torch.where(new <= cur, new, cur)


def total_loss(l_policy: torch.Tensor, l_scale: torch.Tensor) -> torch.Tensor:
    """Eq. (8): ``L_policy + 1/N Σ_i L_scale^(i)`` with ``l_scale`` the ``[N]`` per-expert scale losses.

    >>> total_loss(torch.tensor(0.5), torch.tensor([0.3, 0.6, 0.0]))
    tensor(0.8000)
    """
    if not isinstance(l_scale, torch.Tensor) or l_scale.ndim != 1 or l_scale.numel() == 0:
        raise ValueError("l_scale must be a non-empty [N] tensor of per-expert scale losses")
    if not isinstance(l_policy, torch.Tensor) or l_policy.numel() != 1:
        raise ValueError("l_policy must be a scalar tensor")
    return l_policy.reshape(()) + l_scale.mean()
