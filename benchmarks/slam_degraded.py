"""Degraded vs restored frames through rtdepth.slam (MAV-SLAM Table 1 / Fig. 4): ATE, tracked frames,
keyframes and feature matches per degradation, with sensor / ground-truth depth and with predicted depth.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_degraded.py run      # resumable: one JSON per run
    python benchmarks/slam_degraded.py tables                                # rewrite the table in docs/SLAM.md

Per sequence, every frame is degraded by ``rtdepth.perception.degrade(frame, kind, severity, seed)`` (seed =
the frame number, so the noise / streaks / kernel change from frame to frame as in a video; haze uses the
frame's own depth), then run three ways through ``SlamRunner`` (map off, odometry defaults):

- ``clean``: the undegraded frames;
- ``degraded``: the degraded frames;
- ``restored``: the degraded frames through ``--restore`` (the shipped learned assessor, then
  ``rtdepth.perception.restore(method="auto")``, which leaves a frame it assesses as clean untouched, and a
  blurred one too unless the assessor's probability for the blur kind is >= 0.6);
- ``deconvolved`` (motion blur and defocus only): ``restore(method="classical")``, the deconvolution with the
  assessed kernel whatever the assessor's confidence.

Depth: the sensor / ground truth (the image degradation then only affects the features and the photometric
term) and the shipped SPEED model run on the same degraded or restored frames (ONNX Runtime, 1 thread), so
the depth degrades with the image. Raw results: benchmarks/results/slam_degraded/.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

from common import commands, rendered_sequence

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
RESULTS = REPO / "benchmarks" / "results" / "slam_degraded"
DOC = REPO / "docs" / "SLAM.md"
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"
SEVERITY = 3

# name -> (kind of input, options, depth model for the predicted-depth rows)
SEQUENCES = {
    "synth_indoor_s0": ("synth", {"max_frames": 30}, MODELS / "speed_synth_indoor"),
    # frames 320-359: outside speed_real_indoor's training frames (0-299; its validation split is 320-400)
    "7scenes_40": ("real", {"size": (240, 320)}, MODELS / "speed_real_indoor"),
}
SOURCES = ("sensor", "speed")


def sequence(name: str):
    from rtdepth.slam.sequence import open_sequence

    kind, opts, _ = SEQUENCES[name]
    if kind == "synth":

        return open_sequence(rendered_sequence("indoor", 0, 60), **opts)
    seq = open_sequence(SHARED / "data" / "real" / "7scenes_400", **opts)
    seq.indices = seq.indices[320:360]
    return seq


def degraded_frames(frames: list, kind: str | None) -> list:
    """The frames with ``rgb`` degraded by ``kind`` at ``SEVERITY`` (``None``: unchanged)."""
    import numpy as np

    from rtdepth.perception import degrade
    from rtdepth.perception.degradations import to_uint8
    from rtdepth.slam.sequence import SlamFrame

    if kind is None:
        return frames
    out = []
    for f in frames:
        depth = f.depth if f.depth is not None else None
        img = degrade(f.rgb, kind, SEVERITY, seed=f.index, depth=depth)
        out.append(SlamFrame(f.index, f.timestamp, np.ascontiguousarray(to_uint8(img)), f.depth, f.pose, f.name))
    return out


def machine() -> dict:
    return {"cpu": platform.processor() or platform.machine(), "cores_visible": os.cpu_count(),
            "omp_threads": os.environ.get("OMP_NUM_THREADS"), "load_avg": [round(x, 1) for x in os.getloadavg()],
            "time_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}


def one(seq, frames: list, name: str, kind: str | None, mode: str, source: str, sources: dict, restorer) -> None:
    from rtdepth.slam.run import SlamConfig, SlamRunner
    from rtdepth.utils import write_json_atomic

    path = RESULTS / f"{name}__{kind or 'none'}__{mode}__{source}.json"
    if path.is_file():
        return
    t0 = time.perf_counter()
    cfg = SlamConfig(map="none", eval_every=0)
    runner = SlamRunner(seq.K, seq.size, sources[source], cfg, depth_range=seq.depth_range,
                        restorer=restorer if mode in ("restored", "deconvolved") else None)
    labels: dict[str, int] = {}
    for f in frames:
        _, log = runner.step(f)
        if log.restored is not None:
            labels[log.restored] = labels.get(log.restored, 0) + 1
    m = runner.summary()
    e = m.get("errors", {})
    row = {"name": name, "kind": kind or "none", "severity": SEVERITY if kind else 0, "mode": mode,
           "source": source, "depth_source": m["depth_source"], "frames": m["frames"], "tracked": m["tracked"],
           "keyframes": m["keyframes"], "matches_median": m["matches_median"],
           "inliers_median": m["inliers_median"], "ate_se3": e.get("ate_se3", {}).get("rmse"),
           "ate_sim3": e.get("ate_sim3", {}).get("rmse"), "sim3_scale": e.get("ate_sim3", {}).get("scale"),
           "rpe_rot": e.get("rpe", {}).get("rot_rmse"), "error": e.get("error"),
           "assessed": labels, "ms_per_frame": m["ms_per_frame"],
           "seconds": round(time.perf_counter() - t0, 1), "machine": machine()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, row)
    print(f"{name:16s} {kind or 'none':12s} {mode:9s} {source:6s} tracked {row['tracked']}/{row['frames']} "
          f"kf {row['keyframes']} matches {row['matches_median']} ATE {row['ate_se3']}", flush=True)


def run(only: list[str]) -> None:
    from rtdepth.perception import DEGRADATIONS
    from rtdepth.perception.restoration import deconvolved
    from rtdepth.slam.sources import Restorer, load_depth_source

    restorer = Restorer()
    forced = Restorer(method="classical")  # deconvolve even when the assessor is unsure of the blur kind
    for name, (_, _, model) in SEQUENCES.items():
        if only and name not in only:
            continue
        seq = sequence(name)
        clean = list(seq)
        sources = {"sensor": "sensor",
                   "speed": load_depth_source(str(model), threads=1, cache_dir=REPO / "data" / "slam_bench" / "cache")}
        for src in SOURCES:
            one(seq, clean, name, None, "clean", src, sources, restorer)
        for kind in DEGRADATIONS:
            frames = degraded_frames(clean, kind)
            for mode in ("degraded", "restored"):
                for src in SOURCES:
                    one(seq, frames, name, kind, mode, src, sources, restorer)
            if kind in deconvolved():
                for src in SOURCES:
                    one(seq, frames, name, kind, "deconvolved", src, sources, forced)


def _f(v, nd=3):
    return "—" if v is None else f"{v:.{nd}f}"


def tables() -> None:
    rows = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    by = {(r["name"], r["kind"], r["mode"], r["source"]): r for r in rows}
    from rtdepth.perception import DEGRADATIONS

    lines = []
    for name in SEQUENCES:
        if not any(k[0] == name for k in by):
            continue
        first = next(r for r in rows if r["name"] == name)
        lines += [f"**{name}** ({first['frames']} frames, severity {SEVERITY}; cells: degraded → restored; "
                  f"ATE SE(3) m for sensor depth, Sim(3) m for SPEED):", "",
                  "| degradation | assessed as (restored run) | tracked, sensor | keyframes, sensor | "
                  "matches (median), sensor | ATE m, sensor | tracked, SPEED | ATE Sim(3) m, SPEED | "
                  "Sim(3) scale, SPEED |", "|" + "---|" * 9]
        for kind in ("none", *DEGRADATIONS):
            def cell(field, src, nd=None, modes=("degraded", "restored")):
                if kind == "none":
                    r = by.get((name, "none", "clean", src))
                    v = r.get(field) if r else None
                    return _f(v, nd) if nd is not None else ("—" if v is None else str(v))
                vals = []
                for mode in modes:
                    r = by.get((name, kind, mode, src))
                    v = r.get(field) if r else None
                    vals.append(_f(v, nd) if nd is not None else ("—" if v is None else str(
                        int(v) if isinstance(v, float) else v)))
                return " → ".join(vals)

            res = by.get((name, kind, "restored", "sensor"))
            assessed = ", ".join(f"{k} {v}" for k, v in sorted(res["assessed"].items(), key=lambda kv: -kv[1])) \
                if res and res.get("assessed") else ("—" if kind != "none" else "")
            lines.append(f"| {kind if kind != 'none' else 'clean'} | {assessed} | {cell('tracked', 'sensor')} | "
                         f"{cell('keyframes', 'sensor')} | {cell('matches_median', 'sensor')} | "
                         f"{cell('ate_se3', 'sensor', 4)} | {cell('tracked', 'speed')} | "
                         f"{cell('ate_sim3', 'speed', 4)} | {cell('sim3_scale', 'speed', 3)} |")
            if any((name, kind, "deconvolved", src) in by for src in SOURCES):
                modes = ("degraded", "deconvolved")
                lines.append(f"| {kind}, deconvolved (`method=classical`) | as above | {cell('tracked', 'sensor', None, modes)} | "
                             f"{cell('keyframes', 'sensor', None, modes)} | {cell('matches_median', 'sensor', None, modes)} | "
                             f"{cell('ate_se3', 'sensor', 4, modes)} | {cell('tracked', 'speed', None, modes)} | "
                             f"{cell('ate_sim3', 'speed', 4, modes)} | {cell('sim3_scale', 'speed', 3, modes)} |")
        loads = [r["machine"]["load_avg"][0] for r in rows if r["name"] == name]
        lines += ["", f"Runs: {first['machine']['cpu']}, {first['machine']['cores_visible']} cores visible, "
                  f"1 thread; 1-min load average {min(loads)}–{max(loads)} during the runs; depth model for the "
                  f"SPEED rows: {next((r['depth_source'] for r in rows if r['name'] == name and r['source'] == 'speed'), '—')}.", ""]
    from doc_sections import write_block

    write_block(DOC, "slam-degraded", lines)
    print("\n".join(lines))
    print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    commands({"run": lambda: run(sys.argv[2:]), "tables": tables}, sys.argv[1:])
