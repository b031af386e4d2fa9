"""Render speed of the synthetic scene renderer (goal: >= 30 frames/s at 256x192, one process, one thread).

    OMP_NUM_THREADS=1 python benchmarks/render_speed.py [--size 256x192] [--frames 30] [--seeds 3]

Renders ``--frames`` frames of ``--seeds`` scenes of each kind (after one warm-up frame per scene) and prints
the median per-frame wall time and CPU time of this process (CPU time is what the renderer costs when other
processes share the machine) with the frames/s they give. Rendering only: PNG writing is not included.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # single thread, set before NumPy loads its BLAS

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from common import host_line  # noqa: E402

from rtdepth.data.synthetic import SCENES, SequenceRenderer  # noqa: E402
from rtdepth.utils import parse_size  # noqa: E402


def bench(scene: str, size: tuple[int, int], frames: int, seeds: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame (wall, cpu) seconds over ``seeds`` scenes × ``frames`` frames."""
    wall, cpu = [], []
    for seed in range(seeds):
        seq = SequenceRenderer(scene, frames, size, seed)
        seq.frame(0)  # warm-up
        for i in range(frames):
            w0, c0 = time.perf_counter(), time.process_time()
            seq.frame(i)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
    return np.array(wall), np.array(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="256x192", help="WIDTHxHEIGHT")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--scenes", default=",".join(SCENES))
    args = ap.parse_args()
    size = parse_size(args.size)
    print(f"synthetic renderer, {args.size}, {args.frames} frames x {args.seeds} scenes each, "
          f"threads={os.environ['OMP_NUM_THREADS']}, numpy {np.__version__}, {host_line(None)}, "
          f"load average {os.getloadavg()[0]:.2f}")
    for scene in args.scenes.split(","):
        wall, cpu = bench(scene, size, args.frames, args.seeds)
        mw, mc = np.median(wall), np.median(cpu)
        print(f"{scene:8s} wall {mw * 1e3:6.1f} ms/frame = {1 / mw:5.1f} frames/s   "
              f"cpu {mc * 1e3:6.1f} ms/frame = {1 / mc:5.1f} frames/s   (p90 wall {np.percentile(wall, 90) * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
