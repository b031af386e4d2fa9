"""ATE / RPE / map quality of rtdepth.slam per sequence and depth source, and per-stage speed → docs/SLAM.md.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/slam_tables.py run      # resumable: one JSON per run
    nice -n 10 python benchmarks/slam_speed.py                             # depth + VO + TSDF at 256x192
    python benchmarks/slam_tables.py tables                                # rewrite the tables in docs/SLAM.md

Runs: synthetic sequences rendered with exact poses (data/slam_bench/, ignored by git), the TUM fr1/desk
fixture, 7-Scenes (400 frames, processed at 320x240) and TUM fr3/cabinet key frames (320x240), each with the
sensor / ground-truth depth and with the shipped SPEED models whose training domain fits (``RUNS``; ONNX
Runtime, 1 thread). Raw results: benchmarks/results/slam/. The speed tables come from slam_speed.py.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from common import SLAM_DATA, commands, rendered_sequence

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
RESULTS = REPO / "benchmarks" / "results" / "slam"
DATA = SLAM_DATA
SPEED = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
DOC = REPO / "docs" / "SLAM.md"

# name -> (input path, options for run_slam)
SYNTH = {"synth_indoor_s0": ("indoor", 0, 60), "synth_indoor_s1": ("indoor", 1, 60),
         "synth_outdoor_s0": ("outdoor", 0, 40)}
REAL = {
    "tum_fr1_desk_fixture": (SHARED / "fixtures" / "real" / "tum_fr1_desk", {}),
    "7scenes_400": (SHARED / "data" / "real" / "7scenes_400", {"size": (240, 320)}),
    "tum_fr3_cabinet_keyframes": (SHARED / "data" / "real" / "tum_fr3_cabinet_keyframes", {"size": (240, 320)}),
}
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"
# source key -> (depth spec, label in the table)
SOURCES = {"sensor": ("sensor", "sensor / GT"),
           "sensor_v1": ("sensor", "sensor / GT, first version (no degeneracy check; kept for comparison)"),
           "speed": (str(SPEED), "SPEED synth-indoor (shipped, ORT)"),
           "speed_outdoor": (str(MODELS / "speed_synth_outdoor"), "SPEED-0.5 synth-outdoor (shipped, ORT)"),
           "speed_real": (str(MODELS / "speed_real_indoor"), "SPEED real-indoor (shipped, ORT)"),
           "speed050_outdoor": (str(MODELS / "speed_050_synth_outdoor"), "SPEED-0.5 synth-outdoor 30 epochs (shipped, ORT)")}
# which depth sources run on which sequence (each shipped model where its training domain fits, and the
# synthetic-indoor SPEED zero-shot on the real sequences)
RUNS = {"synth_indoor_s0": ("sensor", "speed"), "synth_indoor_s1": ("sensor", "speed"),
        "synth_outdoor_s0": ("sensor", "speed_outdoor", "speed050_outdoor"),
        "tum_fr1_desk_fixture": ("sensor", "speed", "speed_real"),
        "7scenes_400": ("sensor", "speed_real", "speed"),
        "tum_fr3_cabinet_keyframes": ("sensor", "speed_real", "speed")}


def machine() -> dict:
    return {"cpu": platform.processor() or platform.machine(), "cores_visible": os.cpu_count(),
            "omp_threads": os.environ.get("OMP_NUM_THREADS"), "load_avg": os.getloadavg(),
            "python": platform.python_version(), "time_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}


def one(name: str, source: str, inp: Path, opts: dict) -> None:
    from rtdepth.slam.run import SlamConfig, run_slam

    path = RESULTS / f"{name}__{source}.json"
    if path.is_file():
        return
    out = DATA / "runs" / f"{name}__{source}"
    t0 = time.perf_counter()
    metrics = run_slam(inp, SOURCES[source][0], out, SlamConfig(), threads=1, **opts)
    metrics.pop("vo_config", None)
    for key in ("ate_se3", "ate_sim3"):
        for k in ("rotation", "translation"):
            metrics.get("errors", {}).get(key, {}).pop(k, None)
    metrics.get("map", {}).pop("per_view", None)
    metrics.update({"name": name, "source": source, "options": {k: list(v) for k, v in opts.items()},
                    "seconds": round(time.perf_counter() - t0, 1), "machine": machine()})
    RESULTS.mkdir(parents=True, exist_ok=True)
    from rtdepth.utils import write_json_atomic

    write_json_atomic(path, metrics)
    print(f"{name:28s} {source:7s} ATE {metrics.get('errors', {}).get('ate_se3', {}).get('rmse')}", flush=True)


def run(only: list[str]) -> None:
    jobs = [(n, s, rendered_sequence(*SYNTH[n]), {}) for n in SYNTH for s in RUNS[n]]
    jobs += [(n, s, p, o) for n, (p, o) in REAL.items() if p.exists() for s in RUNS[n]]
    for n, s, p, o in jobs:
        if not only or n in only or f"{n}__{s}" in only:
            one(n, s, p, o)


# --- published anchors (RGB-D ATE RMSE, m) -----------------------------------------------------------------
ANCHORS = {
    "tum_fr1_desk_fixture": "full fr1/desk (573 frames): ORB-SLAM2 0.016, DVO-SLAM 0.021 (Mur-Artal & Tardós, "
                            "T-RO 2017, Table III) — not comparable to a 9-frame excerpt",
    "7scenes_400": "none: neither ORB-SLAM2 nor DVO-SLAM report 7-Scenes",
    "tum_fr3_cabinet_keyframes": "none for key frames 0.67 s apart (ORB-SLAM2 Table III and DVO-SLAM do not "
                                 "list fr3/cabinet)",
}


def _f(v, nd=4):
    return "—" if v is None else f"{v:.{nd}f}"


def recover() -> None:
    """Record the trajectory errors of runs whose tracking finished but whose map stage was cut off (their
    folder has trajectory.txt, groundtruth.txt and frames.jsonl, no metrics.json): ``map`` is then absent."""
    from rtdepth.slam import read_tum
    from rtdepth.slam.errors import trajectory_errors
    from rtdepth.utils import write_json_atomic

    for d in sorted((DATA / "runs").glob("*__*")):
        path = RESULTS / f"{d.name}.json"
        if path.is_file() or not all((d / f).is_file() for f in ("trajectory.txt", "groundtruth.txt", "frames.jsonl")):
            continue
        logs = [json.loads(line) for line in (d / "frames.jsonl").read_text().splitlines()]
        name, source = d.name.split("__")
        ms = {k: round(statistics.median([lg["ms"][k] for lg in logs if k in lg["ms"]]), 3)
              for k in ("depth", "vo", "fusion") if any(k in lg["ms"] for lg in logs)}
        errors = trajectory_errors(read_tum(d / "trajectory.txt"), read_tum(d / "groundtruth.txt"))
        for key in ("ate_se3", "ate_sim3"):
            for k in ("rotation", "translation"):
                errors[key].pop(k, None)
        write_json_atomic(path, {"name": name, "source": source, "frames": len(logs),
                                 "tracked": sum(lg["ok"] for lg in logs), "keyframes": sum(lg["keyframe"] for lg in logs),
                                 "errors": errors, "ms_per_frame": ms, "map": {"note": "map stage not finished"},
                                 "machine": {**machine(), "note": "recovered from the run folder"}})
        print(f"recovered {d.name}")


def speed_lines(s: dict) -> list[str]:
    """The speed tables from benchmarks/slam_speed.py's JSON."""
    ms0, ms1 = s["machine_start"], s["machine_end"]
    out = [f"Speed at {s['size']} on {s['sequence']} ({s['frames']} frames), `{s['command']}`: "
           f"{ms0['cpu']}, {ms0['cores_visible']} cores visible, shared — 1-min load average {ms0['load_avg'][0]} "
           f"at the start, {ms1['load_avg'][0]} at the end. Medians; the stages ran side by side in one process.", "",
           "| depth model | runtime | threads | wall ms/frame | CPU ms/frame |", "|---|---|---|---|---|"]
    for r in s["depth"]:
        rt = r["runtime"].split("(", 1)[-1].rstrip(")") if "(" in r["runtime"] else r["runtime"]
        pick = " (`--backend auto`'s pick)" if r["backend"] == "auto" else ""
        out.append(f"| {r['model']} | {rt}{pick} | {r['threads']} | {r['ms']:.1f} | {r['cpu_ms']:.1f} |")
    out += ["", "| VO setting (on SPEED depth) | wall ms/frame | CPU ms/frame | tracked | ATE Sim(3) m |",
            "|---|---|---|---|---|"]
    out += [f"| {r['setting']} | {r['ms']:.1f} | {r['cpu_ms']:.1f} | {r['tracked']}/{s['frames']} | "
            f"{r['ate_sim3']:.4f} |" for r in s["vo"]]
    out += ["", "| TSDF voxel | wall ms per fused frame | CPU ms |", "|---|---|---|"]
    out += [f"| {r['voxel_m'] * 100:.0f} cm | {r['ms']:.1f} | {r['cpu_ms']:.1f} |" for r in s["fusion"]]
    out += ["", f"The whole loop (`SlamRunner`, depth + VO + TSDF), wall frames/s over the sequence; goal ≥ "
            f"{s['goal_fps']:.0f} frames/s on 2 threads:", "",
            "| depth model (runtime) | VO + map setting | schedule | depth / VO / fusion wall ms (median) | "
            "CPU ms/frame (all threads) | frames/s (wall) | goal | ATE Sim(3) m |", "|---|---|---|---|---|---|---|---|"]
    for r in s["loop"]:
        ms = r["ms_per_frame"]
        sched = "pipelined: depth 1 thread ∥ VO + TSDF 1 thread" if r["pipelined"] else "sequential, depth on 2 threads"
        out.append(f"| {r['model']} ({r['runtime'].split(' (')[-1].rstrip(')')}) | {r['setting']} | {sched} | "
                   f"{'(worker)' if r['pipelined'] else _f(ms.get('depth'), 1)} / {_f(ms.get('vo'), 1)} / "
                   f"{_f(ms.get('fusion'), 1)} | {r['cpu_ms_per_frame']:.1f} | {r['wall_fps']:.1f} | {'✅' if r['goal_met'] else '❌'} | {r['ate_sim3']:.4f} |")
    return out


def tables() -> None:
    recover()
    runs = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*__*.json"))]
    lines = ["| sequence | depth | frames | tracked | keyframes | ATE SE(3) m | ATE Sim(3) m | Sim(3) scale | "
             "RPE m/frame | RPE °/frame | PSNR dB | SSIM | depth L1 m | ms/frame depth / VO / fusion | "
             "published (RGB-D, sensor depth) |", "|" + "---|" * 15]
    order = list(SYNTH) + list(REAL)
    runs.sort(key=lambda r: (order.index(r["name"]) if r["name"] in order else 99, r["source"]))
    for r in runs:
        e = r.get("errors", {})
        m = r.get("map", {})
        ms = r.get("ms_per_frame", {})
        src = SOURCES.get(r["source"], (None, r["source"]))[1]
        if r["name"] == "7scenes_400" and r["source"] == "speed_real":
            src += " — trained on frames 0–299 of this sequence"
        lines.append(
            f"| {r['name']} | {src} | {r['frames']} | {r['tracked']} | {r['keyframes']} | "
            f"{_f(e.get('ate_se3', {}).get('rmse'))} | {_f(e.get('ate_sim3', {}).get('rmse'))} | "
            f"{_f(e.get('ate_sim3', {}).get('scale'), 3)} | {_f(e.get('rpe', {}).get('trans_rmse'))} | "
            f"{_f(e.get('rpe', {}).get('rot_rmse'), 3)} | {_f(m.get('psnr'), 2)} | {_f(m.get('ssim'), 3)} | "
            f"{_f(m.get('depth_l1'))} | {_f(ms.get('depth'), 1)} / {_f(ms.get('vo'), 1)} / {_f(ms.get('fusion'), 1)} | "
            f"{ANCHORS.get(r['name'], 'none (synthetic)') if r['source'] == 'sensor' else ''} |")
    # (sensor_v1 sorts after sensor: the comparison rows stand together)
    loads = sorted({tuple(round(x, 1) for x in r["machine"]["load_avg"]) for r in runs})
    lines += ["", f"Machine: {runs[0]['machine']['cpu'] if runs else '?'}, {runs[0]['machine']['cores_visible'] if runs else '?'} "
              f"cores visible, 1 thread; 1/5/15-min load averages at the start of the runs: "
              f"{', '.join(str(list(x)) for x in loads)} (a shared, oversubscribed machine: the ms columns are "
              f"inflated several-fold and only comparable within a row)."] if runs else []
    sp = RESULTS / "speed.json"
    if sp.is_file():
        lines += [""] + speed_lines(json.loads(sp.read_text()))
    sp = RESULTS / "speed_spin.json"
    if sp.is_file():
        s = json.loads(sp.read_text())
        lines += ["", f"The sequential loop ({s['setting']}) by depth runtime, `{s['command']}` (load "
                  f"{s['machine_start']['load_avg'][0]} → {s['machine_end']['load_avg'][0]}):", "",
                  "| depth model | runtime | depth / VO / fusion wall ms (median) | CPU ms/frame | frames/s | goal |",
                  "|---|---|---|---|---|---|"]
        for r in s["rows"]:
            ms = r["ms_per_frame"]
            lines.append(f"| {r['model']} | {r['runtime']} | {_f(ms.get('depth'), 1)} / {_f(ms.get('vo'), 1)} / "
                         f"{_f(ms.get('fusion'), 1)} | {r['cpu_ms_per_frame']:.1f} | {r['wall_fps']:.1f} | "
                         f"{'✅' if r['goal_met'] else '❌'} |")
    st = RESULTS / "speed_stages.json"
    if st.is_file():
        s_ = json.loads(st.read_text())
        lines += ["", f"Each stage alone on one thread, nothing else in the process (`{s_['command']}`, load "
                  f"{s_['machine_start']['load_avg'][0]} → {s_['machine_end']['load_avg'][0]}): the CPU column is "
                  "the stage's own work per frame.", "",
                  "| stage | variant | wall ms/frame | CPU ms/frame | ATE Sim(3) m |", "|---|---|---|---|---|"]
        lines += [f"| depth | {r['model']} on {r['backend']} | {r['ms']:.1f} | {r['cpu_ms']:.1f} | |" for r in s_["depth"]]
        lines += [f"| VO (SPEED depth) | {r['setting']} | {r['ms']:.1f} | {r['cpu_ms']:.1f} | {r['ate_sim3']:.4f} |"
                  for r in s_["vo"]]
        lines += [f"| TSDF fusion | {r['voxel_m'] * 100:.0f} cm voxels, per fused frame | {r['ms']:.1f} | "
                  f"{r['cpu_ms']:.1f} | |" for r in s_["fusion"]]
    omp = [json.loads((RESULTS / f"speed_omp{n}.json").read_text()) for n in (1, 2)
           if (RESULTS / f"speed_omp{n}.json").is_file()]
    if omp:
        lines += ["", "The loop (fast VO, 4 cm TSDF every 2nd frame, depth on ONNX Runtime 1 thread without spin-wait) "
                  "with torch / Open3D / OpenCV on 1 or 2 OpenMP threads (`OMP_NUM_THREADS=N python "
                  "benchmarks/slam_speed.py omp`):", "",
                  "| OpenMP threads | depth model | schedule | depth / VO / fusion wall ms (median) | CPU ms/frame | "
                  "frames/s | goal | ATE Sim(3) m | load at start |", "|---|---|---|---|---|---|---|---|---|"]
        for s_ in omp:
            for r in s_["rows"]:
                ms = r["ms_per_frame"]
                lines.append(f"| {s_['omp_threads']} | {r['model']} | {'pipelined' if r['pipelined'] else 'sequential'} | "
                             f"{'(worker)' if r['pipelined'] else _f(ms.get('depth'), 1)} / {_f(ms.get('vo'), 1)} / "
                             f"{_f(ms.get('fusion'), 1)} | {r['cpu_ms_per_frame']:.1f} | {r['wall_fps']:.1f} | "
                             f"{'✅' if r['goal_met'] else '❌'} | {r['ate_sim3']:.4f} | {s_['machine_start']['load_avg'][0]} |")
    from doc_sections import write_block

    write_block(DOC, "slam-tables", lines)
    print(f"wrote tables into {DOC}")


if __name__ == "__main__":
    commands({"run": lambda: run(sys.argv[2:]), "tables": tables}, sys.argv[1:])
