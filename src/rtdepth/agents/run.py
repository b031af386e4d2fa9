"""``perceive(input, out)``: a whole input through the agents' pipeline, written to ``OUT/``.

Inputs: anything :func:`rtdepth.slam.sequence.open_sequence` opens (TUM folder, 7-Scenes folder, rtdepth
folder dataset, video) or a plain folder of images. Writes:

- ``depth/NAME_color.png`` and ``depth/NAME_depth.png`` (uint16 mm) — as ``rtdepth predict`` writes them;
- ``frames.jsonl`` — per frame: quality, decision reason (or null), plan, restoration, expert, stage ms, depth
  errors against the input's depth when it has one, tracking state;
- ``trace.jsonl`` — every agent step (see :mod:`.trace`); ``summary.json`` — see :meth:`Perceiver.summary`;
- ``slam/`` with ``--slam`` — what :meth:`rtdepth.slam.run.SlamRunner.finish` writes (trajectory, metrics
  with ATE/RPE, map, views, report).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from ..data.camera import DEFAULT_FOV, camera_from_K, intrinsics_from_fov
from ..utils import atomic_path, json_line, write_json_atomic
from .pipeline import Perceiver
from .plan import SegmentRule
from .team import Team
from .trace import TraceWriter

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
DEFAULT_ROUTER = "router_indoor_outdoor"


class _ImageFolder:
    """A plain folder of images as a frame sequence (no depth, no poses; nominal 60° intrinsics)."""

    kind = "images"
    has_depth = False
    depth_range = (0.1, 80.0)

    def __init__(self, folder: Path, size: tuple[int, int] | None, stride: int, max_frames: int | None,
                 intrinsics: Any) -> None:
        from ..data.io import read_rgb
        from ..slam.sequence import parse_intrinsics

        self.name = str(folder)
        paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)[::stride]
        self.paths = paths[:max_frames] if max_frames else paths
        if not self.paths:
            raise ValueError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)}) and not a sequence folder")
        self._read = read_rgb
        first = read_rgb(self.paths[0])
        self.size = tuple(size) if size is not None else first.shape[:2]
        H, W = self.size
        self.K = parse_intrinsics(intrinsics) if intrinsics is not None else intrinsics_from_fov(W, H, DEFAULT_FOV)

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self):
        import cv2

        from ..slam.sequence import SlamFrame

        for k, p in enumerate(self.paths):
            try:
                rgb = self._read(p)
                if rgb.shape[:2] != self.size:
                    rgb = cv2.resize(rgb, (self.size[1], self.size[0]), interpolation=cv2.INTER_AREA)
                yield SlamFrame(k, float(k), rgb, None, None, p.stem)
            except (ValueError, OSError) as err:
                yield SlamFrame(k, float(k), None, None, None, p.stem, error=str(err))


def open_input(path: str | os.PathLike, *, size: tuple[int, int] | None = None, stride: int = 1,
               max_frames: int | None = None, sequence: str | None = None, intrinsics: Any = None) -> Any:
    """A frame sequence for ``path`` (see the module docstring); errors name the path."""
    from ..slam.sequence import VIDEO_SUFFIXES, open_sequence

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such folder or video")
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES and intrinsics is None:
        import cv2

        cap = cv2.VideoCapture(str(p))
        ok, img = cap.read()
        cap.release()
        if not ok:
            raise ValueError(f"{p}: OpenCV cannot read a frame of this video")
        H, W = img.shape[:2]
        K = intrinsics_from_fov(W, H, DEFAULT_FOV)  # the assumed camera: 60° horizontal field of view
        intrinsics = f"{K[0, 0]},{K[1, 1]},{K[0, 2]},{K[1, 2]}"
    try:
        return open_sequence(p, sequence=sequence, intrinsics=intrinsics, size=size, stride=stride,
                             max_frames=max_frames)
    except ValueError:
        if p.is_dir() and any(q.suffix.lower() in IMAGE_SUFFIXES for q in p.iterdir()):
            return _ImageFolder(p, size, stride, max_frames, intrinsics)
        raise


def _finish_slam(runner: Any, out: Path, name: str) -> tuple[dict[str, Any], str | None]:
    """``runner.finish(out)``; when the SLAM layer cannot finish (evo rejects a degenerate trajectory, e.g.
    every frame lost; an empty TSDF map cannot be meshed) the trajectory and the odometry summary are still
    written and the reason returned, so a perceive run never ends in a traceback."""
    from ..slam.trajectory import write_tum

    runner.orthonormalize_poses()  # evo's SO(3) check (see the method)
    try:
        return runner.finish(out, input_name=name), None
    except Exception as err:  # noqa: BLE001 - reported in summary.json
        why = f"the SLAM outputs are partial: {type(err).__name__}: {str(err).strip()[:300]}"
    out.mkdir(parents=True, exist_ok=True)
    if len(runner.trajectory):
        write_tum(out / "trajectory.txt", runner.trajectory)
    m = runner.summary(errors=False)  # the errors are what failed; the counts are still good
    write_json_atomic(out / "metrics.json", {**m, "error": why})
    return m, why


def _assessed(seq: Any, transform: Callable[[Any], Any] | None, p: Perceiver, overlap: bool) -> Any:
    """``(frame, quality report or None)`` for each frame: transformed, and assessed ahead in a prefetch thread
    when ``overlap`` (the assessment is a pure function of the frame; the agents' loop reuses it)."""
    import dataclasses

    from ..data.io import check_min_side
    from ..engine.pipeline import prefetch
    from ..perception import assess

    def items() -> Any:
        for frame in seq:
            if frame.rgb is not None:  # the one minimum size of the quality commands
                try:
                    check_min_side(frame.rgb.shape[1], frame.rgb.shape[0], frame.name)
                except ValueError as err:
                    frame = dataclasses.replace(frame, rgb=None, error=str(err))
            if transform is not None and frame.rgb is not None:
                frame = transform(frame)
            report = assess(frame.rgb, p.assessor) if overlap and frame.rgb is not None and p.fixed is None \
                else None
            yield frame, report

    return prefetch(items(), depth=2) if overlap else items()


def perceive(input: str | os.PathLike, out: str | os.PathLike, *, llm: tuple[str, str] | None = None,
             slam: bool = False, slam_map: str = "tsdf", every: int = 30, hold: int = 3, router: str = DEFAULT_ROUTER,
             assessor: str = "learned",
             fixed: str | None = None, size: tuple[int, int] | None = None, stride: int = 1,
             max_frames: int | None = None, sequence: str | None = None, intrinsics: Any = None,
             timeout_s: float = 20.0, save: Iterable[str] = ("color", "png16"), progress: bool = True,
             transform: Callable[[Any], Any] | None = None, frames: Any = None, backend: str | None = None,
             threads: int | None = None, overlap: bool = True, odometry: str = "orb_icp") -> dict[str, Any]:
    """Run the pipeline on ``input`` (or on ``frames``, an already opened sequence) and write ``out``; return
    the summary. ``transform(frame) -> frame`` alters frames before the pipeline (benchmarks degrade with it).
    ``fixed`` names an expert for the baseline plan (no agents, no restoration); ``slam_map`` is
    ``tsdf`` or ``none`` (odometry only). ``backend``: the deploy runtime of the depth experts (``onnxruntime``,
    ``openvino``, ``torch`` or ``auto``; None: PyTorch eager). ``overlap``: read and assess the next frame in a
    prefetch thread while the current one goes through depth and odometry. ``odometry``: the back-end by name
    (:mod:`rtdepth.slam.odometry`)."""
    from rich.progress import TextColumn

    from rich.markup import escape

    from ..data.io import write_depth_png, write_rgb
    from ..engine.colormap import colorize
    from ..engine.progress import console
    from ..engine.predict import DEPTH_PNG_SCALE, prepare_output_folder
    from ..route import load_router

    out = prepare_output_folder(out)
    seq = frames if frames is not None else open_input(input, size=size, stride=stride, max_frames=max_frames,
                                                       sequence=sequence, intrinsics=intrinsics)
    save = tuple(save)
    bad = [s for s in save if s not in ("color", "png16", "npy")]
    if bad:
        raise ValueError(f"save: unknown output(s) {bad}; choose from color, png16, npy")
    rt = load_router(router, backend=backend, threads=threads)
    runner = None
    if slam:
        from ..slam.run import SlamConfig, SlamRunner

        cfg = SlamConfig(map=slam_map, odometry=odometry)
        cfg.vo.max_depth = min(cfg.vo.max_depth, float(seq.depth_range[1]) * 1.5)
        # no depth source: the tools give the runner's stages the routed depth of each frame
        runner = SlamRunner(seq.K, seq.size, None, cfg, depth_range=seq.depth_range, depth_name="agents (routed)")
    trace = TraceWriter(out / "trace.jsonl")
    team = (Team(trace, slam=slam, llm=llm, timeout_s=timeout_s, mapping=runner is not None and runner.mapping)
            if fixed is None else None)
    p = Perceiver(rt, team, trace, SegmentRule(every=every, hold=hold), assessor=assessor, slam=runner, fixed=fixed,
                  camera=camera_from_K(seq.K))
    depth_dir = out / "depth"
    if (out / "summary.json").is_file() or (out / "frames.jsonl").is_file() or depth_dir.is_dir():
        console.print(f"[yellow]warning:[/] {escape(str(out))} holds an earlier perceive run: its outputs are "
                      f"replaced (perceive does not resume)", highlight=False, soft_wrap=True)
        if depth_dir.is_dir():  # no stale depth file of another run beside this run's
            for old in depth_dir.iterdir():
                if old.is_file() and (old.suffix == ".npy" or old.name.endswith(("_color.png", "_depth.png"))):
                    old.unlink()
    if save:
        depth_dir.mkdir(exist_ok=True)
    from ..engine.progress import make_progress

    t0 = time.perf_counter()
    interrupted = False
    try:
        with atomic_path(out / "frames.jsonl") as tmp, open(tmp, "w", encoding="utf-8") as flog, \
                make_progress(progress, TextColumn("{task.fields[status]}")) as bar:
            task = bar.add_task(f"perceive {Path(str(seq.name)).name}", total=len(seq), status="")
            try:
                for k, (frame, report) in enumerate(_assessed(seq, transform, p, overlap)):
                    rec = p.process(frame, report)
                    flog.write(json_line(asdict(rec)))
                    if rec.error is None and save:
                        d = p.ctx.depth
                        name = rec.name.replace("/", "_")
                        if "color" in save:
                            write_rgb(depth_dir / f"{name}_color.png", colorize(d, "turbo"))
                        if "png16" in save:
                            write_depth_png(depth_dir / f"{name}_depth.png", d, DEPTH_PNG_SCALE)
                        if "npy" in save:
                            np.save(depth_dir / f"{name}.npy", d.astype(np.float32))
                    fps = (k + 1) / max(time.perf_counter() - t0, 1e-9)
                    bar.update(task, advance=1, status=f"{fps:4.1f} fps  {p.plan.describe() if p.plan else ''}")
            except KeyboardInterrupt:  # Ctrl-C: keep frames.jsonl and write the summary of the frames done
                interrupted = True
    finally:
        trace.close()
        if team is not None:
            team.close()
    wall = time.perf_counter() - t0
    summary = p.summary()
    summary["interrupted"] = interrupted
    summary.update(input=str(seq.name), router=str(router), assessor=str(assessor),
                   wall_seconds=round(wall, 2), wall_fps=round(len(seq) / max(wall, 1e-9), 2))
    if runner is not None:
        m, why = _finish_slam(runner, out / "slam", str(seq.name))
        summary["slam"] = {k: m.get(k) for k in ("frames", "tracked", "lost", "keyframes", "health")}
        if why:
            summary["slam"]["error"] = why
        err = m.get("errors") or {}
        summary["slam"]["ate_se3_rmse"] = (err.get("ate_se3") or {}).get("rmse")
        summary["slam"]["ate_sim3_rmse"] = (err.get("ate_sim3") or {}).get("rmse")
    write_json_atomic(out / "summary.json", summary)
    return summary
