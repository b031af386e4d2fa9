"""Where on the depth axis a model's error on real frames lies: δ1 and the median ratio prediction / truth by
ground-truth depth bin (docs/REAL.md, "Where δ1 is lost").

For each ``NAME=MODEL_DIR`` and real set (those of ``real_zero_shot.py``), every valid pixel of every frame
(the set's depth range) is pooled and put in its ground-truth bin; per bin: the share of pixels, δ1 =
share with max(p/t, t/p) < 1.25, and median(p/t) (1 = right scale; above 1 too far, below too near). A
model that regresses to its training scene's depths shows median ratios above 1 near and below 1 far.
Pooled over pixels, so the all-pixels δ1 differs a little from the per-image mean of ``real_zero_shot.py``.

    python benchmarks/real_depth_bins.py shipped=src/rtdepth/assets/models/speed_real_indoor \\
        synth=src/rtdepth/assets/models/speed_synth_indoor --sets tum_fr3_cabinet 7scenes_val --markdown
    python benchmarks/real_depth_bins.py --plot-only     # docs/real_depth_bins.png from the stored JSON
    python benchmarks/real_depth_bins.py --from-json --out benchmarks/results/real_depth_bins_scenes.json \
        --section real_depth_bins_scenes --markdown   # another stored comparison into its own doc section

Every measuring run also draws ``--plot`` (default docs/real_depth_bins.png): give another path for a
comparison that is not the doc's figure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from real_data import real_sets, write_doc

from rtdepth.engine.inference import infer_images, load_any
from rtdepth.utils import write_json_atomic

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "real_depth_bins.json"
PLOT = HERE.parent / "docs" / "real_depth_bins.png"
BINS = (0.0, 1.5, 2.5, 3.6, 5.0, 10.0)  # metres; 3.6 m: the far end of the 7-Scenes training depths


def pooled_ratios(model: Any, ds: Any) -> tuple[np.ndarray, np.ndarray]:
    """(truth, prediction / truth) of every valid pixel of ``ds`` (metric prediction, no scaling)."""
    meta = ds[0]["meta"]
    lo, hi = float(meta.get("min_depth", 1e-3)) or 1e-3, float(meta.get("max_depth", 10.0))
    truths, ratios = [], []
    for i in range(len(ds)):
        s = ds[i]
        fx = float(s["K"][0, 0]) if s.get("K") is not None else None
        pred = infer_images(model, [s["image"]], fx=[fx])[0][0]
        gt = s["depth"][0].float()
        if pred.shape != gt.shape:
            pred = torch.nn.functional.interpolate(pred[None, None], size=gt.shape, mode="bilinear",
                                                   align_corners=False)[0, 0]
        valid = (gt > lo) & (gt < hi)
        truths.append(gt[valid].numpy())
        ratios.append((pred[valid].clamp_min(1e-6) / gt[valid]).numpy())
    return np.concatenate(truths), np.concatenate(ratios)


def bin_table(truth: np.ndarray, ratio: np.ndarray, bins=BINS) -> list[dict[str, float]]:
    """Per ground-truth bin [lo, hi): pixel share, δ1 and median ratio (None for an empty bin)."""
    out = []
    worst = np.maximum(ratio, 1.0 / ratio)
    rows = [(None, None)] + list(zip(bins[:-1], bins[1:]))
    for lo, hi in rows:
        sel = np.ones_like(truth, bool) if lo is None else (truth >= lo) & (truth < hi)
        n = int(sel.sum())
        out.append({"lo": lo, "hi": hi, "share": round(n / len(truth), 4),
                    "d1": round(float((worst[sel] < 1.25).mean()), 4) if n else None,
                    "median_ratio": round(float(np.median(ratio[sel])), 4) if n else None})
    return out


def markdown(results: dict[str, Any]) -> str:
    lines = []
    for set_name, models in results["sets"].items():
        bins = next(iter(models.values()))
        head = "| model | " + " | ".join("all pixels" if b["lo"] is None else f"{b['lo']:g}–{b['hi']:g} m "
                                         f"({100 * b['share']:.0f} %)" for b in bins) + " |"
        lines += [f"**{set_name}**: δ1 / median(prediction ÷ truth) by ground-truth depth (share of pixels)", "",
                  head, "|" + "---|" * (head.count("|") - 1)]
        for name, row in models.items():
            cells = [f"{b['d1']:.3f} / {b['median_ratio']:.2f}" if b["d1"] is not None else "—" for b in row]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot(results: dict[str, Any], path: Path) -> None:
    """One panel per real set: median(prediction ÷ truth) by ground-truth bin for each model, the δ1 band
    (0.8–1.25) shaded, each bin's pixel share under its label."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = results["sets"]
    fig, axes = plt.subplots(1, len(sets), figsize=(5.2 * len(sets), 3.8), sharey=True, squeeze=False)
    for ax, (set_name, models) in zip(axes[0], sets.items()):
        first = next(iter(models.values()))[1:]  # the bins (row 0 is all pixels)
        labels = [f"{b['lo']:g}–{b['hi']:g} m\n{100 * b['share']:.0f} %" for b in first]
        x = np.arange(len(first))
        ax.axhspan(0.8, 1.25, color="0.9", zorder=0, label="δ1 band (×0.8–×1.25)")
        ax.axhline(1.0, color="0.5", lw=0.8, zorder=1)
        for name, rows in models.items():
            y = [b["median_ratio"] if b["median_ratio"] is not None else np.nan for b in rows[1:]]
            ax.plot(x, y, marker="o", label=name, zorder=2)
        ax.set_xticks(x, labels, fontsize=8)
        ax.set_yscale("log")
        ax.set_yticks([0.25, 0.5, 1, 2], ["×0.25", "×0.5", "×1", "×2"])
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(set_name)
        ax.set_xlabel("ground-truth depth (share of pixels)")
    axes[0][0].set_ylabel("median prediction ÷ truth")
    axes[0][-1].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    from rtdepth.utils import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="*", help="NAME=MODEL_DIR (a model folder: a shipped model or RUN/model)")
    ap.add_argument("--sets", nargs="*", default=["tum_fr3_cabinet", "7scenes_val"])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", action="store_true", help="rewrite the table in docs/REAL.md")
    ap.add_argument("--plot", type=Path, default=PLOT, help="the figure's path (written with every run)")
    ap.add_argument("--plot-only", action="store_true", help="measure nothing: draw --plot from --out")
    ap.add_argument("--from-json", action="store_true", help="measure nothing: print (and --markdown) the tables "
                    "stored in --out")
    ap.add_argument("--section", default="real_depth_bins", help="the doc markers' name: <!-- SECTION:begin/end -->")
    args = ap.parse_args()
    if args.from_json:
        if not args.out.is_file():
            sys.exit(f"error: {args.out} does not exist: measure first")
        text = markdown(json.loads(args.out.read_text()))
        print(text)
        if args.markdown:
            write_doc(args.section, text)
        return
    if args.plot_only:
        if not args.out.is_file():
            sys.exit(f"error: {args.out} does not exist: measure first")
        plot(json.loads(args.out.read_text()), args.plot)
        print(f"wrote {args.plot}")
        return
    if not args.models:
        sys.exit("error: give NAME=MODEL_DIR models to measure (or --plot-only)")
    torch.set_num_threads(1)
    pairs = []
    for item in args.models:
        name, sep, folder = item.partition("=")
        if not sep or not (Path(folder) / "config.json").is_file():
            sys.exit(f"error: {item!r} is not NAME=MODEL_DIR with MODEL_DIR/config.json")
        pairs.append((name, Path(folder)))
    available = real_sets()
    missing = [s for s in args.sets if s not in available]
    if missing:
        sys.exit(f"error: real sets {missing} are not available (have {sorted(available)})")
    results: dict[str, Any] = {"command": "python benchmarks/real_depth_bins.py " + " ".join(sys.argv[1:]),
                               "bins_m": list(BINS), "sets": {}}
    for name, folder in pairs:
        model = load_any(folder)
        for s in args.sets:
            truth, ratio = pooled_ratios(model, available[s][1])
            results["sets"].setdefault(s, {})[name] = bin_table(truth, ratio)
            print(name, s, json.dumps(results["sets"][s][name][0]), flush=True)
    write_json_atomic(args.out, results)
    plot(results, args.plot)
    text = markdown(results)
    print(text)
    if args.markdown:
        write_doc(args.section, text)


if __name__ == "__main__":
    main()
