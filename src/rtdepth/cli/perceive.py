"""``rtdepth perceive INPUT --out DIR [--llm-base-url URL --llm-model M] [--slam]``: the MAV-SLAM pipeline.

Frames from a folder (images, an rtdepth folder dataset, TUM, 7-Scenes) or a video → assess → restore →
routed depth → (odometry + TSDF map), with the agents deciding per segment; a JSONL trace of every agent
step and a summary. Without ``--llm-base-url`` the embedded policy decides (offline). Exit status: 0 when
every frame was processed, 1 when some frames could not be read (listed in ``summary.json``), 2 for bad usage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .app import app
from .console import EXIT_SOME_FAILED, check_finite_options, fail, info, warn
from .paths import check_output_folder


def _size(text: Optional[str]) -> Optional[tuple[int, int]]:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        fail(f"--size must be WIDTHxHEIGHT, got {text!r}")
    if w < 16 or h < 16:
        fail(f"--size must be at least 16x16, got {text!r}")
    return h, w


@app.command("perceive")
def perceive_command(
    input: Path = typer.Argument(..., help="image folder, rtdepth folder dataset, TUM or 7-Scenes folder, video"),
    out: Path = typer.Option(..., "--out", help="output folder"),
    llm_base_url: Optional[str] = typer.Option(None, "--llm-base-url",
                                               help="OpenAI-compatible server, e.g. http://127.0.0.1:8000/v1 "
                                                    "(key from RTDEPTH_LLM_API_KEY or OPENAI_API_KEY)"),
    llm_model: Optional[str] = typer.Option(None, "--llm-model", help="model name on that server"),
    llm_timeout: float = typer.Option(20.0, "--llm-timeout", min=0.1,
                                      help="seconds per LLM turn before the embedded policy takes over"),
    slam: bool = typer.Option(False, "--slam/--no-slam", help="odometry + TSDF map on the routed depth"),
    slam_map: str = typer.Option("tsdf", "--map", help="with --slam: tsdf (fused map, views) | none (odometry only)"),
    every: int = typer.Option(30, "--every", min=0, help="also decide every N frames (0: only on start and "
                                                         "quality changes)"),
    hold: int = typer.Option(3, "--hold", min=1, help="frames a new quality class must hold before a decision "
                                                       "(hysteresis; 1: decide on the first frame of a change)"),
    router: str = typer.Option("router_indoor_outdoor", "--router", help="router folder or shipped name"),
    backend: Optional[str] = typer.Option(None, "--backend", help="runtime of the depth experts: auto | torch | "
                                          "onnxruntime | openvino (default: PyTorch eager; onnxruntime is the "
                                          "fastest CPU path measured in docs/AGENTS.md)"),
    threads: Optional[int] = typer.Option(None, "--threads", min=1, help="threads of the experts' runtime"),
    odometry: str = typer.Option("orb_icp", "--odometry", help="with --slam: the odometry back-end by name "
                                 "(orb_icp, orb_pnp, orb_icp_fast: the real-time setting)"),
    assessor: str = typer.Option("learned", "--assessor", help="learned | classical | model folder"),
    fixed: Optional[str] = typer.Option(None, "--fixed", help="baseline: this expert, no restoration, no agents"),
    size: Optional[str] = typer.Option(None, "--size", help="process at WIDTHxHEIGHT (default: native)"),
    stride: int = typer.Option(1, "--stride", min=1),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", min=1),
    sequence: Optional[str] = typer.Option(None, "--sequence", help="sequence name inside the dataset"),
    intrinsics: Optional[str] = typer.Option(None, "--intrinsics", help="'fx,fy,cx,cy' or a 3x3 file"),
    save: str = typer.Option("color,png16", "--save", help="comma list of color, png16, npy ('' for none)"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Assess, restore, route depth (and track + map with --slam); agents decide per segment of frames."""
    from ..agents.run import perceive

    if (llm_base_url is None) != (llm_model is None):
        fail("--llm-base-url and --llm-model go together")
    llm = (llm_base_url, llm_model) if llm_base_url is not None else None
    if slam_map not in ("tsdf", "none"):
        fail(f"--map must be tsdf or none, got {slam_map!r}")
    check_finite_options(llm_timeout=llm_timeout)
    check_output_folder(out)
    try:
        s = perceive(input, out, llm=llm, slam=slam, slam_map=slam_map, every=every, hold=hold, router=router,
                     backend=backend, threads=threads, odometry=odometry, assessor=assessor, fixed=fixed, size=_size(size), stride=stride, max_frames=max_frames, sequence=sequence,
                     intrinsics=intrinsics, timeout_s=llm_timeout,
                     save=[x.strip() for x in save.split(",") if x.strip()], progress=progress)
    except (FileNotFoundError, ValueError, TypeError) as err:
        fail(err)
    ms = {k: "n/a" if v is None else v for k, v in s["ms_per_frame_median"].items()}
    info(f"{s['frames']} frames, {len(s['decisions'])} decisions, {s['fallbacks']} fallbacks; "
         f"median {ms['without_decision']} ms/frame ({ms['with_decision']} ms with a decision); "
         f"degradations {s['degradations_seen']}; restorations {s['restorations_applied']}; "
         f"experts {s['experts_chosen']}")
    if s.get("slam"):
        ate = s["slam"]["ate_se3_rmse"]
        info(f"slam: tracked {s['slam']['tracked']}/{s['slam']['frames']}, ATE (SE3) "
             f"{'n/a (no reference poses)' if ate is None else f'{ate:.4f} m'}")
    info(f"wrote {out}/summary.json, trace.jsonl, frames.jsonl")
    if s.get("interrupted"):
        warn(f"interrupted after {s['frames']} frames; summary.json and frames.jsonl list the frames done")
        raise typer.Exit(EXIT_SOME_FAILED)
    if s["failed"]:
        for f in s.get("failed_frames", [])[:3]:
            warn(f"frame {f['index']} ({f['name']}): {f['reason']}")
        warn(f"{s['failed']} frame(s) could not be read (all listed in summary.json)")
        raise typer.Exit(EXIT_SOME_FAILED)
