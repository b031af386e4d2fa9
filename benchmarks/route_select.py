"""Choose the recipe of the real-expert router on its training and validation caches only (no test frame).

Reads the caches of a ``rtdepth route train configs/route_real_prior.yaml`` run (``OUT/cache.pt`` and
``OUT/cache_val.pt``: the experts run once), trains GRPO policies for a few variants with the trainer's own
functions, and scores each on the validation frames: the mean abs_rel of the chosen expert's raw prediction,
each validation domain weighing the same (``route.train.domain_mean``), at every margin of the default
expert (``route.train.select_margin``). Variants: the tables with or without 7-Scenes frames 0–299 (the
frames ``speed_real_indoor`` trained on, where it looks better than on any other camera), the ranking
(``abs_rel`` or the paper's ``gt_scaled``), and an entropy bonus. Also the diagnosis of the tables: each
expert's mean raw abs_rel per training and validation domain, and the per-frame oracle's.

    OMP_NUM_THREADS=1 python benchmarks/route_select.py runs/route_real_prior [--section docs/ROUTING.md]

Writes ``benchmarks/results/route_select.json`` and, with ``--section``, the ``route-select`` section.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from common import RESULTS, host, host_line, publish

SECTION = "route-select"
SEVEN = "real 7-Scenes"
MARGINS = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0]
#: name → (drop these training domains, GRPO overrides)
VARIANTS = {
    "abs_rel ranking, all tables": ((), {}),
    "abs_rel ranking, no 7-Scenes table": ((SEVEN,), {}),
    "abs_rel ranking, all tables, entropy 0.01": ((), {"entropy_coef": 0.01}),
    "abs_rel ranking, no 7-Scenes table, entropy 0.01": ((SEVEN,), {"entropy_coef": 0.01}),
    "gt_scaled ranking (paper), all tables": ((), {"rank_by": "gt_scaled"}),
}


def table_diagnosis(cache, label: str) -> list[str]:
    rel = torch.nan_to_num(cache.abs_rel, nan=float("inf"))
    rows = []
    for dom in dict.fromkeys(cache.domains):
        idx = [i for i, d in enumerate(cache.domains) if d == dom]
        r = rel[idx]
        best = r.argmin(1)
        wins = ", ".join(f"{cache.experts[k]} {int((best == k).sum())}" for k in range(len(cache.experts))
                         if bool((best == k).any()))
        rows.append(f"| {label} | {dom} | {len(idx)} | " + " | ".join(f"{v:.3f}" for v in r.mean(0).tolist())
                    + f" | {float(r.min(1).values.mean()):.3f} | {wins} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a route train run folder (its cache.pt and cache_val.pt)")
    p.add_argument("--section", type=Path, default=None)
    p.add_argument("--json", type=Path, default=RESULTS / "route_select.json")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    from rtdepth.route.cache import FrameCache
    from rtdepth.route.config import load_route_config
    from rtdepth.route.experts import load_expert
    from rtdepth.route.policy import PolicyNet
    from rtdepth.route.train import (
        choice_abs_rel,
        default_expert_index,
        domain_mean,
        select_margin,
        train_policy,
    )

    cfg = load_route_config(args.run / "config.yaml")
    train = FrameCache.load(args.run / "cache.pt")
    val = FrameCache.load(args.run / "cache_val.pt")
    experts = train.experts
    focal = [load_expert(e.ref, e.name).uses_focal for e in cfg.experts]  # canonical-camera experts
    results = {}
    for name, (drop, over) in VARIANTS.items():
        sub = train.subset([i for i, d in enumerate(train.domains) if d not in drop])
        g = cfg.grpo.model_copy(update=over)
        torch.manual_seed(cfg.seed)
        policy = PolicyNet(int(sub.emb.shape[1]), len(experts), cfg.policy.hidden, cfg.policy.dropout)
        policy.set_normalization(sub.emb.float())
        out = train_policy(policy, sub, g, cfg.seed, val)
        policy.load_state_dict(out["best_state"])
        d = default_expert_index(sub, g)
        margin, rows = select_margin(policy, val, d, MARGINS)
        per_domain = {}
        _, a = choice_abs_rel(policy, val, d, margin)
        rel = torch.nan_to_num(val.abs_rel, nan=0.0).gather(1, a[:, None]).squeeze(1)
        for dom in dict.fromkeys(val.domains):
            idx = [i for i, x in enumerate(val.domains) if x == dom]
            per_domain[dom] = float(rel[idx].mean())
        # the scale choice on the same frames: RMSE of ŝ·D (closed form from the cached sums), balanced over domains
        with torch.no_grad():
            policy.eval()
            scales = policy(val.emb.float())[1].double()
        scale_rmse = {}
        for mode, use in (("none", [False] * len(experts)), ("without_focal", [not f for f in focal]),
                          ("all", [True] * len(experts))):
            s_used = torch.where(torch.tensor(use)[None], scales, torch.ones_like(scales))
            rm = val.rmse_at(s_used).gather(1, a[:, None]).squeeze(1)
            scale_rmse[mode] = domain_mean(rm, val.domains)
        results[name] = {"default": experts[d], "margin": margin, "margins": rows, "val": per_domain,
                         "val_rmse_by_scale": scale_rmse,
                         "val_score": min(r["val_abs_rel"] for r in rows), "best_epoch": out["best"]["epoch"],
                         "train_frames": len(sub)}
        print(name, results[name]["val_score"], margin, experts[d], flush=True)
    best = min(results, key=lambda k: results[k]["val_score"])
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"host": host(1), "run": str(args.run), "best": best, "results": results},
                                    indent=1) + "\n")
    vd = list(dict.fromkeys(val.domains))
    lines = [f"Tables of `{args.run}` (experts as they predict: mean abs_rel per domain; the oracle takes the best "
             "expert per frame; `wins`: how often each expert is that best):", "",
             "| cache | domain | frames | " + " | ".join(experts) + " | oracle | wins |",
             "|---" * (len(experts) + 5) + "|"]
    lines += table_diagnosis(train, "train") + table_diagnosis(val, "validation")
    lines += ["", "Variants (GRPO on the training cache, best epoch by validation RMSE as the trainer does; the "
              "margin of the default expert chosen on the validation frames; score = the mean over validation "
              "domains of the chosen raw prediction's abs_rel):", "",
              "| variant | default | margin | " + " | ".join(vd) + " | score | RMSE: no scale | scale without focal "
              "| scale on all |", "|---" * (len(vd) + 7) + "|"]
    for name, r in results.items():
        sr = r["val_rmse_by_scale"]
        lines.append(f"| {name}{' (chosen)' if name == best else ''} | {r['default']} | {r['margin']:g} | "
                     + " | ".join(f"{r['val'][d]:.3f}" for d in vd) + f" | {r['val_score']:.3f} | "
                     + " | ".join(f"{sr[m]:.3f}" for m in ("none", "without_focal", "all")) + " |")
    lines += ["", "The RMSE columns [m]: the chosen experts on the validation frames with the predicted scale applied "
              "to no expert, to the experts without a focal input, or to all (mean over validation domains)."]
    lines += ["", f"`python benchmarks/route_select.py {args.run}`; {host_line(1)}"]
    publish("\n".join(lines), args.section, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
