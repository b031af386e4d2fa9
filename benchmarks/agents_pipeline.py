"""Evidence for the agents' pipeline (docs/AGENTS.md): the plan switches where conditions change, and the
agents' plan against a fixed plan (no restoration, one expert) in depth error and ATE.

    python benchmarks/agents_pipeline.py [--runs synthetic,real,real_clean] [--work /tmp/rtdepth_agents_bench] [--out benchmarks/results]

Sequences (conditions change mid-way with ``rtdepth.perception.degrade``, severity 3, seed = frame index;
haze uses the frame's own depth as the scattering model's depth):

- ``synthetic``: an indoor sequence rendered with ``render_dataset(scene="indoor", frames=40, size=(192, 256),
  seed=3)``; frames 0-9 clean, 10-19 low light, 20-29 haze, 30-39 clean;
- ``real``: 7-Scenes (``../shared/data/real/7scenes_400``) frames 300 to 300 + ``--real-frames`` (held out
  from the perception models' training, which used frames 0-299) at 320x240, in the same four segments;
- ``real_clean``: the same 7-Scenes frames without degradation (issue 27 §2: on clean real frames the agents'
  plan must match the fixed plan's abs_rel and ATE).

Each sequence runs through ``rtdepth.agents.run.perceive`` with ``slam=True`` and no map (odometry and ATE
only: with a fixed plan the odometry can diverge on the degraded frames, and fusing a diverged trajectory
into the TSDF took longer than this machine could give): the agents (embedded policy;
decisions on start and on a change of quality class, ``every=0``), and the fixed plans of ``--fixed``
(e.g. ``fixed=indoor``: no assessment, no restoration, that expert at the router's scale for the first frame). Depth errors are against the sequence's depth (ground truth / Kinect), per frame then averaged
per segment. Writes ``agents.json`` to ``--out`` (decisions, per-segment depth errors, ATE, per-frame cost).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from common import DOCS, host, write_named

from rtdepth.agents.run import perceive
from rtdepth.perception import degrade
from rtdepth.perception.degradations import to_uint8
from rtdepth.utils import write_bytes_atomic, write_json_atomic

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "7scenes_400" / "data"
SEVERITY = 3


def schedule(n: int) -> list[str]:
    """clean → low light → haze → clean, in four equal segments of ``n`` frames."""
    q = n // 4
    return ["clean"] * q + ["low_light"] * q + ["haze"] * q + ["clean"] * (n - 3 * q)


def make_transform(kinds: list[str]):
    def transform(frame):
        kind = kinds[frame.index]
        if kind == "clean":
            return frame
        depth = frame.depth if kind == "haze" else None
        return dataclasses.replace(frame, rgb=to_uint8(degrade(frame.rgb, kind, SEVERITY, seed=frame.index,
                                                                depth=depth)))
    return transform


def open_synthetic(work: Path):
    from rtdepth.data.synthetic import render_dataset
    from rtdepth.slam.sequence import open_sequence

    root = work / "synthetic_indoor"
    if not (root / "dataset.json").is_file():
        render_dataset(root, scene="indoor", sequences=1, frames=40, size=(192, 256), seed=3)
    return open_sequence(root)


def open_real(n: int = 100):
    from rtdepth.slam.sequence import open_sequence

    seq = open_sequence(REAL, size=(240, 320))
    seq.indices = seq.indices[300:300 + n]
    return seq


def segment_errors(frames_jsonl: Path, kinds: list[str]) -> dict[str, dict[str, float]]:
    """Mean abs_rel and δ1 per segment (the segments in order: clean_a, low_light, haze, clean_b)."""
    recs = [json.loads(line) for line in frames_jsonl.read_text().splitlines()]
    names, out, start = [], {}, 0
    for k in range(1, len(kinds) + 1):
        if k == len(kinds) or kinds[k] != kinds[start]:
            name = kinds[start] + ("_a" if kinds[start] == "clean" and start == 0 else
                                   "_b" if kinds[start] == "clean" else "")
            seg = [r["depth"] for r in recs[start:k] if r["depth"]]
            out[name] = {"abs_rel": round(statistics.mean(d["abs_rel"] for d in seg), 4),
                         "delta1": round(statistics.mean(d["delta1"] for d in seg), 4), "frames": len(seg),
                         "restored": dict(_count(r["restored"] for r in recs[start:k])),
                         "experts": dict(_count(r["expert"] for r in recs[start:k])),
                         "assessed": dict(_count(r["quality"] for r in recs[start:k]))}
            names.append(name)
            start = k
    return out


def _count(items):
    from collections import Counter

    return Counter(i for i in items if i is not None)


def run_one(name: str, seq, kinds: list[str], work: Path, fixed: str | None) -> dict:
    out = work / "runs" / f"{name}_{fixed or 'agents'}"
    t0 = time.perf_counter()
    s = perceive(None, out, frames=seq, slam=True, slam_map="none", every=0, fixed=fixed, transform=make_transform(kinds),
                 save=(), progress=False)
    wall = time.perf_counter() - t0
    trace = [json.loads(line) for line in (out / "trace.jsonl").read_text().splitlines()]
    return {"plan": fixed or "agents (embedded)", "wall_s": round(wall, 1), "decisions": s["decisions"],
            "fallbacks": s["fallbacks"], "depth_all": s["depth"], "segments": segment_errors(out / "frames.jsonl", kinds),
            "slam": s.get("slam"), "ms_per_stage_median": s["ms_per_stage_median"],
            "ms_per_frame_median": s["ms_per_frame_median"],
            "trace_events": dict(_count(r["event"] for r in trace)),
            "decision_steps": [[r["event"], r.get("agent"), r.get("tool") or r.get("to")] for r in trace
                               if r["frame"] == (s["decisions"][1]["frame"] if len(s["decisions"]) > 1 else 0)
                               and r["event"] in ("tool", "handoff")]}


def tables(results: dict) -> str:
    """The Markdown tables of docs/AGENTS.md from ``agents.json``."""
    lines = []
    for name in ("synthetic", "real", "real_clean"):
        res = results.get(name)
        if not res:
            continue
        segs = list(res["runs"][0]["segments"])
        lines += [f"#### {name}: {res['sequence']} ({res['frames']} frames, {res['size'][1]}x{res['size'][0]}, "
                  + (f"severity {res['severity']})" if name != "real_clean" else "no degradation)"), "",
                  "Decisions of the agents' run (frame: reason → plan):", ""]
        lines += [f"- {d['frame']}: {d['reason']} → {d['plan']}" for d in res["runs"][0]["decisions"]]
        lines += ["", "| plan | " + " | ".join(f"abs_rel {s}" for s in segs) + " | abs_rel all | δ1 all | tracked "
                  "| ATE SE(3) m | ATE Sim(3) m | ms/frame (no decision) | ms/frame (decision) |",
                  "|---" * (len(segs) + 8) + "|"]
        for r in res["runs"]:
            sl = r["slam"] or {}
            ms = r["ms_per_frame_median"]

            def f(v, nd=3):
                return "–" if v is None else ("inf" if v == float("inf") else f"{v:.{nd}f}")
            lines.append(f"| {r['plan']} | " + " | ".join(f(r['segments'][s]['abs_rel']) for s in segs) +
                         f" | {f(r['depth_all']['abs_rel'])} | {f(r['depth_all']['delta1'])} | "
                         f"{sl.get('tracked')}/{sl.get('frames')} | {f(sl.get('ate_se3_rmse'))} | "
                         f"{f(sl.get('ate_sim3_rmse'))} | {f(ms['without_decision'], 0)} | {f(ms['with_decision'], 0)} |")
        a = res["runs"][0]
        lines += ["", "Agents' run, per segment — assessed class, restorations, experts:", "",
                  "| segment | assessed | restored | experts |", "|---|---|---|---|"]
        for s, v in a["segments"].items():
            lines.append(f"| {s} | {v['assessed']} | {v['restored']} | {v['experts']} |")
        lines += ["", f"Agents' run, median ms per stage: {a['ms_per_stage_median']}", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="synthetic,real")
    ap.add_argument("--work", type=Path, default=Path("/tmp/rtdepth_agents_bench"))
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results")
    ap.add_argument("--fixed", default="indoor,robust", help="experts of the fixed-plan baselines")
    ap.add_argument("--real-frames", type=int, default=100, help="7-Scenes frames from 300 on")
    ap.add_argument("--tables-only", action="store_true",
                    help="only rewrite agents_tables.md and docs/AGENTS.md's tables from agents.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    path = args.out / "agents.json"
    if args.tables_only:
        write_tables(args.out, json.loads(path.read_text()))
        return
    args.work.mkdir(parents=True, exist_ok=True)
    path = args.out / "agents.json"
    results = json.loads(path.read_text()) if path.is_file() else {}
    results["machine"] = {**host(1), "note": "shared machine; timings are medians of one run each"}
    for name in args.runs.split(","):
        if name.startswith("real") and not REAL.is_dir():
            print(f"skipping real: {REAL} not found")
            continue
        seq = open_synthetic(args.work) if name == "synthetic" else open_real(args.real_frames)
        kinds = ["clean"] * len(seq) if name == "real_clean" else schedule(len(seq))
        res = {"sequence": str(seq.name), "frames": len(seq), "size": list(seq.size), "severity": SEVERITY,
               "schedule": {k: kinds.count(k) for k in dict.fromkeys(kinds)}, "runs": []}
        for fixed in (None, *[e for e in args.fixed.split(",") if e]):
            r = run_one(name, seq, kinds, args.work, fixed)
            print(name, r["plan"], json.dumps(r["segments"]), r["slam"], flush=True)
            res["runs"].append(r)
        results[name] = res
        write_json_atomic(path, results)
    write_tables(args.out, results)
    print(f"wrote {path}, agents_tables.md and docs/AGENTS.md")


def write_tables(out: Path, results: dict) -> None:
    """``agents_tables.md`` in ``out`` and the ``agents`` section of docs/AGENTS.md."""
    text = tables(results)
    write_bytes_atomic(out / "agents_tables.md", (text + "\n").encode())
    write_named(DOCS / "AGENTS.md", "agents", text.rstrip("\n"))


if __name__ == "__main__":
    main()
