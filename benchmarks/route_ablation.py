"""GRPO design choices on the shipped router's training cache, measured on held-out sequences (docs/ROUTING.md).

::

    OMP_NUM_THREADS=1 rtdepth route train configs/route_indoor_outdoor.yaml    # builds runs/route_indoor_outdoor/cache.pt
    OMP_NUM_THREADS=1 python benchmarks/route_ablation.py

The cache's 300 frames are split by sequence (rendered sequences with index % 4 == 3, and 7-Scenes frames
160–239, are held out), a policy is trained with GRPO on the rest for each variant (same seed, 100 epochs), and the
greedy policy is scored on the held-out frames from the cached statistics: the mean per-frame RMSE of ŝ_a·D_a
("routed") and of D_a ("no scale"), the median |ŝ_a − s_gt,a|, and how often a is the oracle's expert. Writes
``benchmarks/results/route_ablation.json`` and the table between the ``route-ablation`` markers of ROUTING.md.

``--part cost`` sweeps the optional cost-aware ranking (``grpo.cost_weight`` λ, not in the paper) instead, with
each expert's time and the embedding's taken from ``benchmarks/results/route_table.json`` (the median times of
the Table-3 run, same machine, same process); the time per frame of a policy is estimated as embedding + policy
+ its chosen expert, averaged over the held-out frames (``route-cost`` markers, ``route_cost.json``).
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import torch

from rtdepth.route.cache import FrameCache
from rtdepth.route.config import GRPOConfig
from rtdepth.route.policy import PolicyNet
from rtdepth.route.train import frame_rewards, train_policy
from rtdepth.utils import write_bytes_atomic, write_json_atomic

VARIANTS = [
    ("Eq. 7 rollout reading (s_current = π_old), 4 inner steps", {"scale_candidate": "rollout"}),
    ("Eq. 7 rollout reading, 1 inner step", {"scale_candidate": "rollout", "inner_steps": 1}),
    ("Eq. 7 perturbed reading, σ = 0.1", {"scale_candidate": "perturbed", "scale_noise": 0.1}),
    ("Eq. 7 perturbed reading, σ = 0.05 (shipped)", {"scale_candidate": "perturbed", "scale_noise": 0.05}),
    ("… ranked by raw RMSE", {"scale_candidate": "perturbed", "scale_noise": 0.05, "rank_by": "raw"}),
    ("… ranked with the policy's own scale", {"scale_candidate": "perturbed", "scale_noise": 0.05,
                                               "rank_by": "policy_scaled"}),
    ("… + entropy bonus β = 0.01 (not in the paper)", {"scale_candidate": "perturbed", "scale_noise": 0.05,
                                                       "entropy_coef": 0.01}),
    ("… + entropy bonus β = 0.03 (not in the paper)", {"scale_candidate": "perturbed", "scale_noise": 0.05,
                                                       "entropy_coef": 0.03}),
]


def held_out(name: str) -> bool:
    m = re.search(r"_s(\d+)_f\d+$", name)
    if m:
        return int(m.group(1)) % 4 == 3
    m = re.search(r"frame-(\d+)$", name)
    return bool(m) and 160 <= int(m.group(1)) < 240


@torch.no_grad()
def score(policy: PolicyNet, c: FrameCache, cfg: GRPOConfig) -> dict[str, float]:
    logits, s = policy(c.emb.float())
    a = logits.argmax(1)[:, None]
    best = frame_rewards(c, GRPOConfig(rank_by="gt_scaled")).argmax(1)
    return {"routed_rmse": float(c.rmse_at(s.double()).gather(1, a).mean()),
            "no_scale_rmse": float(c.rmse_raw.gather(1, a).mean()),
            "scale_err": float((s.gather(1, a) - c.gt_scale.gather(1, a)).abs().median()),
            "oracle_agree": float((a[:, 0] == best).float().mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path("runs/route_indoor_outdoor/cache.pt"))
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--json", type=Path, default=Path("benchmarks/results/route_ablation.json"))
    ap.add_argument("--docs", type=Path, default=Path("docs/ROUTING.md"))
    ap.add_argument("--part", choices=("design", "cost"), default="design")
    ap.add_argument("--table", type=Path, default=Path("benchmarks/results/route_table.json"))
    args = ap.parse_args()
    if args.part == "cost":
        return cost_sweep(args)
    torch.set_num_threads(1)
    c = FrameCache.load(args.cache)
    test = [i for i, n in enumerate(c.names) if held_out(n)]
    train = [i for i, n in enumerate(c.names) if not held_out(n)]
    tr, te = c.subset(train), c.subset(test)
    rows = []
    for label, kw in VARIANTS:
        cfg = GRPOConfig(epochs=args.epochs, **kw)
        torch.manual_seed(0)
        policy = PolicyNet(c.emb.shape[1], len(c.experts), (128,))
        policy.set_normalization(tr.emb.float())
        t0 = time.perf_counter()
        train_policy(policy, tr, cfg, seed=0)
        rows.append({"variant": label, "options": kw, "time_s": time.perf_counter() - t0,
                     "train": score(policy, tr, cfg), "held_out": score(policy, te, cfg)})
        print(rows[-1])
    ex = [te.rmse_raw[:, k].mean().item() for k in range(len(c.experts))]
    oracle = te.rmse_scaled.min(1).values.mean().item()
    result = {"cache": str(args.cache), "train_frames": len(tr), "held_out_frames": len(te), "experts": c.experts,
              "single_expert_rmse": dict(zip(c.experts, ex)), "oracle_rmse": oracle, "rows": rows,
              "command": "python benchmarks/route_ablation.py"}
    write_json_atomic(args.json, result)
    lines = [f"Held-out frames: {len(te)} of {len(c)} (by sequence); single experts' RMSE "
             + ", ".join(f"`{e}` {v:.3f}" for e, v in zip(c.experts, ex)) + f"; oracle {oracle:.3f}.", "",
             "| variant | routed RMSE | no-scale RMSE | median \\|ŝ − s_gt\\| | = oracle's expert | train: median \\|ŝ − s_gt\\| |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        h, t = r["held_out"], r["train"]
        lines.append(f"| {r['variant']} | {h['routed_rmse']:.3f} | {h['no_scale_rmse']:.3f} | {h['scale_err']:.3f} | "
                     f"{h['oracle_agree']:.2f} | {t['scale_err']:.3f} |")
    md = "\n".join(lines)
    print(md)
    if args.docs.is_file():
        text = args.docs.read_text()
        text = re.sub(r"(<!-- route-ablation:begin -->\n).*?(<!-- route-ablation:end -->)",
                      lambda m: m.group(1) + md + "\n" + m.group(2), text, flags=re.S)
        write_bytes_atomic(args.docs, text.encode())


def cost_sweep(args: argparse.Namespace) -> None:
    import json

    torch.set_num_threads(1)
    c = FrameCache.load(args.cache)
    table = json.loads(args.table.read_text())
    c.costs = [float(table["time_ms"][e]) for e in c.experts]
    overhead = float(table["time_ms"]["embedding"]) + float(table["time_ms"]["policy"])
    tr = c.subset([i for i, n in enumerate(c.names) if not held_out(n)])
    te = c.subset([i for i, n in enumerate(c.names) if held_out(n)])
    rows = []
    for lam in (0.0, 0.5, 1.0, 2.0):
        cfg = GRPOConfig(epochs=args.epochs, cost_weight=lam)
        torch.manual_seed(0)
        policy = PolicyNet(c.emb.shape[1], len(c.experts), (128,))
        policy.set_normalization(tr.emb.float())
        train_policy(policy, tr, cfg, seed=0)
        with torch.no_grad():
            logits, s = policy(te.emb.float())
        a = logits.argmax(1)
        sc = score(policy, te, cfg)
        ms = overhead + sum(c.costs[int(k)] for k in a) / len(a)
        share = {e: float((a == k).float().mean()) for k, e in enumerate(c.experts)}
        rows.append({"cost_weight": lam, **sc, "time_ms": ms, "share": share})
        print(rows[-1])
    mean_ms = sum(c.costs) / len(c.costs)
    ex = [te.rmse_raw[:, k].mean().item() for k in range(len(c.experts))]
    result = {"held_out_frames": len(te), "expert_ms": dict(zip(c.experts, c.costs)), "overhead_ms": overhead,
              "mean_expert_ms": mean_ms, "single_expert_rmse": dict(zip(c.experts, ex)), "rows": rows,
              "command": "python benchmarks/route_ablation.py --part cost"}
    write_json_atomic(args.json.with_name("route_cost.json"), result)
    lines = [f"Held-out frames: {len(te)}; expert times (ms/frame, from the Table-3 run) "
             + ", ".join(f"`{e}` {t:.0f}" for e, t in zip(c.experts, c.costs))
             + f" (mean {mean_ms:.0f}); embedding + policy {overhead:.0f}. Best single expert on these frames: "
             + f"{min(ex):.3f} m.", "",
             "| λ (cost_weight) | routed RMSE | no-scale RMSE | est. time / frame [ms] | frames per expert |",
             "|---|---|---|---|---|"]
    for r in rows:
        share = ", ".join(f"`{e}` {v:.0%}" for e, v in r["share"].items())
        lines.append(f"| {r['cost_weight']:g} | {r['routed_rmse']:.3f} | {r['no_scale_rmse']:.3f} | "
                     f"{r['time_ms']:.0f} | {share} |")
    md = "\n".join(lines)
    print(md)
    if args.docs.is_file():
        text = args.docs.read_text()
        text = re.sub(r"(<!-- route-cost:begin -->\n).*?(<!-- route-cost:end -->)",
                      lambda m: m.group(1) + md + "\n" + m.group(2), text, flags=re.S)
        write_bytes_atomic(args.docs, text.encode())


if __name__ == "__main__":
    main()
