"""Per-stage speed of the SLAM loop at 256x192: depth (SPEED on each deploy runtime), visual odometry and
TSDF fusion, and the whole depth + VO + TSDF loop against the issue's goal of >= 30 frames/s on 2 threads.

    nice -n 10 python benchmarks/slam_speed.py            # prints the figures, writes results/slam/speed.json
    nice -n 10 python benchmarks/slam_speed.py spin       # the sequential loop, depth threads spinning or not
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_speed.py stages  # each stage alone, one thread
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_speed.py omp   # the loop with torch / Open3D on 1 ...
    OMP_NUM_THREADS=2 nice -n 10 python benchmarks/slam_speed.py omp   # ... and on 2 OpenMP threads
    python benchmarks/slam_tables.py tables               # puts them into docs/SLAM.md

All on the rendered indoor sequence synth_indoor_s0 (256x192, exact poses), in one process:

1. depth: SPEED (``speed_synth_indoor``, 256x192 native) and SPEED-0.5 (``speed_050_synth_robust``, 128x96
   native, upsampled) on ONNX Runtime and OpenVINO at 1 and 2 threads, and what ``backend="auto"`` picks
   (``rtdepth.deploy.auto.select_runtime``), called in turn on the same frames (interleaved, so that load
   changes hit every runtime alike); median ms/frame;
2. VO: three odometry settings on SPEED's depth of the frames (median ms/frame, ATE Sim(3));
3. fusion: TSDF at 2 cm and 4 cm voxels (median ms per fused frame);
4. the loop: ``SlamRunner`` end to end (depth + VO + fusion, map views off) sequentially, and pipelined on
   2 threads (frame t+1's depth in a worker thread while the main thread tracks and fuses frame t; the
   runtimes release the GIL) — wall frames/s over the sequence.

The machine is shared: medians, and only the ratios within this one run mean much; the load average is
recorded at the start and end.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import torch

from common import commands, rendered_sequence
from rtdepth.deploy import load_runtime
from rtdepth.deploy.backends.onnxruntime import NO_SPIN
from rtdepth.slam import Trajectory
from rtdepth.slam.sequence import open_sequence
from rtdepth.slam.sources import ModelDepth, _export_once
from rtdepth.utils import write_json_atomic

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "slam"
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"
DEPTH_MODELS = {"SPEED": MODELS / "speed_synth_indoor", "SPEED-0.5": MODELS / "speed_050_synth_robust"}
GOAL_FPS = 30.0
FRAMES = 40


def machine() -> dict:

    return {"cpu": platform.processor() or platform.machine(), "cores_visible": os.cpu_count(),
            "load_avg": [round(x, 1) for x in os.getloadavg()], "opencv_threads": cv2.getNumThreads(),
            "time_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}


def med(values: list[float]) -> float:
    return round(statistics.median(values), 2)


def depth_stage(frames: list, K) -> tuple[list[dict], dict]:
    from rtdepth.slam.sources import load_depth_source

    runtimes = {}
    for label, path in DEPTH_MODELS.items():
        onnx = _export_once(path, REPO / "data" / "slam_bench" / "cache")  # once, verified against PyTorch
        for backend in ("onnxruntime", "openvino"):
            for threads in (1, 2):
                runtimes[(label, backend, threads)] = load_depth_source(str(onnx), backend=backend, threads=threads)
        src = load_depth_source(str(path), backend="auto", threads=2)
        runtimes[(label, "auto", 2)] = src
        print(f"{label}: auto → {src.chosen}", flush=True)
    for src in runtimes.values():
        src.bind_camera(K)
        src(frames[0].rgb, frames[0])  # warm-up
    times: dict = {k: [] for k in runtimes}
    cpu: dict = {k: [] for k in runtimes}
    for f in frames:
        for k, src in runtimes.items():
            t, c = time.perf_counter(), time.process_time()
            src(f.rgb, f)
            times[k].append((time.perf_counter() - t) * 1e3)
            cpu[k].append((time.process_time() - c) * 1e3)
    rows = [{"model": k[0], "backend": k[1], "threads": k[2], "runtime": runtimes[k].name,
             "chosen": runtimes[k].chosen, "ms": med(v), "cpu_ms": med(cpu[k])} for k, v in times.items()]
    for r in rows:
        print(f"depth  {r['model']:9s} {r['backend']:11s} {r['threads']} thr  {r['ms']:7.1f} ms wall "
              f"{r['cpu_ms']:7.1f} ms CPU ({r['runtime']})", flush=True)
    return rows, runtimes


def vo_settings():
    from rtdepth.slam.vo import VOConfig

    return {
        "default (ICP full size, 1000 ORB, two-way)": VOConfig(),
        "fast (ICP half size, 500 ORB, one-way)": VOConfig(refine_scale=0.5, n_features=500, two_way=False,
                                                           refine_iterations=(6, 3)),
        "PnP only (500 ORB)": VOConfig(refine="none", n_features=500, two_way=False),
    }


def vo_stage(frames: list, depths: list, ref, K) -> list[dict]:
    from rtdepth.slam import VisualOdometry, ate

    rows = []
    for label, cfg in vo_settings().items():
        vo = VisualOdometry(K, cfg, initial_pose=frames[0].pose)
        ms, cpu = [], []
        for f, d in zip(frames, depths):
            c = time.process_time()
            ms.append(vo.track(f.rgb, d, f.timestamp).ms)
            cpu.append((time.process_time() - c) * 1e3)
        e = ate(vo.trajectory, ref, "sim3")
        rows.append({"setting": label, "ms": med(ms[1:]), "cpu_ms": med(cpu[1:]),
                     "tracked": sum(r.ok for r in vo.results), "ate_sim3": round(e["rmse"], 4)})
        print(f"vo     {label:45s} {rows[-1]['ms']:7.1f} ms wall {rows[-1]['cpu_ms']:7.1f} ms CPU  "
              f"ATE Sim(3) {rows[-1]['ate_sim3']} m", flush=True)
    return rows


def fusion_stage(frames: list, depths: list, K, size) -> list[dict]:
    from rtdepth.slam.tsdf import TSDFMap

    rows = []
    for voxel in (0.02, 0.04):
        m = TSDFMap(K, size[1], size[0], voxel_size=voxel, depth_trunc=4.0)
        ms, cpu = [], []
        for f, d in zip(frames, depths):
            t, c = time.perf_counter(), time.process_time()
            m.integrate(f.rgb, d, f.pose)
            ms.append((time.perf_counter() - t) * 1e3)
            cpu.append((time.process_time() - c) * 1e3)
        rows.append({"voxel_m": voxel, "ms": med(ms[1:]), "cpu_ms": med(cpu[1:])})
        print(f"fusion voxel {voxel:.2f} m {rows[-1]['ms']:7.1f} ms wall {rows[-1]['cpu_ms']:7.1f} ms CPU per fused "
              "frame", flush=True)
    return rows


def loop(frames: list, seq, source, vo_cfg, voxel: float, fuse_every: int, pipelined: bool) -> dict:
    """Wall frames/s of SlamRunner over the frames; ``pipelined``: depth one frame ahead in a worker thread."""
    from concurrent.futures import ThreadPoolExecutor

    from rtdepth.slam import ate
    from rtdepth.slam.run import SlamConfig, SlamRunner
    from rtdepth.slam.sources import DepthSource

    class Ahead(DepthSource):  # hands the runner the depth the worker computed for this frame
        name, needs_sensor = source.name, False

        def __init__(self) -> None:
            self.next = None

        def __call__(self, rgb, frame):
            return self.next

    cfg = SlamConfig(vo=vo_cfg, voxel_size=voxel, depth_trunc=4.0, fuse_every=fuse_every, eval_every=0)
    ahead = Ahead()
    runner = SlamRunner(seq.K, seq.size, ahead if pipelined else source, cfg, depth_range=seq.depth_range)
    t0, c0 = time.perf_counter(), time.process_time()
    if pipelined:
        with ThreadPoolExecutor(1) as pool:
            fut = pool.submit(source, frames[0].rgb, frames[0])
            for k, f in enumerate(frames):
                ahead.next = fut.result()
                if k + 1 < len(frames):
                    fut = pool.submit(source, frames[k + 1].rgb, frames[k + 1])
                runner.step(f)
    else:
        for f in frames:
            runner.step(f)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    s = runner.summary()
    e = ate(runner.trajectory, runner.reference, "sim3")["rmse"]
    return {"wall_fps": round(len(frames) / wall, 2), "cpu_ms_per_frame": round(cpu / len(frames) * 1e3, 1),
            "ms_per_frame": s["ms_per_frame"],
            "tracked": s["tracked"], "ate_sim3": round(e, 4)}


def bench_frames(threads: int) -> tuple[dict, Any, list]:
    """Set torch's and OpenCV's threads, record the machine and open the rendered indoor sequence's first
    ``FRAMES`` frames: ``(machine at the start, the sequence, its frames)``."""
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    start = machine()
    seq = open_sequence(rendered_sequence("indoor", 0, 60), max_frames=FRAMES)
    return start, seq, list(seq)


def main() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    start, seq, frames = bench_frames(2)
    ref = Trajectory([f.timestamp for f in frames], [f.pose for f in frames])
    depth_rows, runtimes = depth_stage(frames, seq.K)
    speed = runtimes[("SPEED", "auto", 2)]
    depths = [speed(f.rgb, f) for f in frames]
    vo_rows = vo_stage(frames, depths, ref, seq.K)
    fusion_rows = fusion_stage(frames, depths, seq.K, seq.size)
    settings = vo_settings()
    fast = settings["fast (ICP half size, 500 ORB, one-way)"]
    loops = []
    for model in DEPTH_MODELS:
        for label, (vo_cfg, voxel, every) in {
                "default VO, 2 cm TSDF every frame": (settings["default (ICP full size, 1000 ORB, two-way)"], 0.02, 1),
                "fast VO, 4 cm TSDF every 2nd frame": (fast, 0.04, 2)}.items():
            for pipelined in (False, True):
                # sequential: the depth runtime gets both threads ("auto"'s pick); pipelined: one thread for
                # the depth worker (the faster 1-thread backend measured above), one for VO + fusion
                if pipelined:
                    best = min((r for r in depth_rows if r["model"] == model and r["threads"] == 1),
                               key=lambda r: r["ms"])
                    src = runtimes[(model, best["backend"], 1)]
                else:
                    src = runtimes[(model, "auto", 2)]
                r = loop(frames, seq, src, vo_cfg, voxel, every, pipelined)
                r.update({"model": model, "runtime": src.name, "setting": label,
                          "pipelined": pipelined, "goal_met": r["wall_fps"] >= GOAL_FPS})
                loops.append(r)
                print(f"loop   {model:9s} {label:36s} {'pipelined' if pipelined else 'sequential':10s} "
                      f"{r['wall_fps']:6.2f} frames/s {'✅' if r['goal_met'] else '❌'} (goal {GOAL_FPS:.0f}), "
                      f"{r['cpu_ms_per_frame']} ms CPU/frame  "
                      f"{r['ms_per_frame']}  ATE Sim(3) {r['ate_sim3']} m", flush=True)
    out = {"size": "256x192", "frames": FRAMES, "sequence": "synth_indoor_s0", "goal_fps": GOAL_FPS,
           "depth": depth_rows, "vo": vo_rows, "fusion": fusion_rows, "loop": loops,
           "machine_start": start, "machine_end": machine(), "command": "nice -n 10 python benchmarks/slam_speed.py"}
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(RESULTS / "speed.json", out)
    print(f"wrote {RESULTS / 'speed.json'}")


def spin() -> None:
    """The sequential loop (fast VO, 4 cm TSDF every 2nd frame) with the depth runtime's threads spinning or
    not: ONNX Runtime 2 threads with its default spin-wait, 2 threads without, 1 thread; OpenVINO 2 threads."""
    start, seq, frames = bench_frames(2)
    fast = vo_settings()["fast (ICP half size, 500 ORB, one-way)"]
    rows = []
    for model, path in DEPTH_MODELS.items():
        onnx = _export_once(path, REPO / "data" / "slam_bench" / "cache")
        variants = {
            "onnxruntime, 2 threads, spin-wait on (ORT default)": load_runtime(onnx, threads=2),
            "onnxruntime, 2 threads, spin-wait off": load_runtime(onnx, threads=2, session_config=NO_SPIN),
            "onnxruntime, 1 thread": load_runtime(onnx, threads=1),
            "openvino, 2 threads": load_runtime(onnx, threads=2, backend="openvino"),
        }
        for label, rt in variants.items():
            src = ModelDepth(rt, f"{model} ({label})")
            r = loop(frames, seq, src, fast, 0.04, 2, pipelined=False)
            r.update({"model": model, "runtime": label, "goal_met": r["wall_fps"] >= GOAL_FPS})
            rows.append(r)
            print(f"seq    {model:9s} {label:52s} {r['wall_fps']:6.2f} frames/s, {r['cpu_ms_per_frame']} ms CPU/frame "
                  f"{r['ms_per_frame']}", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(RESULTS / "speed_spin.json", {"rows": rows, "frames": FRAMES, "setting":
                      "fast VO, 4 cm TSDF every 2nd frame, sequential", "machine_start": start,
                      "machine_end": machine(), "command": "nice -n 10 python benchmarks/slam_speed.py spin"})


def omp() -> None:
    """The loop (fast VO, 4 cm TSDF every 2nd frame; depth on ONNX Runtime, 1 thread, no spin-wait),
    sequential and pipelined, with torch and Open3D's OpenMP at ``OMP_NUM_THREADS`` threads — run it with 1
    and with 2 (``speed_omp1.json``, ``speed_omp2.json``)."""
    n = int(os.environ.get("OMP_NUM_THREADS", "1"))
    start, seq, frames = bench_frames(n)
    fast = vo_settings()["fast (ICP half size, 500 ORB, one-way)"]
    rows = []
    for model, path in DEPTH_MODELS.items():
        onnx = _export_once(path, REPO / "data" / "slam_bench" / "cache")
        src = ModelDepth(load_runtime(onnx, threads=1, session_config=NO_SPIN), f"{model} (onnxruntime, 1 thread)")
        for pipelined in (False, True):
            r = loop(frames, seq, src, fast, 0.04, 2, pipelined=pipelined)
            r.update({"model": model, "omp_threads": n, "pipelined": pipelined, "goal_met": r["wall_fps"] >= GOAL_FPS})
            rows.append(r)
            print(f"omp {n}  {model:9s} {'pipelined' if pipelined else 'sequential':10s} {r['wall_fps']:6.2f} frames/s, "
                  f"{r['cpu_ms_per_frame']} ms CPU/frame {r['ms_per_frame']} ATE Sim(3) {r['ate_sim3']}", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(RESULTS / f"speed_omp{n}.json", {"rows": rows, "frames": FRAMES, "omp_threads": n,
                      "machine_start": start, "machine_end": machine(),
                      "command": f"OMP_NUM_THREADS={n} nice -n 10 python benchmarks/slam_speed.py omp"})


def stages() -> None:
    """Each stage alone, single-threaded (run with ``OMP_NUM_THREADS=1``), wall and CPU ms per frame: depth on
    ONNX Runtime (1 thread, no spin-wait) and OpenVINO (1 thread) for both models, the three VO settings on
    SPEED's depth, TSDF at 2 and 4 cm — nothing else runs in the process, so the CPU time is the stage's own."""
    start, seq, frames = bench_frames(1)
    ref = Trajectory([f.timestamp for f in frames], [f.pose for f in frames])
    depth_rows, speed_depths = [], None
    for model, path in DEPTH_MODELS.items():
        onnx = _export_once(path, REPO / "data" / "slam_bench" / "cache")
        for backend, rt in (("onnxruntime", load_runtime(onnx, threads=1, session_config=NO_SPIN)),
                            ("openvino", load_runtime(onnx, threads=1, backend="openvino"))):
            src = ModelDepth(rt, model)
            src.bind_camera(seq.K)
            src(frames[0].rgb, frames[0])
            ms, cpu, out = [], [], []
            for f in frames:
                t, c = time.perf_counter(), time.process_time()
                out.append(src(f.rgb, f))
                ms.append((time.perf_counter() - t) * 1e3)
                cpu.append((time.process_time() - c) * 1e3)
            depth_rows.append({"model": model, "backend": backend, "threads": 1, "ms": med(ms), "cpu_ms": med(cpu)})
            print(f"depth  {model:9s} {backend:11s} {depth_rows[-1]['ms']:7.1f} ms wall {depth_rows[-1]['cpu_ms']:7.1f} ms CPU",
                  flush=True)
            if model == "SPEED" and speed_depths is None:
                speed_depths = out
    vo_rows = vo_stage(frames, speed_depths, ref, seq.K)
    fusion_rows = fusion_stage(frames, speed_depths, seq.K, seq.size)
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(RESULTS / "speed_stages.json", {"depth": depth_rows, "vo": vo_rows, "fusion": fusion_rows,
                      "frames": FRAMES, "machine_start": start, "machine_end": machine(),
                      "command": "OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_speed.py stages"})


if __name__ == "__main__":
    commands({"all": main, "spin": spin, "omp": omp, "stages": stages}, sys.argv[1:], default="all")
