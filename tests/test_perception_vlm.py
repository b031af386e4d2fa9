"""The VLM assessor against a local fake OpenAI-compatible server: the real ``openai`` client over real HTTP
on 127.0.0.1; valid answers, malformed JSON, wrong fields, HTTP errors and timeouts (→ fallback, logged)."""

from __future__ import annotations

import base64
import json
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np
import pytest

from rtdepth.perception import QualityReport, assess
from rtdepth.perception.report import one_hot
from rtdepth.perception.vlm import VLMAssessor, VLMConfigError, parse_answer, VLMAnswerError


class FakeChat:
    """What the fake server answers next, and what it received."""

    def __init__(self) -> None:
        self.content: str = "{}"
        self.status = 200
        self.delay = 0.0
        self.requests: list[dict] = []


def _handler(state: FakeChat):
    class H(BaseHTTPRequestHandler):
        def log_message(self, *args):  # keep pytest output clean
            pass

        def do_POST(self):
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            state.requests.append({"path": self.path, "body": body, "auth": self.headers.get("Authorization")})
            if state.delay:
                time.sleep(state.delay)
            if state.status != 200:
                payload = json.dumps({"error": {"message": "overloaded", "type": "server_error"}}).encode()
            else:
                payload = json.dumps({
                    "id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": body["model"],
                    "choices": [{"index": 0, "finish_reason": "stop",
                                 "message": {"role": "assistant", "content": state.content}}],
                    "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}).encode()
            try:
                self.send_response(state.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)
            except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout test)
                pass
    return H


@pytest.fixture()
def server():
    state = FakeChat()
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(state))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    state.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    yield state
    httpd.shutdown()
    httpd.server_close()


class Fallback:
    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, image):
        self.calls += 1
        return QualityReport(score=0.4, probs=one_hot("noise"), primary="noise", severity=3, source="fallback")


def _image() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.random((24, 32, 3)).astype(np.float32)


def test_valid_answer_uses_env_config_and_sends_a_png_data_url(server, monkeypatch):
    monkeypatch.setenv("RTDEPTH_VLM_BASE_URL", server.url)
    monkeypatch.setenv("RTDEPTH_VLM_MODEL", "co-instruct-fake")
    monkeypatch.setenv("RTDEPTH_VLM_API_KEY", "sk-test")
    server.content = 'Sure:\n```json\n{"primary": "haze", "severity": 4, "score": 0.3, "probs": {"haze": 3, "clean": 1}}\n```'
    fb = Fallback()
    vlm = VLMAssessor(fallback=fb)
    img = _image()
    r = assess(img, vlm)
    assert (r.primary, r.severity, r.score, r.source) == ("haze", 4, 0.3, "vlm/co-instruct-fake")
    assert r.probs["haze"] == pytest.approx(0.75) and r.probs["clean"] == pytest.approx(0.25)
    assert fb.calls == 0
    req = server.requests[-1]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    assert req["body"]["model"] == "co-instruct-fake"
    parts = req["body"]["messages"][0]["content"]
    url = next(p["image_url"]["url"] for p in parts if p["type"] == "image_url")
    assert url.startswith("data:image/png;base64,")
    png = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(cv2.cvtColor(png, cv2.COLOR_BGR2RGB), np.round(img * 255).astype(np.uint8))


@pytest.mark.parametrize("content, why", [
    ("the image looks hazy to me", "not JSON"),
    ('{"primary": "fog", "severity": 2}', "'primary' must be one of"),
    ('{"primary": "noise", "severity": 9}', "must be 1..5"),
    ('{"primary": "noise", "severity": 2, "score": 1.7}', "'score' must be"),
    ('["noise", 2]', "must be a JSON object"),
    ("", "empty answer"),
])
def test_malformed_answers_fall_back_and_are_logged(server, content, why, caplog):
    server.content = content
    fb = Fallback()
    vlm = VLMAssessor(base_url=server.url, model="m", fallback=fb)
    with caplog.at_level(logging.WARNING, logger="rtdepth.perception.vlm"):
        r = vlm(_image())
    assert fb.calls == 1 and r.source == "fallback" and vlm.failures == 1
    assert why in r.details["vlm_error"]
    assert any("using the built-in assessor" in m for m in caplog.messages)


def test_timeout_and_http_error_fall_back(server):
    fb = Fallback()
    vlm = VLMAssessor(base_url=server.url, model="m", timeout=0.3, fallback=fb, retry_after=2)
    server.delay = 1.5
    t0 = time.perf_counter()
    r = vlm(_image())
    assert time.perf_counter() - t0 < 1.4  # the client gave up at the timeout, not after the answer
    assert fb.calls == 1 and "Timeout" in r.details["vlm_error"]
    # the circuit breaker: the next 2 frames do not wait for the hanging server, then it is asked again
    asked = len(server.requests)
    for left in (1, 0):
        t0 = time.perf_counter()
        r = vlm(_image())
        assert time.perf_counter() - t0 < 0.2 and len(server.requests) == asked
        assert r.details["vlm_error"].startswith("skipped") and f"after {left} frame" in r.details["vlm_error"]
    assert vlm.skipped == 2 and fb.calls == 3
    server.delay, server.status = 0.0, 503
    r = vlm(_image())
    assert fb.calls == 4 and "503" in r.details["vlm_error"] and len(server.requests) == asked + 1
    server.status, server.content = 200, '{"primary": "clean", "severity": 0, "score": 0.9}'
    assert vlm(_image()).source == "vlm/m"


def test_unreachable_server_falls_back():
    fb = Fallback()
    vlm = VLMAssessor(base_url="http://127.0.0.1:9/v1", model="m", timeout=1.0, fallback=fb)
    assert vlm(_image()).source == "fallback" and "Connection" in vlm(_image()).details["vlm_error"]


def test_missing_configuration_is_one_clear_error(monkeypatch):
    monkeypatch.delenv("RTDEPTH_VLM_BASE_URL", raising=False)
    monkeypatch.delenv("RTDEPTH_VLM_MODEL", raising=False)
    with pytest.raises(VLMConfigError, match="RTDEPTH_VLM_BASE_URL"):
        VLMAssessor()


def test_parse_answer_clean_forces_severity_zero_and_default_score():
    r = parse_answer('{"primary": "clean", "severity": 0}', "v")
    assert r.severity == 0 and r.score == 1.0 and r.probs["clean"] == 1.0
    with pytest.raises(VLMAnswerError, match="integer"):
        parse_answer('{"primary": "rain", "severity": 2.5}', "v")
