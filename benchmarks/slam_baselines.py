"""Sensor-depth odometry against the naive baselines (issue 27 §6) → docs/SLAM.md "Baselines".

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_baselines.py            # all sequences, all methods
    OMP_NUM_THREADS=1 python benchmarks/slam_baselines.py 7scenes_400 ours orb_pnp

Per sequence (sensor depth, no map): ATE RMSE after SE(3) alignment (m), RPE per frame (translation m,
rotation °) from evo, and the odometry's frames/s (median VO ms/frame, one thread) for

- ``static``: every frame at the first ground-truth pose (ATE = the spread of the camera centres about their
  mean, RPE = the ground truth's own per-frame motion);
- ``orb_pnp``: plain ORB + PnP RANSAC + LM on the inliers, no two-way or dense refinement
  (``VOConfig(refine="none", two_way=False)``), same keyframes;
- ``ours``: the default ``rtdepth slam`` odometry; and the variants in ``METHODS`` that isolate a step
  (no two-way refinement, hybrid refinement, raw fr1 images without undistortion).

Raw JSON: benchmarks/results/slam/baselines_<sequence>.json.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
RESULTS = REPO / "benchmarks" / "results" / "slam"

SEQUENCES = {
    "7scenes_400": (SHARED / "data" / "real" / "7scenes_400", {"size": (240, 320)}),
    # every 4th frame: 4x the motion per frame (7.5 Hz), a stand-in for a faster camera
    "7scenes_400_stride4": (SHARED / "data" / "real" / "7scenes_400", {"size": (240, 320), "stride": 4}),
    "tum_fr1_desk_fixture": (SHARED / "fixtures" / "real" / "tum_fr1_desk", {}),
    "tum_fr3_cabinet_keyframes": (SHARED / "data" / "real" / "tum_fr3_cabinet_keyframes", {"size": (240, 320)}),
}
# name -> (VOConfig options, run_slam options, label)
METHODS = {
    "static": (None, {}, "static (identity motion)"),
    "orb_pnp": ({"refine": "none", "two_way": False}, {}, "ORB + PnP RANSAC, no refinement"),
    "ours": ({}, {}, "rtdepth slam (default)"),
    "ours_one_way": ({"two_way": False}, {}, "default without the two-way refinement"),
    "ours_hybrid": ({"refine": "hybrid"}, {}, "default with hybrid (photometric + depth) refinement"),
    "ours_raw": ({}, {"undistort": False}, "default on raw (distorted) images"),
}


def static_errors(ref) -> dict:
    from rtdepth.slam import Trajectory
    from rtdepth.slam.errors import ate_direct, rpe

    P = ref.positions
    still = Trajectory(ref.timestamps, np.repeat(ref.poses[:1], len(ref), axis=0))
    r = rpe(still, ref, 1, "none")
    return {"ate_se3": ate_direct(np.repeat(P[:1], len(P), axis=0), P), "rpe_trans": r["trans_rmse"],
            "rpe_rot": r["rot_rmse"], "fps_vo": None, "frames": len(ref)}


def run(seq: str, method: str) -> dict:
    from rtdepth.slam import VOConfig
    from rtdepth.slam.run import SlamConfig, run_slam
    from rtdepth.slam.sequence import open_sequence

    path, opts = SEQUENCES[seq]
    vo_opts, run_opts, label = METHODS[method]
    if vo_opts is None:
        s = open_sequence(path, **opts)
        from rtdepth.slam import Trajectory

        ts, poses = zip(*[(f.timestamp, f.pose) for f in s if f.pose is not None])
        out = static_errors(Trajectory(np.array(ts), np.array(poses)))
    else:
        t0 = time.perf_counter()
        m = run_slam(path, "sensor", None, SlamConfig(vo=VOConfig(**vo_opts), map="none", eval_every=0),
                     **opts, **run_opts)
        e = m["errors"]
        out = {"ate_se3": e["ate_se3"]["rmse"], "ate_sim3": e["ate_sim3"]["rmse"], "rpe_trans": e["rpe"]["trans_rmse"],
               "rpe_rot": e["rpe"]["rot_rmse"], "fps_vo": round(1e3 / m["ms_per_frame"]["vo"], 1),
               "frames": m["frames"], "lost": m["lost"], "keyframes": m["keyframes"],
               "status": m["health"]["status"], "unreliable": len(m["unreliable_frames"]),
               "seconds": round(time.perf_counter() - t0, 1)}
    out.update(sequence=seq, method=method, label=label, machine=platform.processor() or platform.machine(),
               threads=os.environ.get("OMP_NUM_THREADS"))
    return out


def main(argv: list[str]) -> None:
    seqs = [a for a in argv if a in SEQUENCES] or list(SEQUENCES)
    methods = [a for a in argv if a in METHODS] or list(METHODS)
    RESULTS.mkdir(parents=True, exist_ok=True)
    for seq in seqs:
        if not SEQUENCES[seq][0].exists():
            print(f"{seq}: {SEQUENCES[seq][0]} not found, skipped")
            continue
        rows = []
        for method in methods:
            if method == "ours_raw" and "fr1" not in seq:
                continue  # only TUM fr1/fr2 have a known distortion
            r = run(seq, method)
            rows.append(r)
            fps = "—" if r["fps_vo"] is None else f"{r['fps_vo']:.1f}"
            print(f"{seq:26s} {method:13s} ATE {r['ate_se3']:.4f} m  RPE {r['rpe_trans']:.4f} m "
                  f"{r['rpe_rot']:.3f} deg/frame  VO {fps} frames/s  {r.get('status', '')}", flush=True)
        (RESULTS / f"baselines_{seq}.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
