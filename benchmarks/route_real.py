"""Routers on real indoor frames no router table trained on: routed abs_rel against every single expert, the
per-frame oracles and a flat depth.

Test sets (each camera with its own focal length, through the predict contract): the TUM fr1/desk fixture
(9 frames), the NYU-like frames (5), ICL-NUIM (5; a photoreal render) and 7-Scenes frames 320–399 (every 5th, 16;
``speed_real_indoor`` trained on frames 0–299 of this scene and chose its epoch on 320–399, so that expert is
favoured here: reported, and left out of the "unseen cameras" pool). No router table holds any of them: the
tables are rendered frames, TUM fr3/cabinet and 7-Scenes frames 0–299 (``configs/route_real_prior.yaml``) or
7-Scenes frames 0–239 (the older routers). The NYU frame of ``../shared/fixtures/real/nyu`` has no reader
layout (colour and depth file names differ) and is not used.

    OMP_NUM_THREADS=1 python benchmarks/route_real.py ROUTER [ROUTER ...] [--section docs/ROUTING.md]

Methods per set: each expert as it predicts, ``routed, no scale`` (the chosen expert's raw depth), ``routed``
(what the router returns: the scale only where the router applies one), ``oracle`` (per frame the expert
best after its ground-truth scale, with that scale), ``oracle, abs_rel`` (per frame the expert with the lowest
raw abs_rel, as predicted) and ``flat at median`` (every pixel at the frame's ground-truth median). The last
two need the ground truth. Goal (issue 27 §4): routed abs_rel ≤ the best single expert's, over all test frames
and over the unseen cameras alone. Writes ``benchmarks/results/route_real.json`` and, with ``--section``, the
table between the ``route-real:begin`` / ``route-real:end`` markers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from common import REPO, RESULTS, host, host_line, publish

REAL = REPO.parent / "shared" / "data" / "real"
FIX = REPO.parent / "shared" / "fixtures" / "real"
SECTION = "route-real"
SEVEN = "7-Scenes 320–399"
UNSEEN = "unseen cameras"
ALL = "all"


def sources() -> list:
    from rtdepth.route.config import SourceConfig

    return [SourceConfig(data=f"tum:{FIX / 'tum_fr1_desk'}", domain="TUM fr1/desk",
                         options={"associations": str(FIX / "tum_fr1_desk" / "associations.txt")}),
            SourceConfig(data=f"frames:{REAL / 'nyu_like_5'}", domain="NYU-like",
                         options={"intrinsics": [518.0, 519.0, 325.5, 253.5], "depth_scale": 1000.0}),
            SourceConfig(data=f"frames:{REAL / 'icl_nuim_5'}", domain="ICL-NUIM",
                         options={"intrinsics": [481.2, -480.0, 319.5, 239.5], "depth_scale": 5000.0}),
            SourceConfig(data=f"7scenes:{REAL / '7scenes_400'}", split=":320:400", every=5, domain=SEVEN,
                         options={"register": True})]


def pooled(t: dict, method: str, domains: list[str]) -> float:
    """The mean abs_rel over the frames of ``domains`` (per-image means weighted by frame counts)."""
    rows = [t[method]["domains"][d] for d in domains]
    return sum(r["abs_rel"] * r["frames"] for r in rows) / sum(r["frames"] for r in rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("routers", nargs="+", help="router folders or shipped names")
    p.add_argument("--section", type=Path, default=None)
    p.add_argument("--json", type=Path, default=RESULTS / "route_real.json")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    from rtdepth.route import load_router
    from rtdepth.route.evaluate import FLAT, NO_SCALE, ORACLE, ORACLE_ABS_REL, ROUTED, compare

    results = {}
    for name in args.routers:
        router = load_router(name)
        r = compare(router, sources(), progress=False)
        domains = r["domains"]
        groups = {ALL: domains, UNSEEN: [d for d in domains if d != SEVEN]}
        methods = router.experts + [NO_SCALE, ROUTED, ORACLE, ORACLE_ABS_REL, FLAT]
        pools = {g: {m: pooled(r["table"], m, ds) for m in methods} for g, ds in groups.items()}
        best = {g: min(router.experts, key=lambda e: pools[g][e]) for g in groups}
        results[name] = {"experts": router.experts, "domains": domains, "table": r["table"], "pools": pools,
                         "best_single": best, "choices": r.get("choices"),
                         "goal_met": all(pools[g][ROUTED] <= pools[g][best[g]] for g in groups),
                         "default_expert": router.default_expert, "margin": router.margin,
                         "scale_experts": router.scale_experts}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"host": host(1), "results": results}, indent=1, default=str) + "\n")
    lines = ["Real indoor frames no router table trained on (abs_rel per image, then the mean over images, no "
             "scaling; `python benchmarks/route_real.py " + " ".join(args.routers) + "`). "
             f"`{UNSEEN}` pools every set but {SEVEN} (the scene `speed_real_indoor` trained on).", ""]
    for name, res in results.items():
        t, domains, pools = res["table"], res["domains"], res["pools"]
        extra = (f"; default `{res['default_expert']}`, margin {res['margin']:g}" if res["default_expert"] else "")
        se = res["scale_experts"]
        extra += "" if se is None else (f"; scale on {', '.join(se)}" if se else "; no scale")
        lines += [f"`{Path(name).name}` (experts: {', '.join(res['experts'])}{extra})", "",
                  "| method | " + " | ".join(f"{d} ({t[ROUTED]['domains'][d]['frames']})" for d in domains)
                  + f" | {UNSEEN} | {ALL} |", "|---" * (len(domains) + 3) + "|"]
        for m in res["experts"] + [NO_SCALE, ROUTED, ORACLE, ORACLE_ABS_REL, FLAT]:
            cells = [t[m]["domains"][d]["abs_rel"] for d in domains] + [pools[UNSEEN][m], pools[ALL][m]]
            lines.append(f"| {m} | " + " | ".join("—" if c is None else f"{c:.3f}" for c in cells) + " |")
        b = res["best_single"]
        lines += ["", f"Best single expert: `{b[ALL]}` over all ({pools[ALL][b[ALL]]:.3f}; routed "
                      f"{pools[ALL][ROUTED]:.3f}), `{b[UNSEEN]}` over the unseen cameras "
                      f"({pools[UNSEEN][b[UNSEEN]]:.3f}; routed {pools[UNSEEN][ROUTED]:.3f}): goal "
                      f"{'met' if res['goal_met'] else 'not met'}. Choices: "
                  + "; ".join(f"{d}: " + ", ".join(f"{e} {n}" for e, n in sorted(c.items()))
                              for d, c in (res["choices"] or {}).items()), ""]
    lines.append(host_line(1))
    publish("\n".join(lines), args.section, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
