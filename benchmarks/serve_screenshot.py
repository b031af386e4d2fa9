"""Screenshot of the page (docs/serve.png): the shipped model and router served, a synthetic indoor frame
uploaded to the router, depth, colour bar, cursor readout, point cloud and the quality and expert panels
rendered in headless Chromium.

    python benchmarks/serve_screenshot.py [--out docs/serve.png]
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

import cv2

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "src" / "rtdepth" / "assets" / "models"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "serve.png")
    ap.add_argument("--frame", type=int, default=12, help="frame of the synthetic sequence to upload")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    from rtdepth.data.synthetic import SequenceRenderer
    from rtdepth.serve import ServeConfig, ServerThread, create_app
    from rtdepth.serve.browser import launch

    frame = SequenceRenderer("indoor", 24, (384, 512), seed=7).frame(args.frame)
    with tempfile.TemporaryDirectory() as tmp:
        image = Path(tmp) / "indoor.png"
        cv2.imwrite(str(image), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        app = create_app([f"speed_synth_indoor={MODELS / 'speed_synth_indoor'}",
                          f"router_indoor_outdoor_fast={MODELS / 'router_indoor_outdoor_fast'}"], ServeConfig())
        with ServerThread(app) as url, sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": 1280, "height": 980})
            page.goto(url)
            page.wait_for_selector("body[data-state=idle]")
            page.select_option("#model", "router_indoor_outdoor_fast")
            page.set_input_files("#file", str(image))
            page.wait_for_selector("body[data-state=done]", timeout=60_000)
            box = page.locator("#depth-canvas").bounding_box()
            page.mouse.move(box["x"] + box["width"] * 0.6, box["y"] + box["height"] * 0.55)
            page.mouse.move(page.locator("#cloud").bounding_box()["x"] + 400, 800)
            page.mouse.down()
            page.mouse.move(page.locator("#cloud").bounding_box()["x"] + 460, 780, steps=5)
            page.mouse.up()
            page.mouse.move(box["x"] + box["width"] * 0.6, box["y"] + box["height"] * 0.55)
            page.wait_for_timeout(300)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            png = page.screenshot(full_page=True)
            from PIL import Image
            Image.open(io.BytesIO(png)).save(args.out, optimize=True)  # lossless, smaller
            browser.close()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
