"""The depth service over real HTTP: a uvicorn server on 127.0.0.1 (a thread, and the CLI in a subprocess),
httpx and websockets clients; every endpoint, every kind of bad input, the bounded pool, graceful shutdown."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

httpx = pytest.importorskip("httpx", reason="the serve extra (httpx) is not installed")
pytest.importorskip("fastapi", reason="the serve extra (fastapi) is not installed")
ws_client = pytest.importorskip("websockets.sync.client", reason="websockets (uvicorn[standard]) is not installed")

from rtdepth.engine.colormap import colorize  # noqa: E402
from rtdepth.engine.inference import infer_images, load_any  # noqa: E402
from rtdepth.engine.ply import read_ply  # noqa: E402
from rtdepth.models.predict import predict_depth  # noqa: E402
from rtdepth.serve import ServeConfig, ServerThread, create_app  # noqa: E402
from rtdepth.serve.server import bind_socket  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"
LIMITS = ServeConfig(max_upload_bytes=300_000, max_pixels=400_000, max_side=1500, workers=1, queue=8)


def _encode(rgb: np.ndarray, ext: str = ".png") -> bytes:
    ok, buf = cv2.imencode(ext, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    """A smooth 150x100 test picture (not the model's native 256x192, so resizing back is exercised)."""
    y, x = np.mgrid[0:100, 0:150]
    rgb = np.stack([x * 1.6, y * 2.4, 255 - x * 1.2], -1)
    rgb[30:70, 40:90] = (200, 60, 40)
    return np.clip(rgb, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def png(image) -> bytes:
    return _encode(image)


@pytest.fixture(scope="module")
def server():
    app = create_app([f"speed={MODEL}", f"speed_b={MODEL}"], LIMITS)
    with ServerThread(app) as url:
        with httpx.Client(base_url=url, timeout=60) as client:
            yield url, client


@pytest.fixture(scope="module")
def reference(image) -> np.ndarray:
    """The depth computed in-process from the same weights (independent of the HTTP path)."""
    model = load_any(MODEL)
    x = torch.from_numpy(image).permute(2, 0, 1).float() / 255.0
    return infer_images(model, [x])[0][0].numpy()


def test_healthz_and_models(server):
    _, c = server
    h = c.get("/healthz").json()
    assert h["status"] == "ok" and h["models"] == ["speed", "speed_b"]
    assert h["pool"]["capacity"] == LIMITS.workers + LIMITS.queue
    m = c.get("/v1/models").json()
    assert m["default"] == "speed" and [x["name"] for x in m["models"]] == ["speed", "speed_b"]
    first = m["models"][0]
    assert first["kind"] == "speed" and first["input_size"] == {"height": 192, "width": 256}
    assert (first["min_depth"], first["max_depth"]) == (0.1, 10.0) and first["default"] is True
    assert m["limits"]["max_upload_bytes"] == LIMITS.max_upload_bytes
    assert set(m["capabilities"]) == {"perception", "route"}


def test_openapi_docs(server):
    _, c = server
    assert c.get("/docs").status_code == 200
    spec = c.get("/openapi.json").json()
    assert {"/v1/depth", "/v1/pointcloud", "/v1/models", "/healthz"} <= set(spec["paths"])
    body = spec["paths"]["/v1/depth"]["post"]["requestBody"]["content"]
    assert "multipart/form-data" in body and "image/png" in body


def test_depth_formats_agree_with_in_process_inference(server, png, reference):
    _, c = server
    r = c.post("/v1/depth", params={"format": "npy"}, files={"file": ("pic.png", png, "image/png")})
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
    depth = np.load(io.BytesIO(r.content))
    assert depth.dtype == np.float32 and depth.shape == (100, 150)  # the input's size, not 192x256
    np.testing.assert_allclose(depth, reference, rtol=1e-5, atol=1e-5)
    assert r.headers["x-model"] == "speed" and float(r.headers["x-inference-ms"]) > 0

    r16 = c.post("/v1/depth", params={"format": "png16"}, content=png, headers={"content-type": "image/png"})
    assert r16.status_code == 200 and r16.headers["content-type"] == "image/png"
    mm = cv2.imdecode(np.frombuffer(r16.content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and mm.shape == (100, 150)
    assert np.abs(mm.astype(np.int64) - np.round(reference.astype(np.float64) * 1000)).max() <= 1

    rc = c.post("/v1/depth", params={"format": "color", "colormap": "magma"}, content=png)
    colour = cv2.cvtColor(cv2.imdecode(np.frombuffer(rc.content, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.abs(colour.astype(int) - colorize(depth, "magma")).max() <= 1

    rj = c.post("/v1/depth", params={"format": "json"}, content=png)
    stats = rj.json()
    assert stats["depth"]["width"] == 150 and stats["depth"]["height"] == 100
    assert stats["depth"]["min"] == pytest.approx(float(depth.min()), rel=1e-5)
    assert stats["depth"]["median"] == pytest.approx(float(np.median(depth)), rel=1e-5)
    assert stats["intrinsics"]["source"] == "assumed" and stats["latency_ms"] >= stats["inference_ms"] > 0


def test_second_model_and_jpeg(server, image, reference):
    _, c = server
    r = c.post("/v1/depth", params={"format": "npy", "model": "speed_b"}, content=_encode(image, ".jpg"),
               headers={"content-type": "image/jpeg"})
    assert r.status_code == 200 and r.headers["x-model"] == "speed_b"
    depth = np.load(io.BytesIO(r.content))
    assert np.abs(depth - reference).mean() < 0.05  # JPEG changes the pixels a little


def test_intrinsics_and_pointcloud(server, png, reference, tmp_path):
    _, c = server
    rj = c.post("/v1/depth", params={"format": "json", "fx": 120, "cy": 40}, content=png).json()
    assert rj["intrinsics"]["source"] == "given"
    assert rj["intrinsics"]["K"] == [[120.0, 0.0, 74.5], [0.0, 120.0, 40.0], [0.0, 0.0, 1.0]]
    r = c.post("/v1/pointcloud", params={"fx": 120, "fy": 110, "cx": 70, "cy": 50},
               files={"file": ("p.png", png, "image/png")})
    assert r.status_code == 200 and r.headers["x-points"] == str(150 * 100) and r.headers["x-stride"] == "1"
    (tmp_path / "c.ply").write_bytes(r.content)
    xyz, rgb = read_ply(tmp_path / "c.ply")
    v, u = np.mgrid[0:100, 0:150]
    z = reference.ravel()
    np.testing.assert_allclose(xyz[:, 2], z, rtol=1e-5)
    np.testing.assert_allclose(xyz[:, 0], (u.ravel() - 70) * z / 120, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(xyz[:, 1], (v.ravel() - 50) * z / 110, rtol=1e-4, atol=1e-5)
    assert rgb is not None and rgb.shape == (15000, 3)
    capped = c.post("/v1/pointcloud", params={"max_points": 1000, "fov": 70}, content=png)
    assert capped.headers["x-stride"] == "4" and int(capped.headers["x-points"]) == 38 * 25
    assert capped.headers["x-intrinsics-source"] == "given"


def _png_header(width: int, height: int) -> bytes:
    """A PNG signature and IHDR (8-bit RGB) claiming ``width × height``, followed by a bogus IDAT."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 16))


def _truncated(data: bytes) -> bytes:
    return data[: len(data) // 2]


BAD_RAW = [
    # (id, body, content type, status, words in the message)
    ("empty", b"", "image/png", 400, "empty"),
    ("garbage", b"this is not an image" * 10, "application/octet-stream", 400, "not a decodable image"),
    ("wrong-type", None, "text/plain", 415, "not an image"),
    ("json-type", b'{"a": 1}', "application/json", 415, "not an image"),
    ("oversize", b"\x89PNG" + b"0" * 400_000, "image/png", 413, "exceed"),
]


@pytest.mark.parametrize("case", BAD_RAW, ids=[c[0] for c in BAD_RAW])
def test_bad_raw_bodies_are_4xx(server, png, case):
    _, c = server
    _, body, ctype, status, words = case
    r = c.post("/v1/depth", content=png if body is None else body, headers={"content-type": ctype})
    assert r.status_code == status, r.text
    assert words in r.json()["detail"]


def test_bad_images_are_4xx(server, image, png):
    _, c = server
    r = c.post("/v1/depth", content=_truncated(png))
    assert r.status_code == 400 and "cannot decode" in r.json()["detail"] and "upload" in r.json()["detail"]
    r = c.post("/v1/depth", content=_truncated(_encode(image, ".jpg")))
    assert r.status_code == 400 and "truncated JPEG" in r.json()["detail"]
    big = np.zeros((700, 700, 3), np.uint8)  # 490 000 pixels > 400 000, yet a tiny file
    small_file = _encode(big)
    assert len(small_file) < LIMITS.max_upload_bytes
    r = c.post("/v1/depth", content=small_file)
    assert r.status_code == 413 and "700x700" in r.json()["detail"]
    r = c.post("/v1/depth", content=_png_header(50_000, 50_000))  # a decompression bomb: 2.5 G pixels, 60 bytes
    assert r.status_code == 413 and "too large" in r.json()["detail"]
    gif = io.BytesIO()
    from PIL import Image
    Image.fromarray(image).save(gif, format="GIF")
    r = c.post("/v1/depth", content=gif.getvalue(), headers={"content-type": "application/octet-stream"})
    assert r.status_code == 415 and "GIF" in r.json()["detail"]


def test_bad_multipart_is_4xx(server, png):
    _, c = server
    r = c.post("/v1/depth", files={"image": ("a.png", png, "image/png")})
    assert r.status_code == 400 and "field 'file'" in r.json()["detail"] and "image" in r.json()["detail"]
    r = c.post("/v1/depth", files={"file": ("a.txt", b"hello", "text/plain")})
    assert r.status_code == 415 and "a.txt" in r.json()["detail"]
    r = c.post("/v1/depth", files={"file": ("a.png", b"", "image/png")})
    assert r.status_code == 400 and "empty" in r.json()["detail"]
    r = c.post("/v1/depth", files={"file": ("bad.png", b"\x89PNG\r\n\x1a\n garbage", "image/png")})
    assert r.status_code == 400 and "bad.png" in r.json()["detail"]
    r = c.post("/v1/depth", content=b"--x\r\nnot really multipart", headers={"content-type": "multipart/form-data"})
    assert r.status_code == 400 and "multipart" in r.json()["detail"]


def test_oversize_streamed_without_length_is_413(server):
    _, c = server

    def chunks():
        for _ in range(40):
            yield b"\x89PNG" + b"0" * 10_000

    r = c.post("/v1/depth", content=chunks(), headers={"content-type": "image/png"})
    assert r.status_code == 413 and "exceeds the limit" in r.json()["detail"]


@pytest.mark.parametrize("params,status,words", [
    ({"format": "tiff"}, 422, "format"),
    ({"model": "nope"}, 404, "no model named 'nope'"),
    ({"fov": 200}, 422, "fov"),
    ({"fy": 100}, 422, "need fx"),
    ({"fx": -3}, 422, "fx must be a positive number"),
    ({"fx": "nan"}, 422, "fx must be a finite number"),
    ({"cx": "inf", "fx": 500}, 422, "cx must be a finite number"),
    ({"max_points": 0}, 422, "max_points"),
])
def test_bad_parameters_are_4xx(server, png, params, status, words):
    _, c = server
    path = "/v1/pointcloud" if "max_points" in params else "/v1/depth"
    r = c.post(path, params=params, content=png)
    assert r.status_code == status, r.text
    assert words in json.dumps(r.json())


def test_websocket_stream(server, png, image, reference):
    url, _ = server
    with ws_client.connect(url.replace("http", "ws") + "/v1/stream?temporal=off", max_size=None) as ws:
        ready = json.loads(ws.recv())
        assert ready["type"] == "ready" and ready["model"] == "speed" and ready["settings"]["temporal"] == "off"
        ws.send(png)
        meta = json.loads(ws.recv())
        depth = np.load(io.BytesIO(ws.recv()))
        assert meta["type"] == "depth" and meta["frame"] == 0 and meta["latency_ms"] >= meta["inference_ms"] > 0
        assert meta["bytes"] == len(_encode_npy(depth))
        np.testing.assert_allclose(depth, reference, rtol=1e-5, atol=1e-5)
        ws.send(b"broken frame")
        err = json.loads(ws.recv())
        assert err["type"] == "error" and err["frame"] == 1 and err["status"] == 400
        ws.send(json.dumps({"temporal": "ema", "alpha": 0.5}))
        assert json.loads(ws.recv())["settings"]["temporal"] == "ema"
        ws.send(json.dumps({"temporal": "kalman"}))
        assert "temporal mode" in json.loads(ws.recv())["message"]
        ws.send(json.dumps({"colour": "red"}))
        assert "unknown key" in json.loads(ws.recv())["message"]
        darker = _encode((image * 0.8).astype(np.uint8))
        for k, frame in enumerate((png, darker)):  # the EMA of two frames lies between their raw depths
            ws.send(frame)
            meta = json.loads(ws.recv())
            out = np.load(io.BytesIO(ws.recv()))
            assert meta["frame"] == 2 + k and meta["temporal"]["mode"] == "ema"
        assert meta["temporal"]["reset_fraction"] < 1.0
    with ws_client.connect(url.replace("http", "ws") + "/v1/stream?model=nope") as ws:
        msg = json.loads(ws.recv())
        assert msg["type"] == "error" and msg["status"] == 404
        with pytest.raises(Exception):
            ws.recv()
    assert out.shape == (100, 150)
    with ws_client.connect(url.replace("http", "ws") + "/v1/stream?temporal=off&output=png16") as ws:
        json.loads(ws.recv())
        ws.send(png)
        meta = json.loads(ws.recv())
        mm = cv2.imdecode(np.frombuffer(ws.recv(), np.uint8), cv2.IMREAD_UNCHANGED)
        assert meta["bytes"] > 0 and mm.dtype == np.uint16 and mm.shape == (100, 150)
        assert np.abs(mm.astype(np.int64) - np.round(reference.astype(np.float64) * 1000)).max() <= 1
        ws.send(json.dumps({"output": "none"}))
        json.loads(ws.recv())
        ws.send(png)
        assert json.loads(ws.recv())["bytes"] == 0
        ws.send(json.dumps({"output": "exr"}))
        assert "output: must be one of npy, png16, none" in json.loads(ws.recv())["message"]


def _encode_npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def test_concurrent_clients_no_errors(server, png):
    _, c = server
    url = server[0]

    def one(_):
        with httpx.Client(base_url=url, timeout=60) as cl:
            return cl.post("/v1/depth", params={"format": "json"}, content=png).status_code

    with ThreadPoolExecutor(4) as ex:
        codes = list(ex.map(one, range(8)))
    assert codes == [200] * 8
    assert c.get("/healthz").json()["pool"]["in_flight"] == 0


class _Gated(torch.nn.Module):
    """A model that blocks inside forward until released (to hold the pool busy deterministically)."""

    input_size = (8, 8)

    def __init__(self):
        super().__init__()
        self.entered, self.release = threading.Event(), threading.Event()

    def forward(self, x):
        self.entered.set()
        assert self.release.wait(30)
        return torch.ones(x.shape[0], 1, 8, 8)


def _wait_for(cond, what: str, limit: float = 20.0) -> None:
    deadline = time.monotonic() + limit
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def test_burst_beyond_capacity_gets_503_and_queue_drains(png):
    model = _Gated()
    app = create_app([("gated", model)], ServeConfig(workers=1, queue=1))
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=30) as c, ThreadPoolExecutor(2) as ex:
        first = ex.submit(c.post, "/v1/depth", params={"format": "json"}, content=png)
        _wait_for(model.entered.is_set, "the first request to reach the model")
        second = ex.submit(c.post, "/v1/depth", params={"format": "json"}, content=png)
        _wait_for(lambda: c.get("/healthz").json()["pool"]["in_flight"] == 2, "the second request to queue")
        pool = c.get("/healthz").json()["pool"]
        assert pool["running"] == 1 and pool["waiting"] == 1
        third = c.post("/v1/depth", content=png)
        assert third.status_code == 503 and third.headers["retry-after"] == "1" and "busy" in third.json()["detail"]
        model.release.set()
        assert first.result().status_code == 200 and second.result().status_code == 200
        pool = c.get("/healthz").json()["pool"]
        assert pool["rejected"] == 1 and pool["served"] == 2 and pool["in_flight"] == 0


def test_graceful_shutdown_finishes_requests_in_flight(png):
    model = _Gated()
    app = create_app([("gated", model)], ServeConfig(workers=1, queue=1, shutdown_timeout=20))
    srv = ServerThread(app)
    url = srv.start()
    with ThreadPoolExecutor(2) as ex:
        inflight = ex.submit(httpx.post, url + "/v1/depth", params={"format": "json"}, content=png, timeout=30)
        _wait_for(model.entered.is_set, "the request to reach the model")
        stopper = ex.submit(srv.stop)
        _wait_for(lambda: srv.server.should_exit, "shutdown to begin")

        def refused() -> bool:
            try:
                httpx.get(url + "/healthz", timeout=1)
                return False
            except httpx.TransportError:
                return True

        _wait_for(refused, "the listening socket to close")
        assert not inflight.done()
        model.release.set()
        r = inflight.result()
        stopper.result()
    assert r.status_code == 200 and r.json()["depth"]["width"] == 150
    assert not srv.thread.is_alive()


def test_cli_serves_and_exits_cleanly_on_sigterm(png):
    sock = bind_socket("127.0.0.1", 0)
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "rtdepth.cli", "serve", str(MODEL), "--port", str(port),
                             "--log-level", "warning"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        url = f"http://127.0.0.1:{port}"

        def up() -> bool:
            if proc.poll() is not None:
                raise AssertionError(f"rtdepth serve exited: {proc.communicate()[1].decode()}")
            try:
                return httpx.get(url + "/healthz", timeout=1).status_code == 200
            except httpx.TransportError:
                return False

        _wait_for(up, "rtdepth serve to listen", limit=60)
        r = httpx.post(url + "/v1/depth", params={"format": "json"}, content=png, timeout=60)
        assert r.status_code == 200 and r.json()["model"] == "speed_synth_indoor"
        page = httpx.get(url + "/")
        assert page.status_code == 200 and "three.module.min.js" in page.text
        assert httpx.get(url + "/static/vendor/three/LICENSE").status_code == 200
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err.decode()
        assert "serving speed_synth_indoor on http://127.0.0.1:" in err.decode()
        assert "stopped: 1 request(s) served" in err.decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_cli_refuses_a_missing_model():
    from typer.testing import CliRunner

    from rtdepth.cli import app

    res = CliRunner().invoke(app, ["serve", "/no/such/model"])
    assert res.exit_code == 2 and "no such model folder" in res.output and "Traceback" not in res.output


def test_optional_perception_and_router_panels(png, image):
    """With panels given (stand-ins with the perception layer's documented signatures) and a router, the
    quality report, the restoration and the chosen expert come back; a service without them says so (400)."""
    import dataclasses

    from rtdepth.serve.extras import Extras

    @dataclasses.dataclass
    class Report:
        score: float
        primary: str

        def to_dict(self):
            return {"score": self.score, "primary": self.primary}

    calls = []

    def assess(img):
        calls.append(("assess", img.dtype, img.shape))
        return Report(0.25, "dark")

    def restore(img, report=None):
        calls.append(("restore", report and report.primary))
        return 255 - img

    @dataclasses.dataclass
    class Decision:
        expert: str
        index: int
        scale: float

    class Router(torch.nn.Module):
        input_size = (192, 256)

        def __init__(self):
            super().__init__()
            self.inner = load_any(MODEL)

        def forward(self, x):
            return self.inner(x)

        def decide(self, x):
            assert x.ndim == 4 and x.shape[1] == 3 and float(x.max()) <= 1.0
            return [Decision("speed", 0, 1.0)]

        def predict_decided(self, x, decisions, camera=None):
            assert decisions == [Decision("speed", 0, 1.0)]
            return torch.stack(predict_depth(self.inner, list(x), camera))

    app = create_app([("router", Router())], LIMITS, Extras(assess=assess, restore=restore))
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        caps = c.get("/v1/models").json()
        assert caps["capabilities"]["perception"] == {"assess": True, "restore": True, "reason": None}
        assert caps["models"][0]["router"] is True
        plain = c.post("/v1/depth", params={"format": "json"}, content=png).json()
        assert plain["quality"] is None and plain["route"] == {"expert": "speed", "index": 0, "scale": 1.0}
        assert calls == []  # nothing assessed unless asked
        both = c.post("/v1/depth", params={"format": "json", "assess": "true", "restore": "true"}, content=png)
        body = both.json()
        assert body["quality"] == {"score": 0.25, "primary": "dark"} and body["restored"] == "yes"
        assert calls == [("assess", np.uint8, (100, 150, 3)), ("restore", "dark")]  # one assessment, reused
        assert json.loads(both.headers["x-quality"]) == body["quality"]
        restored_depth = np.load(io.BytesIO(c.post("/v1/depth", params={"format": "npy", "restore": "true"},
                                                   content=png).content))
        model = load_any(MODEL)
        x = torch.from_numpy(255 - image).permute(2, 0, 1).float() / 255.0
        np.testing.assert_allclose(restored_depth, infer_images(model, [x])[0][0].numpy(), rtol=1e-5, atol=1e-5)

    off = create_app([f"speed={MODEL}"], LIMITS, Extras(assess=None, restore=None))
    with ServerThread(off) as url, httpx.Client(base_url=url, timeout=60) as c:
        perception = c.get("/v1/models").json()["capabilities"]["perception"]
        assert perception["assess"] is False and perception["restore"] is False and perception["reason"]
        for param, words in (("restore", "restoration is not available"), ("assess", "assessment is not available")):
            r = c.post("/v1/depth", params={param: "true"}, content=png)
            assert r.status_code == 400 and words in r.json()["detail"], r.text
        assert c.post("/v1/depth", params={"format": "json"}, content=png).status_code == 200


def test_default_panels_are_the_perception_layer():
    """Without arguments the panels are rtdepth.perception's own functions (imported directly, always there)."""
    from rtdepth import perception
    from rtdepth.serve.extras import Extras

    extras = Extras()
    assert extras._assess is perception.assess and extras._restore is perception.restore
    assert extras.capabilities()["perception"] == {"assess": True, "restore": True, "reason": None}


def test_config_and_model_arguments(tmp_path):
    from rtdepth.serve import ModelSet
    from rtdepth.serve.models import parse_model_arg

    with pytest.raises(ValueError, match="workers must be a positive integer"):
        ServeConfig(workers=0)
    with pytest.raises(ValueError, match="queue must be an integer >= 0"):
        ServeConfig(queue=-1)
    assert ServeConfig(workers=2, queue=3).capacity == 5
    assert parse_model_arg("fast=runs/a") == ("fast", "runs/a")
    assert parse_model_arg("runs/a") == (None, "runs/a")
    odd = tmp_path / "a=b"
    odd.mkdir()
    assert parse_model_arg(str(odd)) == (None, str(odd))  # an existing path with '=' is a path
    with pytest.raises(ValueError, match="two models are named 'm'"):
        ModelSet([f"m={MODEL}", f"m={MODEL}"])
    with pytest.raises(ValueError, match="model 'nope'.*no such model"):
        ModelSet([f"nope={tmp_path / 'missing'}"])
    assert ModelSet([str(MODEL)]).names() == ["speed_synth_indoor"]


@pytest.mark.slow
def test_serves_an_onnx_export(tmp_path, png, reference):
    """An ONNX file is served on ONNX Runtime (its own runtime) without spin-waiting, named by its file only."""
    pytest.importorskip("onnxruntime", reason="the onnx extra is not installed")
    from rtdepth.deploy.export import export_onnx

    onnx_path = tmp_path / "speed.onnx"
    export_onnx(load_any(MODEL), onnx_path, verify=False)
    app = create_app([str(onnx_path)], LIMITS)
    session = app.state.models.get("speed").model.session
    assert session.get_session_options().get_session_config_entry("session.intra_op.allow_spinning") == "0"
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        info = c.get("/v1/models").json()["models"][0]
        assert info["name"] == "speed" and info["source"] == "speed.onnx" and info["backend"] == "onnxruntime"
        r = c.post("/v1/depth", params={"format": "npy"}, content=png)
        assert r.status_code == 200
        np.testing.assert_allclose(np.load(io.BytesIO(r.content)), reference, rtol=1e-3, atol=1e-3)


def test_shutdown_closes_open_streams_with_1012():
    from websockets.exceptions import ConnectionClosed

    app = create_app([f"speed={MODEL}"], ServeConfig(shutdown_timeout=20))
    srv = ServerThread(app)
    url = srv.start()
    with ws_client.connect(url.replace("http", "ws") + "/v1/stream") as ws:
        assert json.loads(ws.recv())["type"] == "ready"
        stopper = threading.Thread(target=srv.stop)
        stopper.start()
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=30)
        stopper.join(30)
    assert closed.value.rcvd.code == 1012 and not srv.thread.is_alive()


def test_stalled_upload_is_cut_off_with_408(png):
    """A client that announces a body and stops sending releases its pool slot with a 408."""
    import socket

    app = create_app([f"speed={MODEL}"], ServeConfig(workers=1, queue=0, upload_timeout=0.5))
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=30) as c:
        host, port = url.removeprefix("http://").split(":")
        with socket.create_connection((host, int(port)), timeout=30) as s:
            s.sendall(b"POST /v1/depth HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
                      b"Content-Length: 5000\r\n\r\n" + png[:100])
            reply = s.recv(4096).decode("latin-1")
        assert reply.startswith("HTTP/1.1 408") and "not received within 0.5 s" in reply
        assert c.post("/v1/depth", params={"format": "json"}, content=png).status_code == 200  # slot free again


def test_rgba_and_gray_uploads_go_through_the_one_reader(server, image, tmp_path):
    """Conversions are the image reader's (rtdepth.data.io.read_rgb: RGBA over black, gray replicated): the
    service's depth of an RGBA or gray upload equals in-process inference on what read_rgb makes of the file."""
    from rtdepth.data.io import read_rgb

    _, c = server
    model = load_any(MODEL)
    rgba = np.dstack([image[..., ::-1], np.full(image.shape[:2], 200, np.uint8)])  # BGRA for OpenCV
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    for name, pixels in (("rgba", rgba), ("gray", gray)):
        path = tmp_path / f"{name}.png"
        cv2.imwrite(str(path), pixels)
        r = c.post("/v1/depth", params={"format": "npy"}, content=path.read_bytes())
        assert r.status_code == 200, r.text
        x = torch.from_numpy(read_rgb(path)).permute(2, 0, 1).float() / 255.0
        want = infer_images(model, [x])[0][0].numpy()
        np.testing.assert_allclose(np.load(io.BytesIO(r.content)), want, rtol=1e-5, atol=1e-5)


def test_version_and_no_server_paths_in_models(server, tmp_path):
    """The version is the package's; ``source`` is a shipped name or a file/folder name, never a server path."""
    import rtdepth

    _, c = server
    assert c.get("/openapi.json").json()["info"]["version"] == rtdepth.__version__
    assert c.get("/healthz").json()["version"] == rtdepth.__version__
    m = c.get("/v1/models").json()
    assert m["version"] == rtdepth.__version__
    text = json.dumps(m)
    assert str(REPO) not in text and "/work" not in text and "/src/" not in text
    assert [x["source"] for x in m["models"]] == ["shipped:speed_synth_indoor"] * 2
    from rtdepth.serve.models import public_source

    run = tmp_path / "run_7" / "model"
    run.mkdir(parents=True)
    assert public_source(run) == "run_7/model"
    assert public_source(tmp_path / "speed.onnx") == "speed.onnx"
    assert public_source("speed_synth_indoor") == "shipped:speed_synth_indoor"
    assert public_source(torch.nn.Identity()) == "Identity"


def _ws_url(url: str) -> str:
    return url.replace("http", "ws") + "/v1/stream?temporal=off&output=none"


def test_websocket_origin_check():
    """Same origin and no Origin (not a browser) are let in; a foreign page is refused with 403 before the
    handshake completes, unless it is on the allow-list."""
    from websockets.exceptions import InvalidStatus

    from rtdepth.serve.origin import origin_allowed

    app = create_app([f"speed={MODEL}"], ServeConfig(allow_origins=("http://localhost:3000/",)))
    with ServerThread(app) as url:
        host = url.removeprefix("http://")
        for origin in (None, url, f"https://{host}", "http://localhost:3000", "HTTP://LOCALHOST:3000"):
            headers = {"Origin": origin} if origin else None
            with ws_client.connect(_ws_url(url), additional_headers=headers) as ws:
                assert json.loads(ws.recv())["type"] == "ready", origin
        for origin in ("http://evil.example", "http://localhost:3001", f"http://{host}.evil.example", "null"):
            with pytest.raises(InvalidStatus) as refused:
                ws_client.connect(_ws_url(url), additional_headers={"Origin": origin})
            assert refused.value.response.status_code == 403, origin
    assert origin_allowed(None, None) and not origin_allowed("http://a:1", None)
    assert origin_allowed("http://a:1", "A:1") and not origin_allowed("ftp://a:1", "a:1")
    with pytest.raises(ValueError, match="not an origin"):
        ServeConfig(allow_origins=("localhost:3000",))


def test_rest_origin_check(png):
    """A foreign page's POST (a CORS simple request: multipart or a raw image body, no preflight) is refused
    with 403 before the body is read — nothing is predicted; the page itself, the allow-list and clients that
    send no Origin are served; reads (GET) stay open."""
    app = create_app([f"speed={MODEL}"], ServeConfig(allow_origins=("http://localhost:3000",)))
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        host = url.removeprefix("http://")
        for origin in ("http://evil.example", f"http://{host}.evil.example", "null", "http://localhost:3001"):
            for path in ("/v1/depth", "/v1/pointcloud"):
                r = c.post(path, files={"file": ("a.png", png, "image/png")}, headers={"Origin": origin})
                assert r.status_code == 403 and repr(origin) in r.json()["detail"], (origin, path, r.text)
            r = c.post("/v1/depth", content=png, headers={"Origin": origin, "content-type": "image/png"})
            assert r.status_code == 403, origin
        assert c.get("/healthz").json()["pool"]["served"] == 0  # refused before the pool
        for origin in (None, url, "http://localhost:3000", "HTTP://LOCALHOST:3000"):
            r = c.post("/v1/depth", params={"format": "json"}, content=png,
                       headers={"content-type": "image/png", **({"Origin": origin} if origin else {})})
            assert r.status_code == 200, (origin, r.text)
        assert c.get("/healthz").json()["pool"]["served"] == 4
        assert c.get("/v1/models", headers={"Origin": "http://evil.example"}).status_code == 200


def test_cli_backend_and_origin_options_are_checked():
    from typer.testing import CliRunner

    from rtdepth.cli import app

    runner = CliRunner()
    for args, words in ((["--backend", "tensorflow"], "backend must be one of"),
                        (["--allow-origin", "evil.example"], "not an origin"),
                        (["--threads", "2"], "--threads goes with --backend"),
                        (["--precision", "int8"], "precision goes with a backend")):
        res = runner.invoke(app, ["serve", str(MODEL), *args])
        assert res.exit_code == 2 and words in res.output and "Traceback" not in res.output, res.output


def test_served_on_onnxruntime_matches_torch(png, reference):
    """``backend="onnxruntime"``: the PyTorch folder is exported and run by ONNX Runtime; its depth through
    the service equals PyTorch's within 1 % (mean relative deviation), and /v1/models names the runtime."""
    pytest.importorskip("onnxruntime", reason="the onnx extra is not installed")
    app = create_app([f"speed={MODEL}"], ServeConfig(backend="onnxruntime", threads=1))
    session = app.state.models.get("speed").model.session  # intra-op threads do not spin between requests
    assert session.get_session_options().get_session_config_entry("session.intra_op.allow_spinning") == "0"
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        info = c.get("/v1/models").json()["models"][0]
        assert info["backend"] == "onnxruntime" and info["precision"] == "fp32"
        assert "onnxruntime" in info["runtime"] and info["source"] == "shipped:speed_synth_indoor"
        assert (info["min_depth"], info["max_depth"]) == (0.1, 10.0)
        r = c.post("/v1/depth", params={"format": "npy"}, content=png)
        assert r.status_code == 200, r.text
        depth = np.load(io.BytesIO(r.content))
        assert depth.shape == reference.shape
        assert float(np.mean(np.abs(depth - reference) / reference)) < 0.01
        with ws_client.connect(url.replace("http", "ws") + "/v1/stream?temporal=off") as ws:
            json.loads(ws.recv())
            ws.send(png)
            json.loads(ws.recv())
            streamed = np.load(io.BytesIO(ws.recv()))
        np.testing.assert_allclose(streamed, depth, rtol=1e-6)


ROUTER = "router_indoor_outdoor_fast"


@pytest.fixture(scope="module")
def router():
    return load_any(ROUTER)


def test_router_decides_once_and_runs_the_decision_it_reports(router, png, image):
    """A router's policy runs once per request (REST and stream), and the depth is the one of the decision the
    response reports: a spy replaces ``decide`` with a decision the policy would not make (expert ``outdoor``
    at scale 0.5), and the served depth equals ``predict_decided`` of exactly that decision in-process."""
    from rtdepth.data.camera import make_camera
    from rtdepth.route.router import RouteDecision

    forced = RouteDecision("outdoor", 1, 0.5, [0.2, 0.5, 0.3])
    assert router.decide(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0)[0] != forced
    calls = []

    def spy(x):
        calls.append(tuple(x.shape))
        return [forced]

    router.decide = spy  # an instance attribute: route()/forward() would call it too
    try:
        x = torch.from_numpy(image).permute(2, 0, 1).float()[None] / 255.0
        app = create_app([("r", router)], LIMITS)
        with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
            body = c.post("/v1/depth", params={"format": "json", "fov": 70}, content=png).json()
            assert calls == [(1, 3, 100, 150)]
            assert body["route"] == forced.to_dict() and json.loads(
                c.post("/v1/depth", content=png).headers["x-route"]) == forced.to_dict()
            assert len(calls) == 2
            r = c.post("/v1/depth", params={"format": "npy", "fov": 70}, content=png)
            assert len(calls) == 3
            want = router.predict_decided(x, [forced], make_camera(fov=70.0))[0, 0].numpy()
            np.testing.assert_allclose(np.load(io.BytesIO(r.content)), want, rtol=1e-6, atol=1e-6)
            with ws_client.connect(url.replace("http", "ws") + "/v1/stream?temporal=off", max_size=None) as ws:
                json.loads(ws.recv())
                ws.send(png)
                meta = json.loads(ws.recv())
                streamed = np.load(io.BytesIO(ws.recv()))
            assert len(calls) == 4 and meta["route"] == forced.to_dict()
            np.testing.assert_allclose(streamed, router.predict_decided(x, [forced])[0, 0].numpy(),
                                       rtol=1e-6, atol=1e-6)
    finally:
        del router.decide


def test_router_experts_get_the_service_backend_precision_and_threads(router, monkeypatch):
    """``--backend/--precision/--threads`` reach every expert of a router (converted at start-up), and
    /v1/models says what each runs on."""
    from rtdepth.serve import models as served_models

    seen = []

    def fake_runtime(model, backend, threads=None, precision=None):
        seen.append((backend, threads, precision))
        return model

    monkeypatch.setattr(served_models, "expert_runtime", fake_runtime)
    served_models.load_model(ROUTER, "openvino", "int8", 3)
    assert seen == [("openvino", 3, "int8")] * 3


def test_router_served_on_onnxruntime(router, png, image):
    """``backend="onnxruntime", threads=1`` on a router: each expert is an ONNX Runtime session with 1 thread
    and no spin-wait, /v1/models says so, and the depth is PyTorch's within 1 %."""
    pytest.importorskip("onnxruntime", reason="the onnx extra is not installed")
    app = create_app([f"r={ROUTER}"], ServeConfig(backend="onnxruntime", threads=1))
    routed = app.state.models.get("r").model
    for e in routed.expert_list:
        assert (e.model.backend, e.model.threads, e.model.precision) == ("onnxruntime", 1, "fp32"), e.name
        entry = e.model.session.get_session_options().get_session_config_entry("session.intra_op.allow_spinning")
        assert entry == "0", e.name
    with ServerThread(app) as url, httpx.Client(base_url=url, timeout=60) as c:
        info = c.get("/v1/models").json()["models"][0]
        assert info["backend"] == "onnxruntime" and info["runtime"].startswith("router: experts indoor on onnxruntime")
        assert [r["backend"] for r in info["expert_runtimes"]] == ["onnxruntime"] * 3
        body = c.post("/v1/depth", params={"format": "json"}, content=png).json()
        depth = np.load(io.BytesIO(c.post("/v1/depth", params={"format": "npy"}, content=png).content))
    x = torch.from_numpy(image).permute(2, 0, 1).float()[None] / 255.0
    (decision,) = router.decide(x)
    assert body["route"]["expert"] == decision.expert
    want = router.predict_decided(x, [decision])[0, 0].numpy()
    assert float(np.mean(np.abs(depth - want) / want)) < 0.01


_FAULTS = """
import resource, statistics, sys, torch
from concurrent.futures import ThreadPoolExecutor
from rtdepth.engine.inference import load_any
from rtdepth.serve.heap import keep_freed_memory
applied = keep_freed_memory() if sys.argv[1] == "kept" else None
torch.set_num_threads(1)
model, x = load_any(sys.argv[2]).eval(), torch.rand(1, 3, 192, 256)
def faults():
    out = []
    with torch.no_grad():
        for _ in range(11):
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            model(x)
            out.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
    return statistics.median(out[3:])  # after the heap has grown to the forward's high-water mark
print(applied, ThreadPoolExecutor(1).submit(faults).result())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt (Linux)")
def test_served_forward_reuses_freed_memory():
    """After ``keep_freed_memory`` (what ``rtdepth serve`` and ServerThread do first) a PyTorch forward on a
    worker thread touches no fresh pages: a median below 50 minor page faults per forward (glibc's defaults
    gave ~4000 here: its activations were unmapped on free and faulted in again on the next request)."""
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "OMP_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, "-c", _FAULTS, "kept", str(MODEL)], capture_output=True, text=True,
                         env=env, timeout=300)  # a fresh process: the allocator's state is the test's own
    assert res.returncode == 0, res.stderr[-2000:]
    applied, faults = res.stdout.split()
    assert applied == "True" and float(faults) < 50, res.stdout
