"""``perceive`` in real time: the fixed plan and the agents side by side, frames/s with decisions included.

7-Scenes frames 0–99 at 320×240, ``--slam --map none`` (odometry, no map), the experts on ONNX Runtime (1 thread,
no spin-waiting), the next frame assessed in the prefetch thread. Frames/s is the frame loop's wall time over
frames 1–99 (frame 0 carries the one-off conversion of the expert to ONNX; waits for the prefetch thread and
decisions are included); the median of the loop's own per-frame time is beside it.

    OMP_NUM_THREADS=1 python benchmarks/perceive_speed.py [--section docs/AGENTS.md]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from common import REPO, RESULTS, host, host_line, publish

SEQ = REPO.parent / "shared" / "data" / "real" / "7scenes_400" / "data"
SECTION = "perceive-speed"


def run(out: Path, fixed: str | None, odometry: str, frames: int) -> dict:
    from rtdepth.agents.run import perceive

    s = perceive(SEQ, out, slam=True, slam_map="none", every=30, fixed=fixed, size=(240, 320), max_frames=frames,
                 save=(), progress=False, backend="onnxruntime", threads=1, odometry=odometry)
    t = [json.loads(line)["total_ms"] for line in (out / "frames.jsonl").read_text().splitlines()]
    loop_s = s["wall_seconds"] - t[0] / 1e3  # the frame loop's wall time (prefetch waits included), frame 0 out
    mean = 1e3 * loop_s / (len(t) - 1)
    return {"plan": f"fixed `{fixed}`" if fixed else "agents (embedded)", "odometry": odometry,
            "fps_mean": round(1e3 / mean, 1), "ms_mean": round(mean, 1), "ms_median": round(statistics.median(t), 1),
            "decisions": len(s["decisions"]), "stages": s["ms_per_stage_median"]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3, help="alternated runs of each plan; the median is reported")
    p.add_argument("--section", type=Path, default=None)
    args = p.parse_args(argv)
    if not SEQ.is_dir():
        print(f"{SEQ}: not found (the real frames live beside the repository in shared/)", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for odometry in ("orb_icp_fast", "orb_icp"):
            pairs = []
            for rep in range(args.repeats):  # alternated, so that warm-up and load changes hit both plans
                pairs.append([run(Path(tmp) / f"{odometry}_{fixed}_{rep}", fixed, odometry, args.frames)
                              for fixed in ("indoor", None)])
            for k in range(2):  # the median repeat of each plan (by wall ms per frame)
                runs = sorted((p[k] for p in pairs), key=lambda r: r["ms_mean"])
                rows.append(runs[len(runs) // 2])
    (RESULTS / "perceive_speed.json").write_text(json.dumps({"host": host(1), "rows": rows}, indent=1) + "\n")
    lines = [f"`perceive` on 7-Scenes frames 0–{args.frames - 1} at 320×240, `--slam --map none --backend onnxruntime "
             f"--threads 1` (`python benchmarks/perceive_speed.py`); frames/s from the frame loop's wall time, decisions "
             f"and waits for the prefetch thread included (frame 0, the expert's one-off ONNX conversion, left "
             f"out):", "",
             "| odometry | plan | frames/s (wall, median of the repeats) | wall ms / frame | median loop ms | decisions | depth ms | VO ms |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['odometry']}` | {r['plan']} | {r['fps_mean']} | {r['ms_mean']} | {r['ms_median']} | "
                     f"{r['decisions']} | {r['stages'].get('depth')} | {r['stages'].get('vo')} |")
    for a, b in zip(rows[0::2], rows[1::2]):
        lines.append("")
        lines.append(f"With `{a['odometry']}` the agents cost {100 * (b['ms_mean'] / a['ms_mean'] - 1):+.1f} % per frame "
                     f"against the fixed plan.")
    lines += ["", host_line(1)]
    publish("\n".join(lines), args.section, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
