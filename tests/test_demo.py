"""The main job (`make demo`): fresh synthetic test set, shipped model vs constant baseline, pictures."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rtdepth.data.io import read_rgb
from rtdepth.engine.baseline import ConstantDepth
from rtdepth.engine.demo import run_demo, shipped_model_path
from rtdepth.engine.visualize import comparison_panel, error_map


def test_constant_depth_predicts_its_value_and_checks_input():
    out = ConstantDepth(2.5, input_size=(8, 12))(torch.rand(2, 3, 8, 12))
    assert out.shape == (2, 1, 8, 12) and torch.all(out == 2.5)
    with pytest.raises(ValueError, match="positive"):
        ConstantDepth(0.0)
    with pytest.raises(ValueError, match=r"\[B,3,H,W\]"):
        ConstantDepth(1.0)(torch.rand(3, 8, 12))


def test_comparison_panel_layout_and_error_map():
    gt = np.full((6, 5), 2.0, np.float32)
    gt[0, 0] = 0.0                                  # invalid ground truth
    pred = gt.copy()
    pred[5, 4] = 3.0                                # 50 % error at one pixel
    rgb = np.zeros((6, 5, 3), np.uint8)
    panel = comparison_panel(rgb, gt, pred)
    assert panel.shape == (6, 20, 3) and panel.dtype == np.uint8
    err = error_map(pred, gt)
    assert tuple(err[0, 0]) == (20, 20, 80)         # invalid drawn dark blue
    assert err[5, 4].sum() > err[3, 3].sum()        # the wrong pixel is brighter than an exact one
    with pytest.raises(ValueError, match="shapes differ"):
        comparison_panel(rgb, gt, pred[:, :4])


@pytest.mark.skipif(shipped_model_path("indoor") is None, reason="no shipped model in this checkout")
def test_demo_writes_metrics_and_pictures_and_the_model_beats_the_baseline(tmp_path):
    res = run_demo(tmp_path, progress=False)   # the defaults: what `make demo` shows (2 x 4 frames)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["samples"] == res["samples"] == 8
    pictures = sorted((tmp_path / "pictures").glob("*.png"))
    assert len(pictures) == 8
    assert read_rgb(pictures[0]).shape == (192, 4 * 256, 3)
    model, base = res["model"]["metrics"], res["baseline"]["metrics"]
    assert res["baseline"]["value_source"] == "median depth of the training set"
    assert model["abs_rel"] < base["abs_rel"] and model["silog"] < base["silog"]
