"""Real frames beside their ground truth and each model's metric depth, one row per frame, one colour scale
(docs/REAL.md, "Where δ1 is lost": what the far pixels of TUM fr3/cabinet are, and what the models make of them).

    python benchmarks/real_examples.py real=src/rtdepth/assets/models/speed_real_indoor \\
        synth=src/rtdepth/assets/models/speed_synth_indoor --set tum_fr3_cabinet --frames 5 25 45

Each panel's title gives the frame's abs_rel and δ1 without scaling; invalid ground truth is black.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from real_data import real_sets

from rtdepth.engine.inference import infer_images, load_any

HERE = Path(__file__).resolve().parent
PLOT = HERE.parent / "docs" / "real_fr3_examples.png"


def frame_metrics(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """(abs_rel, δ1) over the valid ground-truth pixels of one frame."""
    v = gt > 0
    p, t = pred[v], gt[v]
    return float(np.mean(np.abs(p - t) / t)), float(np.mean(np.maximum(p / t, t / p) < 1.25))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="+", help="NAME=MODEL_DIR")
    ap.add_argument("--set", default="tum_fr3_cabinet", help="a real set of real_zero_shot.py")
    ap.add_argument("--frames", nargs="+", type=int, default=[5, 25, 45])
    ap.add_argument("--vmax", type=float, default=5.0, help="far end of the colour scale (m)")
    ap.add_argument("--plot", type=Path, default=PLOT)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    torch.set_num_threads(1)
    sets = real_sets()
    if args.set not in sets:
        sys.exit(f"unknown or missing real set {args.set!r}; have {sorted(sets)}")
    ds = sets[args.set][1]
    bad = [i for i in args.frames if not 0 <= i < len(ds)]
    if bad:
        sys.exit(f"frames {bad} are outside {args.set}'s 0..{len(ds) - 1}")
    models = {}
    for spec in args.models:
        name, _, folder = spec.partition("=")
        if not folder:
            sys.exit(f"expected NAME=MODEL_DIR, got {spec!r}")
        models[name] = load_any(Path(folder))
    cols = 2 + len(models)
    fig, axes = plt.subplots(len(args.frames), cols, figsize=(2.9 * cols, 2.5 * len(args.frames)), squeeze=False,
                             layout="constrained")
    cmap = matplotlib.colormaps["turbo"].copy()
    cmap.set_bad("black")
    for r, i in enumerate(args.frames):
        s = ds[i]
        gt = s["depth"][0].numpy()
        fx = float(s["K"][0, 0]) if s.get("K") is not None else None
        axes[r][0].imshow(s["image"].permute(1, 2, 0).numpy())
        axes[r][0].set_title(f"{args.set} #{i}", fontsize=8)
        im = axes[r][1].imshow(np.where(gt > 0, gt, np.nan), vmin=0, vmax=args.vmax, cmap=cmap)
        axes[r][1].set_title("ground truth", fontsize=8)
        for c, (name, model) in enumerate(models.items(), start=2):
            pred = infer_images(model, [s["image"]], fx=[fx])[0][0].numpy()
            a, d1 = frame_metrics(pred, gt)
            axes[r][c].imshow(pred, vmin=0, vmax=args.vmax, cmap=cmap)
            axes[r][c].set_title(f"{name}\nabs_rel {a:.2f}, δ1 {d1:.2f}", fontsize=8)
        print(f"frame {i} done", flush=True)
    for ax in axes.ravel():
        ax.set_xticks([]), ax.set_yticks([])
    fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.6, label="depth (m)")
    from rtdepth.utils import atomic_path

    with atomic_path(args.plot) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
