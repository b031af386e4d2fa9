"""``rtdepth slam``: RGB-D visual odometry, trajectory errors, a TSDF map and a report on one sequence."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import typer

from ..utils import parse_size
from .app import app
from .console import EXIT_SOME_FAILED, fail, info, out, warn


@app.command()
def slam(
    input: Path = typer.Argument(..., help="TUM folder, 7-Scenes folder, rtdepth synth folder, or a video."),
    depth: str = typer.Option("sensor", "--depth", help="sensor | a model folder / ONNX file / artifact | "
                                                          "route:ROUTER_FOLDER"),
    out_dir: Path = typer.Option(..., "--out", help="Output folder (trajectory, map, metrics, report)."),
    map_kind: str = typer.Option("tsdf", "--map", help="tsdf | none (gs needs gsplat + CUDA)."),
    restore: bool = typer.Option(False, "--restore", help="Assess and restore each frame (rtdepth.perception)."),
    size: Optional[str] = typer.Option(None, "--size", help="Process at WIDTHxHEIGHT (K scaled)."),
    sequence: Optional[str] = typer.Option(None, "--sequence", help="Sequence name inside the input folder."),
    intrinsics: Optional[str] = typer.Option(None, "--intrinsics", help="fx,fy,cx,cy or a 3x3 file (videos)."),
    stride: int = typer.Option(1, "--stride", help="Use every N-th frame."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop after N frames."),
    odometry: str = typer.Option("orb_icp", "--odometry", help="Odometry back-end by name (rtdepth.slam.odometry: "
                                 "orb_icp, orb_pnp, orb_icp_fast, and any registered)."),
    refine: str = typer.Option("icp", "--refine", help="icp | hybrid | intensity | none (Open3D refinement)."),
    features: int = typer.Option(1000, "--features", help="ORB features per frame."),
    voxel: Optional[float] = typer.Option(None, "--voxel", help="TSDF voxel size in m (default from depth range)."),
    depth_trunc: Optional[float] = typer.Option(None, "--depth-trunc", help="Fuse depth up to this range (m)."),
    fuse_every: int = typer.Option(1, "--fuse-every", help="Fuse every N-th frame into the map."),
    eval_every: int = typer.Option(10, "--eval-every", help="Hold out every N-th frame for map views (0: none)."),
    backend: str = typer.Option("auto", "--backend", help="Depth model's runtime: auto (the fastest installed "
                                "within 1 % of the model, as in predict) | onnxruntime | openvino | torch."),
    runtime: Optional[str] = typer.Option(None, "--runtime", hidden=True,
                                          help="Former name of --backend (auto/onnx: onnxruntime, torch)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="Threads for the depth model's runtime."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar with fps."),
    undistort: bool = typer.Option(True, "--undistort/--no-undistort", help="Remove the lens distortion the "
                                   "reader knows (TUM fr1/fr2's published k1 k2 p1 p2 k3)."),
    health: bool = typer.Option(True, "--health/--no-health", help="Check each tracked step (depth and "
                                "photometric consistency, inlier ratio, fitness, motion for the frame rate); "
                                "unreliable frames are not fused and the run is marked uncertain / failed."),
) -> None:
    """Track the camera with depth from the sensor or a model, fuse a TSDF map, and write trajectory.txt
    (TUM), metrics.json (ATE/RPE, ms per stage, map PSNR/SSIM/depth L1), map/*.ply, views/ and report.md."""
    home = os.environ.get("HOME")
    if not home or not os.access(home, os.W_OK):  # evo and matplotlib write under $HOME
        from ..slam.errors import ensure_writable_home

        ensure_writable_home()
    from ..slam import VOConfig
    from ..slam.run import SlamConfig, run_slam
    from .console import check_finite_options
    from .paths import check_output_folder

    check_finite_options(voxel=voxel, depth_trunc=depth_trunc)
    check_output_folder(out_dir)

    if map_kind == "gs":
        fail("--map gs needs gsplat and a CUDA GPU (gsplat's rasterizer has no CPU path); it is not implemented "
             "in this build — use --map tsdf")
    if runtime is not None:
        warn(f"--runtime is now --backend (--runtime {runtime} = --backend "
             f"{ {'auto': 'onnxruntime', 'onnx': 'onnxruntime'}.get(runtime, runtime)})")
    try:
        hw = parse_size(size) if size else None
        from ..slam.health import HealthConfig

        vo = VOConfig(refine=refine, n_features=features, health=HealthConfig(enabled=health))
        cfg = SlamConfig(vo=vo, odometry=odometry, map=map_kind, voxel_size=voxel, depth_trunc=depth_trunc, fuse_every=fuse_every,
                         eval_every=eval_every, restore=restore)
        metrics = run_slam(input, depth, out_dir, cfg, size=hw, stride=stride, max_frames=max_frames,
                           sequence=sequence, intrinsics=intrinsics, runtime=runtime, threads=threads,
                           progress=progress, backend=backend, undistort=undistort)
    except (ValueError, FileNotFoundError, ImportError, RuntimeError, TypeError) as err:
        fail(str(err).replace("(pass intrinsics)", "(pass --intrinsics fx,fy,cx,cy or a 3x3 file)"))
    err = metrics.get("errors", {})
    verdict = metrics.get("health", {})
    n_unreliable = len(metrics.get("unreliable_frames", []))
    checks_off = " (per-step checks off)" if verdict.get("checks_off") else ""
    line = f"status {verdict.get('status', '?')}{checks_off}: {metrics['frames']} frames, tracked {metrics['tracked']}" \
           f"{f' ({n_unreliable} unreliable)' if n_unreliable else ''}, lost {metrics['lost']}, " \
           f"keyframes {metrics['keyframes']}"
    if err and "error" not in err:
        line += (f"; ATE {err['ate_se3']['rmse']:.4f} m (SE(3)), {err['ate_sim3']['rmse']:.4f} m (Sim(3), scale "
                 f"{err['ate_sim3']['scale']:.3f}); RPE {err['rpe']['trans_rmse']:.4f} m, "
                 f"{err['rpe']['rot_rmse']:.3f} deg per frame")
    ms = metrics.get("ms_per_frame", {})
    line += "; ms/frame " + ", ".join(f"{k} {v:.1f}" for k, v in ms.items())
    m = metrics.get("map") or {}
    if m.get("views"):
        line += f"; map PSNR {m['psnr']:.2f} dB, SSIM {m['ssim']:.3f}"
    out.print(line, soft_wrap=True, highlight=False, markup=False)
    for b in metrics.get("bad_frames", []):
        warn(f"bad frame {b['index']} ({b['name']}): {b['reason']}")
    for b in metrics.get("fusion_skipped", []):
        warn(f"frame {b['index']}: {b['reason']}")
    if metrics.get("depth_runtime"):
        info(metrics["depth_runtime"])
    if verdict.get("status") not in (None, "ok"):
        warn(f"tracking {verdict['status'].upper()} (depth {metrics.get('depth_source')}): "
             + "; ".join(verdict.get("reasons", [])) + " — the trajectory and map are not to be trusted")
    info(f"wrote {out_dir}/report.md, trajectory.txt, metrics.json")
    if metrics["tracked"] == 0 or verdict.get("status") == "failed":
        raise typer.Exit(EXIT_SOME_FAILED)
