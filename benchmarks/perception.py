"""Evidence for the perception front-end (docs/PERCEPTION.md): assessment, speed, restoration, depth, Table 2.

    python benchmarks/perception.py [--sections assess,clean,speed,restore,depth,sequence] [--out benchmarks/results]
                                    [--before-assessor DIR]

Held-out frames only: synthetic test scenes rendered with seeds never used in training
(``rtdepth synth data/perc/test_indoor --scene indoor --sequences 4 --frames 8 --seed 2300`` and
``... test_outdoor --scene outdoor ... --seed 2301``) and real 7-Scenes frames 300-399 (the models were
trained on frames 0-299 of the same sequence). Writes ``perception.json`` (raw numbers) and
``perception_tables.md`` (the Markdown tables of docs/PERCEPTION.md) to ``--out``; the ``restore`` section
(over all kinds) also writes ``src/rtdepth/assets/perception_auto.json``, the per-kind method ``auto`` uses
(``--sections auto`` rewrites it from the JSON alone).

``clean``: what the assessors say about *clean* real frames — 7-Scenes 300-399 (the training room, later
poses), TUM fr3/cabinet key frames (another camera and scene, strongly compressed JPEGs) and the other real
frames beside the repo (TUM fr1/desk, NYU-like, ICL-NUIM) — as counts per category (the Table 2 analogue
on clean sequences). ``--before-assessor DIR`` adds a previously shipped assessor there for a before/after.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from common import DOCS, host, utc_now, write_named

from rtdepth.perception import DEGRADATIONS, LABELS, QualityReport, assess, degrade, load_assessor, load_restorer
from rtdepth.perception.degradations import degrade_sample
from rtdepth.perception.frames import FrameSet, load_7scenes_frames, load_folder_frames
from rtdepth.perception.report import one_hot
from rtdepth.perception.restoration import AUTO_FILE, AUTO_OVERRIDES, choose_auto_methods, restore
from rtdepth.utils import write_bytes_atomic, write_json_atomic

SHARED = Path(__file__).resolve().parents[2] / "shared"
REAL = SHARED / "data" / "real" / "7scenes_400" / "data"
#: clean real frame sets for the false-alarm count: name -> list of image files
CLEAN_SETS = {
    "7-Scenes 300-399": [REAL / f"frame-{i:06d}.color.jpg" for i in range(300, 400)],
    "TUM fr3/cabinet key frames (validation set of perception_select.py)": sorted((SHARED / "data/real/tum_fr3_cabinet_keyframes/raw_imgs").glob("*.jpg")),
    "TUM fr1/desk + NYU-like + ICL-NUIM": sorted((SHARED / "fixtures/real/tum_fr1_desk/rgb").glob("*.png"))
    + sorted((SHARED / "data/real/nyu_like_5/color").glob("*.png"))
    + sorted((SHARED / "data/real/icl_nuim_5/color").glob("*.png")),
}
DATA = Path("data/perc")


def f32(x: np.ndarray) -> np.ndarray:
    return x.astype(np.float32) / 255.0


def held_out(step_real: int = 2) -> dict[str, FrameSet]:
    syn = FrameSet.concat([load_folder_frames(DATA / "test_indoor"), load_folder_frames(DATA / "test_outdoor")],
                          source="synthetic test (indoor+outdoor)")
    real = load_7scenes_frames(REAL, range(300, 400, step_real))
    real.source = "7-Scenes frames 300-399"
    return {"synthetic": syn, "real": real}


# --- assessment ----------------------------------------------------------------------------------------------
def eval_assessors(sets: dict[str, FrameSet], assessors: dict[str, object]) -> dict:
    out = {}
    for set_name, fs in sets.items():
        rows = []  # (true label, severity, {assessor: (pred label, pred severity)})
        for i in range(len(fs)):
            x = f32(fs.images[i])
            cases = [("clean", 0, x)] + [(k, s, degrade(x, k, s, 1000 + i, depth=fs.depth[i]))
                                         for k in DEGRADATIONS for s in range(1, 6)]
            for k, s, y in cases:
                preds = {}
                for name, a in assessors.items():
                    r = assess(y, a)
                    preds[name] = (r.primary, r.severity)
                rows.append((k, s, preds))
        res = {}
        for name in assessors:
            res[name] = summarise(rows, name)
        out[set_name] = {"frames": len(fs), "images": len(rows), "source": fs.source, "assessors": res}
        print(set_name, {n: round(v["acc_sev3plus"], 3) for n, v in res.items()}, flush=True)
    return out


def summarise(rows, name: str) -> dict:
    idx = {k: i for i, k in enumerate(LABELS)}

    def acc(sel):
        sel = list(sel)
        return float(np.mean([r[2][name][0] == r[0] for r in sel])) if sel else float("nan")

    cm = np.zeros((len(LABELS), len(LABELS)), int)
    for k, s, p in rows:
        if s == 0 or s >= 3:
            cm[idx[k], idx[p[name][0]]] += 1
    sev_err = [abs(p[name][1] - s) for k, s, p in rows if s > 0 and p[name][0] == k]
    return {
        "acc_all": acc(rows),
        "acc_sev3plus": acc(r for r in rows if r[1] == 0 or r[1] >= 3),
        "acc_by_severity": {str(s): acc(r for r in rows if r[1] == s) for s in range(0, 6)},
        "acc_by_kind_sev3plus": {k: acc(r for r in rows if r[0] == k and (r[1] == 0 or r[1] >= 3)) for k in LABELS},
        "severity_mae_when_correct": float(np.mean(sev_err)) if sev_err else float("nan"),
        "confusion_sev3plus": cm.tolist(),
    }


# --- speed ---------------------------------------------------------------------------------------------------
def timeit(fn, n: int = 50, warm: int = 5) -> dict[str, float]:
    """Median wall and CPU (process) time in ms. With one thread the CPU time is what the frame costs; the
    wall time adds the waiting for a core on a shared machine."""
    for _ in range(warm):
        fn()
    wall, cpu = [], []
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"wall_ms": 1e3 * statistics.median(wall), "cpu_ms": 1e3 * statistics.median(cpu),
            "cpu_ms_min": 1e3 * min(cpu)}


def speed(sets: dict[str, FrameSet], before: Path | None = None) -> dict:
    torch.set_num_threads(1)
    x = f32(sets["synthetic"].images[0])
    res = {"size": "256x192", "threads": 1, "load_average": list(__import__("os").getloadavg())}
    for name, a in [("learned/onnxruntime", load_assessor("learned")),
                    ("learned/torch", load_assessor("learned", backend="torch")),
                    ("classical", load_assessor("classical"))] + (
                        [("learned/onnxruntime (before)", load_assessor(before))] if before else []):
        res[f"assess {name}"] = timeit(lambda: a(x), n=200 if "onnx" in name else 50)
    rep = {k: QualityReport(0.4, one_hot(k), k, 3, "oracle") for k in DEGRADATIONS}
    ys = {k: degrade(x, k, 3, 0, depth=sets["synthetic"].depth[0]) for k in DEGRADATIONS}
    lo, lt = load_restorer("learned"), load_restorer("learned", backend="torch")
    res["restore learned/onnxruntime"] = timeit(lambda: lo(ys["noise"], rep["noise"]))
    res["restore learned/torch"] = timeit(lambda: lt(ys["noise"], rep["noise"]), n=20)
    cl = load_restorer("classical")
    for k in DEGRADATIONS:
        res[f"restore classical {k}"] = timeit(lambda: cl(ys[k], rep[k]), n=10, warm=1)
    print(json.dumps(res, indent=1), flush=True)
    return res


# --- restoration ---------------------------------------------------------------------------------------------
def eval_restoration(sets: dict[str, FrameSet], per_set: int = 6, kinds=DEGRADATIONS, previous=None) -> dict:
    """PSNR/SSIM per kind and severity: degraded, classical and learned (oracle report), then ``auto``
    (assessed by the shipped assessor) with the per-kind method chosen from this kind's classical/learned
    rows. With ``previous``, only ``kinds`` are recomputed and merged."""
    methods = {"classical": load_restorer("classical"), "learned": load_restorer("learned")}
    out = previous or {}
    tables = {n: out.get(n, {}).get("psnr_ssim", {}) for n in sets}
    idx = {n: np.linspace(0, len(fs) - 1, per_set).astype(int) for n, fs in sets.items()}

    def score(x, z):
        return (peak_signal_noise_ratio(x, z, data_range=1.0),
                structural_similarity(x, z, data_range=1.0, channel_axis=2))

    def cases(set_name, k, s):
        fs = sets[set_name]
        for i in idx[set_name]:
            x = f32(fs.images[i])
            yield x, degrade(x, k, s, 2000 + int(i), depth=fs.depth[i])

    for k in kinds:
        for set_name in sets:
            for s in range(1, 6):
                acc = {m: [] for m in ("degraded", "classical", "learned")}
                rep = QualityReport(1 - s / 5, one_hot(k), k, s, "oracle")
                for x, y in cases(set_name, k, s):
                    acc["degraded"].append(score(x, y))
                    for m, fn in methods.items():
                        acc[m].append(score(x, fn(y, rep)))
                tables[set_name][f"{k}/{s}"] = {m: np.mean(v, 0).tolist() for m, v in acc.items()}
        chosen = choose_auto_methods({n: {key: v for key, v in t.items() if key.startswith(k + "/")}
                                      for n, t in tables.items()})["methods"][k]
        AUTO_OVERRIDES[k] = chosen  # what restore(method="auto") uses from here on, in this process
        for set_name in sets:
            for s in range(1, 6):
                tables[set_name][f"{k}/{s}"]["auto"] = np.mean([score(x, restore(y)) for x, y in
                                                                cases(set_name, k, s)], 0).tolist()
            print(set_name, k, chosen, {m: round(v[0], 2) for m, v in tables[set_name][f"{k}/3"].items()}, flush=True)
    for n in sets:
        out[n] = {"frames": int(len(idx[n])), "psnr_ssim": tables[n]}
    return out


def write_auto(res: dict) -> dict:
    """The per-kind ``auto`` choice from the restoration table → ``assets/perception_auto.json``."""
    choice = choose_auto_methods({n: d["psnr_ssim"] for n, d in res["restore"].items()})
    if set(choice["methods"]) != set(DEGRADATIONS):
        raise SystemExit(f"restore table lacks kinds {sorted(set(DEGRADATIONS) - set(choice['methods']))}")
    doc = {"methods": choice["methods"],
           "rule": "per kind, the restorer with the higher mean PSNR (oracle report) over severities 1-5 and the "
                   "held-out sets; ties go to classical",
           "sets": {n: f"{d['frames']} frames" for n, d in res["restore"].items()},
           "mean_psnr": choice["mean_psnr"], "mean_ssim": choice["mean_ssim"],
           "source": "benchmarks/perception.py (restore section) -> benchmarks/results/perception.json",
           "date": res.get("meta", {}).get("date")}
    write_json_atomic(AUTO_FILE, doc)
    print("auto methods:", doc["methods"], flush=True)
    return doc


# --- clean real frames: false alarms (the Table 2 analogue on clean sequences) -------------------------------
def eval_clean(assessors: dict[str, object]) -> dict:
    from rtdepth.data.io import read_rgb
    from rtdepth.perception.frames import resize_frame

    out = {}
    for set_name, files in CLEAN_SETS.items():
        files = [f for f in files if Path(f).is_file()]
        if not files:
            print(f"clean: {set_name}: no files, skipped", flush=True)
            continue
        counts = {n: {k: 0 for k in LABELS} for n in assessors}
        for f in files:
            x = f32(resize_frame(read_rgb(f), None)[0])
            for n, a in assessors.items():
                counts[n][assess(x, a).primary] += 1
        out[set_name] = {"frames": len(files), "flagged": counts,
                         "false_alarm_rate": {n: 1 - c["clean"] / len(files) for n, c in counts.items()}}
        print("clean", set_name, {n: round(v, 3) for n, v in out[set_name]["false_alarm_rate"].items()}, flush=True)
    return out


# --- depth ---------------------------------------------------------------------------------------------------
def eval_depth(severity: int = 3, kinds=DEGRADATIONS, previous=None) -> dict:
    from rtdepth.engine import load_any
    from rtdepth.metrics.depth import depth_metrics

    model_dir = Path(__file__).resolve().parents[1] / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
    model = load_any(str(model_dir))
    fs = load_folder_frames(DATA / "test_indoor")
    cl = load_restorer("classical")

    def metrics(img: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
        with torch.no_grad():
            pred = model.predict(torch.from_numpy(img.transpose(2, 0, 1).copy())[None])[0, 0].numpy()
        m = depth_metrics(pred, gt, min_depth=1e-3, max_depth=10.0)
        return m["abs_rel"], m["d1"]

    rows: dict = dict(previous["rows"]) if previous else {}
    clean = [metrics(f32(fs.images[i]), fs.depth[i]) for i in range(len(fs))]
    clean_restored = [metrics(restore(f32(fs.images[i])), fs.depth[i]) for i in range(len(fs))]
    rows["clean"] = {"input": np.mean(clean, 0).tolist(), "restored_auto": np.mean(clean_restored, 0).tolist()}
    for k in kinds:
        deg, auto, cla = [], [], []
        for i in range(len(fs)):
            x = f32(fs.images[i])
            y = degrade(x, k, severity, 3000 + i, depth=fs.depth[i])
            deg.append(metrics(y, fs.depth[i]))
            auto.append(metrics(restore(y), fs.depth[i]))
            cla.append(metrics(cl(y, QualityReport(0.4, one_hot(k), k, severity, "oracle")), fs.depth[i]))
        rows[k] = {"degraded": np.mean(deg, 0).tolist(), "restored_auto": np.mean(auto, 0).tolist(),
                   "restored_classical_oracle": np.mean(cla, 0).tolist()}
        print("depth", k, {m: np.round(v, 3).tolist() for m, v in rows[k].items()}, flush=True)
    return {"model": "speed_synth_indoor", "frames": len(fs), "severity": severity,
            "protocol": "none, 1e-3..10 m, per-image mean", "rows": rows}


# --- a degraded sequence (Table 2) ---------------------------------------------------------------------------
SEQUENCE_PLAN = [("clean", 0), ("motion_blur", 0), ("low_light", 0), ("noise", 0), ("haze", 0)]


def eval_sequence() -> dict:
    """7-Scenes frames 300-399 in five segments of 20: clean, camera-motion blur (from the pose 5 frames
    later, exposure = severity/5, severity 3..5), low light, noise, haze (severity 2..5, cycling)."""
    fs = load_7scenes_frames(REAL, range(300, 400))
    assessors = {"learned": load_assessor("learned"), "classical": load_assessor("classical")}
    counts = {n: {k: 0 for k in LABELS} for n in assessors}
    injected = {k: 0 for k in LABELS}
    ms = {n: [] for n in assessors}
    for j in range(100):
        kind = SEQUENCE_PLAN[j // 20][0]
        x = f32(fs.images[j])
        if kind == "clean":
            y = x
        elif kind == "motion_blur":
            sample = {"image": x.transpose(2, 0, 1), "depth": fs.depth[j][None], "K": fs.K[j], "pose": fs.pose[j],
                      "meta": {}}
            y = degrade_sample(sample, "motion_blur", 3 + j % 3, j, next_pose=fs.pose[j + 5])["image"].transpose(1, 2, 0)
        else:
            y = degrade(x, kind, 2 + j % 4, j, depth=fs.depth[j])
        injected[kind] += 1
        for n, a in assessors.items():
            r = assess(np.ascontiguousarray(y), a)
            counts[n][r.primary] += 1
            ms[n].append(r.ms)
    return {"frames": 100, "source": "7-Scenes frames 300-399", "injected": injected, "flagged": counts,
            "ms_median": {n: float(np.median(v)) for n, v in ms.items()}}


# --- tables --------------------------------------------------------------------------------------------------
def tables(res: dict) -> str:
    lines = []
    if "assess" in res:
        lines.append("#### Assessment accuracy (primary label)\n")
        lines.append("| frames | assessor | all severities | severity ≥ 3 (+ clean) | s1 | s2 | s3 | s4 | s5 | clean | severity MAE |")
        lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for set_name, d in res["assess"].items():
            for name, v in d["assessors"].items():
                b = v["acc_by_severity"]
                lines.append(f"| {set_name} ({d['images']} images) | {name} | {v['acc_all']:.3f} | "
                             f"**{v['acc_sev3plus']:.3f}** | " + " | ".join(f"{b[str(s)]:.2f}" for s in range(1, 6))
                             + f" | {b['0']:.2f} | {v['severity_mae_when_correct']:.2f} |")
        for set_name, d in res["assess"].items():
            for name, v in d["assessors"].items():
                lines.append(f"\nConfusion matrix, {set_name}, {name}, severity ≥ 3 and clean (rows: truth, "
                             f"columns: predicted)\n")
                lines.append("| truth \\ pred | " + " | ".join(LABELS) + " |")
                lines.append("|---" * (len(LABELS) + 1) + "|")
                for lab, row in zip(LABELS, v["confusion_sev3plus"]):
                    lines.append(f"| {lab} | " + " | ".join(str(c) for c in row) + " |")
    if "clean" in res:
        lines.append("\n#### Clean real frames: what each assessor flags (false alarms)\n")
        names = list(next(iter(res["clean"].values()))["flagged"])
        lines.append("| frames | assessor | false-alarm rate | " + " | ".join(LABELS) + " |")
        lines.append("|---" * (len(LABELS) + 3) + "|")
        for set_name, d in res["clean"].items():
            for n in names:
                c = d["flagged"][n]
                lines.append(f"| {set_name} ({d['frames']}) | {n} | **{d['false_alarm_rate'][n]:.2f}** | "
                             + " | ".join(str(c[k]) for k in LABELS) + " |")
    if "auto" in res:
        lines.append("\n#### `auto` restoration: the per-kind choice (mean PSNR dB / SSIM, oracle report, severities 1-5, "
                     "both held-out sets; `assets/perception_auto.json`)\n")
        lines.append("| kind | classical | learned | auto uses |")
        lines.append("|---|---|---|---|")
        au = res["auto"]
        for k in DEGRADATIONS:
            p, q = au["mean_psnr"][k], au["mean_ssim"][k]
            lines.append(f"| {k} | {p['classical']:.2f} / {q['classical']:.3f} | {p['learned']:.2f} / {q['learned']:.3f} | "
                         f"{au['methods'][k]} |")
    if "speed" in res:
        lines.append("\n#### Speed at 256×192, 1 thread (median ms)\n")
        lines.append(f"Load average during the run: {res['speed'].get('load_average')}\n")
        lines.append("| path | CPU ms (median) | CPU ms (min) | wall ms (median) |")
        lines.append("|---|---|---|---|")
        for k, v in res["speed"].items():
            if isinstance(v, dict):
                lines.append(f"| {k} | {v['cpu_ms']:.2f} | {v.get('cpu_ms_min', float('nan')):.2f} | {v['wall_ms']:.2f} |")
    if "restore" in res:
        for set_name, d in res["restore"].items():
            lines.append(f"\n#### Restoration, {set_name} ({d['frames']} frames): PSNR dB / SSIM\n")
            lines.append("| kind | severity | degraded | classical (oracle report) | learned (oracle report) | auto (assessed) |")
            lines.append("|---|---|---|---|---|---|")
            for key, v in d["psnr_ssim"].items():
                k, s = key.split("/")
                cells = [f"{v[m][0]:.2f} / {v[m][1]:.3f}" for m in ("degraded", "classical", "learned", "auto")]
                lines.append(f"| {k} | {s} | " + " | ".join(cells) + " |")
    if "depth" in res:
        d = res["depth"]
        lines.append(f"\n#### Depth of `{d['model']}` on {d['frames']} synthetic indoor test frames, severity "
                     f"{d['severity']} (abs_rel ↓ / δ1 ↑, protocol {d['protocol']})\n")
        lines.append("| input | degraded | restored (auto: assessed + restored) | restored (classical, oracle report) |")
        lines.append("|---|---|---|---|")
        c = d["rows"]["clean"]
        lines.append(f"| clean | {c['input'][0]:.4f} / {c['input'][1]:.4f} (as is) | "
                     f"{c['restored_auto'][0]:.4f} / {c['restored_auto'][1]:.4f} | — |")
        for k in DEGRADATIONS:
            v = d["rows"][k]
            lines.append(f"| {k} | " + " | ".join(f"{v[m][0]:.4f} / {v[m][1]:.4f}" for m in
                                                  ("degraded", "restored_auto", "restored_classical_oracle")) + " |")
    if "sequence" in res:
        d = res["sequence"]
        lines.append(f"\n#### Flagged frames on a degraded sequence ({d['source']}, {d['frames']} frames)\n")
        lines.append("| category | injected | flagged (learned) | flagged (classical) |")
        lines.append("|---|---|---|---|")
        for k in LABELS:
            lines.append(f"| {k} | {d['injected'][k]} | {d['flagged']['learned'][k]} | {d['flagged']['classical'][k]} |")
        lines.append(f"| total | {d['frames']} | {d['frames']} | {d['frames']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sections", default="assess,clean,restore,depth,sequence,speed")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    ap.add_argument("--kinds", default=",".join(DEGRADATIONS),
                    help="restore/depth sections: recompute only these kinds, merging into the existing JSON")
    ap.add_argument("--from-json", action="store_true",
                    help="measure nothing: rewrite the tables and docs/PERCEPTION.md from OUT/perception.json")
    ap.add_argument("--before-assessor", type=Path, default=None,
                    help="clean section: also count a previous assessor model folder ('learned (before)')")
    a = ap.parse_args()
    torch.set_num_threads(1)
    path = a.out / "perception.json"
    res = json.loads(path.read_text()) if path.is_file() else {}
    if a.from_json:  # measure nothing: the tables (and docs/PERCEPTION.md's section) from the stored results
        write_tables(a.out, json.loads(path.read_text()))
        return
    res["meta"] = {"date": utc_now(), "machine": host(1)["cpu"], "cores": host(1)["cores"], "threads": 1,
                   "host": host(1), "command": "python benchmarks/perception.py --sections " + a.sections}
    full = set(a.sections.split(",")) >= {"assess", "clean", "restore", "depth", "sequence", "speed"}
    if full and a.kinds == ",".join(DEGRADATIONS):
        res["commands"] = []  # every table is regenerated: earlier partial runs no longer stand behind any number
    if a.before_assessor:
        res["meta"]["command"] += f" --before-assessor {a.before_assessor}"
    res.setdefault("commands", []).append(res["meta"]["command"] + (f" --kinds {a.kinds}" if a.kinds != ",".join(DEGRADATIONS) else ""))
    sets = held_out()
    for sec in a.sections.split(","):
        t0 = time.time()
        if sec == "assess":
            res["assess"] = eval_assessors(sets, {"learned": load_assessor("learned"),
                                                  "classical": load_assessor("classical")})
        elif sec == "clean":
            assessors = {"learned": load_assessor("learned"), "classical": load_assessor("classical")}
            if a.before_assessor:
                assessors["learned (before)"] = load_assessor(a.before_assessor)
            res["clean"] = eval_clean(assessors)
        elif sec == "auto":
            res["auto"] = write_auto(res)
        elif sec == "speed":
            res["speed"] = speed(sets, a.before_assessor)
        elif sec == "restore":
            kinds = tuple(a.kinds.split(","))
            res["restore"] = eval_restoration(sets, kinds=kinds, previous=res.get("restore") if kinds != DEGRADATIONS else None)
            res["auto"] = write_auto(res)
        elif sec == "depth":
            kinds = tuple(a.kinds.split(","))
            res["depth"] = eval_depth(kinds=kinds, previous=res.get("depth") if kinds != DEGRADATIONS else None)
        elif sec == "sequence":
            res["sequence"] = eval_sequence()
        else:
            raise SystemExit(f"unknown section {sec!r}")
        res.setdefault("section_wall_s", {})[sec] = round(time.time() - t0, 1)
        write_json_atomic(path, res)
    write_tables(a.out, res)


def write_tables(out: Path, res: dict) -> None:
    """``perception_tables.md`` in ``out`` and the ``perception`` section of docs/PERCEPTION.md."""
    text = tables(res)
    write_bytes_atomic(out / "perception_tables.md", text.encode())
    write_named(DOCS / "PERCEPTION.md", "perception", text.rstrip("\n"))
    print(text)


if __name__ == "__main__":
    main()
