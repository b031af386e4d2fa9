"""The routing table of docs/ROUTING.md (MAV-SLAM Table 3 on rtdepth's experts) and the GRPO training curves.

::

    OMP_NUM_THREADS=1 python benchmarks/route_data.py                      # the data (once)
    OMP_NUM_THREADS=1 rtdepth route train configs/route_indoor_outdoor.yaml  # the router (or use the shipped one)
    OMP_NUM_THREADS=1 python benchmarks/route_benchmark.py                 # the shipped router_indoor_outdoor

Mixed test set, none of it seen by any training (experts or policy): rendered rooms and streets (renderer seeds
9100 / 9200), degraded renders (seeds 9300 / 9400; this script family's own degradations, see route_data.py),
7-Scenes frames 300–399 (every 5th; the policy saw frames 0–239) and all 58 TUM fr3/cabinet key frames (a camera
and a scene no training saw). Writes ``benchmarks/results/route_table.json``, the tables between the
``route:begin`` / ``route:end`` markers of docs/ROUTING.md, and ``docs/route_grpo_curves.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import torch
from common import host, host_line, write_named

from rtdepth.route import load_router
from rtdepth.route.config import SourceConfig
from rtdepth.route.experts import asset_path
from rtdepth.route.evaluate import MEAN, NO_SCALE, ORACLE, ROUTED, compare
from rtdepth.utils import write_json_atomic

TUM = "/work/shared/data/real/tum_fr3_cabinet_keyframes"
TEST = [
    SourceConfig(data="folder:data/route/test/indoor", domain="indoor"),
    SourceConfig(data="folder:data/route/test/outdoor", domain="outdoor"),
    SourceConfig(data="folder:data/route/test/degraded", domain="degraded"),
    SourceConfig(data="folder:data/route/test/real", domain="real 7-Scenes"),
    SourceConfig(data=f"tum:{TUM}", domain="real TUM"),
]


def _f(x: float | None, nd: int = 3) -> str:
    return "—" if x is None else f"{x:.{nd}f}"


def tables(r: dict) -> str:
    t = r["table"]
    lines = [f"Mixed test set: {r['frames']} frames ({', '.join(r['domains'])}); metrics per image, protocol `none` "
             f"with each source's depth range, then the mean over images. Time: median ms per frame, batch 1, "
             f"{r['threads']} torch thread, {r['machine']}.", "",
             "| method | RMSE [m] | abs_rel | δ1 | time / frame [ms] |", "|---|---|---|---|---|"]
    best_single = min(r["experts"], key=lambda e: t[e]["all"]["rmse"])
    for m in r["methods"]:
        a = t[m]["all"]
        name = {ORACLE: "oracle (best expert per frame, its GT scale)", MEAN: "run all, mean"}.get(m, m)
        if m in r["experts"]:
            name = f"expert `{m}`" + (" (best single)" if m == best_single else "")
        ms = "needs GT" if t[m]["time_ms"] is None else _f(t[m]["time_ms"], 2)
        lines.append(f"| {name} | {_f(a['rmse'])} | {_f(a['abs_rel'])} | {_f(a['d1'])} | {ms} |")
    lines += ["", f"Mean single-expert time {r['mean_expert_time_ms']:.2f} ms; of the router's time, the embedding "
              f"takes {r['time_ms']['embedding']:.2f} ms and the policy MLP {r['time_ms']['policy']:.3f} ms per frame.",
              "", "RMSE [m] per domain:", "",
              "| method | " + " | ".join(r["domains"]) + " |", "|---|" + "---|" * len(r["domains"])]
    for m in r["methods"]:
        lines.append(f"| {m} | " + " | ".join(_f(t[m]["domains"][d]["rmse"]) for d in r["domains"]) + " |")
    lines += ["", "Routing choices per domain (frames; in brackets the oracle's choice):", "",
              "| domain | " + " | ".join(f"`{e}`" for e in r["experts"]) + " |", "|---|" + "---|" * len(r["experts"])]
    for d in r["domains"]:
        lines.append(f"| {d} | " + " | ".join(f"{r['choices'][d].get(e, 0)} ({r['oracle_choices'][d].get(e, 0)})"
                                            for e in r["experts"]) + " |")
    lines += ["", "Median predicted scale of the chosen expert, per domain:", "",
              "| domain / expert | frames | median scale |", "|---|---|---|"]
    for k, v in sorted(r["scales"].items()):
        lines.append(f"| {k} | {v['n']} | {v['median']:.3f} |")
    return "\n".join(lines)


def curves(log_csv: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(log_csv.open()))
    ep = [int(r["epoch"]) for r in rows]
    fig, ax = plt.subplots(1, 4, figsize=(16, 3.4))
    for a, key, title in zip(ax, ("reward", "policy_loss", "scale_loss", "agree"),
                             ("mean rank reward of sampled actions", "policy loss (Eq. 6)",
                              "scale loss (Eq. 7, mean over experts)", "greedy policy = oracle expert")):
        a.plot(ep, [float(r[key]) for r in rows])
        a.set_title(title, fontsize=10)
        a.set_xlabel("epoch")
        a.grid(alpha=0.3)
    ax[2].set_yscale("log")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--router", default="router_indoor_outdoor", help="router folder, run folder or asset name")
    ap.add_argument("--log", type=Path, default=None, help="GRPO log.csv for the curves (default: RUN/log.csv)")
    ap.add_argument("--json", type=Path, default=Path("benchmarks/results/route_table.json"))
    ap.add_argument("--docs", type=Path, default=Path("docs/ROUTING.md"))
    ap.add_argument("--png", type=Path, default=Path("docs/route_grpo_curves.png"))
    ap.add_argument("--marker", default="route", help="docs section markers: <!-- MARKER:begin/end -->")
    ap.add_argument("--domains", nargs="+", default=None, choices=[s.domain for s in TEST], metavar="DOMAIN",
                    help=f"only these test domains ({', '.join(repr(s.domain) for s in TEST)}; default all)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    sources = [s for s in TEST if Path(s.data.split(":", 1)[1]).exists()
               and (args.domains is None or s.domain in args.domains)]
    router = load_router(args.router)
    result = compare(router, sources, progress=True)
    result["machine"] = host_line(1, "shared with other jobs")
    result["host"] = host(1)
    result["router"] = str(args.router)
    result["command"] = f"python benchmarks/route_benchmark.py --router {args.router}" + (
        " --domains " + " ".join(f"'{d}'" for d in args.domains) if args.domains else "")
    write_json_atomic(args.json, result)
    md = tables(result)
    print(md)
    if args.docs.is_file():
        write_named(args.docs, args.marker, md)
    log = args.log or Path(args.router) / "log.csv"
    if not log.is_file() and asset_path(args.router) is not None:
        log = asset_path(args.router) / "log.csv"  # type: ignore[operator]
    if log.is_file():
        curves(log, args.png)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
