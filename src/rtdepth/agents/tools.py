"""The agents' tools: the real rtdepth functions on the current frame, with typed arguments.

Each tool is a plain function on a :class:`FrameContext` (so the frame loop calls the very same code for the
frames between decisions); its record in :mod:`.toolbox` (the one place to add a tool) gives the SDK's
``FunctionTool`` with its JSON schema, the agent that holds it and the embedded policy's rule. Tools answer
the model with a short JSON observation (never the arrays).

- ``assess_quality(frame)`` — :func:`rtdepth.perception.assess` (the shipped assessor by default);
- ``restore_image(frame, degradation, method)`` — :func:`rtdepth.perception.restore` for that kind;
- ``estimate_depth(frame, expert)`` — the router: ``"auto"`` = its policy (:meth:`Router.decide`), or a
  named expert at the policy's scale for it; then :meth:`Router.run`;
- ``vo_step(frame)`` — the :class:`rtdepth.slam.SlamRunner` stages ``begin`` + ``track`` on the camera's frame
  and the estimated depth; a plan switch is tracked with the previous plan's depth, then re-anchored (the
  odometry never compares one plan's depth with another's);
- ``map_update(frame)`` — the runner's ``integrate`` stage: TSDF fusion at the estimated pose (held-out frames
  are not fused);

:func:`end_frame` closes the frame with the runner's ``record`` stage (its frame log), so a frame the agents
handle and a frame of ``SlamRunner.step`` leave the same log and pose.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..data.camera import Camera
from ..data.sample import image_tensor
from ..models.predict import resize_image
from ..perception import METHODS, QualityReport, assess, kind_names, restore
from ..perception.report import one_hot
from ..route import RouteDecision, Router
from .scale import depth_key, split_key


class ToolError(ValueError):
    """A tool call the model got wrong (its message goes back to the model as the observation)."""


@dataclass
class FrameContext:
    """The state the tools share: resources (assessor, router, SLAM runner) and the current frame's results."""

    router: Router
    assessor: Any = "learned"
    camera: Camera | None = None  # the frames' intrinsics (None: the assumed camera); reaches the depth experts
    map_scale: Any = None  # rtdepth.agents.scale.MapScale: one metric scale per map (None: the router's per decision)
    slam: Any = None  # rtdepth.slam.run.SlamRunner or None
    frame: Any = None  # rtdepth.slam.sequence.SlamFrame
    report: QualityReport | None = None
    rgb: np.ndarray | None = None  # the frame after restoration (uint8 [H,W,3])
    restored: dict[str, Any] | None = None
    depth: np.ndarray | None = None
    #: ``(camera image, depth by the previous plan)`` when this frame's decision changed the depth key (expert
    #: or restoration): the odometry tracks the switch with them and re-anchors on this plan's ``depth``
    reference: tuple[np.ndarray, np.ndarray] | None = None
    #: the map's depth key and its scale before this frame's first ``estimate_depth`` (the plan the odometry's
    #: keyframe was tracked with; a repeated call in the frame compares against it, not against itself)
    before: tuple[str | None, float | None] | None = None
    decision: RouteDecision | None = None
    #: the SLAM runner's stages on this frame: tracked (``begin`` + ``track``/``lose`` ran), their result
    #: (``None``: lost before the first pose), why it was lost, mapped (``integrate`` ran) and its outcome
    tracked: bool = False
    track: Any = None  # rtdepth.slam.vo.TrackResult or None
    lost_reason: str | None = None
    mapped: bool = False
    fused: bool = False
    held: bool = False
    fusion_note: str | None = None
    ms: dict[str, float] = field(default_factory=dict)
    ms_runner: dict[str, float] = field(default_factory=dict)  # the runner's own stage times for its frame log
    calls: list[tuple[str, dict[str, Any]]] = field(default_factory=list)

    def start(self, frame: Any) -> None:
        """A new frame: forget the previous frame's results."""
        self.frame, self.report, self.rgb, self.restored = frame, None, frame.rgb, None
        self.depth, self.reference, self.before, self.decision = None, None, None, None
        self.tracked, self.track, self.lost_reason = False, None, None
        self.mapped, self.fused, self.held, self.fusion_note = False, False, False, None
        self.ms, self.ms_runner, self.calls = {}, {}, []

    def _check_frame(self, frame: int) -> None:
        if self.frame is None:
            raise ToolError("no frame is loaded")
        if int(frame) != self.frame.index:
            raise ToolError(f"frame {frame} is not the current frame ({self.frame.index})")


def _timed(ctx: FrameContext, stage: str, t0: float) -> float:
    ms = (time.perf_counter() - t0) * 1e3
    ctx.ms[stage] = ctx.ms.get(stage, 0.0) + ms
    return ms


# -- the tool functions (plain; the frame loop calls them directly) ---------------------------------------
def assess_quality(ctx: FrameContext, frame: int) -> dict[str, Any]:
    """Assess the frame: ``primary`` label, ``severity`` 0..5, ``score`` (1 = clean), top probabilities."""
    ctx._check_frame(frame)
    t0 = time.perf_counter()
    if ctx.report is None:  # once per frame: the frame loop's class check and the Assessor share it
        ctx.report = assess(ctx.frame.rgb, ctx.assessor)
    ms = _timed(ctx, "assess", t0)
    ctx.calls.append(("assess_quality", {"frame": int(frame)}))
    top = sorted(ctx.report.probs.items(), key=lambda kv: -kv[1])[:3]
    return {"frame": ctx.frame.index, "primary": ctx.report.primary, "severity": ctx.report.severity,
            "score": round(ctx.report.score, 3), "top": {k: round(v, 3) for k, v in top}, "ms": round(ms, 1)}


def restore_image(ctx: FrameContext, frame: int, degradation: str, method: str = "auto") -> dict[str, Any]:
    """Restore the frame as ``degradation`` with ``method``; the assessed severity is kept when it matches."""
    ctx._check_frame(frame)
    if degradation not in kind_names():
        raise ToolError(f"degradation must be one of {list(kind_names())}, got {degradation!r}")
    if method not in METHODS:
        raise ToolError(f"method must be one of {list(METHODS)}, got {method!r}")
    t0 = time.perf_counter()
    src = ctx.frame.rgb
    ctx.rgb, severity = _restored(ctx, degradation, method)
    ms = _timed(ctx, "restore", t0)
    change = float(np.abs(ctx.rgb.astype(np.float32) - src.astype(np.float32)).mean() / 255.0)
    ctx.restored = {"degradation": degradation, "method": method, "severity": severity}
    ctx.calls.append(("restore_image", {"frame": int(frame), "degradation": degradation, "method": method}))
    return {"frame": ctx.frame.index, "restored": degradation, "method": method, "severity": severity,
            "mean_abs_change": round(change, 4), "ms": round(ms, 1)}


def _restored(ctx: FrameContext, degradation: str, method: str) -> tuple[np.ndarray, int]:
    """The camera's frame restored as ``degradation`` with ``method`` and the severity used (the assessed one
    when the assessment names that kind, else the assessed severity or 3); no side effect on ``ctx``."""
    rep = ctx.report
    if rep is None or rep.primary != degradation:
        sev = rep.severity if rep is not None and rep.severity > 0 else 3
        rep = QualityReport(score=1.0 - sev / 5.0, probs=one_hot(degradation), primary=degradation,
                            severity=sev, source="plan")
    return restore(ctx.frame.rgb, rep, method=method), rep.severity


def restoration_of(ctx: FrameContext) -> tuple[str, str] | None:
    """The frame's restoration as ``(degradation, method)`` (``None``: the camera's frame as it is)."""
    r = ctx.restored
    return (r["degradation"], r["method"]) if r and r["method"] != "none" else None


def _tensor(rgb: np.ndarray) -> torch.Tensor:
    return image_tensor(rgb)[None]


def _router_input(router: Router, x: torch.Tensor) -> torch.Tensor:
    return resize_image(x, router.input_size)


@torch.inference_mode()
def choose_expert(router: Router, rgb: np.ndarray, expert: str = "auto") -> RouteDecision:
    """The router's decision for ``rgb``: its policy (``"auto"``) or the named expert at the policy's scale."""
    x = _router_input(router, _tensor(rgb))
    if expert == "auto":
        return router.decide(x)[0]
    if expert not in router.experts:
        raise ToolError(f"expert must be 'auto' or one of {router.experts}, got {expert!r}")
    probs, scales = router.policy_outputs(x)
    k = router.experts.index(expert)
    return RouteDecision(expert, k, float(scales[0, k]) if router.use_scale else 1.0,
                         [float(p) for p in probs[0]])


@torch.inference_mode()
def run_expert(router: Router, rgb: np.ndarray, decision: RouteDecision, camera: Camera | None = None) -> np.ndarray:
    """Depth ``[H,W]`` (metres) at the frame's resolution from ``decision``'s expert and scale, the camera's focal
    length reaching canonical-camera experts (the predict contract; None: the assumed camera)."""
    H, W = rgb.shape[:2]
    d = router.predict_decided(_tensor(rgb), [decision], camera)
    d = d.float().cpu().numpy().reshape(H, W)
    return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)


def estimate_depth(ctx: FrameContext, frame: int, expert: str = "auto") -> dict[str, Any]:
    """Routed depth for the (restored) frame; the observation names the expert, scale and depth range."""
    ctx._check_frame(frame)
    t0 = time.perf_counter()
    ctx.decision = choose_expert(ctx.router, ctx.rgb, expert)
    if ctx.map_scale is not None:  # the map keeps one scale: the decision's expert + restoration is tied to it
        current = restoration_of(ctx)
        images: dict[Any, np.ndarray] = {current: ctx.rgb, None: ctx.frame.rgb}
        seen: dict[tuple[str, float], np.ndarray] = {}

        def image_of(key: str) -> np.ndarray:  # this frame as the plan of ``key`` restores it
            restoration = split_key(key)[1]
            if restoration not in images:
                images[restoration] = _restored(ctx, *restoration)[0]
            return images[restoration]

        def depth_of(key: str, scale: float) -> np.ndarray:  # this frame's depth as the plan of ``key`` gives it
            if (key, scale) not in seen:
                name = split_key(key)[0]
                seen[key, scale] = run_expert(ctx.router, image_of(key),
                                              RouteDecision(name, ctx.router.experts.index(name), scale, []),
                                              ctx.camera)
            return seen[key, scale]

        key = depth_key(ctx.decision.expert, current)
        if ctx.before is None:
            was = ctx.map_scale.current
            ctx.before = (was, ctx.map_scale.scales.get(was) if was is not None else None)
        before, old = ctx.before
        ctx.decision = ctx.map_scale.apply(ctx.decision, depth_of, ctx.frame.index, key=key)
        # a plan switch: the odometry's keyframe holds the previous plan's depth (see FrameContext.reference)
        ctx.reference = (ctx.frame.rgb, depth_of(before, old)) if old is not None and before != key else None
    ctx.depth = run_expert(ctx.router, ctx.rgb, ctx.decision, ctx.camera)
    ms = _timed(ctx, "depth", t0)
    ctx.calls.append(("estimate_depth", {"frame": int(frame), "expert": expert}))
    valid = ctx.depth[ctx.depth > 0]
    return {"frame": ctx.frame.index, "expert": ctx.decision.expert, "scale": round(ctx.decision.scale, 4),
            "confidence": round(max(ctx.decision.probs), 3),
            "depth_median_m": round(float(np.median(valid)), 3) if valid.size else None, "ms": round(ms, 1)}


def vo_step(ctx: FrameContext, frame: int) -> dict[str, Any]:
    """One odometry step on the camera's frame with the estimated depth (``estimate_depth`` first); on a plan
    switch it is tracked with the previous plan's depth and re-anchored (``FrameContext.reference``)."""
    ctx._check_frame(frame)
    if ctx.slam is None:
        raise ToolError("SLAM is off for this run (perceive --slam turns it on)")
    if ctx.depth is None:
        raise ToolError("no depth for this frame yet: call estimate_depth first")
    if not ctx.tracked:
        _track(ctx)
    res = ctx.track
    ctx.calls.append(("vo_step", {"frame": int(frame)}))
    if res is None:
        return {"frame": ctx.frame.index, "ok": False, "keyframe": False, "inliers": 0, "reason": ctx.lost_reason}
    return {"frame": ctx.frame.index, "ok": bool(res.ok), "keyframe": bool(res.keyframe),
            "inliers": int(res.n_inliers), "reason": res.reason}


def _track(ctx: FrameContext) -> None:
    """The SLAM runner's ``begin`` + ``track`` stages on the frame with the estimated depth; once per frame.
    An odometry failure is the runner's ``lose`` (a lost frame at the predicted pose), not the end of the run."""
    t0 = time.perf_counter()
    runner, f = ctx.slam, ctx.frame
    runner.begin(f)
    ctx.tracked = True
    try:
        # the odometry sees the camera's frame: a restoration changes the photometry at each plan switch
        # (tracking the restored frames lost 2 of 40 real 7-Scenes frames, 3 with the re-anchoring)
        ctx.track = runner.track(f, ctx.frame.rgb, ctx.depth, ctx.reference)
    except Exception as err:  # noqa: BLE001 - an odometry failure is a lost frame, not the end of the run
        ctx.lost_reason = f"odometry failed: {type(err).__name__}: {str(err)[:200]}"
        ctx.track = runner.lose(f, ctx.lost_reason)
    else:
        ctx.ms_runner["vo"] = ctx.track.ms
    _timed(ctx, "vo", t0)


def map_update(ctx: FrameContext, frame: int) -> dict[str, Any]:
    """Fuse the frame into the TSDF map at its estimated pose (``vo_step`` first; held-out frames are kept
    out of the map for the map-quality views): the SLAM runner's ``integrate`` stage and its fusion guard."""
    ctx._check_frame(frame)
    if ctx.slam is None or not ctx.slam.mapping:
        raise ToolError("there is no map in this run (perceive --slam turns it on)")
    if not ctx.tracked:
        raise ToolError("the frame has no pose yet: call vo_step first")
    if not ctx.mapped:  # idempotent: a repeated call does not fuse the frame twice
        ctx.mapped = True
        t0 = time.perf_counter()
        ctx.fused, ctx.fusion_note, ctx.held = ctx.slam.integrate(ctx.frame, ctx.rgb, ctx.depth, ctx.track)
        ms = _timed(ctx, "fusion", t0)
        if ctx.fused:
            ctx.ms_runner["fusion"] = ms
    ctx.calls.append(("map_update", {"frame": int(frame)}))
    out = {"frame": ctx.frame.index, "fused": bool(ctx.fused), "held_out": bool(ctx.held)}
    return {**out, "reason": ctx.fusion_note} if ctx.fusion_note else out


def end_frame(ctx: FrameContext) -> Any:
    """Close the frame in the SLAM runner (its ``record`` stage: the frame's log) once it was tracked;
    the log (``None``: SLAM off or the frame never tracked)."""
    if ctx.slam is None or not ctx.tracked:
        return None
    ms = {k: ctx.ms[k] for k in ("restore", "depth") if k in ctx.ms}
    r = ctx.restored if restoration_of(ctx) is not None else None
    return ctx.slam.record(ctx.frame, ctx.track, held=ctx.slam.is_held_out(ctx.frame.index), fused=ctx.fused,
                           note=ctx.fusion_note, ms={**ms, **ctx.ms_runner},
                           restored=f"{r['degradation']}:{r['severity']}" if r else None, reason=ctx.lost_reason)


# -- the observation the agents see --------------------------------------------------------------------
def observe(fn: Any, ctx: FrameContext, **arguments: Any) -> str:
    """The tool's JSON observation; a wrong call or a failure inside the tool becomes ``{"error": ...}``
    (the model sees it and the frame loop goes on). The tools' records are in :mod:`.toolbox`."""
    try:
        return json.dumps(fn(ctx, **arguments))
    except ToolError as err:
        return json.dumps({"error": str(err)})
    except Exception as err:  # noqa: BLE001 - reported to the model and the trace, never raised into the run
        return json.dumps({"error": f"{fn.__name__} failed: {type(err).__name__}: {str(err)[:300]}"})
