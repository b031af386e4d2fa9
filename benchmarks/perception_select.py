"""Choose between candidate assessors on a *validation* split (never the test frames of perception.py).

    python benchmarks/perception_select.py DIR... [--out benchmarks/results/perception_select.json]
    python benchmarks/perception_select.py --restorer DIR... [--out benchmarks/results/perception_select_restorer.json]

Validation: synthetic scenes rendered with seeds used nowhere else
(``rtdepth synth data/perc/val_indoor --scene indoor --sequences 2 --frames 8 --size 256x192 --seed 3300``,
``... val_outdoor --scene outdoor ... --seed 3301``), each frame clean and degraded by every kind at
severities 1-5; and the clean TUM fr3/cabinet key frames (another camera than any training frame) for the
false-alarm rate. The test sets of ``benchmarks/perception.py`` (synthetic seeds 2300/2301, 7-Scenes
300-399, TUM fr1/desk + NYU-like + ICL-NUIM) are not touched. Rule: the higher mean of the synthetic
accuracy at severity >= 3 (+ clean) and the clean rate on TUM fr3/cabinet, over candidates and over the
clean-logit bias b in ``BIASES`` (the operating point: clean's prior odds times e^b; ``--write-bias`` stores
the chosen b as ``clean_logit_bias`` in the chosen folder's ``config.json``); a bias that takes the synthetic
accuracy below ``--min-synthetic`` (0.90, the assessor's accuracy goal) is not eligible. ``--restorer``: learned
restorers, by the mean PSNR (oracle report) over every kind at severities 2 and 4 on 8 synthetic
validation frames.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rtdepth.data.io import read_rgb
from rtdepth.perception import DEGRADATIONS, LABELS, degrade
from rtdepth.perception.learned import LearnedAssessor
from rtdepth.perception.frames import FrameSet, load_folder_frames, resize_frame
from rtdepth.utils import write_json_atomic

SHARED = Path(__file__).resolve().parents[2] / "shared"
TUM = SHARED / "data/real/tum_fr3_cabinet_keyframes/raw_imgs"
#: the clean-logit biases swept (the clean class's prior odds times e^b)
BIASES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("candidates", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/perception_select.json"))
    ap.add_argument("--restorer", action="store_true", help="candidates are learned restorer folders")
    ap.add_argument("--min-synthetic", type=float, default=0.90,
                    help="a bias may not take the synthetic validation accuracy below this (the issue's goal)")
    ap.add_argument("--write-bias", action="store_true",
                    help="write the chosen clean_logit_bias into the chosen candidate's config.json")
    a = ap.parse_args()
    val = FrameSet.concat([load_folder_frames("data/perc/val_indoor"), load_folder_frames("data/perc/val_outdoor")])
    if a.restorer:
        return select_restorer(val, a.candidates, a.out)
    tum = [resize_frame(read_rgb(f), None)[0].astype(np.float32) / 255 for f in sorted(TUM.glob("*.jpg"))]
    res = {"validation": {"synthetic": f"{len(val)} frames, seeds 3300/3301", "tum_clean": f"{len(tum)} frames"},
           "biases": list(BIASES), "min_synthetic": a.min_synthetic, "candidates": {}}
    # the degraded validation frames once (the same for every candidate)
    cases = []
    for i in range(len(val)):
        x = val.images[i].astype(np.float32) / 255
        cases.append((x, "clean"))
        cases += [(degrade(x, k, s, 5000 + i, depth=val.depth[i]), k) for k in DEGRADATIONS for s in (3, 4, 5)]
    truth = np.array([LABELS.index(k) for _, k in cases])
    for c in a.candidates:
        asr = LearnedAssessor(c)
        syn_logits = np.stack([asr.raw(x)[0] for x, _ in cases])
        tum_logits = np.stack([asr.raw(x)[0] for x in tum])
        sweep = {}
        for b in BIASES:
            syn = float(np.mean(with_bias(syn_logits, b).argmax(1) == truth))
            clean = float(np.mean(with_bias(tum_logits, b).argmax(1) == LABELS.index("clean")))
            sweep[f"{b:g}"] = {"synthetic_acc_sev3plus": syn, "tum_clean_rate": clean, "score": (syn + clean) / 2}
        allowed = [k for k in sweep if sweep[k]["synthetic_acc_sev3plus"] >= a.min_synthetic] or ["0"]
        best = max(allowed, key=lambda k: sweep[k]["score"])
        res["candidates"][str(c)] = {**sweep["0"], "best_bias": float(best), "at_best_bias": sweep[best],
                                     "sweep": sweep}
        print(c, "bias 0:", sweep["0"], f"| bias {best}:", sweep[best], flush=True)
    res["chosen"] = max(res["candidates"], key=lambda k: res["candidates"][k]["at_best_bias"]["score"])
    res["chosen_bias"] = res["candidates"][res["chosen"]]["best_bias"]
    write_json_atomic(a.out, res)
    print("chosen:", res["chosen"], "clean_logit_bias", res["chosen_bias"])
    if a.write_bias:
        cfg_path = Path(res["chosen"]) / "config.json"
        cfg = json.loads(cfg_path.read_text())
        cfg["clean_logit_bias"] = res["chosen_bias"]
        write_json_atomic(cfg_path, cfg)
        print("wrote clean_logit_bias to", cfg_path)


def with_bias(logits: np.ndarray, b: float) -> np.ndarray:
    """The logits with the clean class's raised by ``b`` (what ``LearnedAssessor`` does with ``clean_logit_bias``)."""
    out = logits.copy()
    out[:, LABELS.index("clean")] += b
    return out


def select_restorer(val: FrameSet, candidates: list[Path], out: Path) -> None:
    from skimage.metrics import peak_signal_noise_ratio as psnr

    from rtdepth.perception import QualityReport, load_restorer
    from rtdepth.perception.report import one_hot

    idx = np.linspace(0, len(val) - 1, 8).astype(int)
    res = {"validation": f"{len(idx)} synthetic frames (seeds 3300/3301), severities 2 and 4", "candidates": {}}
    for c in candidates:
        r = load_restorer(c)
        per_kind = {}
        for k in DEGRADATIONS:
            vals = []
            for s in (2, 4):
                rep = QualityReport(1 - s / 5, one_hot(k), k, s, "oracle")
                for i in idx:
                    x = val.images[i].astype(np.float32) / 255
                    vals.append(psnr(x, r(degrade(x, k, s, 6000 + int(i), depth=val.depth[i]), rep), data_range=1.0))
            per_kind[k] = float(np.mean(vals))
        res["candidates"][str(c)] = {"psnr_by_kind": per_kind, "score": float(np.mean(list(per_kind.values())))}
        print(c, {k: round(v, 2) for k, v in per_kind.items()}, flush=True)
    res["chosen"] = max(res["candidates"], key=lambda k: res["candidates"][k]["score"])
    write_json_atomic(out, res)
    print("chosen:", res["chosen"])


if __name__ == "__main__":
    main()
