"""The plan an agent decision produces, and when to make one (the real-time segment rule).

A :class:`Plan` is what the frames of one segment reuse: the restoration (degradation kind and method,
``None`` = leave the frame alone) and the depth expert with its scale. :class:`SegmentRule` says when a new
decision is needed: on the first frame, when the assessed quality class (the report's ``primary`` label, mild JPEG
counted as clean) has changed for ``hold`` frames in a row, when tracking is lost, when it degrades (the median
inlier ratio — inliers / matches — of the last ``window`` tracked frames below ``inlier_drop`` × that of the plan's
first ``window`` tracked frames; the ratio, not the count, because the count follows the scene's texture), or every ``every`` frames; never per frame on the hot path.
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

from pydantic import BaseModel


@dataclass
class Plan:
    """One segment's processing: ``restore`` kind (``None`` = no restoration) with ``method``; ``expert`` and
    its ``scale``; ``quality`` the class the plan was made for; ``backend`` who decided; ``frame`` where."""

    restore: str | None
    method: str
    expert: str
    scale: float
    quality: str
    backend: str = "embedded"
    frame: int = 0
    fallbacks: list[str] = field(default_factory=list)

    def key(self) -> tuple[Any, ...]:
        """What identifies the plan's behaviour (for comparing plans from two backends)."""
        return (self.restore, self.method if self.restore else None, self.expert, round(self.scale, 4))

    def describe(self) -> str:
        r = f"restore {self.restore}/{self.method}" if self.restore else "no restore"
        return f"{r} → {self.expert} ×{self.scale:.2f}"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["scale"] = round(float(self.scale), 4)
        return d


class PlanAnswer(BaseModel):
    """The Orchestrator's final answer (the SDK's ``output_type``, a JSON object): the plan it states, which
    must be the plan its tool calls made (:func:`answer_problem`)."""

    restore: str | None
    method: str
    expert: str
    scale: float
    quality: str


def answer_problem(answer: Any, restore: str | None, method: str, expert: str, scale: float,
                   quality: str) -> str | None:
    """Why the final ``answer`` cannot be the plan of record (``None``: it can): not a :class:`PlanAnswer`, or a
    field that disagrees with what the tools did (``scale`` within 1 %)."""
    if not isinstance(answer, PlanAnswer):
        return f"the final answer is not a plan ({type(answer).__name__}: {str(answer)[:80]!r})"
    told = {"restore": restore, "method": method if restore else None, "expert": expert, "quality": quality}
    said = {"restore": answer.restore, "method": answer.method if answer.restore else None,
            "expert": answer.expert, "quality": answer.quality}
    wrong = [f"{k} {said[k]!r} (the tools: {told[k]!r})" for k in told if said[k] != told[k]]
    if not (isinstance(answer.scale, (int, float)) and abs(answer.scale - scale) <= 0.01 * abs(scale)):
        wrong.append(f"scale {answer.scale!r} (the tools: {scale:.4g})")
    return f"the final answer disagrees with the tools: {', '.join(wrong)}" if wrong else None


@dataclass
class SegmentRule:
    """Decide on the first frame, when a new quality class has held for ``hold`` frames in a row (hysteresis: one
    misread frame is not a new segment), when tracking has been lost for ``lost`` frames in a row, when tracking
    degrades (``m_recent < inlier_drop · m_ref``: ``m_ref`` the median inlier ratio (inliers / matches) of the
    first ``window`` tracked frames after the last decision, ``m_recent`` that of the last ``window``;
    ``inlier_drop`` 0 = off),
    and every ``every`` frames (0 = never). ``mild_jpeg``: a ``jpeg`` report of at most this severity counts as
    ``clean`` (a JPEG stream's own compression is not a degradation worth restoring). Every decision starts the
    counts afresh: the new plan is judged by its own frames."""

    every: int = 30
    hold: int = 3
    lost: int = 2
    mild_jpeg: int = 2
    inlier_drop: float = 0.6
    window: int = 5
    _pending: str | None = field(default=None, repr=False)
    _count: int = field(default=0, repr=False)
    _lost_run: int = field(default=0, repr=False)
    _ref: list[float] = field(default_factory=list, repr=False)
    _recent: deque = field(default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        if self.every < 0:
            raise ValueError(f"every must be >= 0 frames, got {self.every}")
        if self.hold < 1 or self.lost < 1 or self.window < 1:
            raise ValueError(f"hold, lost and window must be >= 1 frame, got {self.hold}, {self.lost}, {self.window}")
        if not 0.0 <= self.inlier_drop < 1.0:
            raise ValueError(f"inlier_drop must be in [0, 1) (0 = off), got {self.inlier_drop}")
        self._recent = deque(maxlen=self.window)

    def quality_class(self, primary: str, severity: int | None = None) -> str:
        """The class a report stands for: its ``primary`` label, except mild JPEG, which is ``clean``."""
        if primary == "jpeg" and severity is not None and severity <= self.mild_jpeg:
            return "clean"
        return primary

    def track(self, ok: bool | None, inliers: int = 0, matches: int = 0) -> None:
        """Record the last odometry step (``None``: no odometry) with its inlier and match counts: a run of
        ``lost`` failures, or a falling inlier ratio, asks for a decision (a step without matches — the first
        frame — has no ratio)."""
        self._lost_run = self._lost_run + 1 if ok is False else 0
        if ok and matches > 0:
            ratio = inliers / matches
            (self._ref if len(self._ref) < self.window else self._recent).append(ratio)

    def degraded(self) -> tuple[float, float] | None:
        """``(m_ref, m_recent)``, the median inlier ratios, when tracking has degraded since the last decision."""
        if not self.inlier_drop or len(self._ref) < self.window or len(self._recent) < self.window:
            return None
        ref, recent = statistics.median(self._ref), statistics.median(self._recent)
        return (ref, recent) if recent < self.inlier_drop * ref else None

    def _decided(self, why: str) -> str:
        self._pending, self._count, self._lost_run = None, 0, 0
        self._ref.clear()
        self._recent.clear()
        return why

    def reason(self, plan: Plan | None, quality: str, frames_since: int) -> str | None:
        """Why a decision is due (``"start"``, ``"quality a→b"``, ``"tracking lost …"``, ``"tracking degraded
        …"``, ``"every N"``), or ``None``."""
        if plan is None:
            return self._decided("start")
        if quality != plan.quality:
            self._count = self._count + 1 if quality == self._pending else 1
            self._pending = quality
            if self._count >= self.hold:
                return self._decided(f"quality {plan.quality}→{quality}")
        else:
            self._pending, self._count = None, 0
        if self._lost_run >= self.lost:
            return self._decided(f"tracking lost for {self.lost} frames")
        drop = self.degraded()
        if drop is not None:
            return self._decided(f"tracking degraded: inlier ratio {drop[0]:.2f} → {drop[1]:.2f}")
        if self.every and frames_since >= self.every:
            return self._decided(f"every {self.every}")
        return None
