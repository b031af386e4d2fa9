"""The ``perceive`` frame loop: assess every frame, let the agents decide per segment, reuse the plan between.

Per frame (the hot path): ``assess_quality`` (the shipped CNN; it is also the segment rule's class check),
then, with the current :class:`Plan`, ``restore_image`` (when the plan restores), ``estimate_depth`` with the
plan's expert and scale, and with SLAM ``vo_step`` + ``map_update`` — the very tool functions the agents
call. When :class:`SegmentRule` says a decision is due (start, quality class change, every N frames) the
frame goes through :meth:`Team.decide` instead, and its plan is kept for the frames that follow.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..route import RouteDecision, Router
from .plan import Plan, SegmentRule
from .scale import MapScale
from .team import Team
from .tools import (FrameContext, assess_quality, choose_expert, end_frame, map_update,
                    restore_image, run_expert, vo_step)
from .trace import TraceWriter

STAGES = ("assess", "restore", "depth", "vo", "fusion")


def depth_errors(pred: np.ndarray, gt: np.ndarray | None, min_depth: float = 1e-3) -> dict[str, float] | None:
    """abs_rel = mean(|d − d*| / d*) and δ1 = mean(max(d/d*, d*/d) < 1.25) over pixels with d* > min_depth."""
    if gt is None:
        return None
    m = (gt > min_depth) & (pred > 0)
    if not m.any():
        return None
    d, g = pred[m].astype(np.float64), gt[m].astype(np.float64)
    return {"abs_rel": float(np.mean(np.abs(d - g) / g)), "delta1": float(np.mean(np.maximum(d / g, g / d) < 1.25))}


@dataclass
class FrameRecord:
    index: int
    name: str
    quality: str | None
    severity: int | None
    decision: str | None
    plan: str | None
    restored: str | None
    expert: str | None
    ms: dict[str, float]
    total_ms: float
    error: str | None = None
    depth: dict[str, float] | None = None
    ok: bool | None = None


@dataclass
class Perceiver:
    """The loop's state. ``fixed``: an expert name for the baseline (no agents, no restoration, that expert at
    the router's scale for the first frame), else ``None`` (the agents decide)."""

    router: Router
    team: Team | None
    trace: TraceWriter
    rule: SegmentRule = field(default_factory=SegmentRule)
    assessor: Any = "learned"
    slam: Any = None
    fixed: str | None = None
    camera: Any = None  # rtdepth.data.camera.Camera of the frames (None: the assumed camera)
    map_scale: MapScale | None = field(default_factory=MapScale)  # None: the router's scale at each decision
    plan: Plan | None = None
    records: list[FrameRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.team is None and self.fixed is None:
            raise ValueError("Perceiver: give a team (agents) or a fixed expert")
        if self.fixed is not None and self.fixed not in self.router.experts:
            raise ValueError(f"fixed expert must be one of {self.router.experts}, got {self.fixed!r}")
        self.ctx = FrameContext(router=self.router, assessor=self.assessor, slam=self.slam, camera=self.camera,
                                map_scale=self.map_scale)

    def _apply(self, ctx: FrameContext, plan: Plan) -> None:
        i = ctx.frame.index
        if plan.restore is not None:
            restore_image(ctx, i, plan.restore, plan.method)
        t0 = time.perf_counter()
        k = self.router.experts.index(plan.expert)
        ctx.decision = RouteDecision(plan.expert, k, plan.scale, [])
        ctx.depth = run_expert(self.router, ctx.rgb, ctx.decision, ctx.camera)
        ctx.ms["depth"] = ctx.ms.get("depth", 0.0) + (time.perf_counter() - t0) * 1e3
        if self.slam is not None:
            vo_step(ctx, i)
            if self.slam.mapping:
                map_update(ctx, i)

    def process(self, frame: Any, report: Any = None) -> FrameRecord:
        """One frame through the pipeline; the frame's outputs stay in ``self.ctx`` until the next call.
        ``report``: the frame's quality report when it was assessed ahead (``perceive``'s prefetch thread)."""
        t0 = time.perf_counter()
        ctx = self.ctx
        ctx.start(frame)
        ctx.report = report
        self.trace.frame = frame.index
        if frame.rgb is None:
            if self.slam is not None:
                self.slam.step(frame)  # no depth is needed: the runner keeps the trajectory dense (predicted pose)
            rec = FrameRecord(frame.index, frame.name, None, None, None, None, None, None, {}, 0.0,
                              error=f"unreadable frame: {frame.error}")
            self.records.append(rec)
            return rec
        reason = None
        if self.fixed is None:
            assess_quality(ctx, frame.index)
            since = frame.index - self.plan.frame if self.plan is not None else 0
            quality = self.rule.quality_class(ctx.report.primary, ctx.report.severity)
            reason = self.rule.reason(self.plan, quality, since)
        elif self.plan is None:
            d = choose_expert(self.router, frame.rgb, self.fixed)
            self.plan = Plan(None, "none", d.expert, d.scale, "any", backend="fixed", frame=frame.index)
        if reason is not None:
            self.plan = self.team.decide(ctx, reason)
            self.plan.quality = quality  # the class the rule compares (mild JPEG is clean)
            if self.slam is not None and not ctx.mapped and self.slam.mapping and ctx.tracked:
                map_update(ctx, frame.index)
        else:
            self._apply(ctx, self.plan)
        res = ctx.track
        ok = bool(res is not None and res.ok) if ctx.tracked else None
        if ok:  # the odometry's state: lost frames and the inlier ratio feed the segment rule
            self.rule.track(True, int(res.n_inliers), int(res.n_matches))
        elif ok is not None:
            self.rule.track(False)
        end_frame(ctx)  # the SLAM runner's frame log
        total = (time.perf_counter() - t0) * 1e3
        rep = ctx.report
        rec = FrameRecord(frame.index, frame.name, rep.primary if rep else None, rep.severity if rep else None,
                          reason, self.plan.describe(), ctx.restored["degradation"] if ctx.restored else None,
                          ctx.decision.expert if ctx.decision else None,
                          {k: round(v, 3) for k, v in ctx.ms.items()}, round(total, 3),
                          depth=depth_errors(ctx.depth, frame.depth) if ctx.depth is not None else None,
                          ok=ok)
        self.records.append(rec)
        return rec

    def summary(self) -> dict[str, Any]:
        """Degradations seen, restorations applied, experts chosen, decisions, fallbacks, per-stage ms."""
        recs = [r for r in self.records if r.error is None]
        dec = [r for r in recs if r.decision is not None]
        plain = [r for r in recs if r.decision is None]

        def med(vals: list[float]) -> float | None:
            return round(statistics.median(vals), 3) if vals else None

        stages = {s: med([r.ms[s] for r in recs if s in r.ms]) for s in STAGES}
        d_rel = [r.depth["abs_rel"] for r in recs if r.depth]
        d_d1 = [r.depth["delta1"] for r in recs if r.depth]
        fallbacks = [x for x in self.trace.records if x["event"] == "fallback"]
        return {
            "frames": len(self.records), "failed": len(self.records) - len(recs),
            "failed_frames": [{"index": r.index, "name": r.name, "reason": r.error} for r in self.records if r.error],
            "degradations_seen": dict(Counter(r.quality for r in recs)),
            "restorations_applied": dict(Counter(r.restored for r in recs if r.restored)),
            "experts_chosen": dict(Counter(r.expert for r in recs if r.expert)),
            "decisions": [{"frame": r.index, "reason": r.decision, "plan": r.plan} for r in dec],
            "fallbacks": len(fallbacks),
            "ms_per_stage_median": {k: v for k, v in stages.items() if v is not None},
            "ms_per_frame_median": {"without_decision": med([r.total_ms for r in plain]),
                                    "with_decision": med([r.total_ms for r in dec])},
            "fps_median": round(1e3 / statistics.median([r.total_ms for r in recs]), 2) if recs else None,
            "depth": ({"abs_rel": round(float(np.mean(d_rel)), 4), "delta1": round(float(np.mean(d_d1)), 4),
                       "frames": len(d_rel), "reference": "the input's depth (sensor / ground truth)"}
                      if d_rel else None),
            "backend": self.team.backend if self.team is not None else f"fixed:{self.fixed}",
            "decision_backends": dict(Counter(x.get("backend") for x in self.trace.records
                                              if x["event"] == "decision")),
            "map_scale": self.map_scale.to_dict() if self.map_scale is not None else None,
            "decide_every": self.rule.every, "quality_hold": self.rule.hold,
        }
