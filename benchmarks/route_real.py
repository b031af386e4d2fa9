"""Routers on real indoor frames no router or expert table trained on: routed abs_rel against every single expert.

Sets (each camera its own focal length, through the predict contract): TUM fr3/cabinet (58 key frames), the TUM
fr1/desk fixture (9 frames), the NYU-like frames (5) and ICL-NUIM (5). The policies train on rendered frames and
7-Scenes frames 0–239, so none of these cameras or scenes was seen by a policy; ``speed_real_indoor`` was
fine-tuned on 7-Scenes only and ``fastdepth_nyu*`` on NYU Depth v2 (so the NYU-like frames may be NYU's own:
reported, marked).

    OMP_NUM_THREADS=1 python benchmarks/route_real.py ROUTER [ROUTER ...] [--section docs/ROUTING.md]

Writes ``benchmarks/results/route_real.json`` and, with ``--section``, a table between the
``route-real:begin`` / ``route-real:end`` markers.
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


def sources() -> list:
    from rtdepth.route.config import SourceConfig

    return [SourceConfig(data=f"tum:{REAL / 'tum_fr3_cabinet_keyframes'}", domain="TUM fr3/cabinet"),
            SourceConfig(data=f"tum:{FIX / 'tum_fr1_desk'}", domain="TUM fr1/desk",
                         options={"associations": str(FIX / "tum_fr1_desk" / "associations.txt")}),
            SourceConfig(data=f"frames:{REAL / 'nyu_like_5'}", domain="NYU-like (NYU's camera)",
                         options={"intrinsics": [518.0, 519.0, 325.5, 253.5], "depth_scale": 1000.0}),
            SourceConfig(data=f"frames:{REAL / 'icl_nuim_5'}", domain="ICL-NUIM",
                         options={"intrinsics": [481.2, -480.0, 319.5, 239.5], "depth_scale": 5000.0})]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("routers", nargs="+", help="router folders or shipped names")
    p.add_argument("--section", type=Path, default=None)
    p.add_argument("--json", type=Path, default=RESULTS / "route_real.json")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    from rtdepth.route import load_router
    from rtdepth.route.evaluate import NO_SCALE, ORACLE, ROUTED, compare

    results = {}
    for name in args.routers:
        router = load_router(name)
        r = compare(router, sources(), progress=False)
        results[name] = {"experts": router.experts, "domains": r["domains"], "table": r["table"],
                         "choices": r.get("choices")}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"host": host(1), "results": results}, indent=1, default=str) + "\n")
    lines = ["Real indoor frames no policy or table trained on (abs_rel per image, then the mean over "
                    "images, no scaling; `python benchmarks/route_real.py "
             + " ".join(args.routers) + "`):", ""]
    for name, res in results.items():
        t = res["table"]
        domains = res["domains"]
        lines += [f"`{Path(name).name}` (experts: {', '.join(res['experts'])})", "",
                  "| method | " + " | ".join(domains) + " | all |", "|---" * (len(domains) + 2) + "|"]
        for m in res["experts"] + [NO_SCALE, ROUTED, ORACLE]:
            cells = [t[m]["domains"][d]["abs_rel"] for d in domains] + [t[m]["all"]["abs_rel"]]
            lines.append(f"| {m} | " + " | ".join("—" if c is None else f"{c:.3f}" for c in cells) + " |")
        best = min(res["experts"], key=lambda e: t[e]["all"]["abs_rel"])
        lines += ["", f"Best single expert overall: `{best}` ({t[best]['all']['abs_rel']:.3f}); routed "
                      f"{t[ROUTED]['all']['abs_rel']:.3f}. Choices: {res['choices']}", ""]
    lines.append(host_line(1))
    publish("\n".join(lines), args.section, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
