"""The run report: a trajectory plot (matplotlib), rendered-view panels and ``report.md``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..utils import atomic_path
from .trajectory import Trajectory


def _depth_colour(depth: np.ndarray, vmax: float) -> np.ndarray:
    import cv2

    d = np.clip(depth / max(vmax, 1e-6), 0, 1)
    img = cv2.applyColorMap((255 - d * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[:, :, ::-1].copy()
    img[depth <= 0] = 0
    return img


def write_view(path: Path, rgb: np.ndarray, rendered: np.ndarray, rendered_depth: np.ndarray,
               depth_ref: np.ndarray | None) -> None:
    """One PNG panel: frame | rendered colour | rendered depth | reference depth (same colour scale)."""
    from ..data.io import write_rgb

    ref = depth_ref if depth_ref is not None else np.zeros_like(rendered_depth)
    valid = np.concatenate([rendered_depth[rendered_depth > 0], ref[ref > 0]])
    vmax = float(np.percentile(valid, 98)) if valid.size else 1.0
    panel = np.concatenate([rgb, rendered, _depth_colour(rendered_depth, vmax), _depth_colour(ref, vmax)], axis=1)
    write_rgb(path, np.ascontiguousarray(panel))


def _aligned(est: Trajectory, ref: Trajectory, sim3: bool) -> np.ndarray | None:
    from .geometry import umeyama

    t_ref = {round(t, 4): i for i, t in enumerate(ref.timestamps)}
    pairs = [(i, t_ref[round(t, 4)]) for i, t in enumerate(est.timestamps) if round(t, 4) in t_ref]
    if len(pairs) < 3:
        return None
    ie, ir = np.array(pairs).T
    R, t, s = umeyama(est.positions[ie], ref.positions[ir], sim3)
    return s * est.positions @ R.T + t


def plot_trajectory(path: Path, est: Trajectory, ref: Trajectory | None, title: str = "") -> None:
    """Top and side views of the estimated trajectory (Sim(3)-aligned to the reference when there is one),
    in the reference's two principal horizontal axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    P = est.positions
    if ref is not None:
        A = _aligned(est, ref, sim3=False)
        P = A if A is not None else P
        Q = ref.positions
    else:
        Q = None
    base = Q if Q is not None else P
    c = base - base.mean(0)
    _, _, Vt = np.linalg.svd(c, full_matrices=False) if len(base) >= 3 else (None, None, np.eye(3))
    axes = Vt  # principal directions: first two span the dominant plane of motion
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    for k, (i, j) in enumerate(((0, 1), (0, 2))):
        if Q is not None:
            q = (Q - base.mean(0)) @ axes.T
            ax[k].plot(q[:, i], q[:, j], "k-", lw=1.5, label="reference")
        p = (P - base.mean(0)) @ axes.T
        ax[k].plot(p[:, i], p[:, j], "-", color="tab:orange", lw=1.2, label="estimate (SE(3)-aligned)")
        ax[k].plot(p[:1, i], p[:1, j], "o", color="tab:green", label="start")
        ax[k].set_xlabel(f"principal axis {i + 1} (m)")
        ax[k].set_ylabel(f"principal axis {j + 1} (m)")
        ax[k].axis("equal")
        ax[k].grid(alpha=0.3)
    ax[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def plot_confidence(path: Path, frames: list[dict[str, Any]], title: str = "") -> None:
    """Per-frame tracking confidence (:mod:`rtdepth.slam.health`: the lowest check score, 0.5 = a check's
    threshold), unreliable frames in orange, lost frames as red marks at 0, keyframes as ticks on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = np.array([f["index"] for f in frames])
    conf = np.array([f.get("confidence", 0.0) if f["ok"] else 0.0 for f in frames])
    reliable = np.array([bool(f.get("reliable", f["ok"])) for f in frames])
    ok = np.array([bool(f["ok"]) for f in frames])
    kf = np.array([bool(f["keyframe"]) for f in frames])
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.plot(idx, conf, "-", color="0.6", lw=0.8)
    ax.plot(idx[reliable], conf[reliable], ".", color="tab:green", ms=4, label="reliable")
    sel = ok & ~reliable
    ax.plot(idx[sel], conf[sel], ".", color="tab:orange", ms=5, label="unreliable (not fused)")
    ax.plot(idx[~ok], conf[~ok], "x", color="tab:red", ms=5, label="lost")
    ax.plot(idx[kf], np.full(kf.sum(), 1.04), "|", color="tab:blue", ms=6, label="keyframe")
    ax.axhline(0.5, color="k", lw=0.8, ls="--")
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlabel("frame")
    ax.set_ylabel("tracking confidence")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=7, ncol=4)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _fmt(v: Any, nd: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def write_report(out: Path, metrics: dict[str, Any], est: Trajectory, ref: Trajectory | None,
                 frames: list[dict[str, Any]] | None = None) -> Path:
    """``out/report.md`` (and ``trajectory.png``, ``confidence.png`` from the per-frame ``frames`` records)
    from the metrics of a run."""
    title = f"{Path(str(metrics.get('input', ''))).name} — depth: {metrics.get('depth_source')}"
    if len(est) >= 2:
        plot_trajectory(out / "trajectory.png", est, ref, title)
    if frames:
        plot_confidence(out / "confidence.png", frames, title)
    verdict = metrics.get("health") or {}
    status = verdict.get("status", "?")
    head = f"**Status: {status.upper()}**" + (f" — {'; '.join(verdict['reasons'])}" if verdict.get("reasons") else "")
    lines = [f"# SLAM run: {metrics.get('input', '')}", "", head, "",
             f"Depth source: **{metrics.get('depth_source')}**; frames {metrics['frames']}, tracked "
             f"{metrics['tracked']}, lost {metrics['lost']}, keyframes {metrics['keyframes']}, "
             f"frame size {metrics['size'][0]}x{metrics['size'][1]}.", ""]
    err = metrics.get("errors")
    if err and "error" not in err:
        lines += ["| ATE SE(3) (m) | ATE Sim(3) (m) | Sim(3) scale | RPE trans (m/frame) | RPE rot (deg/frame) |",
                  "|---|---|---|---|---|",
                  f"| {_fmt(err['ate_se3']['rmse'])} | {_fmt(err['ate_sim3']['rmse'])} | "
                  f"{_fmt(err['ate_sim3']['scale'], 3)} | {_fmt(err['rpe']['trans_rmse'])} | "
                  f"{_fmt(err['rpe']['rot_rmse'], 3)} |", ""]
    elif err:
        lines += [f"Trajectory errors not computed: {err['error']}", ""]
    else:
        lines += ["No reference trajectory: no ATE/RPE.", ""]
    ms = metrics.get("ms_per_frame", {})
    lines += ["Per-stage time, median ms/frame: " + ", ".join(f"{k} {v:.1f}" for k, v in ms.items())
              + f" (total {_fmt(metrics.get('ms_per_frame_total_median'), 1)} ms = {_fmt(metrics.get('fps_median'), 1)} "
              f"frames/s).", ""]
    m = metrics.get("map")
    if m and m.get("views"):
        lines += [f"Map (TSDF, voxel {m['voxel_size']:.3f} m): {m['views']} held-out views rendered at their "
                  f"estimated poses — PSNR {_fmt(m['psnr'], 2)} dB, SSIM {_fmt(m['ssim'], 3)}, depth L1 "
                  f"{_fmt(m['depth_l1'])} m (vs {m['depth_reference']} depth), coverage {_fmt(m['coverage'], 3)}.", ""]
    unreliable = metrics.get("unreliable_frames", [])
    if unreliable:
        lines += [f"Unreliable frames ({len(unreliable)}, tracked but not fused):", ""]
        lines += [f"- {b['index']}: {b['reason']}" for b in unreliable[:50]] + [""]
    if (out / "confidence.png").is_file():
        lines += ["Per-frame tracking confidence (the lowest score of the step's checks; below 0.5 a check "
                  "failed):", "", "![confidence](confidence.png)", ""]
    bad = metrics.get("bad_frames", [])
    if bad:
        lines += [f"Bad frames ({len(bad)}):", ""] + [f"- {b['index']} `{b['name']}`: {b['reason']}" for b in bad] + [""]
    lost = metrics.get("lost_frames", [])
    if lost:
        lines += [f"Tracking losses ({len(lost)}):", ""] + [f"- {b['index']}: {b['reason']}" for b in lost[:50]] + [""]
    if (out / "trajectory.png").is_file():
        lines += ["![trajectory](trajectory.png)", ""]
    views = sorted((out / "views").glob("*.png")) if (out / "views").is_dir() else []
    if views:
        lines += ["Rendered views (frame | map render | rendered depth | reference depth):", ""]
        lines += [f"![{v.stem}](views/{v.name})" for v in views] + [""]
    path = out / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines), encoding="utf-8")
    return path
