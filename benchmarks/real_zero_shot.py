"""Zero-shot accuracy of depth models on real RGB-D frames no training saw, beside the baselines.

For every model × real set: the model's metric depth as it is (no scaling), the same with per-image median
scaling (``align=median``: the scale-free quality), the constant baseline (every pixel at the model's
training-set median depth) and the flat oracle (every pixel at the frame's own ground-truth median: what
perfect scale with no structure at all scores; a model whose median-scaled figures do not beat it has
learned no depth structure on that set). Models with a canonical camera (``canonical_focal``) are also run *as if without
the transform*: every test image is given the training camera's focal length (scaled to its width), which is
exactly what a model trained on that one camera without the transform would predict (for a single training
camera the transform is a fixed rescaling of the labels).

Real sets (``../shared/data/real`` and ``../shared/fixtures/real``; absent ones are skipped with a reason):
7-Scenes frames 320-399 (the validation split of the real model: its scene, frames it did not see), TUM
fr3/cabinet key frames, TUM fr1/desk (fixture), NYU-like (5 frames, probably NYU v2 raw), NYU v2 (1 fixture
frame), ICL-NUIM (5 photoreal synthetic frames) and KITTI (1 fixture frame, for the outdoor model).

    python benchmarks/real_zero_shot.py            # the shipped depth models → benchmarks/results/real_zero_shot.json
    python benchmarks/real_zero_shot.py --markdown # also rewrite the tables in docs/REAL.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from rtdepth.data import load_dataset  # noqa: E402
from rtdepth.data.sample import make_sample  # noqa: E402
from rtdepth.engine.inference import infer_images, load_any  # noqa: E402
from rtdepth.metrics import MetricAccumulator  # noqa: E402
from rtdepth.utils import write_json_atomic  # noqa: E402

REAL = REPO.parent / "shared" / "data" / "real"
FIX = REPO.parent / "shared" / "fixtures" / "real"
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"
OUT = REPO / "benchmarks" / "results" / "real_zero_shot.json"
DOC = REPO / "docs" / "REAL.md"
METRICS = ("abs_rel", "rmse", "d1")
#: the shipped depth models measured by default (the assets folder also holds routers and perception models)
DEFAULT_MODELS = ("speed_synth_indoor", "speed_real_indoor", "speed_synth_outdoor", "speed_050_synth_outdoor")


#: the cameras of the two small real sets in the ``frames`` layout (their SOURCE.md files give them)
REAL_FRAMES: dict[str, dict[str, Any]] = {
    "nyu_like_5": {"intrinsics": [518.0, 519.0, 325.5, 253.5], "depth_scale": 1000.0},
    "icl_nuim_5": {"intrinsics": [481.2, -480.0, 319.5, 239.5], "depth_scale": 5000.0},
}


class FramesDataset(torch.utils.data.Dataset):
    """Named colour + uint16 depth file pairs with one pinhole K (the single-frame fixtures)."""

    def __init__(self, name: str, pairs: list[tuple[Path, Path]], K: tuple[float, float, float, float],
                 depth_scale: float, max_depth: float) -> None:
        self.name, self.pairs, self.K, self.scale, self.max_depth = name, pairs, K, depth_scale, max_depth

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, i: int) -> dict[str, Any]:
        import cv2

        rgb_path, depth_path = self.pairs[i]
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if bgr is None or raw is None or raw.dtype != np.uint16:
            raise ValueError(f"{rgb_path} / {depth_path}: cannot read a colour image and a uint16 depth")
        fx, fy, cx, cy = self.K
        K = np.array([[fx, 0, cx], [0, abs(fy), cy], [0, 0, 1]], dtype=np.float64)
        meta = {"dataset": self.name, "name": f"{self.name}/{rgb_path.stem}", "min_depth": 1e-3,
                "max_depth": self.max_depth}
        return make_sample(bgr[..., ::-1].copy(), raw.astype(np.float32) / self.scale, meta, K=K)


def real_sets() -> dict[str, tuple[str, Any]]:
    """name → (scene kind, dataset); sets whose files are absent are left out (and reported)."""
    sets: dict[str, tuple[str, Any]] = {}

    def add(name: str, kind: str, make: Any) -> None:
        try:
            sets[name] = (kind, make())
        except (FileNotFoundError, OSError, ValueError) as err:
            print(f"skip {name}: {err}", file=sys.stderr)

    add("7scenes_val", "indoor", lambda: load_dataset("7scenes", str(REAL / "7scenes_400"), split=":320:400",
                                                       register=True))
    add("tum_fr3_cabinet", "indoor", lambda: load_dataset("tum", str(REAL / "tum_fr3_cabinet_keyframes")))
    add("tum_fr1_desk", "indoor", lambda: load_dataset("tum", str(FIX / "tum_fr1_desk"),
                                                        associations=str(FIX / "tum_fr1_desk" / "associations.txt")))
    add("nyu_like_5", "indoor", lambda: load_dataset("frames", str(REAL / "nyu_like_5"), **REAL_FRAMES["nyu_like_5"]))
    add("nyu_fixture", "indoor", lambda: FramesDataset(
        "nyu_fixture", [(FIX / "nyu" / "rgb_00000.jpg", FIX / "nyu" / "sync_depth_00000.png")],
        (518.8579, 519.4696, 325.5825, 253.7362), 1000.0, 10.0))
    add("icl_nuim_5", "indoor", lambda: load_dataset("frames", str(REAL / "icl_nuim_5"), **REAL_FRAMES["icl_nuim_5"]))
    add("kitti_fixture", "outdoor", lambda: FramesDataset(
        "kitti_fixture", [(FIX / "kitti" / "rgb_0000000005.png", FIX / "kitti" / "depth_0000000005.png")],
        (707.0493, 707.0493, 604.0814, 180.5066), 256.0, 80.0))
    for name, (_, ds) in list(sets.items()):
        if not (REAL.is_dir() or FIX.is_dir()) or len(ds) == 0:
            del sets[name]
    return sets


def pick(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: round(float(metrics[k]), 4) for k in METRICS} | {"count": int(metrics["count"])}


def model_info(folder: Path) -> dict[str, Any]:
    info = json.loads((folder / "training.json").read_text()) if (folder / "training.json").is_file() else {}
    return info


def set_metrics(model: Any, ds: Any, median: float, train_focal: float | None, tta: str | None = None
                ) -> dict[str, Any]:
    """One inference pass over ``ds``; metrics without scaling, median-scaled, of the constant baseline and
    (``train_focal``: the training camera's focal length at the input) as if without the transform, which for
    a canonical-camera model is exactly ``pred · f_train / f`` (``d = d_c · f / f_c``). ``tta="flip"``:
    horizontal-flip test-time augmentation (``infer_images``)."""
    meta = ds[0]["meta"]
    rng = {"min_depth": float(meta.get("min_depth", 1e-3)) or 1e-3, "max_depth": float(meta.get("max_depth", 10.0))}
    accs = {"model": MetricAccumulator(**rng), "median_scaled": MetricAccumulator(align="median", **rng),
            "constant": MetricAccumulator(**rng), "oracle_constant": MetricAccumulator(align="median", **rng)}
    if train_focal is not None:
        accs["without_canonical"] = MetricAccumulator(**rng)
    W_in = model.input_size[1]
    for i in range(len(ds)):
        s = ds[i]
        fx = float(s["K"][0, 0]) if s.get("K") is not None else None
        pred = infer_images(model, [s["image"]], fx=[fx], tta=tta)[0][None]
        gt = s["depth"][None].float()
        name = str(s["meta"].get("name", i))
        accs["model"].update(pred, gt, name=name)
        accs["median_scaled"].update(pred, gt, name=name)
        accs["constant"].update(torch.full_like(gt, median), gt, name=name)
        accs["oracle_constant"].update(torch.full_like(gt, median), gt, name=name)  # = the frame's own median
        if train_focal is not None and fx is not None:
            f_in = fx * W_in / s["image"].shape[-1]
            accs["without_canonical"].update(pred * (train_focal / f_in), gt, name=name)
    return {k: pick({**a.compute(), "count": a.count}) for k, a in accs.items()}


def run(models: list[Path], only: list[str] | None = None) -> dict[str, Any]:
    sets = {k: v for k, v in real_sets().items() if not only or k in only}
    results: dict[str, Any] = {"sets": {n: {"kind": k, "frames": len(ds)} for n, (k, ds) in sets.items()},
                               "models": {}}
    for folder in models:
        model = load_any(folder)
        info = model_info(folder)
        scene = info.get("scene_kind", "outdoor" if model.max_depth > 20 else "indoor")
        # the constant baseline: the training set's median depth, else the range's geometric mean
        median = float(info.get("train_median_depth", (model.min_depth * model.max_depth) ** 0.5))
        train_fx = info.get("train_camera_fx_over_width")
        train_focal = (float(train_fx) * model.input_size[1]
                       if model.canonical_focal is not None and train_fx is not None else None)
        row: dict[str, Any] = {"scene_kind": scene, "canonical_focal": model.canonical_focal,
                               "train_median_depth": median, "sets": {}}
        for name, (kind, ds) in sets.items():
            if kind != scene:
                continue
            t0 = time.perf_counter()
            cell = set_metrics(model, ds, median, train_focal)
            cell["seen_in_training"] = name in info.get("real_sets_seen", [])
            cell["wall_s"] = round(time.perf_counter() - t0, 1)
            row["sets"][name] = cell
            print(folder.name, name, {k: v["abs_rel"] for k, v in cell.items() if isinstance(v, dict)}, flush=True)
        results["models"][folder.name] = row
    return results


def markdown(results: dict[str, Any]) -> str:
    lines = []
    for name, row in results["models"].items():
        lines.append(f"**{name}** (canonical focal {row['canonical_focal']}, constant baseline "
                     f"{row['train_median_depth']:.2f} m)\n")
        has_wo = any("without_canonical" in c for c in row["sets"].values())
        head = ("| real set | frames | abs_rel | RMSE (m) | δ1 | median-scaled abs_rel / δ1 | constant abs_rel / δ1 |"
                " flat at each frame's median abs_rel / δ1 |")
        head += " without canonical abs_rel / δ1 |" if has_wo else ""
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for s, c in row["sets"].items():
            m, ms, k, o = c["model"], c["median_scaled"], c["constant"], c.get("oracle_constant")
            seen = (" (**in its training data**: not zero-shot)" if c.get("seen_in_training")
                    else " (its scene: frames not trained on)" if s == "7scenes_val" else "")
            cells = [f"{s}{seen}", str(m["count"]), f"{m['abs_rel']:.3f}", f"{m['rmse']:.3f}", f"{m['d1']:.3f}",
                     f"{ms['abs_rel']:.3f} / {ms['d1']:.3f}", f"{k['abs_rel']:.3f} / {k['d1']:.3f}",
                     f"{o['abs_rel']:.3f} / {o['d1']:.3f}" if o else "–"]
            if has_wo:
                w = c.get("without_canonical")
                cells.append(f"{w['abs_rel']:.3f} / {w['d1']:.3f}" if w else "–")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_doc(text: str, begin: str = "<!-- real_zero_shot:begin -->", end: str = "<!-- real_zero_shot:end -->") -> None:
    """``text`` between the markers ``begin`` and ``end`` of docs/REAL.md (atomically: ``doc_sections``)."""
    from doc_sections import write_section

    write_section(DOC, f"{begin}\n{text}\n{end}", begin, end)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="*", type=Path, help="model folders (default: DEFAULT_MODELS)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", action="store_true", help="rewrite the tables in docs/REAL.md")
    ap.add_argument("--sets", nargs="*", default=None, help="only these real sets (default: all)")
    ap.add_argument("--update", action="store_true", help="keep the other models already in --out (add or replace these)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    models = args.models or [MODELS / n for n in DEFAULT_MODELS if (MODELS / n / "config.json").is_file()]
    results = run(models, args.sets)
    if args.update and args.out.is_file():
        old = json.loads(args.out.read_text())
        results["models"] = {**old.get("models", {}), **results["models"]}
        results["sets"] = {**old.get("sets", {}), **results["sets"]}
    results["command"] = "python benchmarks/real_zero_shot.py " + " ".join(sys.argv[1:])
    results["machine"] = "2-core x86_64 shared with other jobs, 1 torch thread"
    write_json_atomic(args.out, results)
    text = markdown(results)
    print(text)
    if args.markdown:
        write_doc(text)


if __name__ == "__main__":
    main()
