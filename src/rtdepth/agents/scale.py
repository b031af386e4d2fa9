"""One metric scale per map: re-deciding the expert or the restoration must not move the map.

The router gives each frame an expert ``a`` and a scale ``s_a`` (MAV-SLAM §4.3: ``d = s_a · D_a``). The raw
depth ``D`` is a function of the expert *and* of the image it sees: a restoration (low light, haze) changes
``D`` on the same frame (up to ×1.24 on real 7-Scenes frames), so a scale belongs to a *depth key* — the
expert and the plan's restoration (:func:`depth_key`), not the expert alone. Taking a new
``s_a`` at every decision changes the map's metric scale at every decision (a ×0.5 … ×2.3 jump on clean real
frames), and odometry fed by that depth draws a trajectory in a new unit each segment. :class:`MapScale` keeps
one scale for the whole map instead:

1. the first decision fixes it: the applied scale of the first expert is the router's ``s_a``;
2. a later decision whose key ``b`` is new (another expert, or another restoration) is *tied* to the map on
   its own frame: ``s_b = median(d_current) / median(D_b)`` over the pixels where both are valid, with
   ``d_current`` the depth the current plan (its expert and restoration) gives that frame — so the depth (and
   the map, and the odometry's keyframe depth) is continuous across the switch. A new restoration is tied to
   its expert *on the camera's frame* (``d_current`` = that expert's depth of the unrestored frame) when that
   expert's key is known: the current plan may be another restoration, wrong for the new condition (on the
   rendered sequence of benchmarks/agents_pipeline.py, haze tied to the low-light restoration of a haze frame
   gave the haze segment abs_rel 0.27 against 0.17).
   A decision whose key is known keeps that key's scale;
3. the router's scale at each decision on the camera's frame (no restoration: on a restored one the router's
   scale is what the tie replaces) is kept as *evidence*, ``r = s_router / s_applied`` (how much the router
   would rescale the map). The map's scale changes only when the median of the last ``window`` pieces of
   evidence departs from 1 by more than ``tolerance`` — then every applied scale is multiplied by that median
   at once, the evidence is cleared and the change is recorded (:attr:`changes`). A single decision never
   moves the map.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

__all__ = ["MapScale", "depth_key", "split_key"]


def depth_key(expert: str, restoration: tuple[str, str] | None = None) -> str:
    """The key of a plan's depth: ``expert`` alone, or ``expert+degradation/method`` with a restoration."""
    return expert if restoration is None else f"{expert}+{restoration[0]}/{restoration[1]}"


def split_key(key: str) -> tuple[str, tuple[str, str] | None]:
    """The inverse of :func:`depth_key`: ``(expert, (degradation, method) or None)``."""
    expert, _, rest = key.partition("+")
    if not rest:
        return expert, None
    degradation, _, method = rest.partition("/")
    return expert, (degradation, method)


@dataclass
class MapScale:
    """See the module docstring. ``window``: decisions of evidence needed to rescale; ``tolerance``: relative
    departure of their median from 1 that counts as evidence of a wrong scale."""

    window: int = 5
    tolerance: float = 0.3
    scales: dict[str, float] = field(default_factory=dict)  # applied scale per depth key, in the map's units
    current: str | None = None  # the depth key of the current plan
    evidence: list[float] = field(default_factory=list)
    changes: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError(f"window must be >= 1 decision, got {self.window}")
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"tolerance must be a positive number, got {self.tolerance}")

    @staticmethod
    def tie_ratio(reference: np.ndarray, candidate: np.ndarray) -> float | None:
        """``median(reference) / median(candidate)`` over pixels valid (finite, > 0) in both; None if none are."""
        m = np.isfinite(reference) & np.isfinite(candidate) & (reference > 0) & (candidate > 0)
        if not m.any():
            return None
        return float(np.median(reference[m]) / np.median(candidate[m]))

    def apply(self, decision: Any, depth_of: Callable[[str, float], np.ndarray], frame: int | None = None,
              key: str | None = None) -> Any:
        """The ``decision`` (a :class:`rtdepth.route.RouteDecision`) with its scale replaced by the map's.

        ``key``: the decision's depth key (:func:`depth_key`; default its expert). ``depth_of(key, scale)``
        computes the frame's depth for that key at that scale; it is called only when a new key must be tied to
        the map (twice: the current plan's depth and the new key's at scale 1)."""
        proposed = float(decision.scale)
        if not (math.isfinite(proposed) and proposed > 0):
            proposed = 1.0
        name = key if key is not None else decision.expert
        if not self.scales:  # the first decision fixes the map's scale
            self.scales[name] = proposed
        expert, restoration = split_key(name)
        if self.scales and name not in self.scales:  # a new key: tied to the map on this frame
            # a restoration is tied to its expert on the camera's frame when that key is known (the current plan
            # may be another restoration, wrong for the new condition), anything else to the current plan
            anchor = expert if restoration is not None and expert in self.scales else self.current
            if anchor is not None:
                ref = depth_of(anchor, self.scales[anchor])
                cand = depth_of(name, 1.0)
                ratio = self.tie_ratio(ref, cand)
                if ratio is not None and math.isfinite(ratio) and ratio > 0:
                    self.scales[name] = ratio
            self.scales.setdefault(name, proposed)
        self.current = name
        applied = self.scales[name]
        if restoration is None:  # the router's scale for a restored image is what the tie replaces: no evidence
            self.evidence.append(proposed / applied)
            self.evidence = self.evidence[-self.window:]
        if restoration is None and len(self.evidence) >= self.window:
            med = statistics.median(self.evidence)
            if abs(med - 1.0) > self.tolerance:
                for k in self.scales:
                    self.scales[k] *= med
                self.changes.append({"frame": frame, "factor": round(med, 4),
                                     "reason": f"the router's scale departed from the map's by ×{med:.2f} over the "
                                               f"last {self.window} decisions"})
                self.evidence.clear()
                applied = self.scales[name]
        return replace(decision, scale=applied)

    def to_dict(self) -> dict[str, Any]:
        return {"scales": {k: round(v, 4) for k, v in self.scales.items()}, "current": self.current,
                "changes": list(self.changes), "window": self.window, "tolerance": self.tolerance}
