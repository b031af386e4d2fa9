"""Where an adapted model's scale goes wrong: median ratio pred/gt of one ``rtdepth adapt`` run's models by part.

For a finished run (``OUT`` and ``OUT.run/``, e.g. from ``benchmarks/adapt_goal.py``) it measures, on the
training frames (spread in time), the last training frames (nearest the held-out part) and the held-out frames:
the calibrated start (``OUT.run/start``), the fine-tune's saved moving average (``OUT.run/model``), its last
weights (``checkpoint.pt``: the average's lag), the adapted model (``OUT``, after the final calibration), and the
average on the training frames under the recipe's focal zoom (the zoom's bias at the test camera's zoom 1). Each
figure is the median over frames of ``median(pred)/median(gt)`` and the mean abs_rel, as ``rtdepth adapt``
reports them. It reads the held-out frames only to report them.

    OMP_NUM_THREADS=1 python benchmarks/adapt_scale.py runs/adapt_goal/7scenes runs/adapt_goal/tum_fr3_cabinet

Writes ``benchmarks/results/adapt_scale.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
OUT = REPO / "benchmarks" / "results" / "adapt_scale.json"
#: frames per part (spread evenly); the zoom factors of the recipe's focal range measured
PER_PART = 40
LAST = 15
ZOOMS = (1.1, 1.2)


def measure(out: Path) -> dict[str, Any]:
    import torch

    from rtdepth.data.augment.geometric import focal
    from rtdepth.engine import adapt as A
    from rtdepth.engine.trainer import CHECKPOINT_NAME
    from rtdepth.models import load_model
    from rtdepth.utils import load_torch_file

    run = A.run_dir_of(out)
    plan = A.AdaptPlan.load(run / A.PLAN_NAME)
    rec = A.open_recording(plan.recording["root"], plan.recording["kind"], camera=A._plan_camera(plan),
                           options=plan.recording["options"])
    tr, ho = plan.train_frames, plan.held_out_frames
    parts = {"training": A._spread(tr, PER_PART), "last training": tr[-min(LAST, len(tr)):],
             "held out": A._spread(ho, PER_PART)}
    last = load_model(run / "model")
    last.load_state_dict(load_torch_file(run / CHECKPOINT_NAME, "checkpoint")["model"])
    models = {"start × probe scale": load_model(run / "start"), "fine-tuned (average)": load_model(run / "model"),
              "fine-tuned (last weights)": last, "adapted (× final scale)": load_model(out)}
    samples = {i: rec.dataset[i] for idx in parts.values() for i in idx}

    def figures(model: Any, idx: list[int], zoom: float = 1.0) -> dict[str, float]:
        ratios, rels = [], []
        for i in idx:
            s = samples[i] if zoom == 1.0 else focal(samples[i], zoom)
            with torch.no_grad():
                p = A._predict(model, s)
            v, g = A._valid(s), np.asarray(s["depth"], dtype=np.float32)[0]
            if v.any():
                ratios.append(float(np.median(p[v]) / np.median(g[v])))
                rels.append(float(np.mean(np.abs(p[v] - g[v]) / g[v])))
        return {"median_ratio": float(np.median(ratios)), "abs_rel": float(np.mean(rels)), "frames": len(ratios)}

    result: dict[str, Any] = {"out": str(out), "parts": {k: [v[0], v[-1], len(v)] for k, v in parts.items()},
                              "models": {}}
    for name, model in models.items():
        result["models"][name] = {part: figures(model, idx) for part, idx in parts.items()}
    avg = models["fine-tuned (average)"]
    result["zoom"] = {f"{z:g}": {"start × probe scale": figures(models["start × probe scale"], parts["training"], z),
                                 "fine-tuned (average)": figures(avg, parts["training"], z)} for z in ZOOMS}
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outs", nargs="+", type=Path, help="adapt --out folders (with OUT.run/ beside them)")
    args = ap.parse_args()
    from rtdepth.utils import write_json_atomic

    results = [measure(o) for o in args.outs]
    for r in results:
        print(r["out"])
        for name, parts in r["models"].items():
            print(f"  {name:28s} " + "  ".join(f"{p} {f['median_ratio']:.3f} ({f['abs_rel']:.3f})"
                                               for p, f in parts.items()))
        for z, m in r["zoom"].items():
            print(f"  training frames at zoom {z}: " + "  ".join(f"{k} {f['median_ratio']:.3f}" for k, f in m.items()))
    write_json_atomic(OUT, results)


if __name__ == "__main__":
    main()
