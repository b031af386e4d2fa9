"""The SLAM driver: depth source → (restoration) → odometry → TSDF fusion, per frame, then errors, map,
rendered views and a report.

:class:`SlamRunner` is the per-frame API: ``step(frame)`` (what ``run_slam`` calls) composes the public stages
``begin`` → ``restore`` → ``estimate_depth`` → ``track`` / ``lose`` → ``integrate`` → ``record``, which the agents'
tools call one by one with their own depth;
``run_slam(input, depth, out)`` runs a whole sequence and writes ``OUT/``:

- ``trajectory.txt`` (TUM format), ``groundtruth.txt`` (the reference, when the input has one);
- ``frames.jsonl`` — one line per frame: ok, keyframe, matches, inliers, reason, ``reasons``
  (:class:`~rtdepth.slam.health.Reason` values), ``reliable``, ``confidence`` and the health ``checks``,
  per-stage ms;
- ``metrics.json`` — ATE (SE(3), Sim(3)), RPE, tracked / lost / bad / unreliable frames, ``health`` (the run's
  ``status`` ok / uncertain / failed and its reasons, :func:`~rtdepth.slam.health.run_status`), per-stage
  ms/frame (median), map quality at held-out views;
- ``map/mesh.ply``, ``map/cloud.ply``; ``views/*.png`` (frame | render | rendered depth | reference depth);
- ``trajectory.png``, ``confidence.png`` (per-frame tracking confidence) and ``report.md``.

A tracked frame that fails a health check (:mod:`rtdepth.slam.health`) is *unreliable*: reported, and not
fused into the map.

Every ``eval_every``-th frame is *held out* of the fusion and the map is rendered at its estimated pose.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..utils import atomic_path, write_json_atomic
from .errors import trajectory_errors
from .health import BAD_INPUT, Reason, run_status
from .sequence import FrameSequence, SlamFrame, open_sequence
from .sources import DepthSource, Restorer, load_depth_source
from .trajectory import Trajectory, write_tum
from .odometry import DEFAULT_ODOMETRY, build_odometry, odometry_names
from .vo import TrackResult, VisualOdometry, VOConfig

MAPS = ("tsdf", "gs", "none")


@dataclass
class SlamConfig:
    """Driver options. ``voxel_size``/``depth_trunc`` ``None`` = chosen from the sequence's depth range
    (``depth_trunc = min(max_depth, 4 m indoor-scale, 30 m)``, ``voxel = depth_trunc / 200``)."""

    vo: VOConfig = field(default_factory=VOConfig)
    #: the odometry back-end by name (:mod:`rtdepth.slam.odometry`; ``--odometry``)
    odometry: str = DEFAULT_ODOMETRY
    map: str = "tsdf"
    voxel_size: float | None = None
    depth_trunc: float | None = None
    fuse_every: int = 1
    eval_every: int = 10
    n_views: int = 4
    restore: bool = False
    #: fusion guard: a tracked frame is not fused when its pose is not finite or it moved more than
    #: (metres, degrees) from the previous frame's pose — a diverged step would smear a copy of the scene
    #: into the map; metres ``None`` = a quarter of the fused depth range (``depth_trunc / 4``)
    fuse_max_step: tuple[float | None, float] = (None, 30.0)

    def __post_init__(self) -> None:
        if self.map not in MAPS:
            raise ValueError(f"map must be one of {MAPS}, got {self.map!r}")
        if self.odometry not in odometry_names():
            raise ValueError(f"odometry must be one of {list(odometry_names())}, got {self.odometry!r}")
        if self.fuse_every < 1:
            raise ValueError(f"fuse_every must be >= 1, got {self.fuse_every}")
        if self.eval_every < 0 or self.eval_every == 1:
            raise ValueError(f"eval_every must be 0 (no held-out views) or >= 2, got {self.eval_every}")
        t, r = self.fuse_max_step
        if (t is not None and not t > 0) or not r > 0:
            raise ValueError(f"fuse_max_step must be positive (metres or None, degrees), got {self.fuse_max_step}")


def _median(values: list[int]) -> float | None:
    return float(statistics.median(values)) if values else None


def fusion_check(prev_pose: np.ndarray | None, pose: np.ndarray, max_translation: float,
                 max_rotation_deg: float) -> str | None:
    """Why a tracked frame must not be fused (``None``: fuse it): a non-finite pose, or a step from
    ``prev_pose`` larger than ``max_translation`` m or ``max_rotation_deg`` degrees."""
    from .geometry import inverse, motion_size

    if not np.isfinite(pose).all():
        return "fusion skipped: pose not finite"
    if prev_pose is None or not np.isfinite(prev_pose).all():
        return None
    dt, dr = motion_size(inverse(prev_pose) @ pose)
    if dt > max_translation or dr > max_rotation_deg:
        return (f"fusion skipped: jump of {dt:.2f} m / {dr:.1f} deg in one frame "
                f"(> {max_translation:.2f} m / {max_rotation_deg:.0f} deg)")
    return None


def gs_unavailable() -> None:
    """``--map gs``: Gaussian splatting needs gsplat's CUDA rasterizer, which this build does not ship."""
    raise RuntimeError("--map gs needs gsplat and a CUDA GPU (gsplat's rasterizer has no CPU path); it is not "
                       "implemented in this build — use --map tsdf")


@dataclass
class FrameLog:
    index: int
    name: str
    timestamp: float
    ok: bool
    keyframe: bool
    n_matches: int
    n_inliers: int
    reason: str | None
    bad: bool
    held_out: bool
    fused: bool
    ms: dict[str, float]
    restored: str | None = None
    fusion_note: str | None = None
    #: the :class:`~rtdepth.slam.health.Reason` values of a lost, re-initialised or unreliable frame
    reasons: list[str] = field(default_factory=list)
    #: tracked and every health check passed (an unreliable frame is not fused)
    reliable: bool = False
    confidence: float = 0.0
    checks: dict[str, float] = field(default_factory=dict)


class SlamRunner:
    """Per-frame SLAM: ``step(frame) -> (TrackResult | None, FrameLog)``; ``finish(out)`` writes the outputs.

    ``step`` is the composition of public stages a caller with its own depth (the agents) calls one by one:
    ``held = begin(frame)`` → ``restore(rgb)`` → ``estimate_depth(rgb, frame)`` → ``track(frame, rgb, depth)``
    (or ``lose(frame, reason)``) → ``integrate(frame, rgb, depth, result)`` → ``record(frame, result, ...)``.
    ``depth=None``: no depth source, the caller gives the depth (``depth_name`` names it in the metrics)."""

    def __init__(self, K: np.ndarray, size: tuple[int, int], depth: DepthSource | Any = "sensor",
                 config: SlamConfig | None = None, depth_range: tuple[float, float] = (0.1, 10.0),
                 restorer: Restorer | None = None, initial_pose: np.ndarray | None = None,
                 depth_name: str | None = None) -> None:
        self.config = config or SlamConfig()
        if self.config.map == "gs":
            gs_unavailable()
        self.K = np.asarray(K, dtype=np.float64)
        self.size = tuple(size)
        #: ``None``: the caller gives each frame's depth to the stages (the agents' routed depth)
        self.source = load_depth_source(depth) if depth is not None else None
        if hasattr(self.source, "bind_camera"):
            self.source.bind_camera(self.K)
        self.depth_name = self.source.name if self.source is not None else (depth_name or "given per frame")
        self.restorer = restorer if restorer is not None else (Restorer() if self.config.restore else None)
        self.depth_range = depth_range
        self.vo: VisualOdometry | None = None
        self._initial_pose = initial_pose
        self.map = None
        if self.config.map == "tsdf":
            from .tsdf import TSDFMap

            trunc = self.config.depth_trunc or float(min(depth_range[1], 30.0) if depth_range[1] > 12 else
                                                     min(depth_range[1], 4.0))
            voxel = self.config.voxel_size or max(trunc / 200.0, 0.01)
            self.map = TSDFMap(self.K, self.size[1], self.size[0], voxel_size=voxel, depth_trunc=trunc)
        self.logs: list[FrameLog] = []
        self.ref_times: list[float] = []
        self.ref_poses: list[np.ndarray] = []
        self.held_out: list[dict[str, Any]] = []
        #: the odometry's pose before the last step (the fusion guard's reference for that step's pose)
        self.prev_pose: np.ndarray | None = None

    @property
    def mapping(self) -> bool:
        """Whether this run fuses a map (``config.map`` is not ``none``)."""
        return self.map is not None

    def _vo(self, frame: SlamFrame) -> VisualOdometry:
        if self.vo is None:
            init = self._initial_pose if self._initial_pose is not None else frame.pose
            self.vo = build_odometry(self.config.odometry, self.K, self.config.vo, init)
        return self.vo

    # -- the stages of one frame (``step`` composes them; the agents' tools call them one by one) ----------
    def is_held_out(self, index: int) -> bool:
        """Whether frame ``index`` is a held-out view (every ``eval_every``-th, offset by half of it)."""
        c = self.config
        return c.eval_every >= 2 and index % c.eval_every == c.eval_every // 2

    def begin(self, frame: SlamFrame) -> bool:
        """Start ``frame``: record its reference pose (when it has one); return whether it is held out."""
        if frame.pose is not None:
            self.ref_times.append(frame.timestamp)
            self.ref_poses.append(frame.pose)
        return self.is_held_out(frame.index)

    def restore(self, rgb: np.ndarray) -> tuple[np.ndarray, str | None]:
        """The frame after the runner's restorer (``--restore``) and its label; unchanged without one."""
        return self.restorer(rgb) if self.restorer is not None else (rgb, None)

    def estimate_depth(self, rgb: np.ndarray, frame: SlamFrame) -> np.ndarray:
        """Metric depth ``[H,W]`` of ``rgb`` from the runner's depth source (errors name the source)."""
        if self.source is None:
            raise ValueError("this runner has no depth source: the caller gives each frame's depth")
        try:
            return self.source(rgb, frame)
        except ValueError as err:
            raise ValueError(f"depth source {self.source.name}: {err}") from None

    def track(self, frame: SlamFrame, rgb: np.ndarray, depth: np.ndarray,
              reference: tuple[np.ndarray, np.ndarray] | None = None) -> TrackResult:
        """One odometry step on ``rgb`` and ``depth``; the pose before it is kept as :attr:`prev_pose` (the
        fusion guard's reference for this frame). ``reference``: ``(rgb, depth)`` of this frame from the
        *previous* source when the source changes on it (the agents' plan switch: another restoration or expert)
        — the step is tracked with them, consistent with the keyframe, and the frame becomes the keyframe with
        ``rgb`` and ``depth`` (the odometry's ``reanchor``, when the back-end has one)."""
        vo = self._vo(frame)
        self.prev_pose = vo.last_pose
        if reference is None:
            return vo.track(rgb, depth, frame.timestamp)
        res = vo.track(*reference, frame.timestamp)
        if res.ok and hasattr(vo, "reanchor"):
            vo.reanchor(rgb, depth)
        return res

    def lose(self, frame: SlamFrame, reason: str) -> TrackResult | None:
        """A frame that cannot be tracked (unreadable, or the odometry failed on it): lost at the odometry's
        constant-velocity prediction, so the trajectory stays dense (``None`` before the first frame)."""
        return self.vo.skip(reason, frame.timestamp) if self.vo is not None else None

    def integrate(self, frame: SlamFrame, rgb: np.ndarray, depth: np.ndarray, result: TrackResult | None
                  ) -> tuple[bool, str | None, bool]:
        """Map the tracked frame: ``(fused, note, held)``. A held-out frame is kept for the map-quality views
        (not fused); a reliable tracked frame (every ``fuse_every``-th) goes through :meth:`fuse` and its guard;
        ``note`` says why a tracked frame was not fused. Nothing happens without a map or a result."""
        held = self.is_held_out(frame.index)
        if self.map is None or result is None:
            return False, None, held
        fused, note = False, None
        if held:
            self.held_out.append({"index": frame.index, "name": frame.name, "rgb": rgb, "depth_ref": frame.depth,
                                  "depth_used": depth, "pose": result.pose.copy(), "ok": result.ok})
        elif result.ok and result.reliable and frame.index % self.config.fuse_every == 0:
            note = self.fuse(rgb, depth, result.pose, self.prev_pose)
            fused = note is None
        elif result.ok and not result.reliable:
            note = "fusion skipped: unreliable step"
        return fused, note, held

    def record(self, frame: SlamFrame, result: TrackResult | None, *, held: bool = False, fused: bool = False,
               note: str | None = None, ms: dict[str, float] | None = None, restored: str | None = None,
               reason: str | None = None) -> FrameLog:
        """The frame's :class:`FrameLog` from its stages' outcomes, appended to :attr:`logs`. ``result``
        ``None`` (no odometry yet) is a lost, bad frame with ``reason``."""
        ms = {k: round(v, 3) for k, v in (ms or {}).items()}
        if result is None:
            log = FrameLog(frame.index, frame.name, frame.timestamp, False, False, 0, 0, reason, True, False, False,
                           ms, restored, note, reasons=[Reason.UNREADABLE.value])
        else:
            bad = not result.ok and any(r in BAD_INPUT for r in result.reasons)
            log = FrameLog(frame.index, frame.name, frame.timestamp, result.ok, result.keyframe, result.n_matches,
                           result.n_inliers, result.reason, bad, held, fused, ms, restored, note,
                           [r.value for r in result.reasons], result.ok and result.reliable,
                           round(result.confidence, 4), result.checks)
        self.logs.append(log)
        return log

    def step(self, frame: SlamFrame) -> tuple[TrackResult | None, FrameLog]:
        """Process one frame: :meth:`begin`, :meth:`restore` (optional), :meth:`estimate_depth`, :meth:`track`,
        :meth:`integrate` (unless held out), :meth:`record`; an unreadable frame is :meth:`lose`."""
        ms: dict[str, float] = {}
        self.begin(frame)  # held out or not, integrate says (an unreadable frame is never held out)
        if frame.rgb is None:
            reason = f"unreadable frame: {frame.error}"
            return (res := self.lose(frame, reason)), self.record(frame, res, ms=ms, reason=reason)
        rgb, restored = frame.rgb, None
        if self.restorer is not None:
            t = time.perf_counter()
            rgb, restored = self.restore(rgb)
            ms["restore"] = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()
        depth = self.estimate_depth(rgb, frame)
        ms["depth"] = (time.perf_counter() - t) * 1e3
        res = self.track(frame, rgb, depth)
        ms["vo"] = res.ms
        t = time.perf_counter()
        fused, note, held = self.integrate(frame, rgb, depth, res)
        if fused:
            ms["fusion"] = (time.perf_counter() - t) * 1e3
        return res, self.record(frame, res, held=held, fused=fused, note=note, ms=ms, restored=restored)

    def fuse(self, rgb: np.ndarray, depth: np.ndarray, pose: np.ndarray, prev_pose: np.ndarray | None
             ) -> str | None:
        """Integrate a tracked frame into the map at ``pose`` unless the fusion guard (:func:`fusion_check`
        against ``prev_pose``, ``config.fuse_max_step``) refuses; returns the refusal's reason (``None``: fused).
        The one place a frame enters the map (:meth:`integrate` calls it)."""
        c = self.config
        max_t = c.fuse_max_step[0] if c.fuse_max_step[0] is not None else self.map.depth_trunc / 4
        note = fusion_check(prev_pose, pose, max_t, c.fuse_max_step[1])
        if note is None:
            self.map.integrate(rgb, depth, pose)
        return note

    def step_arrays(self, rgb: np.ndarray | None, depth: np.ndarray | None = None, timestamp: float | None = None,
                    pose: np.ndarray | None = None, name: str | None = None) -> tuple[TrackResult | None, FrameLog]:
        """:meth:`step` on arrays: uint8 RGB, the sensor depth (or ``None`` with a model source), the timestamp
        (default: the frame number) and the ground-truth pose when known."""
        k = len(self.logs)
        ts = float(k if timestamp is None else timestamp)
        return self.step(SlamFrame(k, ts, rgb, depth, pose, name or f"frame{k:06d}",
                                   error=None if rgb is not None else "no image"))

    def orthonormalize_poses(self) -> None:
        """Project the odometry's and the reference's poses onto SO(3) (SVD), in place, before evo checks them:
        constant-velocity predictions over a run of lost frames compound round-off until evo rejects the
        rotation, and the KinectFusion poses of 7-Scenes fail evo's check as they are; the correction is of
        the order of that round-off."""
        from .geometry import orthonormalize

        for T in [*getattr(self.vo, "_poses", []), *self.ref_poses]:
            T[...] = orthonormalize(T)  # in place: the odometry's and the runner's lists hold these arrays

    # -- results ---------------------------------------------------------------------------------------
    @property
    def trajectory(self) -> Trajectory:
        return self.vo.trajectory if self.vo is not None else Trajectory()

    @property
    def reference(self) -> Trajectory | None:
        if len(self.ref_poses) < 3:
            return None
        return Trajectory(np.asarray(self.ref_times), np.asarray(self.ref_poses))

    def summary(self, errors: bool = True) -> dict[str, Any]:
        """Counts, per-stage median ms/frame and trajectory errors (when a reference exists and ``errors``)."""
        logs = self.logs
        stages: dict[str, float] = {}
        for key in ("restore", "depth", "vo", "fusion"):
            vals = [lg.ms[key] for lg in logs if key in lg.ms]
            if vals:
                stages[key] = round(statistics.median(vals), 3)
        per_frame = [sum(lg.ms.get(k, 0.0) for k in ("restore", "depth", "vo", "fusion")) for lg in logs if lg.ms]
        out: dict[str, Any] = {
            "frames": len(logs), "tracked": sum(lg.ok for lg in logs), "lost": sum(not lg.ok for lg in logs),
            "bad_frames": [{"index": lg.index, "name": lg.name, "reason": lg.reason} for lg in logs if lg.bad],
            "lost_frames": [{"index": lg.index, "reason": lg.reason} for lg in logs if not lg.ok and not lg.bad],
            "keyframes": sum(lg.keyframe for lg in logs), "ms_per_frame": stages,
            "fused": sum(lg.fused for lg in logs),
            "matches_median": _median([lg.n_matches for lg in logs if lg.ok and lg.n_matches > 0]),
            "inliers_median": _median([lg.n_inliers for lg in logs if lg.ok and lg.n_inliers > 0]),
            "fusion_skipped": [{"index": lg.index, "reason": lg.fusion_note} for lg in logs
                               if lg.fusion_note and lg.reliable],
            "unreliable_frames": [{"index": lg.index, "reason": lg.reason} for lg in logs
                                  if lg.ok and not lg.reliable],
            "confidence_median": _median([lg.confidence for lg in logs if lg.ok]),
            "health": run_status([asdict(lg) for lg in logs], self.config.vo.health),
            "ms_per_frame_total_median": round(statistics.median(per_frame), 3) if per_frame else None,
            "fps_median": round(1e3 / statistics.median(per_frame), 2) if per_frame and statistics.median(per_frame) > 0 else None,
            "depth_source": self.depth_name, "K": self.K.tolist(), "size": [self.size[1], self.size[0]],
            "vo_config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.config.vo).items()},
        }
        if not self.config.vo.health.enabled:  # the verdict then rests on lost frames alone
            out["health"]["checks_off"] = True
        ref = self.reference
        est = self.trajectory
        if errors and ref is not None and len(est) >= 3:
            try:
                out["errors"] = trajectory_errors(est, ref)
            except Exception as err:  # noqa: BLE001 - evo's GeometryException (degenerate Umeyama), sync, linalg:
                # the summary of a finished run must still be written, with the reason in place of the errors
                out["errors"] = {"error": f"{type(err).__name__}: {err}"}
        return out

    def evaluate_map(self, views_dir: Path | None = None) -> dict[str, Any]:
        """Render the map at every held-out frame's estimated pose; PSNR/SSIM/depth L1 (see mapeval)."""
        from .mapeval import merge_view_stats, view_stats

        if self.map is None or not self.held_out:
            return {"views": 0}
        stats = []
        picks = set(np.linspace(0, len(self.held_out) - 1, min(self.config.n_views, len(self.held_out)))
                    .round().astype(int).tolist())
        for k, h in enumerate(self.held_out):
            r_rgb, r_depth = self.map.render(h["pose"])
            ref = h["depth_ref"]
            s = view_stats(r_rgb, r_depth, h["rgb"], ref)
            s["index"] = h["index"]
            stats.append(s)
            if views_dir is not None and k in picks:
                from .report import write_view

                write_view(views_dir / f"view_{h['index']:05d}.png", h["rgb"], r_rgb, r_depth,
                           ref if ref is not None else h["depth_used"])
        out = merge_view_stats(stats)
        out["per_view"] = stats
        out["depth_reference"] = "sensor/GT" if any(h["depth_ref"] is not None for h in self.held_out) else "none"
        return out

    def finish(self, out: str | os.PathLike, input_name: str = "", progress: bool = False) -> dict[str, Any]:
        """Write trajectory, frame log, map, views, metrics and report into ``out``; return the metrics."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        metrics = self.summary()
        metrics["input"] = input_name
        est = self.trajectory
        if len(est):
            write_tum(out / "trajectory.txt", est)
        ref = self.reference
        if ref is not None:
            write_tum(out / "groundtruth.txt", ref)
        with atomic_path(out / "frames.jsonl") as tmp:
            with open(tmp, "w", encoding="utf-8") as f:
                for lg in self.logs:
                    f.write(json.dumps(asdict(lg)) + "\n")
        if self.map is not None:
            t = time.perf_counter()
            metrics["map"] = self.evaluate_map(out / "views")
            metrics["map"]["voxel_size"] = self.map.voxel_size
            metrics["map"]["depth_trunc"] = self.map.depth_trunc
            metrics["map"]["files"] = {k: str(v.relative_to(out)) for k, v in self.map.save(out / "map").items()}
            if self.map.empty:
                metrics["map"]["note"] = "empty map: no frame was fused (all lost, held out or without depth)"
            metrics["map"]["seconds"] = round(time.perf_counter() - t, 2)
        write_json_atomic(out / "metrics.json", metrics)
        from .report import write_report

        write_report(out, metrics, est, ref, [asdict(lg) for lg in self.logs])
        return metrics


def run_slam(input: str | os.PathLike | FrameSequence, depth: Any = "sensor", out: str | os.PathLike | None = None,
             config: SlamConfig | None = None, *, size: tuple[int, int] | None = None, stride: int = 1,
             max_frames: int | None = None, sequence: str | None = None, intrinsics: Any = None,
             backend: str = "auto", threads: int | None = None, progress: bool = False,
             on_frame: Any = None, runtime: str | None = None, undistort: bool = True) -> dict[str, Any]:
    """Run SLAM over a whole sequence (a path for :func:`open_sequence`, or a ``FrameSequence``) with depth
    from ``depth`` (``"sensor"``, a model path, ``"route:PATH"`` or an object with ``predict``); write ``out``
    (when given) and return the metrics. ``on_frame(result, log)`` is called after each frame. ``backend``:
    a deploy backend or ``"auto"`` for a model (see :func:`~rtdepth.slam.sources.load_depth_source`;
    ``runtime``: its former option);
    ``undistort``: remove the lens distortion the reader knows (TUM fr1/fr2)."""
    seq = input if isinstance(input, FrameSequence) else open_sequence(
        input, sequence=sequence, intrinsics=intrinsics, size=size, stride=stride, max_frames=max_frames,
        undistort=undistort)
    config = config or SlamConfig()
    source = load_depth_source(depth, backend=backend, threads=threads,
                               cache_dir=(Path(out) / "cache") if out is not None else None, runtime=runtime)
    if source.needs_sensor and not seq.has_depth:
        raise ValueError(f"{seq.name}: the input has no depth (a video); pass a model with --depth")
    if config.vo.max_depth > seq.depth_range[1] * 1.5:
        config.vo.max_depth = float(seq.depth_range[1] * 1.5)
    runner = SlamRunner(seq.K, seq.size, source, config, depth_range=seq.depth_range)
    from ..engine.progress import make_progress
    from rich.progress import TextColumn

    t0 = time.perf_counter()
    with make_progress(progress, TextColumn("{task.fields[status]}")) as bar:
        task = bar.add_task(f"slam {Path(seq.name).name}", total=len(seq), status="")
        for k, frame in enumerate(seq):
            res, log = runner.step(frame)
            if on_frame is not None:
                on_frame(res, log)
            fps = (k + 1) / max(time.perf_counter() - t0, 1e-9)
            bar.update(task, advance=1, status=f"{fps:5.1f} fps  lost {sum(not lg.ok for lg in runner.logs)}")
    wall = time.perf_counter() - t0
    if out is None:
        metrics = runner.summary()
    else:
        metrics = runner.finish(out, input_name=str(seq.name))
    if getattr(source, "chosen", None):
        metrics["depth_runtime"] = source.chosen
    metrics["wall_seconds"] = round(wall, 2)
    metrics["wall_fps"] = round(len(seq) / max(wall, 1e-9), 2)
    if out is not None:
        write_json_atomic(Path(out) / "metrics.json", metrics)
    return metrics
