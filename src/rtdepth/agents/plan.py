"""The plan an agent decision produces, and when to make one (the real-time segment rule).

A :class:`Plan` is what the frames of one segment reuse: the restoration (degradation kind and method,
``None`` = leave the frame alone) and the depth expert with its scale. :class:`SegmentRule` says when a new
decision is needed: on the first frame, when the assessed quality class (the report's ``primary`` label, mild JPEG
counted as clean) has changed for ``hold`` frames in a row, when tracking is lost, or every ``every`` frames; never
per frame on the hot path.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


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


@dataclass
class SegmentRule:
    """Decide on the first frame, when a new quality class has held for ``hold`` frames in a row (hysteresis: one
    misread frame is not a new segment), when tracking has been lost for ``lost`` frames in a row, and every
    ``every`` frames (0 = never). ``mild_jpeg``: a ``jpeg`` report of at most this severity counts as ``clean``
    (a JPEG stream's own compression is not a degradation worth restoring)."""

    every: int = 30
    hold: int = 3
    lost: int = 2
    mild_jpeg: int = 2
    _pending: str | None = field(default=None, repr=False)
    _count: int = field(default=0, repr=False)
    _lost_run: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        if self.every < 0:
            raise ValueError(f"every must be >= 0 frames, got {self.every}")
        if self.hold < 1 or self.lost < 1:
            raise ValueError(f"hold and lost must be >= 1 frame, got {self.hold}, {self.lost}")

    def quality_class(self, primary: str, severity: int | None = None) -> str:
        """The class a report stands for: its ``primary`` label, except mild JPEG, which is ``clean``."""
        if primary == "jpeg" and severity is not None and severity <= self.mild_jpeg:
            return "clean"
        return primary

    def track(self, ok: bool | None) -> None:
        """Record the last odometry step (``None``: no odometry); a run of ``lost`` failures asks for a decision."""
        self._lost_run = self._lost_run + 1 if ok is False else 0

    def reason(self, plan: Plan | None, quality: str, frames_since: int) -> str | None:
        """Why a decision is due (``"start"``, ``"quality a→b"``, ``"tracking lost"``, ``"every N"``), or ``None``."""
        if plan is None:
            self._pending, self._count = None, 0
            return "start"
        if quality != plan.quality:
            self._count = self._count + 1 if quality == self._pending else 1
            self._pending = quality
            if self._count >= self.hold:
                self._pending, self._count = None, 0
                return f"quality {plan.quality}→{quality}"
        else:
            self._pending, self._count = None, 0
        if self._lost_run >= self.lost:
            self._lost_run = 0
            return f"tracking lost for {self.lost} frames"
        if self.every and frames_since >= self.every:
            return f"every {self.every}"
        return None
