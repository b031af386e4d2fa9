"""Tracking health: why a frame failed (:class:`Reason`), per-step plausibility checks, and the run's verdict.

Odometry from *predicted* depth can "track" every frame while the trajectory is nonsense (7-Scenes with a
synthetic-only model: 400 of 400 frames tracked, a 33 m path against 3 m of ground truth). Each tracked step
``T_cur←kf`` is therefore checked against what it claims:

- **depth consistency** (:func:`depth_consistency`): the keyframe's depth, back-projected, moved by the step
  and projected into the current frame, must agree with the current frame's depth,
  ``|z_cur(π(T·X)) − (T·X)_z| ≤ rel_tol · (T·X)_z``, on at least ``min_depth_agree`` of the overlapping
  pixels. Consistent depth (a sensor) agrees up to its noise; per-frame-inconsistent predicted depth does not.
- **scale drift**: the median ``log(z_cur / (T·X)_z)`` over the same pixels is the step's scale change; a
  depth source whose scale flickers shows ``|log s| > log(1 + max_scale_change)``.
- **photometric consistency**: the keyframe's intensity at the warped pixels against the current image
  (median absolute difference, grey levels of 255) — reported, and checked against the same difference
  with no motion: a step that explains the image change *worse than not moving* is implausible.
- **PnP inlier ratio** ``inliers / matches`` below ``min_inlier_ratio``;
- **dense fitness** (Open3D's fraction of pixels with a correspondence) below ``min_fitness``;
- **motion for the frame rate**: speed ``|Δt| / Δτ`` above ``max_speed`` m/s, angular speed above
  ``max_angular_speed`` °/s, or acceleration (the step's deviation from the constant-velocity prediction,
  ``|δt| / Δτ²``) above ``max_acceleration`` m/s² — a hand-held or flying camera does not do that.

Each check gives a *margin* ``m`` (``value / threshold`` for "at least", ``threshold / value`` for "at most";
it fails when ``m < 1``) and a score ``clip(m / 2, 0, 1)``; the frame's **confidence** is the lowest score, so
``confidence < 0.5`` exactly when a check fails. Such a frame is *unreliable*: reported with its reasons and
not fused into the map.

The run's **status** (:func:`run_status`; frames with bad *input* — blank, no depth, unreadable — are not
counted): ``failed`` when fewer than ``min_tracked`` of the frames are tracked or at least
``max_unreliable_failed`` of the tracked ones are unreliable; ``uncertain`` when at least ``max_unreliable``
of the frames are lost or of the tracked ones unreliable; else ``ok``; with the reasons counted by kind.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from enum import Enum
from typing import Any, Iterable

import cv2
import numpy as np

from .geometry import motion_size


class Reason(str, Enum):
    """Why a frame was lost, re-initialised or judged unreliable (``value`` is the stable name in JSON)."""

    # lost (no pose from the frame itself)
    BLANK_IMAGE = "blank image"
    NO_DEPTH = "no valid depth"
    FEW_FEATURES = "too few features"
    FEW_MATCHES = "too few matches"
    FEW_INLIERS = "too few PnP inliers"
    NOT_FINITE = "pose not finite"
    JUMP = "implausible jump"
    DEGENERATE = "degenerate geometry"
    OPENCV_ERROR = "opencv error"
    UNREADABLE = "unreadable frame"
    # tracking state
    INITIALISED = "initialised"
    REINITIALISED = "reinitialised"
    # tracked, but unreliable (health checks)
    DEPTH_INCONSISTENT = "depth inconsistent with the keyframe"
    SCALE_DRIFT = "depth scale changed"
    PHOTOMETRIC = "photometrically inconsistent"
    LOW_INLIER_RATIO = "low PnP inlier ratio"
    LOW_FITNESS = "low dense fitness"
    TOO_FAST = "too fast for the frame rate"
    TOO_FAST_ROTATION = "rotating too fast for the frame rate"
    ACCELERATION = "acceleration beyond the frame rate"

    def __str__(self) -> str:
        return self.value


#: frames whose *content* is bad (not a tracking failure)
BAD_INPUT = frozenset({Reason.BLANK_IMAGE, Reason.NO_DEPTH, Reason.FEW_FEATURES, Reason.UNREADABLE})
STATUSES = ("ok", "uncertain", "failed")


@dataclass
class HealthConfig:
    """Thresholds of the per-step checks and of the run's verdict (module docstring); ``enabled=False``
    turns the per-step checks off."""

    enabled: bool = True
    subsample: int = 4
    rel_tol: float = 0.05
    abs_tol: float = 0.01
    min_overlap: float = 0.2
    min_depth_agree: float = 0.5
    max_scale_change: float = 0.05
    photometric_worse: float = 1.25
    min_inlier_ratio: float = 0.3
    min_fitness: float = 0.3
    max_speed: float = 3.0
    max_angular_speed: float = 300.0
    max_acceleration: float = 30.0
    min_tracked: float = 0.5
    max_unreliable: float = 0.1
    max_unreliable_failed: float = 0.5

    def __post_init__(self) -> None:
        if self.subsample < 1:
            raise ValueError(f"HealthConfig.subsample must be >= 1, got {self.subsample}")
        for name in ("rel_tol", "max_scale_change", "max_speed", "max_angular_speed", "max_acceleration"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HealthConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("min_overlap", "min_depth_agree", "min_inlier_ratio", "min_fitness", "min_tracked",
                     "max_unreliable", "max_unreliable_failed"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"HealthConfig.{name} must lie in [0, 1], got {getattr(self, name)}")


@dataclass
class Check:
    """One check of a step: the measured ``value``, its ``threshold``, whether larger is better, the
    :class:`Reason` it reports when it fails."""

    value: float
    threshold: float
    at_least: bool
    reason: Reason

    @property
    def margin(self) -> float:
        v, t = float(self.value), float(self.threshold)
        if self.at_least:
            return v / t if t > 0 else float("inf")
        return t / v if v > 0 else float("inf")

    @property
    def passed(self) -> bool:
        return self.margin >= 1.0

    @property
    def score(self) -> float:
        return float(np.clip(self.margin / 2.0, 0.0, 1.0))


def depth_consistency(depth_kf: np.ndarray, depth_cur: np.ndarray, K: np.ndarray, T_cur_kf: np.ndarray,
                      step: int = 4, rel_tol: float = 0.05, abs_tol: float = 0.01,
                      gray_kf: np.ndarray | None = None, gray_cur: np.ndarray | None = None) -> dict[str, float]:
    """Warp the keyframe's depth (every ``step``-th pixel) into the current frame with ``T_cur←kf``.

    Returns ``overlap`` (fraction of the keyframe's valid samples landing on valid current depth), ``agree``
    (of those, the fraction within ``rel_tol·z + abs_tol``), ``log_scale`` (median ``log(z_cur / z_warp)``)
    and, with both grey images, ``photo`` / ``photo_static`` (median absolute intensity difference at the
    warped pixels / at the same pixels without motion, grey levels)."""
    H, W = depth_kf.shape
    v, u = np.mgrid[step // 2:H:step, step // 2:W:step]
    z = depth_kf[v, u].astype(np.float64)
    ok = z > 0
    out = {"overlap": 0.0, "agree": 0.0, "log_scale": 0.0, "photo": float("nan"), "photo_static": float("nan")}
    if ok.sum() < 10:
        return out
    u, v, z = u[ok].astype(np.float64), v[ok].astype(np.float64), z[ok]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    X = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=1)
    Y = X @ T_cur_kf[:3, :3].T + T_cur_kf[:3, 3]
    front = Y[:, 2] > 1e-6
    zw = np.where(front, Y[:, 2], 1.0)
    uw = fx * Y[:, 0] / zw + cx
    vw = fy * Y[:, 1] / zw + cy
    xi, yi = np.rint(uw).astype(np.int64), np.rint(vw).astype(np.int64)
    inside = front & (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H)
    zc = np.zeros_like(zw)
    zc[inside] = depth_cur[yi[inside], xi[inside]]
    both = inside & (zc > 0)
    n = int(both.sum())
    out["overlap"] = n / len(z)
    if n < 10:
        return out
    err = np.abs(zc[both] - zw[both])
    out["agree"] = float(np.mean(err <= rel_tol * zw[both] + abs_tol))
    out["log_scale"] = float(np.median(np.log(zc[both] / zw[both])))
    if gray_kf is not None and gray_cur is not None:
        g0 = gray_kf[v[both].astype(np.int64), u[both].astype(np.int64)].astype(np.float32)
        g1 = cv2.remap(gray_cur, uw[both].astype(np.float32).reshape(1, -1), vw[both].astype(np.float32).reshape(1, -1),
                       cv2.INTER_LINEAR).reshape(-1).astype(np.float32)
        g_static = gray_cur[v[both].astype(np.int64), u[both].astype(np.int64)].astype(np.float32)
        out["photo"] = float(np.median(np.abs(g1 - g0)))
        out["photo_static"] = float(np.median(np.abs(g_static - g0)))
    return out


def step_checks(cfg: HealthConfig, *, consistency: dict[str, float] | None = None, n_matches: int = 0,
                n_inliers: int = 0, fitness: float | None = None, step: np.ndarray | None = None,
                deviation: np.ndarray | None = None, dt: float | None = None) -> dict[str, Check]:
    """The checks that apply to one tracked step (a name → :class:`Check`); absent inputs skip their check.
    ``step`` is ``T_prev←cur`` (the motion since the previous frame), ``deviation`` ``T_pred⁻¹·T_cur`` (from
    the constant-velocity prediction), ``dt`` the time since the previous frame (s)."""
    checks: dict[str, Check] = {}
    c = consistency
    if c is not None and c["overlap"] >= cfg.min_overlap:
        checks["depth_agree"] = Check(c["agree"], cfg.min_depth_agree, True, Reason.DEPTH_INCONSISTENT)
        checks["scale_change"] = Check(abs(c["log_scale"]), np.log1p(cfg.max_scale_change), False,
                                       Reason.SCALE_DRIFT)
        if np.isfinite(c.get("photo", np.nan)) and c["photo_static"] > 0:
            checks["photometric"] = Check(c["photo"], cfg.photometric_worse * c["photo_static"], False,
                                          Reason.PHOTOMETRIC)
    if n_matches > 0 and n_inliers > 0:
        checks["inlier_ratio"] = Check(n_inliers / n_matches, cfg.min_inlier_ratio, True, Reason.LOW_INLIER_RATIO)
    if fitness is not None:
        checks["fitness"] = Check(fitness, cfg.min_fitness, True, Reason.LOW_FITNESS)
    if dt is not None and dt > 0:
        if step is not None:
            t, r = motion_size(step)
            checks["speed"] = Check(t / dt, cfg.max_speed, False, Reason.TOO_FAST)
            checks["angular_speed"] = Check(r / dt, cfg.max_angular_speed, False, Reason.TOO_FAST_ROTATION)
        if deviation is not None:
            checks["acceleration"] = Check(motion_size(deviation)[0] / dt ** 2, cfg.max_acceleration, False,
                                           Reason.ACCELERATION)
    return checks


def confidence(checks: dict[str, Check]) -> float:
    """The lowest check score (1 when there is nothing to check); ``< 0.5`` exactly when a check fails."""
    return min((ch.score for ch in checks.values()), default=1.0)


def failed_reasons(checks: dict[str, Check]) -> list[Reason]:
    """The :class:`Reason` of each failed check, in check order."""
    return [ch.reason for ch in checks.values() if not ch.passed]


def describe(checks: dict[str, Check]) -> str:
    """``name value (threshold)`` of each failed check, for the frame's reason line."""
    parts = []
    for name, ch in checks.items():
        if not ch.passed:
            op = "<" if ch.at_least else ">"
            parts.append(f"{ch.reason.value} ({name} {ch.value:.3g} {op} {ch.threshold:.3g})")
    return "; ".join(parts)


def run_status(frames: Iterable[dict[str, Any]], cfg: HealthConfig | None = None) -> dict[str, Any]:
    """The run's verdict from per-frame records (``ok``, ``reliable``, ``reasons`` — lists of
    :class:`Reason` values; ``bad`` input frames are not counted against tracking):
    ``{"status": ok|uncertain|failed, "reasons": [sentences], "counts": {reason: frames}, ...}``."""
    cfg = cfg or HealthConfig()
    frames = [f for f in frames if not f.get("bad")]
    n = len(frames)
    if n == 0:
        return {"status": "failed", "reasons": ["no frame with usable content"], "counts": {},
                "tracked_fraction": 0.0, "unreliable_fraction": 0.0}
    tracked = [f for f in frames if f["ok"]]
    unreliable = [f for f in tracked if not f.get("reliable", True)]
    counts = Counter(r for f in frames for r in (f.get("reasons") or []))
    tf = len(tracked) / n
    uf = len(unreliable) / max(len(tracked), 1)
    reasons: list[str] = []
    status = "ok"
    lost = [f for f in frames if not f["ok"]]
    if tf < cfg.min_tracked or 1 - tf >= cfg.max_unreliable:
        status = "failed" if tf < cfg.min_tracked else "uncertain"
        kinds = Counter(r for f in lost for r in (f.get("reasons") or [])[:1])
        top = ", ".join(f"{Reason(r).value} {k}" for r, k in kinds.most_common(3))
        reasons.append(f"{100 * (1 - tf):.0f} % of the frames lost"
                       f" (>= {100 * (1 - cfg.min_tracked if status == 'failed' else cfg.max_unreliable):.0f} %)"
                       + (f": {top}" if top else ""))
    if uf >= cfg.max_unreliable:
        if status != "failed":
            status = "failed" if uf >= cfg.max_unreliable_failed else "uncertain"
        health = Counter(r for f in unreliable for r in (f.get("reasons") or []))
        top = ", ".join(f"{Reason(r).value} {k}" for r, k in health.most_common(4))
        reasons.append(f"{100 * uf:.0f} % of the tracked frames are unreliable "
                       f"(>= {100 * (cfg.max_unreliable_failed if status == 'failed' else cfg.max_unreliable):.0f} %): "
                       f"{top}")
    return {"status": status, "reasons": reasons, "counts": {Reason(r).value: k for r, k in counts.most_common()},
            "tracked_fraction": round(tf, 4), "unreliable_fraction": round(uf, 4)}
