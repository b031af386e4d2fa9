"""Markdown tables of the training evidence (``benchmarks/results/train/*.json`` written by
``benchmarks/train_evidence.py``; CPU training speed from ``benchmarks/results/cpu_train_speed.json``), written
into ``docs/BENCHMARKS.md`` between ``<!-- train:begin -->`` and ``<!-- train:end -->``.

    python benchmarks/train_tables.py            # rewrite the section
    python benchmarks/train_tables.py --print    # print it instead

Cells with several seeds show ``mean ± half the range`` (with 2 seeds: the two values are mean ± spread) and
the number of seeds; a run not finished yet shows ``—``.
"""

from __future__ import annotations

import argparse
import json
import statistics

import train_plan as te
from common import REPO as ROOT
from common import write_section

DOC = ROOT / "docs" / "BENCHMARKS.md"
BEGIN, END = "<!-- train:begin -->", "<!-- train:end -->"
RECIPE = """Recipe, the same for every run unless a table varies it: synthetic scenes rendered at 128×96 (indoor rooms
0.1–10 m; outdoor streets 0.5–80 m), 40 sequences × 4 frames split by sequence (35 train = 140 frames, 4 held-out
test = 16 frames); every model at a **64×96 input** (SPEED's native 192×256 and the KITTI sizes of MonoDepth and
EMTNet are far too slow on this 2-core machine shared by 8 jobs, where one run gets about a tenth of a core);
SPEED's loss; Adam (AMSGrad) with a one-cycle schedule (20 % warm-up to a peak lr of 2e-3, cosine down),
gradients clipped at norm 1; batch 8; 8 epochs of 17 steps = **136 steps**; `ori+flip`; the head's bias at the
training set's median depth; one thread. One deviation: full-width `emtnet` peaks at lr 3e-4 (at 2e-3 its
output saturates at `max_depth` within three Adam steps and the sigmoid's gradient vanishes). The outdoor
experiments (output map, RMS recipes) use the RMS `synth_outdoor` preset's loss and peak lr: SigLoss
(warm-up 20 steps), 3e-3."""
ROOMS200_RECIPE = """This table's recipe (`train_evidence.py --only rooms200_8ep`, run ids `r96_MODEL_rooms200_8ep_sSEED`): 200 indoor
rooms × 4 frames rendered at 128×96 (seed 0, `data/evidence/indoor200x4`, 9 s to render), split by room: the first
179 rooms = 716 training frames, the last 20 rooms = **80 held-out test frames** (one room between them is the
unused val split); every model at a **96×128 input**; **8 whole epochs** of 89 steps = **712 steps** of batch 8
(5696 samples, 8 passes); the final weights, validated on the test rooms every 2 epochs only to show the curve;
seeds 0 and 1 (the seed draws the initial weights, the batch order and the augmentation); everything else as the
shared recipe above (SPEED's loss, AMSGrad one-cycle to 2e-3, clip at 1, `ori+flip`, head bias at the training
median, one thread; `emtnet` at 3e-4). Why this recipe replaced the 71-room one below: there the unscaled error of
every model sat near the −30 % line and moved across it with the schedule (emtnet_s −40 % at 200 steps, −16 % at
400; fastdepth −27 % then −33 %) while the median-scaled error stayed at 0.09–0.11: the global scale learned from
71 rooms drifted on 8 test rooms. A moving average of the weights (`train.ema=0.99`) did not remove the drift
(`--only ema`, the table after this one). More rooms did: at 400 steps on 200 rooms fastdepth and emtnet_s were
still improving (−29 %, −33 %; `--only rooms200`), hence whole epochs. Runs of 2026-12-21/22, two to five at a
time on the 2 cores (load 2–5)."""
MODELS_RECIPE = """This table's recipe (`train_evidence.py --only models`, run ids `r96_MODEL_s0`): 80 indoor rooms × 6 frames
rendered at 128×96 (seed 0, `data/evidence/indoor80x6`), split by room: the first 71 rooms = 426 training
frames, the last 8 rooms = **48 held-out test frames** (one room between them is the unused val split); every
model at the render size, a **96×128 input**; 8 epochs × 25 steps = **200 steps** of batch 8 (1600 samples,
3.8 passes over the training frames), validated on the test rooms every 2 epochs; everything else as the shared recipe above (SPEED's loss, AMSGrad one-cycle to
2e-3, clip at 1, `ori+flip`, head bias at the training median, one thread; `emtnet` at 3e-4). The reference
row is the shipped `speed_synth_indoor` model (`configs/speed_synth.yaml`: 600 steps at 192×256 on 10 rooms ×
24 views; its rooms are the first 10 of this table's training rooms, none of its test rooms) evaluated on the
same 48 frames. Runs of 2026-12-17, 12:32–13:45 UTC, load average 4–9."""
CMD = """OMP_NUM_THREADS=1 nice -n 10 python benchmarks/train_evidence.py   # every experiment (finished runs are skipped), then eval
OMP_NUM_THREADS=1 nice -n 10 python benchmarks/train_evidence.py --only rasenet   # one table's runs: rooms200_8ep, rooms200,
                                  # ema, models, models400, models_first, probe, depth_map, rasenet, dspp, emtnet, rms
# two processes with the same arguments share the runs (each claims a run with a lock file)
python benchmarks/train_tables.py                                  # this section"""
MACHINE = ("Machine: AMD EPYC, 2 cores (AVX2 only: no AVX-512, VNNI, AMX or bf16), torch 2.13 CPU, **1 thread** per "
           "run, shared with the other jobs of this project (load average 10–16 during these runs, so wall times are "
           "3–10× the CPU times shown).")


def load(rid: str) -> dict | None:
    p = te.result_path(rid)
    if not p.is_file():
        return None
    rec = json.loads(p.read_text())
    return rec if rec.get("done") and "test" in rec else None


def cell(values: list[float], fmt: str = "{:.3f}") -> str:
    values = [v for v in values if v is not None and v == v]
    if not values:
        return "—"
    if len(values) == 1:
        return fmt.format(values[0])
    m = statistics.mean(values)
    half = (max(values) - min(values)) / 2
    return f"{fmt.format(m)} ± {fmt.format(half)} ({len(values)})"


def metric(recs: list[dict], key: str, where: str = "test") -> list[float]:
    return [r[where][key] for r in recs if r is not None and key in r.get(where, {})]


def seeds_of(prefix: str, seeds=(0, 1)) -> list[dict]:
    return [r for r in (load(f"{prefix}_s{s}") for s in seeds) if r is not None]


def _input(r: dict) -> str:
    """The run's model input ``H×W`` (from the last ``model.options`` override of its config)."""
    opts = [c.split("=", 1)[1] for c in r["config"] if c.startswith("model.options=")]
    h, w = json.loads(opts[-1]).get("input_size", [64, 96]) if opts else (64, 96)
    return f"{h}×{w}"


def models_table(rids: list[tuple[str, str]], reference: bool = False) -> list[str]:
    """One row per (label, run id): the test abs_rel against the constant's and the ≥ 30 % goal; with
    ``reference``, a last row for the shipped SPEED model evaluated on the same test rooms."""
    lines = ["| model | input | steps | val abs_rel during training | test abs_rel | constant | vs constant | "
             "≥ 30 % better | test δ1 | test rmse (m) | median-scaled abs_rel: model / constant | CPU s |",
             "|---|---|---:|---|---:|---:|---:|:-:|---:|---:|---:|---:|"]
    for m, rid in rids:
        r = load(rid)
        if r is None:
            lines.append(f"| {m} | — | — | not run | — | — | — | — | — | — | — | — |")
            continue
        rel, base = r["test"]["abs_rel"], r["baseline"]["metrics"]["abs_rel"]
        curve = " → ".join(f"{c['abs_rel']:.3f}" for c in r["curve"])
        aligned = (f"{r['test_median']['abs_rel']:.3f} / {r['baseline']['metrics_median']['abs_rel']:.3f}"
                   if "test_median" in r else "—")
        lines.append(f"| {m} | {_input(r)} | {r['steps']} | {curve} | "
                     f"{rel:.3f} | {base:.3f} | {100 * (rel / base - 1):+.0f} % | {'✅' if rel <= 0.7 * base else '❌'} | "
                     f"{r['test']['d1']:.3f} | {r['test']['rmse']:.3f} | {aligned} | {r['cpu_s']:.0f} |")
    ref = te.reference_path()
    if reference and ref.is_file():
        x = json.loads(ref.read_text())
        rel, base = x["test"]["abs_rel"], x["baseline"]["metrics"]["abs_rel"]
        lines.append(f"| reference: shipped `{x['model_dir'].rsplit('/', 1)[-1]}` ({x['about']}) | "
                     f"{x['input']} | {x['steps']} | — | {rel:.3f} | {base:.3f} | {100 * (rel / base - 1):+.0f} % | "
                     f"{'✅' if rel <= 0.7 * base else '❌'} | {x['test']['d1']:.3f} | {x['test']['rmse']:.3f} | "
                     f"{x['test_median']['abs_rel']:.3f} / {x['baseline']['metrics_median']['abs_rel']:.3f} | — |")
    return lines


def models_seeds_table(rows: list[tuple[str, list[str]]]) -> list[str]:
    """One row per model over its seeds' runs: test abs_rel of each seed and their mean against the constant
    (the same test frames, so one constant), the ≥ 30 % goal for the mean and for every seed."""
    lines = ["| model | input | steps | test abs_rel by seed | mean | constant | mean vs constant | ≥ 30 % better "
             "(mean / every seed) | test δ1 | median-scaled abs_rel: model / constant | CPU s per run |",
             "|---|---|---:|---|---:|---:|---:|:-:|---:|---:|---:|"]
    for m, rids in rows:
        recs = [r for r in (load(rid) for rid in rids) if r is not None]
        if not recs:
            lines.append(f"| {m} | — | — | not run | — | — | — | — | — | — | — |")
            continue
        rels = [r["test"]["abs_rel"] for r in recs]
        base = recs[0]["baseline"]["metrics"]["abs_rel"]
        mean = statistics.mean(rels)
        ok_mean, ok_all = mean <= 0.7 * base, all(v <= 0.7 * base for v in rels)
        lines.append(
            f"| {m} | {_input(recs[0])} | {recs[0]['steps']} | " + " / ".join(f"{v:.3f}" for v in rels)
            + f" ({len(rels)}) | {mean:.3f} | {base:.3f} | {100 * (mean / base - 1):+.0f} % | "
            f"{'✅' if ok_mean else '❌'} / {'✅' if ok_all else '❌'} | {cell(metric(recs, 'd1'))} | "
            f"{cell(metric(recs, 'abs_rel', 'test_median'))} / "
            f"{recs[0]['baseline']['metrics_median']['abs_rel']:.3f} | {cell([r['cpu_s'] for r in recs], '{:.0f}')} |")
    return lines


def probe_table() -> list[str]:
    """SPEED with one ingredient of the shared recipe changed at a time (the ``probe`` experiment)."""
    rows = (("speed_s0", "shared recipe (136 steps, 35 rooms × 4 frames)"),
            ("probe_speed_544steps_s0", "4× the steps (32 epochs = 544 steps)"),
            ("probe_speed_rooms200x2_s0", "179 rooms × 2 frames (200 rendered; 20 held out), 136 steps"),
            ("probe_speed_canonical_s0", "canonical camera (`canonical_focal: 72`, labels d·f_c/f), 136 steps"))
    lines = ["| SPEED, 64×96 | steps | val abs_rel during training | test abs_rel | constant | vs constant | "
             "test δ1 | median-scaled abs_rel: model / constant | CPU s |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for rid, label in rows:
        r = load(rid)
        if r is None:
            lines.append(f"| {label} | — | — | — | — | — | — | — | — |")
            continue
        rel, base = r["test"]["abs_rel"], r["baseline"]["metrics"]["abs_rel"]
        curve = " → ".join(f"{c['abs_rel']:.3f}" for c in r["curve"])
        aligned = (f"{r['test_median']['abs_rel']:.3f} / {r['baseline']['metrics_median']['abs_rel']:.3f}"
                   if "test_median" in r else "— (model not kept)")
        lines.append(f"| {label} | {r['steps']} | {curve} | {rel:.3f} | {base:.3f} | "
                     f"{100 * (rel / base - 1):+.0f} % | {r['test']['d1']:.3f} | {aligned} | {r['cpu_s']:.0f} |")
    return lines


def rasenet_table() -> list[str]:
    lines = ["| SPEED-0.5 + | δ1 | δ1-Fg | EdgeAcc | Grad-MAE | abs_rel |", "|---|---|---|---|---|---|"]
    for tag, label in (("", "base"), ("_simam", "NoEffectSimAM"), ("_seu", "SEU"), ("_simam_seu", "both")):
        recs = seeds_of(f"speed050{tag}")
        lines.append(f"| {label} | {cell(metric(recs, 'd1'))} | {cell(metric(recs, 'fg_d1'))} | "
                     f"{cell(metric(recs, 'edge_acc'))} | {cell(metric(recs, 'grad_mae'), '{:.4f}')} | "
                     f"{cell(metric(recs, 'abs_rel'))} |")
    return lines


def pair_table(rows: list[tuple[str, str]], extra: str = "") -> list[str]:
    lines = ["| model | abs_rel | δ1 | rmse (m) | EdgeAcc | CPU s per run |", "|---|---|---|---|---|---|"]
    for prefix, label in rows:
        recs = seeds_of(prefix)
        lines.append(f"| {label} | {cell(metric(recs, 'abs_rel'))} | {cell(metric(recs, 'd1'))} | "
                     f"{cell(metric(recs, 'rmse'))} | {cell(metric(recs, 'edge_acc'))} | "
                     f"{cell([r['cpu_s'] for r in recs], '{:.0f}')} |")
    return lines


def rms_table() -> list[str]:
    lines = ["| recipe (SigLoss) | abs_rel | δ1 | rmse (m) |", "|---|---|---|---|"]
    for r in te.RMS_RECIPES:
        recs = seeds_of(f"rms_{r.replace('+', '-')}")
        lines.append(f"| `{r}` | {cell(metric(recs, 'abs_rel'))} | {cell(metric(recs, 'd1'))} | "
                     f"{cell(metric(recs, 'rmse'))} |")
    base = [r["baseline"]["metrics"]["abs_rel"] for r in seeds_of("rms_ori")][:1]
    if base:
        lines.append(f"| constant (training median) | {base[0]:.3f} | — | — |")
    return lines


def map_table() -> list[str]:
    lines = ["| model | depth map | head bias starts at | test abs_rel | δ1 | seeds |", "|---|---|---|---|---|---|"]
    for m, init in (("sigmoid", "range"), ("log_sigmoid", "range"), ("log_sigmoid", "data")):
        recs = seeds_of(f"map_{m}_{init}")
        lines.append(f"| `speed_050` | `{m}` | {_init_label(m, init)} | {cell(metric(recs, 'abs_rel'))} | "
                     f"{cell(metric(recs, 'd1'))} | {len(recs)} |")
    for net in ("monodepth", "fastdepth"):
        for m, init in (("sigmoid", "range"), ("log_sigmoid", "data")):
            recs = seeds_of(f"map_{net}_{m}_{init}", seeds=(0,))
            lines.append(f"| `{net}` | `{m}` | {_init_label(m, init)} | {cell(metric(recs, 'abs_rel'))} | "
                         f"{cell(metric(recs, 'd1'))} | {len(recs)} |")
    base = [r["baseline"]["metrics"]["abs_rel"] for r in seeds_of("map_sigmoid_range")][:1]
    if base:
        lines.append(f"| constant (training median) | — | — | {base[0]:.3f} | — | — |")
    return lines


def _init_label(m: str, init: str) -> str:
    if init == "data":
        return "training median"
    return "(0.5 + 80)/2 = 40.25 m" if m == "sigmoid" else "√(0.5·80) = 6.3 m"


CPU_SPEED = ROOT / "benchmarks" / "results" / "cpu_train_speed.json"


def cpu_speed_command(r: dict | None) -> str:
    """The command that measures the table (its batch, steps and threads as recorded in the JSON)."""
    args = "" if r is None else (f" --batch {r['batch']} --steps {r['steps']} --threads {','.join(r['threads'])}")
    return f"python benchmarks/cpu_train_speed.py{args} --json benchmarks/results/cpu_train_speed.json"


def cpu_speed_table(r: dict | None) -> list[str]:
    """samples/s and ms per training step of SPEED per variant and thread count (``cpu_train_speed.py``)."""
    if r is None:
        return [f"(not measured yet: `{cpu_speed_command(None)}`)"]
    h, w = r["input"].split("x")
    native = any(k in r["cpu_capability"].upper() for k in ("BF16", "AMX"))
    bf16 = "" if native else " (no AVX-512-BF16 or AMX: bf16 matmuls are emulated)"
    lines = [f"SPEED at {h}×{w}, batch {r['batch']}, one training step = forward, SPEED's loss, backward, Adam; "
             f"median of {r['steps']} interleaved steps per variant. Machine: {r['machine']}, {r['cores']} cores, "
             f"PyTorch {r['torch']}, CPU capability `{r['cpu_capability']}`{bf16}; load average {r['load_before']:.1f} before, {r['load_after']:.1f} after.", "",
             "| threads | variant | samples/s | ms/step (wall) | ms/step (CPU, all threads) | speed vs fp32 |",
             "|---:|---|---:|---:|---:|---:|"]
    for t, vs in r["threads"].items():
        ref = vs["fp32"]["wall_ms_per_step"]
        for k, v in vs.items():
            lines.append(f"| {t} | `{k}` | {v['samples_per_s']:.2f} | {v['wall_ms_per_step']:.0f} | "
                         f"{v['cpu_ms_per_step']:.0f} | {ref / v['wall_ms_per_step']:.2f}× |")
    return lines


def section() -> str:
    speed = json.loads(CPU_SPEED.read_text()) if CPU_SPEED.is_file() else None
    parts = [
        BEGIN, "",
        "Generated by `benchmarks/train_tables.py` from `benchmarks/results/train/*.json`; regenerate with", "",
        f"```bash\n{CMD}\n```", "",
        RECIPE, "", MACHINE, "",
        "Test metrics are on the 16 frames of the 4 held-out rooms (streets) at 128×96 (the ≥ 30 % table: 80 frames "
        "of 20 rooms; the 71-room models tables: 48 frames of 8 rooms), protocol `none`, the final "
        "weights (no model selection); the constant baseline predicts the training set's median depth everywhere. "
        "Cells: mean ± half the range over the seeds (their number in brackets); median-scaled = each prediction "
        "multiplied by median(truth)/median(prediction) first (what is left once the global scale is given).", "",
        "### Every real-time model, one recipe (indoor, 200 rooms, 2 seeds): the ≥ 30 % table", "", ROOMS200_RECIPE, "",
        *models_seeds_table([(f"`{m}`", [te.rooms200_run(m, s, full=True).rid for s in (0, 1)])
                             for m in te.MODELS]), "",
        "#### A moving average of the weights on 71 rooms, 400 steps (`--only ema`: 16 epochs × 25 steps)", "",
        *models_table([(f"`{r.model}`" + (" + `train.ema=0.99`" if "ema" in r.rid else ""), r.rid)
                       for r in te.experiments()["ema"]]), "",
        "#### The two models short of −30 % at 400 steps on 71 rooms, at 400 steps on 200 rooms (`--only rooms200`)",
        "", *models_table([(f"`{r.model}`", r.rid) for r in te.experiments()["rooms200"]]), "",
        "### Every real-time model, the earlier recipe (indoor, 71 rooms, 1 seed)", "", MODELS_RECIPE, "",
        *models_table([(f"`{m}`", te.models_run(m).rid) for m in te.MODELS], reference=True), "",
        "#### The same recipe with twice the steps (8 epochs × 50 = 400 steps; `--only models400`)", "",
        *models_table([(f"`{m}`", te.models400_run(m).rid) for m in te.MODELS]), "",
        "#### First recipe (136 steps at 64×96, 35 rooms × 4 frames, 16 test frames of 4 rooms)", "",
        *models_table([(f"`{r.model}`", r.rid) for r in te.experiments()["models_first"]]), "",
        "### What the first recipe lacked for −30 %: SPEED with one ingredient changed (64×96)", "", *probe_table(), "",
        "### Output parametrization on 0.5–80 m streets (RMS recipe)", "", *map_table(), "",
        "### RASE-Net plug-ins on SPEED-0.5 (indoor)", "", *rasenet_table(), "",
        "### SPEED: DSPP vs SPP at equal training (indoor)", "",
        *pair_table([("speed", "`speed` (DSPP, depthwise-separable)"), ("speed_spp", "`speed_spp` (SPP, ordinary 3×3)")]),
        "",
        "### EMTNet beside SPEED, and MoSA vs standard self-attention at equal widths (indoor)", "",
        *pair_table([("speed", "`speed`"), ("emtnet_s", "`emtnet_s` (MoSA)"),
                     ("emtnet_sa_narrow", "`emtnet_sa` at `emtnet_s`'s widths (standard MHSA)")]), "",
        "### RMS recipes with SigLoss (outdoor, `speed_050`, equal steps)", "", *rms_table(), "",
        "### CPU training speed: bf16 autocast and channels-last", "",
        f"```bash\n{cpu_speed_command(speed)}\n```", "", *cpu_speed_table(speed), "",
        END,
    ]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true")
    args = ap.parse_args(argv)
    text = section()
    if args.print:
        print(text)
        return 0
    write_section(DOC, text, BEGIN, END)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
