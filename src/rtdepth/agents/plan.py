"""The plan an agent decision produces, and when to make one (the real-time segment rule).

A :class:`Plan` is what the frames of one segment reuse: the restoration (degradation kind and method,
``None`` = leave the frame alone) and the depth expert with its scale. :class:`SegmentRule` says when a new
decision is needed: on the first frame, when the assessed quality class (the report's ``primary`` label)
changes, or every ``every`` frames; never per frame on the hot path.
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
    """Decide on the first frame, on a change of quality class, and every ``every`` frames (0 = never)."""

    every: int = 30

    def __post_init__(self) -> None:
        if self.every < 0:
            raise ValueError(f"every must be >= 0 frames, got {self.every}")

    def reason(self, plan: Plan | None, quality: str, frames_since: int) -> str | None:
        """Why a decision is due (``"start"``, ``"quality a→b"``, ``"every N"``), or ``None``."""
        if plan is None:
            return "start"
        if quality != plan.quality:
            return f"quality {plan.quality}→{quality}"
        if self.every and frames_since >= self.every:
            return f"every {self.every}"
        return None
