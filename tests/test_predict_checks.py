"""The predict contract's input checks and helpers (``models/predict.py``), message by message: what a caller
who gets the shapes wrong reads, and the small helpers every path shares."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from rtdepth.data.camera import make_camera
from rtdepth.models.predict import (check_tta, model_device, native_size, predict_batch, predict_depth,
                                    resize_depth, uses_focal)


class Const(nn.Module):
    """Depth = 2 m everywhere, at the input's size; records the focal it was called with and its mode."""

    input_size = (8, 12)

    def __init__(self, out_channels: int = 1, batch_extra: int = 0, canonical: float | None = None):
        super().__init__()
        self.w = nn.Parameter(torch.ones(()))
        self.out_channels, self.batch_extra, self.canonical_focal = out_channels, batch_extra, canonical
        self.calls: list[tuple[object, bool]] = []

    def forward(self, x, focal=None):
        self.calls.append((None if focal is None else focal.clone(), self.training))
        return torch.full((x.shape[0] + self.batch_extra, self.out_channels, *x.shape[-2:]), 2.0) * self.w


def test_bad_images_and_cameras_are_named():
    m = Const()
    with pytest.raises(ValueError, match=r"^image must be \[B,3,H,W\] or \[3,H,W\] RGB, got shape \(2, 4, 5, 6\)$"):
        predict_depth(m, torch.rand(2, 4, 5, 6))
    with pytest.raises(ValueError, match=r"^image must be \[B,3,H,W\] or \[3,H,W\] RGB, got shape \(1, 5, 6\)$"):
        predict_depth(m, torch.rand(1, 5, 6))
    for bad, got in ((torch.rand(4, 5, 6), r"\(4, 5, 6\)"), (torch.rand(3, 5), r"\(3, 5\)"), ("x", "str")):
        with pytest.raises(ValueError, match=rf"^image 1 of the batch must be a \[3,H,W\] tensor, got {got}$"):
            predict_depth(m, [torch.rand(3, 5, 6), bad])
    with pytest.raises(ValueError, match=r"^predict_depth: 1 camera\(s\) for 2 image\(s\)$"):
        predict_depth(m, torch.rand(2, 3, 5, 6), [make_camera(fx=5.0)])
    with pytest.raises(TypeError, match=r"^camera 0 must be a rtdepth.data.camera.Camera or None, got float$"):
        predict_depth(m, torch.rand(1, 3, 5, 6), [5.0])
    with pytest.raises(TypeError, match=r"^image must be a torch.Tensor, got list$"):
        predict_batch(m, [torch.rand(3, 5, 6)])
    assert predict_depth(m, []) == []


def test_model_output_must_be_one_depth_channel_per_image():
    for bad in (Const(out_channels=2), Const(batch_extra=1)):
        with pytest.raises(ValueError, match=r"^model output must be \[B,1,h,w\] with B=1, got \(\d, \d, 8, 12\)$"):
            predict_depth(bad, torch.rand(1, 3, 5, 6))


def test_eval_mode_is_restored_and_the_focal_is_passed_only_to_focal_models():
    m = Const().train()
    out = predict_batch(m, torch.rand(2, 3, 16, 24), make_camera(fx=30.0))
    assert out.shape == (2, 1, 16, 24) and m.training  # restored after
    assert m.calls[-1] == (None, False)  # ran in eval mode, without a focal: a fixed-camera model
    c = Const(canonical=10.0).eval()
    predict_batch(c, torch.rand(1, 3, 16, 24), make_camera(fx=30.0))
    focal, training = c.calls[-1]
    assert not training and torch.allclose(focal, torch.tensor([30.0 * 12 / 24]))
    assert uses_focal(c) and not uses_focal(m)
    flag = type("R", (), {"uses_focal": True})()
    assert uses_focal(flag) and not uses_focal(object())


def test_flip_tta_and_native_size_without_resize_reach_the_model():
    c = Const(canonical=10.0).eval()
    predict_batch(c, torch.rand(1, 3, 16, 24), make_camera(fx=30.0), tta="flip")
    assert len(c.calls) == 2  # the image and its mirror
    predict_batch(c, torch.rand(1, 3, 16, 24), make_camera(fx=30.0), resize=False)
    assert torch.allclose(c.calls[-1][0], torch.tensor([30.0]))  # at the image's own size the focal is fx
    assert check_tta("none") is None and check_tta(None) is None and check_tta("flip") == "flip"
    with pytest.raises(ValueError, match=r"^tta must be 'none' or 'flip', got 'NONE'$"):
        check_tta("NONE")


def test_native_size_and_device_helpers():
    assert native_size(Const()) == (8, 12)
    with pytest.raises(ValueError, match=r"^Module: model declares no input_size \(H, W\)$"):
        native_size(nn.Module())
    bad = nn.Module()
    bad.input_size = (8,)
    with pytest.raises(ValueError, match=r"^Module: model declares no input_size"):
        native_size(bad)
    assert model_device(nn.ReLU()) == torch.device("cpu")  # no parameters, no buffers
    assert model_device(nn.BatchNorm2d(2)) == torch.device("cpu") and model_device(object()) == torch.device("cpu")


def test_resize_depth_checks_its_arguments():
    d = torch.rand(1, 1, 4, 6)
    assert resize_depth(d, (4, 6)) is d  # already at the size: the very tensor
    assert resize_depth(d, (8, 12)).shape == (1, 1, 8, 12)
    with pytest.raises(ValueError, match=r"^resize_depth: depth must be a \[B,C,h,w\] tensor, got \(4, 6\)$"):
        resize_depth(torch.rand(4, 6), (4, 6))
    with pytest.raises(ValueError, match=r"^resize_depth: depth must be a \[B,C,h,w\] tensor, got list$"):
        resize_depth([1.0], (4, 6))
    for size in ((0, 6), (1.5, 6), (4,), (4, 6, 1), "ab", None):
        with pytest.raises(ValueError, match=r"^resize_depth: size \(H, W\) must be 2 integers >= 1, got "):
            resize_depth(d, size)
    assert resize_depth(d, (1, 1)).shape == (1, 1, 1, 1) and resize_depth(d, (4.0, 6.0)) is d
