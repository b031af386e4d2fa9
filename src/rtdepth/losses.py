"""Training losses for metric depth: plain functions holding the maths, thin ``nn.Module`` wrappers, a registry.

Every loss takes ``pred [B,1,h,w]``, ``target [B,1,H,W]`` (metres) and ``valid_mask`` bool ``[B,1,H,W]``
(``None`` means ``target > 0``) and returns a scalar. Conventions shared by all of them:

- **Resolution**: a prediction smaller than the target is upsampled to the target's size bilinearly
  (``align_corners=False``, :func:`rtdepth.models.resize_depth`) before the loss, so the loss is computed at
  ground-truth resolution on valid pixels only; sparse ground truth is never interpolated. A prediction
  larger than the target is refused.
- **Pooling**: the valid pixels of the whole batch are pooled (as the Monocular-Depth-Estimation-Toolbox does).
- **No valid pixel**: the loss is 0, connected to ``pred`` so that ``backward()`` gives a zero gradient.
  With one or two valid pixels every loss stays finite, with finite gradients.
- Log losses take ``log(pred + eps)`` and ``log(target + eps)``; they refuse a non-positive ``pred + eps``
  at a valid pixel (a clear error instead of a NaN loss).
- Square roots are taken of max(x, 1e-24) (a no-op in practice), so that the gradient at an exact zero is 0,
  not inf/NaN.

Losses (``create_loss(name, **options)``, :data:`LOSSES`), with g = log(p + ε) − log(t + ε) over the T valid
pixels, e = p − t:

=============  ==========================================================================================
``sig``        loss_weight · sqrt(Var(g) + (1 − λ)·mean(g)²), λ = 0.85, ε = 1e-3 (the toolbox's SigLoss);
               warm-up: loss_weight · sqrt((1 − λ)·mean(g)²) for the first ``warm_iter`` training calls
``sig_rms``    (1/T) Σ g² − (1/T²)(Σ g)²   (RMS paper, Eq. 1: the variance of g, exactly scale-invariant)
``si``         α · sqrt((1/T) Σ g² − (λ/T²)(Σ g)²), α = 10, λ = 0.85 (Eigen et al.; EMTNet Eq. 8)
``berhu``      mean of |e| if |e| ≤ c else (e² + c²)/(2c), c = 0.2 · max |e| over the batch (Laina et al.;
               RMS paper Eq. 2), c treated as a constant (no gradient through the max)
``l1``         mean |e|
``speed``      mean|e| + mean(1 − cos(n_p, n_t)) + mean(|∇x e| + |∇y e|), Sobel ∇, n = (−∇x d, −∇y d, 1)
               (Hu et al.'s loss as SPEED uses it; the intended formula, not the reference code's)
=============  ==========================================================================================

Var is the population variance (1/T): it is Eq. 1's form and stays defined at T = 1. The toolbox's
``torch.var`` is the unbiased (1/(T − 1)) one; the two differ by a factor T/(T − 1) on the variance term,
negligible at training resolutions. Since (1/T)Σg² − (λ/T²)(Σg)² = Var(g) + (1 − λ)·mean(g)², ``si`` equals
``sig`` with ε = 0 and ``loss_weight = α``.
"""

from __future__ import annotations

from typing import Any, Callable

import torch
import torch.nn.functional as F
from torch import nn

_SQRT_FLOOR = 1e-24


# --- input handling ----------------------------------------------------------------------------------------
def prepare_inputs(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None,
                   loss: str = "loss") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check shapes and types, upsample ``pred`` to ``target``'s size; returns ``(pred, target, mask)``."""
    for arg, x in (("pred", pred), ("target", target)):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{loss}: {arg} must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim != 4 or x.shape[1] != 1:
            raise ValueError(f"{loss}: {arg} must be [B,1,H,W], got shape {tuple(x.shape)}")
        if not x.is_floating_point():
            raise TypeError(f"{loss}: {arg} must be a floating-point tensor, got {x.dtype}")
    if pred.shape[0] != target.shape[0]:
        raise ValueError(f"{loss}: pred batch {pred.shape[0]} differs from target batch {target.shape[0]}")
    H, W = target.shape[-2:]
    h, w = pred.shape[-2:]
    if h > H or w > W:
        raise ValueError(f"{loss}: pred {h}x{w} (HxW) is larger than target {H}x{W}; losses are computed at the "
                         f"target's resolution and only upsample the prediction")
    if (h, w) != (H, W):
        pred = F.interpolate(pred, size=(H, W), mode="bilinear", align_corners=False)
    if valid_mask is None:
        valid_mask = target > 0
    else:
        if not isinstance(valid_mask, torch.Tensor) or valid_mask.dtype != torch.bool:
            got = valid_mask.dtype if isinstance(valid_mask, torch.Tensor) else type(valid_mask).__name__
            raise TypeError(f"{loss}: valid_mask must be a bool tensor, got {got}")
        if valid_mask.shape != target.shape:
            raise ValueError(f"{loss}: valid_mask shape {tuple(valid_mask.shape)} differs from target shape "
                             f"{tuple(target.shape)}")
    return pred, target, valid_mask


def _zero(pred: torch.Tensor) -> torch.Tensor:
    """0, connected to ``pred`` (zero gradient)."""
    return pred.sum() * 0.0


def _log_diff(p: torch.Tensor, t: torch.Tensor, eps: float, loss: str) -> torch.Tensor:
    for arg, x in (("pred", p), ("target", t)):
        if bool((x + eps <= 0).any()):
            raise ValueError(f"{loss}: {arg} + eps must be positive at valid pixels (min {arg} "
                             f"{float(x.min()):.4g}, eps {eps}); log losses need positive depth")
    return torch.log(p + eps) - torch.log(t + eps)


def _sqrt(x: torch.Tensor) -> torch.Tensor:
    return torch.sqrt(x.clamp_min(_SQRT_FLOOR))


def sobel(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sobel derivatives ``(∂x, ∂y)`` of ``[B,1,H,W]`` on the interior ``[B,1,H−2,W−2]`` (unscaled kernel
    [[-1,0,1],[-2,0,2],[-1,0,1]] and its transpose, as in Hu et al.'s code), as separable shifted differences
    (the same numbers as ``conv2d`` with that kernel, several times faster for one channel)."""
    dx = x[..., 2:] - x[..., :-2]                       # [-1, 0, 1] along columns
    dy = x[..., 2:, :] - x[..., :-2, :]                 # [-1, 0, 1] along rows
    gx = dx[..., :-2, :] + 2 * dx[..., 1:-1, :] + dx[..., 2:, :]   # smoothed [1, 2, 1] along rows
    gy = dy[..., :-2] + 2 * dy[..., 1:-1] + dy[..., 2:]             # smoothed [1, 2, 1] along columns
    return gx, gy


def interior_valid(mask: torch.Tensor) -> torch.Tensor:
    """``[B,1,H−2,W−2]``: pixels whose whole 3×3 neighbourhood is valid (empty when H or W < 3)."""
    B, C, H, W = mask.shape
    if H < 3 or W < 3:
        return torch.zeros(B, C, max(H - 2, 0), max(W - 2, 0), dtype=torch.bool, device=mask.device)
    return -F.max_pool2d(-(mask.to(torch.float32)), 3, stride=1) > 0.5


# --- the losses (plain functions) ----------------------------------------------------------------------------
def sig_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None, *,
             variance_focus: float = 0.85, eps: float = 1e-3, warm_up: bool = False) -> torch.Tensor:
    """SigLoss: sqrt(Var(g) + (1 − λ)·mean(g)²), g = log(p + ε) − log(t + ε); warm-up: sqrt((1 − λ)·mean(g)²).

    >>> t = torch.ones(1, 1, 1, 2); p = torch.tensor([[[[1.0, 4.0]]]])
    >>> round(float(sig_loss(p, t, eps=0.0)), 4)   # g = (0, ln 4): sqrt(ln²2 + 0.15 ln²2)
    0.7433
    """
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "sig")
    if not bool(mask.any()):
        return _zero(pred)
    g = _log_diff(pred[mask], target[mask], eps, "sig")
    mean = g.mean()
    if warm_up:
        return _sqrt((1 - variance_focus) * mean * mean)
    var = ((g - mean) ** 2).mean()
    return _sqrt(var + (1 - variance_focus) * mean * mean)


def sig_rms_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None, *,
                 eps: float = 0.0) -> torch.Tensor:
    """RMS paper Eq. 1: (1/T) Σ g² − (1/T²)(Σ g)², g = log(p + ε) − log(t + ε) (no square root)."""
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "sig_rms")
    if not bool(mask.any()):
        return _zero(pred)
    g = _log_diff(pred[mask], target[mask], eps, "sig_rms")
    return ((g - g.mean()) ** 2).mean()


def si_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None, *,
            alpha: float = 10.0, lam: float = 0.85, eps: float = 0.0) -> torch.Tensor:
    """Eigen's scale-invariant loss (EMTNet Eq. 8): α · sqrt((1/T) Σ g² − (λ/T²)(Σ g)²)."""
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "si")
    if not bool(mask.any()):
        return _zero(pred)
    g = _log_diff(pred[mask], target[mask], eps, "si")
    mean = g.mean()
    return alpha * _sqrt(((g - mean) ** 2).mean() + (1 - lam) * mean * mean)


def berhu_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None, *,
               threshold: float = 0.2) -> torch.Tensor:
    """Reverse Huber: mean of |e| (|e| ≤ c) or (e² + c²)/(2c) (|e| > c), c = threshold · max |e| (constant)."""
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "berhu")
    if not bool(mask.any()):
        return _zero(pred)
    err = (pred[mask] - target[mask]).abs()
    c = threshold * err.detach().max()
    if float(c) <= 0:
        return err.mean()
    l2 = (err * err + c * c) / (2 * c)
    return torch.where(err <= c, err, l2).mean()


def l1_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None) -> torch.Tensor:
    """mean |p − t| over the valid pixels."""
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "l1")
    if not bool(mask.any()):
        return _zero(pred)
    return (pred[mask] - target[mask]).abs().mean()


def speed_loss(pred: torch.Tensor, target: torch.Tensor, valid_mask: torch.Tensor | None = None) -> torch.Tensor:
    """SPEED's loss (Hu et al.): l_depth + l_norm + l_grad.

    l_depth = mean_V |e|; on the pixels I whose 3×3 neighbourhood is valid, with Sobel ∇:
    l_grad = mean_I (|∇x e| + |∇y e|) and l_norm = mean_I (1 − ⟨n_p, n_t⟩ / (‖n_p‖‖n_t‖)),
    n = (−∇x d, −∇y d, 1). l_grad and l_norm are 0 when I is empty.
    """
    pred, target, mask = prepare_inputs(pred, target, valid_mask, "speed")
    if not bool(mask.any()):
        return _zero(pred)
    err = pred - target
    loss = err[mask].abs().mean()
    inner = interior_valid(mask)
    if bool(inner.any()):
        t = torch.where(mask, target, torch.zeros_like(target))  # invalid pixels only reach non-interior ones
        pdx, pdy = sobel(pred)
        with torch.no_grad():
            tdx, tdy = sobel(t)
        n_inner = inner.sum()
        zero = pred.new_zeros(())
        grad = (pdx - tdx).abs() + (pdy - tdy).abs()
        loss = loss + torch.where(inner, grad, zero).sum() / n_inner
        dot = pdx * tdx + pdy * tdy + 1.0
        norm = torch.sqrt((pdx * pdx + pdy * pdy + 1.0) * (tdx * tdx + tdy * tdy + 1.0))
        loss = loss + torch.where(inner, 1.0 - dot / norm, zero).sum() / n_inner
    return loss


# --- module wrappers ---------------------------------------------------------------------------------------
class _DepthLoss(nn.Module):
    """Base: stores ``loss_weight``; ``forward(pred, target, valid_mask=None) -> scalar``."""

    def __init__(self, loss_weight: float = 1.0) -> None:
        super().__init__()
        self.loss_weight = float(loss_weight)

    def extra_repr(self) -> str:
        return f"loss_weight={self.loss_weight}"


class SigLoss(_DepthLoss):
    """:func:`sig_loss` with warm-up: for the first ``warm_iter`` calls in training mode (counted in the
    ``warm_up_counter`` buffer, so it is saved with the module's state) the warm-up form is returned."""

    def __init__(self, variance_focus: float = 0.85, eps: float = 1e-3, loss_weight: float = 1.0,
                 warm_up: bool = True, warm_iter: int = 100) -> None:
        super().__init__(loss_weight)
        if not 0.0 <= variance_focus <= 1.0:
            raise ValueError(f"variance_focus must lie in [0, 1], got {variance_focus}")
        if warm_iter < 0:
            raise ValueError(f"warm_iter must be >= 0, got {warm_iter}")
        self.variance_focus, self.eps = float(variance_focus), float(eps)
        self.warm_up, self.warm_iter = bool(warm_up), int(warm_iter)
        self.register_buffer("warm_up_counter", torch.zeros((), dtype=torch.long))

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        warming = self.warm_up and self.training and int(self.warm_up_counter) < self.warm_iter
        if warming:
            self.warm_up_counter += 1
        return self.loss_weight * sig_loss(pred, target, valid_mask, variance_focus=self.variance_focus,
                                           eps=self.eps, warm_up=warming)


class SigRMSLoss(_DepthLoss):
    """:func:`sig_rms_loss` (RMS paper Eq. 1) times ``loss_weight``."""

    def __init__(self, eps: float = 0.0, loss_weight: float = 1.0) -> None:
        super().__init__(loss_weight)
        self.eps = float(eps)

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.loss_weight * sig_rms_loss(pred, target, valid_mask, eps=self.eps)


class SILoss(_DepthLoss):
    """:func:`si_loss` (Eigen / EMTNet Eq. 8, α = 10, λ = 0.85) times ``loss_weight``."""

    def __init__(self, alpha: float = 10.0, lam: float = 0.85, eps: float = 0.0, loss_weight: float = 1.0) -> None:
        super().__init__(loss_weight)
        if not 0.0 <= lam <= 1.0:
            raise ValueError(f"lam must lie in [0, 1], got {lam}")
        self.alpha, self.lam, self.eps = float(alpha), float(lam), float(eps)

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.loss_weight * si_loss(pred, target, valid_mask, alpha=self.alpha, lam=self.lam, eps=self.eps)


class BerHuLoss(_DepthLoss):
    """:func:`berhu_loss` (c = ``threshold`` · max |e|) times ``loss_weight``."""

    def __init__(self, threshold: float = 0.2, loss_weight: float = 1.0) -> None:
        super().__init__(loss_weight)
        if threshold <= 0:
            raise ValueError(f"threshold must be positive, got {threshold}")
        self.threshold = float(threshold)

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.loss_weight * berhu_loss(pred, target, valid_mask, threshold=self.threshold)


class L1Loss(_DepthLoss):
    """:func:`l1_loss` times ``loss_weight``."""

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.loss_weight * l1_loss(pred, target, valid_mask)


class SpeedLoss(_DepthLoss):
    """:func:`speed_loss` (depth + Sobel gradient + surface normal) times ``loss_weight``."""

    def forward(self, pred: torch.Tensor, target: torch.Tensor,
                valid_mask: torch.Tensor | None = None) -> torch.Tensor:
        return self.loss_weight * speed_loss(pred, target, valid_mask)


LOSSES: dict[str, type[_DepthLoss]] = {
    "sig": SigLoss,
    "sig_rms": SigRMSLoss,
    "si": SILoss,
    "berhu": BerHuLoss,
    "l1": L1Loss,
    "speed": SpeedLoss,
}

LOSS_FUNCTIONS: dict[str, Callable[..., torch.Tensor]] = {
    "sig": sig_loss,
    "sig_rms": sig_rms_loss,
    "si": si_loss,
    "berhu": berhu_loss,
    "l1": l1_loss,
    "speed": speed_loss,
}


def create_loss(name: str, **options: Any) -> nn.Module:
    """Build the loss module registered as ``name`` (see :data:`LOSSES`) with ``options``.

    >>> create_loss("si", alpha=10.0)
    SILoss(loss_weight=1.0)
    """
    try:
        cls = LOSSES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown loss {name!r}; choose from {sorted(LOSSES)}") from None
    try:
        return cls(**options)
    except TypeError as err:
        raise TypeError(f"loss {name!r}: bad options {sorted(options)} ({err})") from err


__all__ = [
    "LOSSES",
    "LOSS_FUNCTIONS",
    "BerHuLoss",
    "L1Loss",
    "SILoss",
    "SigLoss",
    "SigRMSLoss",
    "SpeedLoss",
    "berhu_loss",
    "create_loss",
    "interior_valid",
    "l1_loss",
    "prepare_inputs",
    "si_loss",
    "sig_loss",
    "sig_rms_loss",
    "sobel",
    "speed_loss",
]
