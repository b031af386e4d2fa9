"""The quality report every assessor returns."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from .registry import CLEAN, labels


@dataclass
class QualityReport:
    """One frame's assessment.

    ``score`` in [0, 1] (1 = clean) is ``1 − E[severity]/5``; ``probs`` has one probability per label
    (``clean`` and each kind, summing to 1); ``primary`` is the most probable label; ``severity`` is 0 for
    clean, else 1..5; ``source`` names the assessor; ``ms`` its wall time; ``details`` anything it measured.
    """

    score: float
    probs: dict[str, float]
    primary: str
    severity: int
    source: str
    ms: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.primary not in labels():
            raise ValueError(f"primary must be one of {list(labels())}, got {self.primary!r}")
        if self.primary == CLEAN and self.severity != 0:
            raise ValueError(f"a clean report has severity 0, got {self.severity}")
        if self.primary != CLEAN and not 1 <= self.severity <= 5:
            raise ValueError(f"severity of {self.primary!r} must be 1..5, got {self.severity}")
        if not 0.0 <= self.score <= 1.0:
            raise ValueError(f"score must be in [0,1], got {self.score}")

    @property
    def clean(self) -> bool:
        return self.primary == CLEAN

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["score"] = round(float(self.score), 4)
        d["probs"] = {k: round(float(v), 4) for k, v in self.probs.items()}
        d["ms"] = round(float(self.ms), 3)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "QualityReport":
        return cls(score=float(d["score"]), probs={k: float(v) for k, v in d["probs"].items()},
                   primary=str(d["primary"]), severity=int(d["severity"]), source=str(d.get("source", "")),
                   ms=float(d.get("ms", 0.0)), details=dict(d.get("details", {})))


def one_hot(label: str, confidence: float = 1.0) -> dict[str, float]:
    """``probs`` with ``confidence`` on ``label`` and the rest spread evenly over the other labels."""
    names = labels()
    rest = (1.0 - confidence) / (len(names) - 1)
    return {k: (confidence if k == label else rest) for k in names}
