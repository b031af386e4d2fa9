"""``engine/inference.py``: the one model loader (formats by entry point, run folders, registrations) and the model
identity of predict's resume keys, checked by value (a changed identity makes every earlier output stale)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from torch import nn

from rtdepth.engine import inference
from rtdepth.engine.inference import load_any, model_identity, register_folder_loader, register_loader


class Tiny(nn.Module):
    """A module with hand-set weights, so that its identity is a fixed value."""

    input_size = (2, 3)

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, 1, 1)
        with torch.no_grad():
            self.conv.weight.copy_(torch.arange(3.0).view(1, 3, 1, 1))
            self.conv.bias.fill_(0.5)
        self.model_name, self.model_config = "tiny", {"width": 1}

    def forward(self, x):
        return self.conv(x)


def test_model_identity_is_stable_and_changes_with_what_predicts():
    a = model_identity(Tiny())
    assert a == model_identity(Tiny()) and a.startswith("torch:") and len(a) == len("torch:") + 32
    assert a == GOLDEN_TORCH  # the identity of a fixed module does not change between releases
    b = Tiny()
    with torch.no_grad():
        b.conv.bias.fill_(0.25)
    c = Tiny()
    c.model_config = {"width": 2}
    d = Tiny().double()
    e = Tiny()
    e.model_name = "other"
    ids = {a, model_identity(b), model_identity(c), model_identity(d), model_identity(e)}
    assert len(ids) == 5  # weights, config, dtype and registered name each change it


class Wrapper:
    """A runtime that wraps a module (as the torch backend's runtime does)."""

    input_size = (2, 3)

    def __init__(self, name: str, precision: str) -> None:
        self.model, self.name, self.precision = Tiny(), name, precision

    def __call__(self, x):
        return self.model(x)


class Files:
    """A runtime that loaded files (as the ONNX Runtime and OpenVINO runtimes do)."""

    input_size = (2, 3)

    def __init__(self, paths: list[Path], name: str = "onnxruntime/cpu", precision: str = "fp32") -> None:
        self.paths, self.name, self.precision = paths, name, precision

    def files(self):
        return self.paths

    def __call__(self, x):
        return x[:, :1]


def test_identity_of_runtimes_by_mode_and_by_files(tmp_path):
    w = model_identity(Wrapper("torch/eager", "fp32"))
    assert w == f"Wrapper:Wrapper|torch/eager|fp32:{GOLDEN_TORCH}"
    assert model_identity(Wrapper("torch/jit", "fp32")) != w and model_identity(Wrapper("torch/eager", "bf16")) != w
    f = tmp_path / "m.onnx"
    f.write_bytes(b"abc")
    os.utime(f, ns=(1_700_000_000_000_000_000, 1_700_000_000_000_000_000))
    one = model_identity(Files([f]))
    assert one.startswith("Files:") and one == model_identity(Files([f]))
    assert model_identity(Files([f], name="openvino/CPU")) != one
    assert model_identity(Files([f], precision="int8")) != one
    f.write_bytes(b"abcd")
    os.utime(f, ns=(1_700_000_000_000_000_000, 1_700_000_000_000_000_000))
    assert model_identity(Files([f])) != one  # the size changed
    os.utime(f, ns=(1_700_000_000_000_000_001, 1_700_000_000_000_000_001))
    assert model_identity(Files([f])) not in (one, None)
    assert model_identity(Files([])) is None and model_identity(object()) is None


def test_an_identity_the_model_declares_is_used():
    class Declared(Tiny):
        identity = "mine:1"

    class Method(Tiny):
        def identity(self):
            return "mine:2"

    class Empty(Tiny):
        identity = ""

    assert model_identity(Declared()) == "mine:1" and model_identity(Method()) == "mine:2"
    assert model_identity(Empty()).startswith("torch:")  # an empty declared identity: the weights' digest


def test_registrations_check_their_names(tmp_path):
    with pytest.raises(ValueError, match=r"^suffix must start with '\.', got 'onnx'$"):
        register_loader("onnx", lambda p: None)
    for bad in ("", "a/b", "a\\b"):
        with pytest.raises(ValueError, match=r"^marker must be a plain file name, got "):
            register_folder_loader(bad, lambda p: None)
    seen: list[Path] = []
    register_folder_loader("marker.txt", lambda p: seen.append(p) or Tiny())
    try:
        run = tmp_path / "run"
        (run / "model").mkdir(parents=True)
        (run / "model" / "marker.txt").write_text("x")
        assert isinstance(load_any(run), Tiny) and seen == [run / "model"]  # a run folder's model/
        (tmp_path / "m2").mkdir()
        (tmp_path / "m2" / "marker.txt").write_text("x")
        load_any(tmp_path / "m2")
        assert seen[-1] == tmp_path / "m2"
    finally:
        inference._FOLDER_LOADERS.pop("marker.txt")
    register_loader(".fmt", lambda p: seen.append(p) or "loaded")
    try:
        (tmp_path / "x.FMT").write_text("x")
        assert load_any(tmp_path / "x.FMT") == "loaded" and seen[-1] == tmp_path / "x.FMT"
    finally:
        inference._LOADERS.pop(".fmt")


def test_load_any_errors_and_objects(tmp_path):
    (tmp_path / "w.xyz").write_text("x")
    with pytest.raises(ValueError, match=r"w\.xyz: cannot load a model from a \.xyz file \(model folders are "
                                         r"supported; file formats: .*\.json, \.onnx, \.xml"):
        load_any(tmp_path / "w.xyz")
    (tmp_path / "noext").write_text("x")
    with pytest.raises(ValueError, match=r"cannot load a model from a suffix-less file"):
        load_any(tmp_path / "noext")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"neither a model folder \(config\.json \+ weights\) nor a run"):
        load_any(tmp_path / "empty")
    rt = Files([])
    assert load_any(rt) is rt  # an already-built runtime: as it is
    m = Tiny().train()
    out = load_any(m, device="cpu")
    assert out is m and not m.training
    with pytest.raises(TypeError, match=r"^load_any: expected a model, a runtime .* got function$"):
        load_any(lambda x: x)  # callable without input_size: not a runtime, not a path either


def test_formats_come_from_the_entry_points(tmp_path):
    """No registration by import: router folders and ONNX files open through the pyproject entry points."""
    from importlib.metadata import entry_points

    names = {ep.name for ep in entry_points(group=inference.FORMAT_GROUP)}
    assert {".onnx", ".xml", ".json", "artifact.json", "router.json"} <= names
    saved = dict(inference._LOADERS), dict(inference._FOLDER_LOADERS), inference._PLUGINS_READ
    try:
        inference._LOADERS.clear()
        inference._FOLDER_LOADERS.clear()
        inference._PLUGINS_READ = False
        router = load_any("router_indoor_outdoor_fast")
        assert type(router).__name__ == "Router" and inference._PLUGINS_READ
        assert ".onnx" in inference._LOADERS and "router.json" in inference._FOLDER_LOADERS
        assert ".ONNX" not in inference._LOADERS
        n = len(inference._LOADERS)
        inference._read_plugins()  # once only
        assert len(inference._LOADERS) == n
    finally:
        inference._LOADERS.clear()
        inference._LOADERS.update(saved[0])
        inference._FOLDER_LOADERS.clear()
        inference._FOLDER_LOADERS.update(saved[1])
        inference._PLUGINS_READ = saved[2]


GOLDEN_TORCH = "torch:e59e5c412b9af4f546d385b9fe4b4c03"  # model_identity(Tiny()), fixed


def test_identity_of_a_config_with_values_json_does_not_know(tmp_path):
    m = Tiny()
    m.model_config = {"root": tmp_path, "size": (2, 3)}  # a Path: written through str()
    n = Tiny()
    n.model_config = {"root": str(tmp_path), "size": [2, 3]}
    assert model_identity(m) == model_identity(n)


def test_infer_images_takes_cameras_or_focal_lengths():
    from rtdepth.data.camera import make_camera
    from rtdepth.engine.inference import infer_images

    img = torch.rand(3, 4, 6)
    with pytest.raises(ValueError, match=r"^infer_images: give cameras or fx, not both$"):
        infer_images(Tiny(), [img], fx=[5.0], cameras=[make_camera(fx=5.0)])
    with pytest.raises(ValueError, match=r"^infer_images: 2 focal length\(s\) for 1 image\(s\)$"):
        infer_images(Tiny(), [img], fx=[5.0, 6.0])
