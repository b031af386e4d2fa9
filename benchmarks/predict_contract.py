"""The predict contract on real frames: the service, ``rtdepth predict`` and the router's expert give the same
metric depth for the same focal length, and the focal length matters for a canonical-camera model.

On TUM fr3/cabinet (58 key frames, fx 535.4) with ``speed_real_indoor`` it measures, side by side:

- ``predict_depth`` with the true camera (what ``rtdepth predict --fx 535.4`` runs);
- the service (a real uvicorn server on 127.0.0.1): ``POST /v1/depth?format=npy&fx=535.4``;
- the same without a camera (the assumed 60° camera, what the service computed for every request before);
- the largest relative difference between the service's and predict's depth.

    python benchmarks/predict_contract.py [--frames N] [--section docs/REAL.md]
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
import torch

from common import REPO, RESULTS, host, host_line, publish

REAL = REPO.parent / "shared" / "data" / "real"
SECTION = "predict-contract"


def _png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="speed_real_indoor")
    p.add_argument("--frames", type=int, default=None, help="first N frames only")
    p.add_argument("--section", type=Path, default=None, help="write the table into this doc")
    p.add_argument("--json", type=Path, default=RESULTS / "predict_contract.json")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    import httpx

    from rtdepth.data import load_dataset
    from rtdepth.data.camera import camera_from_K
    from rtdepth.metrics import depth_metrics
    from rtdepth.models import load_model, predict_depth
    from rtdepth.serve import ModelSet, create_app
    from rtdepth.serve.server import ServerThread

    root = REAL / "tum_fr3_cabinet_keyframes"
    if not root.is_dir():
        print(f"{root}: not found (the real frames live beside the repository in shared/)", file=sys.stderr)
        return 2
    ds = load_dataset("tum", str(root))
    n = len(ds) if args.frames is None else min(args.frames, len(ds))
    model = load_model(args.model)
    rows: dict[str, list[dict[str, float]]] = {"predict --fx": [], "service ?fx=": [], "no camera (assumed 60°)": []}
    worst = 0.0
    with ServerThread(create_app(ModelSet([(args.model, model)]))) as url, httpx.Client(base_url=url,
                                                                                     timeout=60) as client:
        for i in range(n):
            s = ds[i]
            cam = camera_from_K(s["K"])
            gt = s["depth"][0]
            d_pred = predict_depth(model, [s["image"]], cam)[0][0]
            d_none = predict_depth(model, [s["image"]])[0][0]
            rgb = (s["image"].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
            r = client.post(f"/v1/depth?format=npy&fx={cam.fx}&fy={cam.fy}&cx={cam.cx}&cy={cam.cy}",
                            content=_png(rgb), headers={"content-type": "image/png"})
            r.raise_for_status()
            d_serve = torch.from_numpy(np.load(io.BytesIO(r.content)))
            # the service decodes an 8-bit PNG of the frame: compare it with predict on the same 8-bit image
            x8 = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0
            d_pred8 = predict_depth(model, [x8], cam)[0][0]
            worst = max(worst, float(((d_serve - d_pred8).abs() / d_pred8).max()))
            for key, d in (("predict --fx", d_pred), ("service ?fx=", d_serve), ("no camera (assumed 60°)", d_none)):
                rows[key].append(depth_metrics(d, gt))
    table = {k: {m: float(np.mean([r[m] for r in v])) for m in ("abs_rel", "d1", "rmse")} for k, v in rows.items()}
    result = {"model": args.model, "set": "tum_fr3_cabinet_keyframes", "frames": n, "fx": 535.4, "table": table,
              "max_rel_diff_service_vs_predict": worst, "host": host(1)}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    lines = [f"`{args.model}` on TUM fr3/cabinet ({n} key frames, fx 535.4, every valid pixel, no scaling); "
             f"`python benchmarks/predict_contract.py` (the service is a real uvicorn server on 127.0.0.1):", "",
             "| path | abs_rel | δ1 | rmse (m) |", "|---|---|---|---|"]
    lines += [f"| {k} | {v['abs_rel']:.3f} | {v['d1']:.3f} | {v['rmse']:.3f} |" for k, v in table.items()]
    lines += ["", f"Largest per-pixel relative difference between the service's and predict's depth for the same "
                  f"8-bit image and camera: {worst:.1e}. {host_line(1)}."]
    publish("\n".join(lines), args.section, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
