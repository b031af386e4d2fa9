"""RGB-D visual odometry from any depth source: frame-to-keyframe ORB + PnP RANSAC, refined by Open3D.

Per frame ``track(rgb, depth, t)``:

1. **Checks**: a blank image (intensity std < ``min_image_std``) or a depth map with fewer than
   ``min_valid_depth`` valid pixels is a *bad frame*: reported (``ok=False``, ``reason``), its pose is the
   constant-velocity prediction ``P_t = P_{t−1} · V`` and the keyframe is kept.
2. **Features**: ORB keypoints and descriptors (OpenCV), matched to the current keyframe's with the
   Lowe ratio test (Hamming distance, ``ratio``).
3. **PnP RANSAC**: keyframe keypoints are back-projected with the keyframe's depth,
   ``X = z·K⁻¹[u, v, 1]ᵀ``; ``solvePnPRansac`` finds ``T_cur←kf`` minimising the reprojection error of the
   3D–2D matches, seeded with the constant-velocity prediction.
4. **Refinement** (``refine``): Open3D's multi-scale RGB-D odometry between the current frame and the
   keyframe, started from the PnP estimate — ``icp`` (dense projective point-to-plane, the default),
   ``hybrid`` (photometric + geometric term) or ``intensity`` (:mod:`rtdepth.slam.refine`). It is kept only
   when it converges and stays within ``refine_max_change`` (m, degrees) of PnP.
5. **Keyframes**: a new keyframe when inliers fall below ``kf_min_inliers`` or the motion from the keyframe
   exceeds ``kf_translation`` / ``kf_rotation_deg``.
6. **Dense fallback**: when PnP fails (repetitive or weak texture), the dense refinement alone, started from
   the constant-velocity prediction, tracks the frame if it converges within ``dense_max_change`` of the
   prediction (the frame becomes a keyframe).
   On a degenerate view (one plane: the dense information matrix has near-zero eigenvalues) the frame is
   reported lost, its pose taken from the dense solution only along the constrained directions
   (:mod:`rtdepth.slam.degeneracy`).
7. **Loss**: otherwise too few matches/inliers is a tracking loss (pose predicted, ``ok=False``); the keyframe is kept
   for ``max_lost`` frames (so that a few corrupt frames do not poison it), then the next frame with
   features and depth becomes a new keyframe at the predicted pose ("reinitialised").

Between 3 and 4, ``two_way`` refines the PnP pose by minimising the reprojection errors of the inlier
matches in both images (depth of both frames, :mod:`rtdepth.slam.ba`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from typing import Any

import cv2
import numpy as np

from .geometry import (backproject, check_K, inverse, matrix_to_rodrigues, motion_size, orthonormalize,
                       rodrigues_to_matrix, sample_depth)
from .health import HealthConfig, Reason, confidence, depth_consistency, describe, failed_reasons, step_checks
from .trajectory import Trajectory

REFINERS = ("hybrid", "icp", "intensity", "none")


@dataclass
class VOConfig:
    """Visual odometry options (defaults tuned on the synthetic and TUM sequences, see docs/SLAM.md)."""

    n_features: int = 1000
    fast_threshold: int = 12
    ratio: float = 0.8
    two_way: bool = True
    min_matches: int = 20
    min_inliers: int = 25
    ransac_reproj_px: float = 2.0
    ransac_iterations: int = 200
    refine: str = "icp"
    refine_max_change: tuple[float, float] = (0.1, 5.0)
    refine_scale: float = 1.0
    refine_iterations: tuple[int, ...] = (10, 5, 3)
    refine_depth_diff: float = 0.07
    dense_max_change: tuple[float, float] = (0.3, 15.0)
    kf_min_inliers: int = 100
    kf_translation: float = 0.3
    kf_rotation_deg: float = 20.0
    min_depth: float = 0.1
    max_depth: float = 100.0
    min_image_std: float = 2.0
    min_valid_depth: float = 0.01
    max_lost: int = 3
    max_step_rotation_deg: float = 45.0
    #: a tracked pose more than this fraction of the keyframe's median depth away from the constant-velocity
    #: prediction is an implausible jump (scale-free: at video rate the camera does not cross half the
    #: scene in one frame); 0 disables the check
    max_step_depth_fraction: float = 0.5
    #: dense-only tracking (no PnP) on a view whose point-to-plane information has eigenvalues below this
    #: fraction of the largest (a texture-less wall) is reported as lost — the pose follows the dense
    #: solution only along the constrained directions (:mod:`rtdepth.slam.degeneracy`); 0 disables
    degenerate_ratio: float = 5e-3
    #: per-step plausibility checks (:mod:`rtdepth.slam.health`); a dict is turned into a ``HealthConfig``
    health: HealthConfig = field(default_factory=HealthConfig)

    def __post_init__(self) -> None:
        if isinstance(self.health, dict):
            self.health = HealthConfig(**self.health)
        if self.refine not in REFINERS:
            raise ValueError(f"VOConfig.refine must be one of {REFINERS}, got {self.refine!r}")
        if not 0 < self.ratio <= 1:
            raise ValueError(f"VOConfig.ratio must lie in (0, 1], got {self.ratio}")
        if not 0 < self.min_depth < self.max_depth:
            raise ValueError(f"VOConfig needs 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        for name in ("n_features", "min_matches", "min_inliers", "ransac_iterations", "max_lost"):
            if getattr(self, name) < 1:
                raise ValueError(f"VOConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.min_inliers < 4:
            raise ValueError(f"VOConfig.min_inliers must be >= 4 (PnP), got {self.min_inliers}")
        if not 0 <= self.degenerate_ratio < 1:
            raise ValueError(f"VOConfig.degenerate_ratio must lie in [0, 1), got {self.degenerate_ratio}")
        if not self.max_step_depth_fraction >= 0:
            raise ValueError(f"VOConfig.max_step_depth_fraction must be >= 0, got {self.max_step_depth_fraction}")
        if not 0 < self.refine_scale <= 1:
            raise ValueError(f"VOConfig.refine_scale must lie in (0, 1], got {self.refine_scale}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "VOConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown VOConfig option(s) {unknown}; known: {sorted(known)}")
        return cls(**d)


@dataclass
class TrackResult:
    """The outcome of one ``track`` call: camera-to-world ``pose``, whether tracking succeeded, whether the
    frame became a keyframe, feature matches / PnP inliers, why it failed (``reason``: a sentence;
    ``reasons``: the :class:`~rtdepth.slam.health.Reason` kinds), the time taken, and the health of a tracked
    step: ``reliable`` (every check passed), ``confidence`` (0..1, < 0.5 when a check failed) and the
    measured ``checks`` (name → value)."""

    pose: np.ndarray
    ok: bool
    keyframe: bool
    n_matches: int = 0
    n_inliers: int = 0
    reason: str | None = None
    ms: float = 0.0
    timestamp: float = 0.0
    index: int = 0
    refined: bool = False
    method: str = "none"
    reasons: list[Reason] = field(default_factory=list)
    reliable: bool = True
    confidence: float = 1.0
    checks: dict[str, float] = field(default_factory=dict)
    fitness: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "timestamp": self.timestamp, "ok": self.ok, "keyframe": self.keyframe,
                "n_matches": self.n_matches, "n_inliers": self.n_inliers, "reason": self.reason,
                "reasons": [r.value for r in self.reasons], "reliable": self.reliable,
                "confidence": round(self.confidence, 4), "checks": self.checks,
                "refined": self.refined, "method": self.method, "ms": round(self.ms, 3)}


@dataclass
class Keyframe:
    index: int
    pose: np.ndarray
    gray: np.ndarray
    depth: np.ndarray
    uv: np.ndarray
    descriptors: np.ndarray
    points: np.ndarray  # [N,3] camera points of keypoints (NaN where the depth is invalid)
    rgbd: Any = None  # Open3D RGBDImage, built lazily
    median_depth: float = 0.0  # of its valid depth pixels (m)


def check_frame(rgb: np.ndarray, depth: np.ndarray, size: tuple[int, int] | None = None) -> None:
    """Raise a ``ValueError`` naming the problem when ``rgb`` is not uint8 ``[H,W,3]`` or ``depth`` is not
    a float ``[H,W]`` of the same size (and of ``size`` when given)."""
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        got = f"{rgb.dtype} {rgb.shape}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise ValueError(f"rgb must be a uint8 HxWx3 array, got {got}")
    if not isinstance(depth, np.ndarray) or depth.ndim != 2 or depth.shape != rgb.shape[:2]:
        got = depth.shape if isinstance(depth, np.ndarray) else type(depth).__name__
        raise ValueError(f"depth must be an HxW array matching rgb {rgb.shape[:2]}, got {got}")
    if size is not None and rgb.shape[:2] != tuple(size):
        raise ValueError(f"frame is {rgb.shape[1]}x{rgb.shape[0]} (WxH) but the odometry was started at "
                         f"{size[1]}x{size[0]}")


def clean_depth(depth: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """float32 depth with NaN/inf and values outside ``[min_depth, max_depth]`` set to 0 (invalid)."""
    d = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(d) | (d < min_depth) | (d > max_depth)
    if bad.any():
        d = d.copy()
        d[bad] = 0.0
    return d


class VisualOdometry:
    """Frame-to-keyframe RGB-D odometry; see the module docstring. ``K`` is the 3×3 intrinsic matrix of the
    frames passed to :meth:`track`; the first frame's pose is ``initial_pose`` (identity by default)."""

    def __init__(self, K: np.ndarray, config: VOConfig | None = None, initial_pose: np.ndarray | None = None):
        self.K = check_K(K)
        self.config = config or VOConfig()
        if not isinstance(self.config, VOConfig):
            raise TypeError(f"config must be a VOConfig, got {type(self.config).__name__}")
        self.initial_pose = np.eye(4) if initial_pose is None else np.asarray(initial_pose, dtype=np.float64)
        c = self.config
        self.orb = cv2.ORB_create(nfeatures=c.n_features, fastThreshold=c.fast_threshold)
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.keyframe: Keyframe | None = None
        self.keyframes: list[Keyframe] = []
        self.results: list[TrackResult] = []
        self._timestamps: list[float] = []
        self._poses: list[np.ndarray] = []
        self._velocity = np.eye(4)
        self._lost_run = 0
        self._size: tuple[int, int] | None = None
        self._o3d = None
        self._cur: tuple[np.ndarray, np.ndarray] | None = None  # this frame's grey image and cleaned depth
        self._pred_valid = False

    # -- public ------------------------------------------------------------------------------------
    @property
    def trajectory(self) -> Trajectory:
        """Every tracked frame's timestamp and pose (lost frames carry their predicted pose)."""
        return Trajectory(np.asarray(self._timestamps), np.asarray(self._poses).reshape(-1, 4, 4))

    @property
    def last_pose(self) -> np.ndarray | None:
        """The pose of the last frame tracked (or predicted), ``None`` before the first."""
        return self._poses[-1].copy() if self._poses else None

    @property
    def lost_frames(self) -> list[TrackResult]:
        return [r for r in self.results if not r.ok]

    def track(self, rgb: np.ndarray, depth: np.ndarray, timestamp: float | None = None) -> TrackResult:
        """Track one frame (uint8 RGB ``[H,W,3]``, depth ``[H,W]`` metres, 0 invalid); never raises on bad
        content (blank image, no depth, no matches) — only on wrong shapes or types."""
        t0 = time.perf_counter()
        check_frame(rgb, depth, self._size)
        self._size = rgb.shape[:2]
        index = len(self.results)
        ts = float(index if timestamp is None else timestamp)
        kf = self.keyframe
        # the step is checked against the keyframe it was tracked from (which _track may replace)
        ref = (kf.pose.copy(), kf.gray, kf.depth) if kf is not None and kf.depth is not None else None
        pred = self._predicted()
        prev = (self._poses[-1].copy(), self._timestamps[-1]) if self._poses else None
        # the constant-velocity prediction means something once the previous step was tracked from a keyframe
        self._pred_valid = bool(self.results) and self.results[-1].ok and self.results[-1].method != "init"
        self._cur = None
        try:
            res = self._track(rgb, depth, index)
        except cv2.error as err:  # an OpenCV failure on odd content is a tracking loss, not a crash
            res = self._lost(f"opencv error: {str(err).strip().splitlines()[-1]}", kind=Reason.OPENCV_ERROR)
        res.index, res.timestamp = index, ts
        res.pose = orthonormalize(res.pose)
        if res.ok and ref is not None and self._cur is not None and self.config.health.enabled:
            self._assess(res, ref, pred, prev)
        if res.keyframe and self.keyframe is not None:
            self.keyframe.pose = orthonormalize(self.keyframe.pose)
        res.ms = (time.perf_counter() - t0) * 1e3
        self.results.append(res)
        self._timestamps.append(ts)
        self._poses.append(res.pose.copy())
        return res

    def reanchor(self, rgb: np.ndarray, depth: np.ndarray) -> bool:
        """Make the last tracked frame the keyframe, with ``rgb`` and ``depth`` in place of the image and depth
        it was tracked with.

        For a change of source between two frames (the agents' plan switch: another restoration or expert):
        the step is tracked with the old source's image and depth, consistent with the keyframe's, and the
        frames after it are tracked against this frame as the new source gives it — never one source's image or
        depth against the other's. ``False`` (nothing changed) when the last frame was not tracked."""
        if not self.results or not self.results[-1].ok or self._cur is None:
            return False
        c = self.config
        check_frame(rgb, depth, self._size)
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        depth = clean_depth(depth, c.min_depth, c.max_depth)
        kps, desc = self.orb.detectAndCompute(gray, None)
        if desc is None:
            uv, desc = np.zeros((0, 2)), np.zeros((0, 32), np.uint8)
        else:
            uv = np.array([k.pt for k in kps], dtype=np.float64)
        res = self.results[-1]
        if self.keyframe is not None and self.keyframe.index == res.index:  # it is the keyframe already
            self.keyframes.pop()
        self._new_keyframe(res.index, self._poses[-1], gray, depth, uv, desc)
        self._cur = (gray, depth)
        res.keyframe = True
        return True

    def skip(self, reason: str, timestamp: float | None = None) -> TrackResult:
        """Record a frame that could not be read at all: lost, at the constant-velocity prediction."""
        res = self._lost(reason, kind=Reason.UNREADABLE)
        res.index = len(self.results)
        res.timestamp = float(res.index if timestamp is None else timestamp)
        self.results.append(res)
        self._timestamps.append(res.timestamp)
        self._poses.append(res.pose.copy())
        return res

    # -- steps ---------------------------------------------------------------------------------------
    def _predicted(self) -> np.ndarray:
        if not self._poses:
            return self.initial_pose.copy()
        return self._poses[-1] @ self._velocity

    def _lost(self, reason: str, n_matches: int = 0, n_inliers: int = 0, *, kind: Reason) -> TrackResult:
        self._lost_run += 1
        return TrackResult(self._predicted(), False, False, n_matches, n_inliers, reason, reasons=[kind],
                           reliable=False, confidence=0.0)

    def _assess(self, res: TrackResult, ref: tuple, pred: np.ndarray, prev: tuple | None) -> None:
        """Run the health checks (:mod:`rtdepth.slam.health`) on a tracked step; mark it unreliable (with its
        reasons) when one fails."""
        h = self.config.health
        kf_pose, kf_gray, kf_depth = ref
        gray, depth = self._cur
        T_cur_kf = inverse(res.pose) @ kf_pose
        cons = depth_consistency(kf_depth, depth, self.K, T_cur_kf, h.subsample, h.rel_tol, h.abs_tol,
                                 kf_gray, gray)
        step = dt = None
        if prev is not None:
            step, dt = inverse(prev[0]) @ res.pose, res.timestamp - prev[1]
        n_m = res.n_matches if res.method.startswith("pnp") else 0
        checks = step_checks(h, consistency=cons, n_matches=n_m, n_inliers=res.n_inliers, fitness=res.fitness,
                             step=step, deviation=inverse(pred) @ res.pose if self._pred_valid else None, dt=dt)
        res.checks = {k: round(float(c.value), 5) for k, c in checks.items()}
        res.checks["overlap"] = round(cons["overlap"], 4)
        res.confidence = confidence(checks)
        failed = failed_reasons(checks)
        if failed:
            res.reliable = False
            res.reasons = list(res.reasons) + failed
            why = describe(checks)
            res.reason = f"{res.reason}; {why}" if res.reason else f"unreliable: {why}"

    def _track(self, rgb: np.ndarray, depth: np.ndarray, index: int) -> TrackResult:
        c = self.config
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        if float(gray.std()) < c.min_image_std:
            return self._lost(f"blank image (intensity std {gray.std():.2f} < {c.min_image_std})",
                              kind=Reason.BLANK_IMAGE)
        depth = clean_depth(depth, c.min_depth, c.max_depth)
        valid = float((depth > 0).mean())
        if valid < c.min_valid_depth:
            return self._lost(f"no valid depth ({100 * valid:.1f} % of pixels valid)", kind=Reason.NO_DEPTH)
        self._cur = (gray, depth)
        kps, desc = self.orb.detectAndCompute(gray, None)
        if desc is None or len(kps) < c.min_matches:
            reason = f"too few features ({0 if desc is None else len(kps)})"
            if self.keyframe is None:
                return self._lost(reason, kind=Reason.FEW_FEATURES)
            # texture-less view: dense odometry may still track it on geometry
            uv, desc = np.zeros((0, 2)), np.zeros((0, 32), np.uint8)
            return self._lost_or_reinit(reason, Reason.FEW_FEATURES, index, gray, depth, uv, desc)
        uv = np.array([k.pt for k in kps], dtype=np.float64)

        if self.keyframe is None:
            pose = self._predicted()
            self._new_keyframe(index, pose, gray, depth, uv, desc)
            self._lost_run = 0
            return TrackResult(pose, True, True, 0, 0, None if index == 0 else "initialised", method="init",
                               reasons=[] if index == 0 else [Reason.INITIALISED])

        kf = self.keyframe
        matches = self._match(kf.descriptors, desc)
        sel = [m for m in matches if np.isfinite(kf.points[m.queryIdx, 0])]
        if len(sel) < c.min_matches:
            return self._lost_or_reinit(f"too few matches with depth ({len(sel)} < {c.min_matches})",
                                        Reason.FEW_MATCHES, index, gray, depth, uv, desc, len(matches))
        obj = kf.points[[m.queryIdx for m in sel]]
        img = uv[[m.trainIdx for m in sel]]
        T_cur_kf_pred = inverse(self._predicted()) @ kf.pose
        rvec, tvec = matrix_to_rodrigues(T_cur_kf_pred)
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj, img, self.K, None, rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy(), useExtrinsicGuess=True,
            iterationsCount=c.ransac_iterations, reprojectionError=c.ransac_reproj_px, confidence=0.999,
            flags=cv2.SOLVEPNP_ITERATIVE)
        n_in = 0 if inliers is None else len(inliers)
        if not ok or n_in < c.min_inliers:
            return self._lost_or_reinit(f"too few PnP inliers ({n_in} < {c.min_inliers})", Reason.FEW_INLIERS,
                                        index, gray, depth, uv, desc, len(sel), n_in)
        idx = inliers.reshape(-1)
        rvec, tvec = cv2.solvePnPRefineLM(obj[idx], img[idx], self.K, None, rvec, tvec)
        T_cur_kf = rodrigues_to_matrix(rvec, tvec)
        if c.two_way:
            T_cur_kf = self._two_way(T_cur_kf, kf, sel, idx, uv, depth)
        T_kf_cur = inverse(T_cur_kf)
        refined, fitness = False, None
        if c.refine != "none":
            T_ref = self._refine(kf, gray, depth, T_kf_cur)
            if T_ref is not None:
                dt, dr = motion_size(inverse(T_kf_cur) @ T_ref)
                if dt <= c.refine_max_change[0] and dr <= c.refine_max_change[1]:
                    T_kf_cur, refined, fitness = T_ref, True, self._o3d.last_fitness
            if not refined:  # PnP and the dense term disagree: trust dense odometry from the prediction
                dense = self._dense_fallback(index, gray, depth, uv, desc, len(sel), n_in)
                if dense is not None:
                    return dense
        pose = kf.pose @ T_kf_cur
        if not np.isfinite(pose).all():
            return self._lost_or_reinit("pose not finite", Reason.NOT_FINITE, index, gray, depth, uv, desc,
                                        len(sel), n_in)
        jump = self._jump(pose)
        if jump is not None:
            return self._lost_or_reinit(jump, Reason.JUMP, index, gray, depth, uv, desc, len(sel), n_in)
        self._update_velocity(pose)
        self._lost_run = 0
        dt, dr = motion_size(T_kf_cur)
        is_kf = n_in < c.kf_min_inliers or dt > c.kf_translation or dr > c.kf_rotation_deg
        if is_kf:
            self._new_keyframe(index, pose, gray, depth, uv, desc)
        return TrackResult(pose, True, is_kf, len(sel), n_in, None, refined=refined,
                           method="pnp+" + c.refine if refined else "pnp", fitness=fitness)

    def _dense_fallback(self, index: int, gray, depth, uv, desc, n_matches: int, n_inliers: int
                        ) -> TrackResult | None:
        """When PnP fails (repetitive or weak texture), dense odometry from the constant-velocity prediction;
        accepted within ``dense_max_change`` (m, degrees) of the prediction."""
        c, kf = self.config, self.keyframe
        if c.refine == "none" or kf is None:
            return None
        pred = self._predicted()
        T = self._refine(kf, gray, depth, inverse(kf.pose) @ pred)
        if T is None:
            return None
        fitness = self._o3d.last_fitness
        pose = kf.pose @ T
        if not np.isfinite(pose).all():
            return None
        dt, dr = motion_size(inverse(pred) @ pose)
        if dt > c.dense_max_change[0] or dr > c.dense_max_change[1] or self._jump(pose) is not None:
            return None
        reason, ok, method, kinds = None, True, "dense", []
        if c.degenerate_ratio > 0:
            from .degeneracy import degenerate_directions, plane_information, remap

            H, s, _ = plane_information(clean_depth(depth, c.min_depth, c.max_depth), self.K)
            _, constrained, ratio = degenerate_directions(H, c.degenerate_ratio)
            if constrained.shape[1] < 6:
                # a texture-less plane: ICP slides along it; report the loss, keep the prediction there
                pose = remap(pred, pose, constrained, s) if s > 0 else pred.copy()
                reason = (f"degenerate geometry ({6 - constrained.shape[1]} of 6 directions unconstrained, "
                          f"eigenvalue ratio {ratio:.1e} < {c.degenerate_ratio:g}: a texture-less plane?); "
                          "pose predicted along them")
                ok, method, kinds = False, "dense-remapped", [Reason.DEGENERATE]
        self._update_velocity(pose)
        self._lost_run = 0
        # the keyframe's features no longer match: this frame becomes the keyframe
        self._new_keyframe(index, pose, gray, depth, uv, desc)
        return TrackResult(pose, ok, True, n_matches, n_inliers, reason, refined=True, method=method,
                           reasons=kinds, reliable=ok, confidence=1.0 if ok else 0.0, fitness=fitness)

    def _jump(self, pose: np.ndarray) -> str | None:
        """Why ``pose`` is an implausible jump from the constant-velocity prediction (``None``: plausible)."""
        c = self.config
        dt, dr = motion_size(inverse(self._predicted()) @ pose)
        if dr > c.max_step_rotation_deg:
            return f"implausible jump ({dr:.0f} deg from the prediction)"
        kf = self.keyframe
        limit = c.max_step_depth_fraction * (kf.median_depth if kf is not None else 0.0)
        if limit > 0 and dt > limit:
            return (f"implausible jump ({dt:.2f} m from the prediction > {c.max_step_depth_fraction:g} x the "
                    f"keyframe's median depth {kf.median_depth:.2f} m)")
        return None

    def _lost_or_reinit(self, reason: str, kind: Reason, index: int, gray, depth, uv, desc, n_matches: int = 0,
                        n_inliers: int = 0) -> TrackResult:
        dense = self._dense_fallback(index, gray, depth, uv, desc, n_matches, n_inliers)
        if dense is not None:
            return dense
        res = self._lost(reason, n_matches, n_inliers, kind=kind)
        if self._lost_run > self.config.max_lost:
            self._new_keyframe(index, res.pose, gray, depth, uv, desc)
            self._lost_run = 0
            res.keyframe = True
            res.reason = f"{reason}; reinitialised (new keyframe at the predicted pose)"
            res.reasons.append(Reason.REINITIALISED)
        return res

    def _two_way(self, T_cur_kf: np.ndarray, kf: Keyframe, sel: list, idx: np.ndarray, uv: np.ndarray,
                 depth: np.ndarray) -> np.ndarray:
        from .ba import refine_two_way

        qi = np.array([m.queryIdx for m in sel])[idx]
        ti = np.array([m.trainIdx for m in sel])[idx]
        uv_cur, uv_kf = uv[ti], kf.uv[qi]
        z = sample_depth(depth, uv_cur)
        has = z > 0
        X_cur = backproject(uv_cur[has], z[has], self.K)
        return refine_two_way(T_cur_kf, self.K, kf.points[qi], uv_cur, X_cur, uv_kf[has],
                              f_scale=self.config.ransac_reproj_px / 2)

    def _update_velocity(self, pose: np.ndarray) -> None:
        last = self._poses[-1] if self._poses else self.initial_pose
        self._velocity = inverse(last) @ pose

    def _match(self, d_kf: np.ndarray, d_cur: np.ndarray) -> list:
        if len(d_kf) < 2 or len(d_cur) < 2:
            return []
        pairs = self.matcher.knnMatch(d_kf, d_cur, k=2)
        good, used = [], set()
        for p in pairs:
            if len(p) == 2 and p[0].distance < self.config.ratio * p[1].distance and p[0].trainIdx not in used:
                good.append(p[0])
                used.add(p[0].trainIdx)
        return good

    def _new_keyframe(self, index, pose, gray, depth, uv, desc) -> None:
        z = sample_depth(depth, uv)
        pts = backproject(uv, z, self.K)
        pts[z <= 0] = np.nan
        valid = depth[depth > 0]
        med = float(np.median(valid)) if valid.size else 0.0
        self.keyframe = Keyframe(index, pose.copy(), gray, depth, uv, desc, pts, median_depth=med)
        self.keyframes.append(self.keyframe)
        if len(self.keyframes) > 1:  # keep memory bounded: only the current keyframe keeps its images
            old = self.keyframes[-2]
            old.gray = old.depth = old.rgbd = None

    # -- refinement ------------------------------------------------------------------------------------
    def _refine(self, kf: Keyframe, gray: np.ndarray, depth: np.ndarray, T_kf_cur: np.ndarray) -> np.ndarray | None:
        from . import refine as _refine

        if self._o3d is None:
            self._o3d = _refine.Refiner(self.K, gray.shape, self.config)
        return self._o3d.refine(kf, gray, depth, T_kf_cur)
