"""The predict contract over every path: the camera reaches a canonical-camera model on each of them.

For a canonical-camera model ``d = d_c · f_in / f_c`` with ``f_in = fx · w_in / W``: doubling the focal length
doubles the depth, and every path (``DepthModel.predict``, ``rtdepth predict --fx``, the ONNX runtime, the router
and its experts, the temporal filter, the agents' depth tool, SLAM's depth source, the service's REST and
WebSocket endpoints) must give the same depth as ``model.predict(image, fx=...)`` on the same image. The image is
120×200 while the network takes 64×96, so a focal scaled by the height instead of the width is caught.
"""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
import torch

from rtdepth.data.camera import Camera, assumed_camera, camera_from_K, focal_from_fov, make_camera
from rtdepth.data.io import read_rgb, write_rgb
from rtdepth.models import create_model, predict_depth
from rtdepth.utils import OptionError

H, W = 120, 200  # the image; the network's input is 64×96 (another aspect ratio)
F_C = 250.0


def _canonical():
    torch.manual_seed(0)
    return create_model("speed", width=0.25, input_size=(64, 96), canonical_focal=F_C).eval()


@pytest.fixture(scope="module")
def model():
    return _canonical()


@pytest.fixture(scope="module")
def rgb(tmp_path_factory):
    """A uint8 image written as PNG and read back (what every file path sees)."""
    rng = np.random.default_rng(0)
    img = (rng.random((H, W, 3)) * 255).astype(np.uint8)
    path = tmp_path_factory.mktemp("img") / "frame.png"
    write_rgb(path, img)
    return read_rgb(path), path


def _tensor(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(img).permute(2, 0, 1).float().div(255.0)


def _reference(model, img, fx):
    return model.predict(_tensor(img), fx=fx)[0, 0].numpy()


def test_the_focal_reaches_the_network_at_its_input_width(model, rgb):
    img, _ = rgb
    x = _tensor(img)
    a, b = _reference(model, img, 300.0), _reference(model, img, 600.0)
    np.testing.assert_allclose(b, 2 * a, rtol=1e-5)  # 2× the focal length → 2× the depth
    # by hand: the network sees 96 px of width, so f_in = 300 · 96 / 200 = 144 and d = d_c · 144 / 250
    with torch.no_grad():
        small = torch.nn.functional.interpolate(x[None], size=(64, 96), mode="bilinear", align_corners=False,
                                                antialias=True)  # shrinking: antialiased, as in training
        d_c = model(small)  # no focal: canonical depth
        expected = torch.nn.functional.interpolate(d_c * (300.0 * 96 / 200 / F_C), size=(H, W), mode="bilinear",
                                                   align_corners=False)[0, 0].numpy()
    np.testing.assert_allclose(a, expected, rtol=1e-5)
    # the same through predict_depth with a Camera, and with a field of view
    np.testing.assert_allclose(predict_depth(model, [x], make_camera(fx=300.0))[0][0].numpy(), a, rtol=1e-6)
    fov_cam = make_camera(fov=70.0)
    np.testing.assert_allclose(predict_depth(model, [x], fov_cam)[0][0].numpy(),
                               _reference(model, img, focal_from_fov(70.0, W)), rtol=1e-6)
    # no camera: the assumed 60° camera, stated as such
    none = predict_depth(model, [x])[0][0].numpy()
    np.testing.assert_allclose(none, _reference(model, img, focal_from_fov(60.0, W)), rtol=1e-6)
    assert assumed_camera().assumed and assumed_camera().describe()["source"] == "assumed"


def test_a_fixed_camera_model_ignores_the_camera(rgb):
    torch.manual_seed(0)
    plain = create_model("speed", width=0.25, input_size=(64, 96)).eval()
    x = _tensor(rgb[0])
    a = predict_depth(plain, [x], make_camera(fx=300.0))[0]
    b = predict_depth(plain, [x], make_camera(fx=900.0))[0]
    assert torch.equal(a, b)


def test_predict_command_equals_model_predict(model, rgb, tmp_path):
    from rtdepth.engine.predict import predict_paths

    img, path = rgb
    for fx in (300.0, 600.0):
        out = tmp_path / f"out{int(fx)}"
        res = predict_paths(model, [path], out, save=("npy",), camera=make_camera(fx=fx), progress=False)
        assert res["processed"] == 1 and res["intrinsics"]["fx"] == fx  # the camera is stated in the manifest
        np.testing.assert_allclose(np.load(out / "frame.npy"), _reference(model, img, fx), rtol=1e-5)
    # a changed focal recomputes (the camera is part of the resume key of a canonical-camera model)
    out = tmp_path / "again"
    predict_paths(model, [path], out, save=("npy",), camera=make_camera(fx=300.0), progress=False)
    res = predict_paths(model, [path], out, save=("npy",), camera=make_camera(fx=600.0), progress=False)
    assert res["processed"] == 1 and res["skipped"] == 0
    np.testing.assert_allclose(np.load(out / "frame.npy"), _reference(model, img, 600.0), rtol=1e-5)


def test_onnx_runtime_equals_model_predict(model, rgb):
    pytest.importorskip("onnxruntime")
    from rtdepth.deploy import load_runtime

    img, _ = rgb
    rt = load_runtime(model, backend="onnxruntime", threads=1)
    try:
        for fx in (300.0, 600.0):
            got = rt.predict(_tensor(img), camera=make_camera(fx=fx))[0, 0].numpy()
            np.testing.assert_allclose(got, _reference(model, img, fx), rtol=1e-3, atol=1e-4)
    finally:
        rt.close()


def _router(model):
    from rtdepth.route.experts import Expert
    from rtdepth.route.policy import PolicyNet
    from rtdepth.route.router import Router

    class Embed(torch.nn.Module):
        dim = 4

        def forward(self, x):
            return torch.zeros(x.shape[0], 4)

    torch.manual_seed(0)
    plain = create_model("speed", width=0.25, input_size=(64, 64)).eval()
    policy = PolicyNet(4, 2)  # the decisions are given below: the policy is not consulted
    router = Router([Expert("canon", "canon", model), Expert("plain", "plain", plain)], Embed(), policy,
                    input_size=(96, 128), use_scale=False).eval()
    return router


def test_router_and_agents_tool_pass_the_focal_to_canonical_experts(model, rgb):
    from rtdepth.agents.tools import run_expert
    from rtdepth.route.router import RouteDecision

    router = _router(model)
    img, _ = rgb
    x = _tensor(img)
    decision = RouteDecision("canon", 0, 1.0, [1.0, 0.0])
    for fx in (300.0, 600.0):
        cam = make_camera(fx=fx)
        # the router resizes to its own input (128 wide), the expert again to 96: the focal follows both
        want = torch.nn.functional.interpolate(x[None], size=(96, 128), mode="bilinear", align_corners=False,
                                               antialias=True)
        want = model.predict(want, fx=fx * 128 / W)[0, 0]
        want = torch.nn.functional.interpolate(want[None, None], size=(H, W), mode="bilinear",
                                               align_corners=False)[0, 0].numpy()
        got = router.predict_decided(x[None], [decision], cam)[0, 0].numpy()
        np.testing.assert_allclose(got, want, rtol=1e-5)
        np.testing.assert_allclose(run_expert(router, img, decision, cam), want, rtol=1e-5)
    a = router.predict_decided(x[None], [decision], make_camera(fx=300.0))
    b = router.predict_decided(x[None], [decision], make_camera(fx=600.0))
    torch.testing.assert_close(b, 2 * a, rtol=1e-5, atol=1e-6)
    assert router.uses_focal


def test_temporal_filter_and_slam_source_use_the_camera(model, rgb):
    from rtdepth.engine.temporal import StreamPredictor
    from rtdepth.slam.sources import load_depth_source

    img, _ = rgb
    for fx in (300.0, 600.0):
        want = _reference(model, img, fx)
        np.testing.assert_allclose(StreamPredictor(model, "off", make_camera(fx=fx)).raw(img), want, rtol=1e-5)
        src = load_depth_source(model)
        src.bind_camera(np.array([[fx, 0, W / 2], [0, fx, H / 2], [0, 0, 1]]))
        np.testing.assert_allclose(src(img, None), want, rtol=1e-5)


def test_intrinsics_are_refused_when_not_finite_or_not_positive():
    for kwargs, field in (({"fx": math.nan}, "fx"), ({"fx": math.inf}, "fx"), ({"fx": 500.0, "cx": math.nan}, "cx"),
                          ({"fov": math.inf}, "fov"), ({"fx": -1.0}, "fx"), ({"fx": 5.0, "fy": 0.0}, "fy")):
        with pytest.raises(OptionError, match=field):
            make_camera(**kwargs)
    with pytest.raises(ValueError, match="field of view"):
        focal_from_fov(math.nan, 100)
    cam = camera_from_K(np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]]))
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (500.0, 510.0, 320.0, 240.0)
    assert Camera(fx=500.0).K(10, 8)[0, 2] == pytest.approx(4.5)


@pytest.fixture(scope="module")
def client(model):
    pytest.importorskip("fastapi")
    from fastapi.testclient import TestClient

    from rtdepth.serve import ModelSet, create_app

    app = create_app(ModelSet([("canon", model)]))
    with TestClient(app) as c:
        yield c


def _png(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def test_service_rest_depth_equals_predict_and_changes_with_the_focal(client, model, rgb):
    img, _ = rgb
    for fx in (300.0, 600.0):
        r = client.post(f"/v1/depth?format=npy&fx={fx}", content=_png(img), headers={"content-type": "image/png"})
        assert r.status_code == 200, r.text
        got = np.load(io.BytesIO(r.content))
        np.testing.assert_allclose(got, _reference(model, img, fx), rtol=1e-5)
        assert r.headers["X-Intrinsics-Source"] == "given"
    r = client.post("/v1/depth?format=json", content=_png(img), headers={"content-type": "image/png"})
    assert r.json()["intrinsics"]["source"] == "assumed"
    for bad in ("fx=nan", "fx=inf", "fx=-3", "fx=500&cx=nan", "fov=inf"):
        for fmt in ("json", "npy"):
            r = client.post(f"/v1/depth?format={fmt}&{bad}", content=_png(img), headers={"content-type": "image/png"})
            assert r.status_code == 422, (bad, r.status_code, r.text)
            assert "intrinsics" in r.json()["detail"]
        r = client.post(f"/v1/pointcloud?{bad}", content=_png(img), headers={"content-type": "image/png"})
        assert r.status_code == 422, (bad, r.text)


def test_service_websocket_uses_the_camera_settings(client, model, rgb):
    img, _ = rgb
    with client.websocket_connect("/v1/stream?temporal=off&fx=600") as ws:
        ready = ws.receive_json()
        assert ready["type"] == "ready" and ready["camera"]["fx"] == 600.0
        ws.send_bytes(_png(img))
        msg = ws.receive_json()
        assert msg["type"] == "depth", msg
        got = np.load(io.BytesIO(ws.receive_bytes()))
        np.testing.assert_allclose(got, _reference(model, img, 600.0), rtol=1e-5)
        ws.send_text(json.dumps({"fx": 300}))
        assert ws.receive_json()["camera"]["fx"] == 300.0
        ws.send_bytes(_png(img))
        ws.receive_json()
        np.testing.assert_allclose(np.load(io.BytesIO(ws.receive_bytes())), _reference(model, img, 300.0), rtol=1e-5)
        ws.send_text(json.dumps({"fx": "nan"}))
        err = ws.receive_json()
        assert err["type"] == "error" and err["status"] == 422
