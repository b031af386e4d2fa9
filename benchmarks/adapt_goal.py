"""The goal of ``rtdepth adapt`` (issue 26 §3): held-out abs_rel before / after / flat on the shipped recordings.

For each recording, ``rtdepth adapt REC --out runs/adapt_goal/NAME --minutes M`` runs as its own process (the
command a user types: the start model chosen by the probe, the recipe, the schedule from the budget), then
the held-out figures are read from ``OUT/adapt.json``: the flat baseline (each frame at its own ground-truth
median), the start model as shipped and × the probe's scale, the fine-tuned model before and after the final
scale calibration, median ratios pred/gt (on the training frames the calibration measured, all and the last
quarter in time, and on the held-out frames) and the wall time.

    OMP_NUM_THREADS=1 python benchmarks/adapt_goal.py                 # both recordings, 10 minutes each
    python benchmarks/adapt_goal.py --sets 7scenes --minutes 10
    python benchmarks/adapt_goal.py --markdown-only                   # the docs/REAL.md table from the JSON

Writes ``benchmarks/results/adapt_goal.json`` and the table between ``<!-- adapt_goal:begin -->`` and
``<!-- adapt_goal:end -->`` in docs/REAL.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "benchmarks"))

REAL = REPO.parent / "shared" / "data" / "real"
OUT = REPO / "benchmarks" / "results" / "adapt_goal.json"
DOC = REPO / "docs" / "REAL.md"
BEGIN, END = "<!-- adapt_goal:begin -->", "<!-- adapt_goal:end -->"
#: name -> (recording, extra adapt options, what it is)
RECORDINGS: dict[str, tuple[Path, list[str], str]] = {
    "7scenes": (REAL / "7scenes_400" / "data", [], "7-Scenes (Kinect v1), 400 frames"),
    "tum_fr3_cabinet": (REAL / "tum_fr3_cabinet_keyframes", [], "TUM fr3/cabinet (Kinect, fr3 camera), 58 key frames"),
}


def run_one(name: str, minutes: float, out_root: Path) -> dict[str, Any]:
    rec, extra, what = RECORDINGS[name]
    out = out_root / name
    for p in (out, out.parent / (out.name + ".run")):
        if p.exists():
            subprocess.run(["rm", "-rf", str(p)], check=True)
    cmd = [sys.executable, "-m", "rtdepth.cli", "adapt", str(rec), "--out", str(out), "--minutes", str(minutes),
           "--no-progress", *extra]
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, text=True, capture_output=True)
    wall = time.perf_counter() - t0
    sys.stderr.write(proc.stderr)
    if proc.returncode != 0:
        raise SystemExit(f"{name}: rtdepth adapt exited {proc.returncode}")
    record = json.loads((out / "adapt.json").read_text())
    return {"name": name, "what": what, "recording": str(rec), "minutes": minutes, "wall_s": wall,
            "command": "rtdepth adapt " + " ".join(cmd[4:]),
            "load_avg_1min_before": load_before, "load_avg_1min_after": os.getloadavg()[0], "adapt": record}


def train_ratios(a: dict[str, Any]) -> tuple[float, float]:
    """The fine-tuned model's median ratio pred/gt on the calibration frames (training part, spread in time):
    all of them and the last quarter (the training frames nearest the held-out part)."""
    r = [x for x in a["final_calibration"]["ratios"] if math.isfinite(x)]
    return statistics.median(r), statistics.median(r[-max(1, len(r) // 4):])


def relative(command: str) -> str:
    """The command as typed in the repository: paths relative to it (``../shared/...``, ``runs/...``)."""
    return command.replace(str(REPO) + "/", "").replace(str(REPO.parent) + "/", "../")


def table(results: list[dict[str, Any]]) -> str:
    rows = [BEGIN, "| recording | frames train / held out | start (probe) | steps (training s) | wall | flat | start | "
            "start × probe scale | fine-tuned | **adapted** (× final scale) | median ratio pred/gt: training frames "
            "(all / last ¼), before the final scale | held out: start × probe scale → fine-tuned → **adapted** |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        a = r["adapt"]
        h = a["held_out"]
        tr, ho = a["train_frames"], a["held_out_frames"]
        every, last = train_ratios(a)
        rows.append(f"| {r['what']} | {tr[0]}–{tr[1]} / {ho[0]}–{ho[1]} | `{a['start']}` | {a['steps']} "
                    f"({a['train_seconds']:.0f} of {a['train_budget_s']:.0f} s) | {r['wall_s']:.0f} s | "
                    f"{h['flat']['abs_rel']:.3f} | {h['start']['abs_rel']:.3f} | "
                    f"{h['calibrated']['abs_rel']:.3f} (×{a['scale']:.3f}) | {h['fine_tuned']['abs_rel']:.3f} | "
                    f"**{h['adapted']['abs_rel']:.3f}** (×{a['final_calibration']['scale']:.3f}) | "
                    f"{every:.3f} / {last:.3f} | {h['calibrated']['median_ratio']:.3f} → {h['fine_tuned']['median_ratio']:.3f} → "
                    f"**{h['adapted']['median_ratio']:.3f}** |")
    rows.append("")
    rows.append("Held-out abs_rel, unscaled (metres from each recording's own sensor); flat = every pixel at the "
                "frame's own ground-truth median. " + "; ".join(
                    f"{r['name']}: `{relative(r['command'])}`, budget {r['minutes']:g} min, load average "
                    f"{r.get('load_avg_1min_before', float('nan')):.1f} before and {r['load_avg_1min_after']:.1f} "
                    f"after the run" for r in results) + ".")
    rows.append(END)
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", nargs="*", default=list(RECORDINGS), choices=list(RECORDINGS))
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--out-root", type=Path, default=REPO / "runs" / "adapt_goal")
    ap.add_argument("--markdown-only", action="store_true", help="rewrite the docs table from the JSON")
    args = ap.parse_args()
    from doc_sections import write_section

    from rtdepth.utils import write_json_atomic

    results: list[dict[str, Any]] = json.loads(OUT.read_text()) if OUT.is_file() else []
    if not args.markdown_only:
        for name in args.sets:
            if not RECORDINGS[name][0].exists():
                print(f"skip {name}: {RECORDINGS[name][0]} not found", file=sys.stderr)
                continue
            r = run_one(name, args.minutes, args.out_root)
            results = [x for x in results if x["name"] != name] + [r]
            h = r["adapt"]["held_out"]
            print(f"{name}: held-out abs_rel flat {h['flat']['abs_rel']:.3f}, start {h['start']['abs_rel']:.3f}, "
                  f"adapted {h['adapted']['abs_rel']:.3f} (median ratio {h['adapted']['median_ratio']:.3f}), "
                  f"{r['wall_s']:.0f} s wall")
            write_json_atomic(OUT, results)
    order = list(RECORDINGS)
    results.sort(key=lambda r: order.index(r["name"]))
    write_section(DOC, table(results), BEGIN, END, before="## What is not done yet")


if __name__ == "__main__":
    main()
