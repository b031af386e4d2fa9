"""The page's panels, errors, readout, narrow layout and camera input in Debian's headless Chromium (issue 24 §5).

Against real uvicorn servers: the shipped SPEED model, and the shipped router (real ``router.decide``) with a
stand-in perception layer whose report is known, so every bar, percentage and sentence is checked against
values worked out by hand; the camera the user types is checked where it reaches the service (the request
and WebSocket URLs Playwright sees) and where the page uses it (the point cloud's focal length).
"""

from __future__ import annotations

import io
import itertools
import json
import math
import re
import sys
import types
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import cv2
import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the serve extra (fastapi) is not installed")
httpx = pytest.importorskip("httpx", reason="the serve extra (httpx) is not installed")
pytest.importorskip("playwright.sync_api", reason="playwright (serve extra) is not installed")

from browser_fixtures import (
    browser,  # noqa: F401 - the fixture
    open_page,
)

from rtdepth.data.synthetic import SequenceRenderer
from rtdepth.serve import ServeConfig, ServerThread, create_app
from rtdepth.serve.browser import chromium_path

MODELS = Path(__file__).resolve().parents[1] / "src" / "rtdepth" / "assets" / "models"
UPLOAD_LIMIT = 300_000

if chromium_path() is None:
    pytest.skip("no system Chromium: install Debian's 'chromium' (make test does so as root with apt-get) "
                "or set RTDEPTH_CHROMIUM", allow_module_level=True)

#: the stand-in assessor's report: tiny probabilities as a real softmax gives them (raw JSON showed 2.56e-32)
REPORT = {"score": 0.4, "primary": "noise", "severity": 3, "source": "stand-in",
          "probs": {"clean": 2.56e-32, "noise": 0.62, "motion_blur": 0.2, "defocus": 0.1, "low_light": 4e-4,
                    "haze": 0.07, "rain": 0.0096, "jpeg": 1e-9}}
#: what the bars must say, worked out by hand (one decimal; below 0.1 % as "<0.1 %")
QUALITY_BARS = [("clean", "<0.1 %"), ("noise", "62.0 %"), ("motion blur", "20.0 %"), ("defocus", "10.0 %"),
                ("low light", "<0.1 %"), ("haze", "7.0 %"), ("rain", "1.0 %"), ("JPEG artefacts", "<0.1 %")]
RAW_NUMBER = re.compile(r"\d(\.\d+)?[eE][-+]?\d")


def _write(path: Path, scene: str, hw: tuple[int, int], seed: int) -> Path:
    frame = SequenceRenderer(scene, 8, hw, seed=seed).frame(3)
    cv2.imwrite(str(path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("page")
    return _write(d / "room.png", "indoor", (144, 192), 11), _write(d / "street.png", "outdoor", (96, 128), 5)


@pytest.fixture(scope="module")
def server():
    app = create_app([f"speed={MODELS / 'speed_synth_indoor'}"], ServeConfig(max_upload_bytes=UPLOAD_LIMIT))
    with ServerThread(app) as url:
        yield url


@pytest.fixture(scope="module")
def router_server():
    """The shipped router (its own decide) with a perception stand-in of the documented signatures."""
    fake = types.ModuleType("rtdepth.perception")
    fake.assess = lambda img: dict(REPORT)
    fake.restore = lambda img, report=None: img
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sys.modules, "rtdepth.perception", fake)
        app = create_app([f"router={MODELS / 'router_indoor_outdoor_fast'}"], ServeConfig())
    with ServerThread(app) as url:
        yield url


def _bars(page, panel: str) -> list[tuple[str, str, bool]]:
    rows = page.locator(f"#{panel} .bar")
    return [(rows.nth(i).locator(".bar-label").inner_text(), rows.nth(i).locator(".bar-value").inner_text(),
             "chosen" in (rows.nth(i).get_attribute("class") or "")) for i in range(rows.count())]


def _fill_fraction(page, panel: str, i: int) -> float:
    row = page.locator(f"#{panel} .bar").nth(i)
    return row.locator(".bar-fill").bounding_box()["width"] / row.locator(".bar-track").bounding_box()["width"]


def _upload(page, path: Path) -> None:
    """Upload and wait for this upload's depth (the frame counter moves on, whatever the state was before)."""
    frames = int(page.locator("#depth-canvas").get_attribute("data-frames"))
    page.set_input_files("#file", str(path))
    page.wait_for_function(f"Number(document.getElementById('depth-canvas').dataset.frames) > {frames} && "
                           "document.body.dataset.state === 'done'", timeout=60_000)


def _percent(p: float) -> str:
    return "<0.1 %" if p < 0.001 else f"{100 * min(1.0, p):.1f} %"


def test_panels_are_labelled_bars_and_a_sentence(browser, router_server, images):  # noqa: F811
    with open_page(browser, router_server) as page:
        page.check("#restore")
        with page.expect_response(lambda r: "/v1/depth" in r.url) as resp_info:
            _upload(page, images[0])
        headers = resp_info.value.headers
        route = json.loads(headers["x-route"])
        # the service's raw values hold exponents: the page must not show them
        assert RAW_NUMBER.search(headers["x-quality"]) and RAW_NUMBER.search(headers["x-route"])

        assert page.locator("#quality .sentence").inner_text() == "Probably noise, severity 3 of 5 (score 0.40)"
        bars = _bars(page, "quality")
        assert [(label, value) for label, value, _ in bars] == QUALITY_BARS
        assert [label for label, _, chosen in bars if chosen] == ["noise"]
        assert _fill_fraction(page, "quality", 1) == pytest.approx(0.62, abs=0.02)
        assert _fill_fraction(page, "quality", 0) < 0.02
        assert "Restored before the depth was predicted." in page.locator("#quality").inner_text()

        assert page.locator("#route .sentence").inner_text() == \
            f"Routed to {route['expert']} at scale ×{route['scale']:.2f}"
        bars = _bars(page, "route")
        assert len(bars) == len(route["probs"]) == 3
        assert [i for i, (_, _, chosen) in enumerate(bars) if chosen] == [route["index"]]
        assert [value for _, value, _ in bars] == [_percent(p) for p in route["probs"]]
        model = httpx.get(router_server + "/v1/models").json()["models"][0]
        names = model.get("experts") or [route["expert"] if i == route["index"] else f"expert {i}" for i in range(3)]
        assert [label for label, _, _ in bars] == [str(n) for n in names]
        assert _fill_fraction(page, "route", route["index"]) == pytest.approx(max(route["probs"]), abs=0.02)

        text = page.locator("#extras").inner_text()
        assert not RAW_NUMBER.search(text) and "{" not in text and '"' not in text


def test_narrow_viewport_has_no_horizontal_overflow(browser, router_server, images):  # noqa: F811
    width = "document.documentElement.scrollWidth"
    with open_page(browser, router_server, width=420) as page:
        assert page.evaluate(width) <= 420
        _upload(page, images[0])
        assert page.evaluate(width) <= 420
        boxes = [page.locator(s).bounding_box() for s in ("#views figure:nth-child(1)", "#views figure:nth-child(2)",
                                                          "#cloud-figure", "#quality-panel", "#route-panel")]
        for upper, lower in itertools.pairwise(boxes):  # stacked, one under the other, inside the viewport
            assert lower["y"] >= upper["y"] + upper["height"] - 1
            assert upper["x"] >= 0 and upper["x"] + upper["width"] <= 420
    # a page laid out wide, then narrowed (the point cloud's canvas used to hold it at the wide width)
    with open_page(browser, router_server, width=1100) as page:
        _upload(page, images[0])
        page.set_viewport_size({"width": 420, "height": 900})
        page.wait_for_timeout(300)
        assert page.evaluate(width) <= 420


def test_failed_upload_says_why_in_the_status(page_on_server, images):
    page = page_on_server
    _upload(page, images[0])
    assert "server" in page.locator("#latency").inner_text()
    cases = [({"name": "notes.txt", "mimeType": "text/plain", "buffer": b"not an image\n"}, "415"),
             ({"name": "huge.png", "mimeType": "image/png",
               "buffer": b"\x89PNG\r\n\x1a\n" + bytes(UPLOAD_LIMIT)}, "413")]
    for upload, status in cases:
        page.set_input_files("#file", files=[upload])
        page.wait_for_selector("body[data-state=error]", timeout=30_000)
        text = page.locator("#latency").inner_text()
        assert "predicting" not in text and upload["name"] in text and status in text, text
        assert page.locator("#error").is_visible() and status in page.locator("#error").inner_text()
        page.evaluate("document.body.dataset.state = 'idle'")


def test_readout_belongs_to_the_image_on_screen(page_on_server, server, images):
    page = page_on_server
    ro = page.locator("#readout")
    with page.expect_response(lambda r: "/v1/depth" in r.url) as resp_info:
        _upload(page, images[0])
    assert ro.get_attribute("data-value") is None and "move the cursor" in ro.inner_text()
    # the real assessor's report (perception is installed here), in words; no router: no expert panel
    report = json.loads(resp_info.value.headers.get("x-quality", "null"))
    if report is None:  # an install without the perception layer's runtime: no panel at all
        assert page.locator("#quality-panel").is_hidden()
    else:
        words = page.locator("#quality .sentence").inner_text()
        assert words.startswith("Looks clean" if report["primary"] == "clean" else "Probably "), words
        assert f"(score {report['score']:.2f})" in words
        assert page.locator("#quality .bar").count() == len(report["probs"])
    assert page.locator("#route-panel").is_hidden()
    box = page.locator("#depth-canvas").bounding_box()
    page.mouse.move(box["x"] + 0.3 * box["width"], box["y"] + 0.7 * box["height"])
    first = float(ro.get_attribute("data-value"))

    # a new image under the still cursor: the readout is the new depth there, not the old value
    _upload(page, images[1])
    npy = np.load(io.BytesIO(httpx.post(server + "/v1/depth", params={"format": "npy"},
                                        content=images[1].read_bytes(), timeout=60).content))
    assert ro.get_attribute("data-x") is not None, f"readout not redone for the new image: {ro.inner_text()!r}"
    x, y = int(ro.get_attribute("data-x")), int(ro.get_attribute("data-y"))  # without moving the mouse
    assert abs(x - 0.3 * npy.shape[1]) <= 1.5 and abs(y - 0.7 * npy.shape[0]) <= 1.5
    assert float(ro.get_attribute("data-value")) == pytest.approx(float(npy[y, x]), abs=1e-5)
    assert abs(float(npy[y, x]) - first) > 1e-3  # the two images differ there: a stale value would show
    assert f"{npy[y, x]:.3f} m" in ro.inner_text()

    page.mouse.move(5, 5)  # away from the depth: back to the hint
    assert ro.get_attribute("data-value") is None and "move the cursor" in ro.inner_text()


def _query(url: str) -> dict[str, list[str]]:
    return parse_qs(urlparse(url).query)


def test_camera_reaches_the_service_and_the_point_cloud(page_on_server, images):
    page = page_on_server
    sent: list[str] = []
    page.on("request", lambda r: sent.append(r.url) if "/v1/" in r.url else None)
    w = 192  # images[0] is 192 × 144

    assert page.locator("#camera-info").inner_text() == "camera: 60° assumed"
    _upload(page, images[0])
    q = _query(sent[-1])
    assert "fov" not in q and "fx" not in q
    assert f"fx {(w / 2) / math.tan(math.radians(30)):.1f} px" in page.locator("#cloud-info").inner_text()

    page.fill("#cam-value", "70")
    page.press("#cam-value", "Enter")  # with an image shown, a new camera predicts it again
    page.wait_for_function("document.body.dataset.state === 'done' && "
                           "document.getElementById('camera-info').textContent === 'camera: 70° given'")
    q = _query(sent[-1])
    assert q["fov"] == ["70"] and "fx" not in q
    assert f"fx {(w / 2) / math.tan(math.radians(35)):.1f} px" in page.locator("#cloud-info").inner_text()

    page.select_option("#cam-kind", "fx")
    page.fill("#cam-value", "585")
    page.press("#cam-value", "Enter")
    page.wait_for_function("document.body.dataset.state === 'done' && "
                           "document.getElementById('camera-info').textContent === 'camera: fx 585 px given'")
    q = _query(sent[-1])
    assert q["fx"] == ["585"] and "fov" not in q and "/v1/depth" in sent[-1]
    assert "fx 585.0 px" in page.locator("#cloud-info").inner_text()
    with page.expect_download():
        page.click("#dl-ply")
    assert "/v1/pointcloud" in sent[-1] and _query(sent[-1])["fx"] == ["585"]

    # bad values: a message beside the field, nothing sent
    for kind, value, says in [("fx", "abc", "positive number"), ("fx", "-5", "positive number"),
                              ("fx", "0", "positive number"), ("fx", "1e999", "positive number"),
                              ("fx", "12px", "positive number"), ("fov", "200", "below 180")]:
        page.select_option("#cam-kind", kind)
        page.fill("#cam-value", value)
        msg = page.locator("#cam-msg")
        assert msg.is_visible() and says in msg.inner_text(), (value, msg.inner_text())
        assert page.locator("#cam-value").get_attribute("aria-invalid") == "true"
        n = len(sent)
        page.set_input_files("#file", str(images[1]))
        page.wait_for_selector("body[data-state=error]")
        page.wait_for_timeout(200)
        assert len(sent) == n, sent[n:]
        assert "nothing was sent" in page.locator("#latency").inner_text(), (value, sent[-3:])
        page.evaluate("document.body.dataset.state = 'idle'")
    page.fill("#cam-value", "")
    assert page.locator("#cam-msg").is_hidden()

    # the stream carries the camera as settings keys in its query string
    page.select_option("#cam-kind", "fov")
    page.fill("#cam-value", "75")
    page.press("#cam-value", "Enter")
    page.wait_for_function("document.body.dataset.state === 'done' && "
                           "document.getElementById('camera-info').textContent === 'camera: 75° given'")
    with page.expect_websocket() as ws_info:
        page.click("#webcam")
    q = _query(ws_info.value.url)
    assert q["fov"] == ["75"] and "fx" not in q and q["output"] == ["npy"]
    page.click("#webcam")


@pytest.fixture()
def page_on_server(browser, server):  # noqa: F811
    with open_page(browser, server) as pg:
        yield pg
