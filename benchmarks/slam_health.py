"""Distributions of the per-step tracking checks (rtdepth.slam.health) and the run's verdict, per depth source.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_health.py                      # 7-Scenes 400, 320x240
    OMP_NUM_THREADS=1 python benchmarks/slam_health.py --frames 100 sensor MODEL_DIR

For each depth source (default: the sensor and the synthetic-only ``speed_synth_indoor``): the status, the
reasons, and the 5th / 50th / 95th percentiles of every check's value over the tracked steps (docs/SLAM.md
"Tracking health"). Raw JSON: benchmarks/results/slam/health_<source>.json.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SEVENSCENES = REPO.parent / "shared" / "data" / "real" / "7scenes_400"
RESULTS = REPO / "benchmarks" / "results" / "slam"
DEFAULT_SOURCES = ["sensor", str(REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor")]


def measure(source: str, input: Path, frames: int | None, size: tuple[int, int]) -> dict:
    from rtdepth.slam.run import SlamConfig, run_slam

    logs = []
    m = run_slam(input, source, None, SlamConfig(map="none", eval_every=0), size=size, max_frames=frames,
                 on_frame=lambda r, lg: logs.append(lg))
    checks = {}
    for k in sorted({k for lg in logs for k in lg.checks}):
        v = np.array([lg.checks[k] for lg in logs if k in lg.checks])
        checks[k] = {"n": int(v.size), **{f"p{q}": float(np.percentile(v, q)) for q in (5, 50, 95)}}
    return {"source": m["depth_source"], "frames": m["frames"], "health": m["health"],
            "unreliable": len(m["unreliable_frames"]), "confidence_median": m["confidence_median"],
            "ate_se3": m["errors"]["ate_se3"]["rmse"], "checks": checks,
            "reasons": dict(Counter(r for lg in logs for r in lg.reasons))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sources", nargs="*", default=DEFAULT_SOURCES)
    ap.add_argument("--input", type=Path, default=SEVENSCENES)
    ap.add_argument("--frames", type=int, default=None)
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    for src in args.sources:
        r = measure(src, args.input, args.frames, (240, 320))
        print(f"{r['source']}: status {r['health']['status']} — {'; '.join(r['health']['reasons']) or 'no reason'}; "
              f"{r['unreliable']}/{r['frames']} unreliable, median confidence {r['confidence_median']}, "
              f"ATE {r['ate_se3']:.4f} m")
        for k, c in r["checks"].items():
            print(f"  {k:14s} n={c['n']:4d}  p5 {c['p5']:.4g}  p50 {c['p50']:.4g}  p95 {c['p95']:.4g}")
        name = Path(src).name
        (RESULTS / f"health_{name}.json").write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
