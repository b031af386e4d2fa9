"""The real-start comparison (docs/REAL.md "Real starts"): selection on the RealSense validation sweep, then the
zero-shot tables on the other cameras, with the flat-at-median baseline and the peers in every table.

Each ``NAME=PATH`` is a training run (``RUN/model``: the epoch its own 7-Scenes validation split picked) or a
model folder / shipped model name (a reference row: the shipped model, the peers). For every row:

* **validation** (``real_data.realsense_val``, the RealSense office sweep at the assumed camera; validation only,
  never a test table): unscaled and median-scaled abs_rel / δ1;
* **zero-shot test** on every indoor set of ``real_data.real_sets`` (7-Scenes frames 320–399, fr3/cabinet,
  fr1/desk, NYU-like, the NYU fixture, ICL-NUIM): unscaled and median-scaled abs_rel / δ1; the flat row (every
  pixel at the frame's own ground-truth median) is the same for every model and printed once per table.

The rule (fixed in docs/REAL.md before the runs): the run with the lowest validation abs_rel is selected, and it
ships only if that is at least ``--margin`` below the best of the ``--bar`` rows (the shipped real models).

    python benchmarks/real_starts.py shipped=speed_real_indoor fastdepth_nyu=fastdepth_nyu \\
        fastdepth_nyu_metric=fastdepth_nyu_metric distill=runs/real_distill fd_ft=runs/real_fd_ft \\
        --bar shipped fastdepth_nyu_metric --markdown
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch
from common import RESULTS, host, host_line
from real_data import real_sets, realsense_val, set_metrics, write_doc

from rtdepth.engine.inference import load_any
from rtdepth.models.assets import shipped_path
from rtdepth.utils import write_json_atomic

OUT = RESULTS / "real_starts.json"
VAL = "realsense_office_val"


def resolve(path_text: str) -> tuple[Path, bool]:
    """``(model folder, is_run)``: a run folder's selected ``model/``, a model folder, or a shipped name."""
    p = Path(path_text)
    if (p / "log.csv").is_file() and (p / "model").is_dir():
        return p / "model", True
    if (p / "config.json").is_file():
        return p, False
    shipped = shipped_path(path_text)
    if shipped is not None:
        return Path(shipped), False
    sys.exit(f"error: {path_text!r} is neither a run folder (log.csv + model/), a model folder nor a shipped model")


def run_info(run: Path) -> dict[str, Any]:
    """Steps, training time and the picked validation row of a run folder."""
    import csv

    with open(run / "log.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["phase"] == "val"]
    curve = [{"step": int(r["step"]), "abs_rel": round(float(r["val_abs_rel"]), 4)} for r in rows]
    metrics = json.loads((run / "metrics.json").read_text()) if (run / "metrics.json").is_file() else {}
    return {"val_curve": curve, "picked": min(curve, key=lambda r: r["abs_rel"]) if curve else None,
            "steps": metrics.get("steps"), "train_time_s": round(float(metrics.get("train_time_s", 0.0)), 1),
            "teacher": metrics.get("teacher")}


def cells(model: Any, ds: Any) -> dict[str, Any]:
    out = set_metrics(model, ds, 1.0, None)  # the constant column (median 1.0) is not reported here
    return {k: out[k] for k in ("model", "median_scaled", "oracle_constant")}


def measure(rows: list[tuple[str, str]]) -> dict[str, Any]:
    val = realsense_val()
    tests = {k: ds for k, (kind, ds) in real_sets().items() if kind == "indoor"}
    result: dict[str, Any] = {"val_frames": len(val), "sets": {k: len(ds) for k, ds in tests.items()}, "rows": {}}
    for name, path_text in rows:
        folder, is_run = resolve(path_text)
        model = load_any(folder)
        row: dict[str, Any] = {"path": path_text, "run": is_run, "canonical_focal": model.canonical_focal}
        if is_run:
            row.update(run_info(Path(path_text)))
        t0 = time.perf_counter()
        row[VAL] = cells(model, val)
        print(name, VAL, row[VAL]["model"], flush=True)
        row["sets"] = {}
        for set_name, ds in tests.items():
            row["sets"][set_name] = cells(model, ds)
            print(name, set_name, row["sets"][set_name]["model"], flush=True)
        row["wall_s"] = round(time.perf_counter() - t0, 1)
        result["rows"][name] = row
    return result


def decide(result: dict[str, Any], bar: list[str], margin: float) -> dict[str, Any]:
    """The rule: the run with the lowest validation abs_rel; it ships iff ≤ best bar row − margin."""
    rows = result["rows"]
    runs = {n: r[VAL]["model"]["abs_rel"] for n, r in rows.items() if r["run"]}
    bars = {n: rows[n][VAL]["model"]["abs_rel"] for n in bar if n in rows}
    if not runs or not bars:
        return {"selected": None, "ships": False, "why": "no run or no bar row measured"}
    best = min(runs, key=runs.get)
    bar_name = min(bars, key=bars.get)
    ships = runs[best] <= bars[bar_name] - margin
    return {"selected": best, "val_abs_rel": runs[best], "bar": bar_name, "bar_abs_rel": bars[bar_name],
            "margin": margin, "ships": bool(ships)}


def _pair(c: dict[str, Any]) -> str:
    return f"{c['abs_rel']:.3f} / {c['d1']:.3f}"


def markdown(result: dict[str, Any]) -> str:
    rows = result["rows"]
    first = next(iter(rows.values()))
    lines = [f"Selection, RealSense office sweep ({result['val_frames']} frames, assumed fx 615; validation only):",
             "", ("| model | steps | training time (s) | picked on 7-Scenes val (abs_rel, step) | val abs_rel / δ1 | "
                  "val median-scaled abs_rel / δ1 |"), "|---|---|---|---|---|---|"]
    lines.append(f"| flat at each frame's median | — | — | — | — | {_pair(first[VAL]['oracle_constant'])} |")
    for name, r in rows.items():
        p = r.get("picked")
        picked = f"{p['abs_rel']:.3f}, step {p['step']}" if p else "—"
        lines.append(f"| {name} (`{r['path']}`) | {r.get('steps') or '—'} | {r.get('train_time_s') or '—'} | "
                     f"{picked} | {_pair(r[VAL]['model'])} | {_pair(r[VAL]['median_scaled'])} |")
    d = result.get("decision")
    if d and d.get("selected"):
        verdict = "ships" if d["ships"] else "does not ship"
        lines += ["", (f"Rule: `{d['selected']}` has the lowest validation abs_rel ({d['val_abs_rel']:.3f}); the bar "
                       f"is `{d['bar']}`'s {d['bar_abs_rel']:.3f} − {d['margin']:.2f}: it **{verdict}**.")]
    sets = list(first["sets"])
    head = "| model | " + " | ".join(f"{s} ({result['sets'][s]}) abs_rel / δ1 (median-scaled)" for s in sets) + " |"
    lines += ["", "Zero-shot on the other cameras (unscaled; median-scaled in brackets):", "", head,
              "|" + "---|" * (head.count("|") - 1)]
    lines.append("| flat at each frame's median | " + " | ".join(
        f"— ({_pair(first['sets'][s]['oracle_constant'])})" for s in sets) + " |")
    for name, r in rows.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{_pair(r['sets'][s]['model'])} ({_pair(r['sets'][s]['median_scaled'])})" for s in sets) + " |")
    if result.get("command"):
        lines += ["", f"(`{result['command']}`; {result.get('machine', '')}; raw: `benchmarks/results/real_starts.json`.)"]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rows", nargs="*", help="NAME=RUN_FOLDER | NAME=MODEL_FOLDER | NAME=SHIPPED_NAME")
    ap.add_argument("--bar", nargs="*", default=[], help="rows whose best validation abs_rel is the bar to ship")
    ap.add_argument("--margin", type=float, default=0.03)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", action="store_true", help="rewrite the real_starts section of docs/REAL.md")
    ap.add_argument("--from-json", action="store_true", help="measure nothing: re-render --out")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.from_json:
        result = json.loads(args.out.read_text())
    else:
        pairs = []
        for item in args.rows:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                sys.exit(f"error: {item!r} is not NAME=PATH")
            pairs.append((name, path))
        if not pairs:
            sys.exit("error: give NAME=PATH rows (or --from-json)")
        result = measure(pairs)
        result["decision"] = decide(result, args.bar, args.margin)
        result["command"] = "python benchmarks/real_starts.py " + " ".join(sys.argv[1:])
        result["machine"] = host_line(1, "shared with other jobs")
        result["host"] = host(1)
        write_json_atomic(args.out, result)
    text = markdown(result)
    print(text)
    if args.markdown:
        write_doc("real_starts", text)


if __name__ == "__main__":
    main()
