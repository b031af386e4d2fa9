"""The page in a real browser: Debian's headless Chromium driven by Playwright against a real uvicorn server.

Pixel checks are made on screenshots (what the user sees), not only on the DOM: the depth canvas must match
the service's own colour PNG of the same image, the point-cloud canvas must show points and change when
orbited, the readout must equal the depth at the pixel under the cursor. Skips, with the reason, only where
no Chromium is installed (``make test`` installs Debian's package when it can).
"""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the serve extra (fastapi) is not installed")
httpx = pytest.importorskip("httpx", reason="the serve extra (httpx) is not installed")
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (serve extra) is not installed")

from browser_fixtures import (
    browser,  # noqa: F401 - the fixture
    open_page,
)
from browser_fixtures import inside as _inside
from browser_fixtures import shot as _shot

from rtdepth.data.synthetic import SequenceRenderer
from rtdepth.serve import ServeConfig, ServerThread, create_app
from rtdepth.serve.browser import chromium_path

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"

if chromium_path() is None:
    pytest.skip("no system Chromium: install Debian's 'chromium' (make test does so as root with apt-get) "
                "or set RTDEPTH_CHROMIUM", allow_module_level=True)


@pytest.fixture(scope="module")
def image_file(tmp_path_factory) -> Path:
    frame = SequenceRenderer("indoor", 8, (144, 192), seed=11).frame(3)
    path = tmp_path_factory.mktemp("page") / "room.png"
    cv2.imwrite(str(path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="module")
def server():
    app = create_app([f"speed={MODEL}", f"speed_copy={MODEL}"], ServeConfig(max_upload_bytes=2_000_000))
    with ServerThread(app) as url:
        yield url


@pytest.fixture()
def page(browser, server):  # noqa: F811 - the imported fixture
    with open_page(browser, server) as pg:
        yield pg


def test_upload_renders_depth_colour_bar_readout_and_point_cloud(page, server, image_file):
    assert page.locator("#model option").all_inner_texts()[0].startswith("speed (speed, 256×192)")
    assert page.locator("#model option").count() == 2
    blank_cloud = _inside(_shot(page.locator("#cloud")))
    page.set_input_files("#file", str(image_file))
    page.wait_for_selector("body[data-state=done]", timeout=60_000)
    assert page.locator("#error").is_hidden()

    # the depth canvas, as rendered, is the service's own colour map of the same image
    body = image_file.read_bytes()
    colour = httpx.post(server + "/v1/depth", params={"format": "color"}, content=body, timeout=60)
    want = cv2.cvtColor(cv2.imdecode(np.frombuffer(colour.content, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    seen = _shot(page.locator("#depth-canvas"))
    seen = cv2.resize(seen, (want.shape[1], want.shape[0]), interpolation=cv2.INTER_AREA)
    inner = (slice(3, -3), slice(3, -3))
    assert np.abs(seen[inner].astype(int) - want[inner]).mean() < 10
    assert seen.std() > 20  # not a flat picture

    # the colour bar shows the map, its labels the depth range in metres
    bar = _shot(page.locator("#colorbar"))
    assert np.abs(np.diff(bar[bar.shape[0] // 2].astype(int), axis=0)).sum() > 500
    assert "m near" in page.locator("#cb-near").inner_text() and "far" in page.locator("#cb-far").inner_text()

    # the readout is the depth of the pixel under the cursor
    npy = np.load(io.BytesIO(httpx.post(server + "/v1/depth", params={"format": "npy"}, content=body,
                                        timeout=60).content))
    box = page.locator("#depth-canvas").bounding_box()
    page.mouse.move(box["x"] + 0.3 * box["width"], box["y"] + 0.7 * box["height"])
    ro = page.locator("#readout")
    x, y = int(ro.get_attribute("data-x")), int(ro.get_attribute("data-y"))
    assert abs(x - 0.3 * npy.shape[1]) <= 1.5 and abs(y - 0.7 * npy.shape[0]) <= 1.5
    assert float(ro.get_attribute("data-value")) == pytest.approx(float(npy[y, x]), abs=1e-5)
    assert f"{npy[y, x]:.3f} m" in ro.inner_text()

    # the point cloud is drawn (WebGL) and orbiting changes the view
    assert int(page.locator("#cloud").get_attribute("data-points")) == npy.size
    cloud = _inside(_shot(page.locator("#cloud")))
    background = np.array([11, 12, 15])
    lit = np.abs(cloud.astype(int) - background).sum(-1) > 40
    assert lit.mean() > 0.03 and np.abs(blank_cloud.astype(int) - background).sum(-1).max() < 40
    cb = page.locator("#cloud").bounding_box()
    page.mouse.move(cb["x"] + cb["width"] / 2, cb["y"] + cb["height"] / 2)
    page.mouse.down()
    page.mouse.move(cb["x"] + cb["width"] / 2 + 150, cb["y"] + cb["height"] / 2 + 40, steps=8)
    page.mouse.up()
    page.wait_for_timeout(300)
    orbited = _inside(_shot(page.locator("#cloud")))
    assert np.abs(orbited.astype(int) - cloud).sum(-1).astype(bool).mean() > 0.02
    assert "server" in page.locator("#latency").inner_text() and "ms" in page.locator("#latency").inner_text()


def test_corrupt_file_shows_an_error(page):
    page.set_input_files("#file", files=[{"name": "broken.png", "mimeType": "image/png",
                                          "buffer": b"\x89PNG\r\n\x1a\n" + b"\x00" * 64}])
    page.wait_for_selector("body[data-state=error]", timeout=30_000)
    err = page.locator("#error")
    assert err.is_visible()
    text = err.inner_text()
    assert "broken.png" in text and "400" in text
    # the message is visible on screen: the error box is painted in its colour
    box = _shot(err)
    assert (np.abs(box.astype(int) - np.array([255, 107, 107])).sum(-1) < 60).mean() > 0.01


def test_webcam_streams_over_websocket(page):
    page.click("#webcam")
    page.wait_for_function("Number(document.getElementById('depth-canvas').dataset.stream || 0) >= 3",
                           timeout=60_000)
    assert page.locator("#error").is_hidden()
    assert "fps" in page.locator("#latency").inner_text()
    assert page.locator("#temporal-panel").is_visible() and "reset_fraction" in page.locator("#temporal-state").inner_text()
    seen = _shot(page.locator("#depth-canvas"))
    assert seen.std() > 5
    page.click("#webcam")
    assert page.locator("#webcam").inner_text() == "start webcam"


def test_video_file_streams_with_temporal_filter(page, tmp_path):
    """A dropped video file plays in a loop and streams over the WebSocket like the webcam."""
    path = tmp_path / "walk.webm"
    frames = SequenceRenderer("indoor", 20, (96, 128), seed=4)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"VP80"), 10, (128, 96))
    if not vw.isOpened():
        pytest.skip("this OpenCV build cannot write VP8 WebM")
    for i in range(20):
        vw.write(cv2.cvtColor(frames.frame(i).rgb, cv2.COLOR_RGB2BGR))
    vw.release()
    page.select_option("#temporal", "ema")
    page.set_input_files("#file", str(path))
    page.wait_for_function("Number(document.getElementById('depth-canvas').dataset.stream || 0) >= 3",
                           timeout=60_000)
    assert page.locator("#error").is_hidden()
    assert page.locator("#webcam").inner_text() == "stop video"
    assert '"mode": "ema"' in page.locator("#temporal-state").inner_text()
    assert page.locator("#image-info").inner_text() == "128×96"
    page.click("#webcam")


def test_api_docs_render_offline(page, server):
    """/docs is Swagger UI from the package's own copy: it renders with no network (the browser has none)."""
    page.goto(server + "/docs")
    page.locator(".opblock-summary-path").first.wait_for(timeout=30_000)
    paths = page.locator(".opblock-summary-path").all_inner_texts()
    assert {"/healthz", "/v1/models", "/v1/depth", "/v1/pointcloud"} <= set(paths)
    html = page.content()
    assert "cdn.jsdelivr" not in html and "/static/vendor/swagger-ui/swagger-ui-bundle.js" in html
