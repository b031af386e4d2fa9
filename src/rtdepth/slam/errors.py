"""Trajectory errors through evo's Python API: ATE RMSE (SE(3) or Sim(3) Umeyama alignment) and RPE.

- **ATE** (Sturm et al., IROS 2012): associate the estimate with the reference by timestamp, align it with
  the least-squares rigid (``se3``) or similarity (``sim3``, for depth of unknown scale) transform of the
  camera centres (Umeyama), then ``ATE = sqrt(mean_i ‖t_ref,i − (s R t_est,i + t)‖²)``.
- **RPE** over ``delta`` frames: ``E_i = (Q_i⁻¹ Q_{i+Δ})⁻¹ (P_i⁻¹ P_{i+Δ})``; translation RMSE of ``trans(E_i)``
  (m) and rotation RMSE of ``angle(E_i)`` (degrees). With ``align="sim3"`` the estimate is first scaled by the
  Sim(3) scale, so that the translational RPE of a depth source with a scale error is read at the right scale.

evo keeps settings under ``$HOME/.evo``; :func:`ensure_writable_home` points ``HOME`` at a temporary folder
when the real one is not writable, before evo is imported.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

from .trajectory import Trajectory, as_trajectory

ALIGNMENTS = ("se3", "sim3", "none")


def ensure_writable_home() -> None:
    """Set ``HOME`` to a temporary folder if it is unset or not writable (evo writes ``~/.evo``)."""
    home = os.environ.get("HOME")
    if home and os.path.isdir(home) and os.access(home, os.W_OK):
        return
    os.environ["HOME"] = tempfile.mkdtemp(prefix="rtdepth-home-")


def _evo():
    ensure_writable_home()
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    return metrics, sync, PoseTrajectory3D


def _pair(est: Any, ref: Any, max_diff: float):
    metrics, sync, PoseTrajectory3D = _evo()
    est, ref = as_trajectory(est), as_trajectory(ref)
    for name, t in (("estimate", est), ("reference", ref)):
        if len(t) < 2:
            raise ValueError(f"{name} trajectory needs at least 2 poses, got {len(t)}")
    from .geometry import orthonormalize

    te = PoseTrajectory3D(poses_se3=[orthonormalize(P) for P in est.poses], timestamps=est.timestamps.copy())
    tr = PoseTrajectory3D(poses_se3=[orthonormalize(P) for P in ref.poses], timestamps=ref.timestamps.copy())
    try:
        tr, te = sync.associate_trajectories(tr, te, max_diff=max_diff)
    except sync.SyncException as err:
        raise ValueError(f"cannot associate the trajectories by timestamp (max_diff={max_diff} s): {err}") from None
    if te.num_poses < 3:
        raise ValueError(f"only {te.num_poses} poses associate within {max_diff} s; need at least 3")
    return metrics, te, tr


def _align(te, tr, align: str) -> dict[str, Any]:
    if align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {ALIGNMENTS}, got {align!r}")
    if align == "none":
        return {"scale": 1.0}
    R, t, s = te.align(tr, correct_scale=(align == "sim3"))
    return {"scale": float(s), "rotation": np.asarray(R).tolist(), "translation": np.asarray(t).tolist()}


def ate(est: Any, ref: Any, align: str = "se3", max_diff: float = 0.01) -> dict[str, Any]:
    """Absolute trajectory error of ``est`` against ``ref`` (Trajectory, ``(timestamps, poses)`` or TUM file).

    Returns ``rmse``, ``mean``, ``median``, ``max``, ``std`` (metres), ``n`` (associated poses), ``align``
    and the alignment (``scale``, ``rotation``, ``translation``)."""
    metrics, te, tr = _pair(est, ref, max_diff)
    alignment = _align(te, tr, align)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((tr, te))
    stats = ape.get_all_statistics()
    return {"rmse": float(stats["rmse"]), "mean": float(stats["mean"]), "median": float(stats["median"]),
            "max": float(stats["max"]), "std": float(stats["std"]), "n": int(te.num_poses), "align": align,
            **alignment}


def rpe(est: Any, ref: Any, delta: int = 1, align: str = "se3", max_diff: float = 0.01) -> dict[str, Any]:
    """Relative pose error over ``delta`` frames: ``trans_rmse`` (m) and ``rot_rmse`` (degrees), with means,
    ``n`` pairs, ``delta`` and the Sim(3) ``scale`` applied (1 for ``se3``/``none``)."""
    metrics, te, tr = _pair(est, ref, max_diff)
    scale = 1.0
    if align == "sim3":
        scale = _align(te, tr, "sim3")["scale"]
    elif align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {ALIGNMENTS}, got {align!r}")
    out: dict[str, Any] = {"delta": int(delta), "align": align, "scale": float(scale)}
    for key, relation in (("trans", metrics.PoseRelation.translation_part),
                          ("rot", metrics.PoseRelation.rotation_angle_deg)):
        m = metrics.RPE(relation, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=False)
        m.process_data((tr, te))
        stats = m.get_all_statistics()
        out[f"{key}_rmse"] = float(stats["rmse"])
        out[f"{key}_mean"] = float(stats["mean"])
        out["n"] = int(len(m.error))
    return out


def ate_direct(est_positions: np.ndarray, ref_positions: np.ndarray, with_scale: bool = False) -> float:
    """ATE RMSE from matched camera centres ``[N,3]`` with this package's own Umeyama (no evo)."""
    from .geometry import umeyama

    R, t, s = umeyama(est_positions, ref_positions, with_scale)
    aligned = s * est_positions @ R.T + t
    return float(np.sqrt(np.mean(np.sum((ref_positions - aligned) ** 2, axis=1))))


def trajectory_errors(est: Trajectory, ref: Trajectory, max_diff: float = 0.01) -> dict[str, Any]:
    """ATE (SE(3) and Sim(3)) and per-frame RPE in one dict (what the driver writes to metrics.json)."""
    out: dict[str, Any] = {}
    out["ate_se3"] = ate(est, ref, "se3", max_diff)
    out["ate_sim3"] = ate(est, ref, "sim3", max_diff)
    out["rpe"] = rpe(est, ref, 1, "se3", max_diff)
    out["rpe_sim3"] = rpe(est, ref, 1, "sim3", max_diff)
    return out
