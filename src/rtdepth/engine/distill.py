"""Distillation: a trained depth model (the *teacher*) labels the training images (``train.teacher``).

The teacher — a shipped depth model by name (``fastdepth_nyu_metric``), a model folder or a run folder
(:func:`rtdepth.engine.finetune.resolve_init_path`) — is frozen and run on each training batch as it reaches
the student (augmented and fitted to the training size) through the predict contract
(:func:`rtdepth.models.predict.predict_batch`) with **each sample's own camera** (``K`` at the training size):
its depth ``d_T`` comes back at the image's size, in metres of that camera, so it is a target of the same kind
as the ground truth. A canonical-camera teacher needs the samples' ``K``; a fixed-camera teacher ignores it.

With ``λ = train.teacher_weight`` and the run's loss ``L`` (``loss.name``), a step's loss is

    L_step = λ · L(pred, d_T, m_T) + (1 − λ) · L(pred, d_GT, m_GT)     when the batch has a ground-truth pixel,
    L_step = L(pred, d_T, m_T)                                          when it has none,

with ``m_GT`` the usual valid mask and ``m_T`` the pixels where the teacher's depth lies in the sample's depth
range. ``λ = 1`` is pure distillation; samples of a source without ground truth (``data.mix[i].ground_truth:
false``, or a reader's frames whose depth is all 0) are learned from the teacher alone in every case.
"""

from __future__ import annotations

from typing import Any, Sequence

import torch
from torch import nn

from ..data.camera import camera_from_K
from ..models.predict import predict_batch, uses_focal
from .data import valid_mask
from .finetune import resolve_init_path

__all__ = ["Teacher", "distill_loss", "teacher_mask"]


class Teacher:
    """A frozen depth model that labels batches: ``teacher(image [B,3,H,W], K [B,3,3] | None) → [B,1,H,W]``."""

    def __init__(self, spec: str, device: torch.device | str = "cpu") -> None:
        from ..models import load_model

        folder = resolve_init_path(spec)
        self.spec, self.folder = spec, folder
        self.model: nn.Module = load_model(folder).to(device).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.needs_camera = uses_focal(self.model)

    def __call__(self, image: torch.Tensor, K: torch.Tensor | None) -> torch.Tensor:
        if K is None and self.needs_camera:
            raise ValueError(f"train.teacher: {self.spec} is a canonical-camera model and needs each training "
                             f"sample's intrinsics K, but the batch has none (a reader without a camera)")
        cams = [camera_from_K(k) for k in K] if K is not None else None
        return predict_batch(self.model, image, cams).to(image.device)

    def describe(self) -> dict[str, Any]:
        return {"teacher": self.spec, "folder": str(self.folder),
                "model": getattr(self.model, "model_name", type(self.model).__name__),
                "canonical_focal": getattr(self.model, "canonical_focal", None)}


def teacher_mask(depth: torch.Tensor, meta: Sequence[dict[str, Any]]) -> torch.Tensor:
    """Pixels where the teacher's depth lies in each sample's depth range (and is positive and finite)."""
    return valid_mask(depth, meta) & torch.isfinite(depth)


def distill_loss(loss_fn: nn.Module, pred: torch.Tensor, gt: torch.Tensor, gt_mask: torch.Tensor,
                 teacher_depth: torch.Tensor, t_mask: torch.Tensor, weight: float) -> torch.Tensor:
    """``λ·L(pred, d_T) + (1 − λ)·L(pred, d_GT)``, or ``L(pred, d_T)`` without a ground-truth pixel (module doc)."""
    if not 0.0 <= weight <= 1.0:
        raise ValueError(f"train.teacher_weight must lie in [0, 1], got {weight}")
    loss_t = loss_fn(pred, teacher_depth, t_mask)
    if weight >= 1.0 or not bool(gt_mask.any()):
        return loss_t
    return weight * loss_t + (1.0 - weight) * loss_fn(pred, gt, gt_mask)
