"""Horizontal-flip test-time augmentation (``infer_images(..., tta="flip")``, ``evaluate``, ``predict``,
``rtdepth eval/predict --tta flip``): exact identities on a model that is not mirror-symmetric."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.io import write_rgb
from rtdepth.data.sample import make_sample
from rtdepth.engine.evaluate import evaluate
from rtdepth.engine.inference import infer_images
from rtdepth.engine.predict import OptionError, predict_paths
from rtdepth.models import create_model
from test_engine_support import tiny_model  # noqa: F401  (fixture)

HW = (8, 12)


class Skewed(nn.Module):
    """A depth model that is not mirror-equivariant (random 3×3 kernel, a left-to-right ramp), optionally
    with a canonical camera; records the focal lengths it was given."""

    def __init__(self, canonical: float | None = None) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.input_size = HW
        self.canonical_focal = canonical
        self.conv = nn.Conv2d(3, 1, 3, padding=1)
        self.register_buffer("ramp", torch.linspace(0.0, 1.0, HW[1]).view(1, 1, 1, -1))
        self.focals: list[torch.Tensor] = []

    def forward(self, x: torch.Tensor, focal: torch.Tensor | None = None) -> torch.Tensor:
        d = torch.exp(self.conv(x) + self.ramp)
        if focal is not None:
            self.focals.append(focal.clone())
            d = d * focal.view(-1, 1, 1, 1) / self.canonical_focal
        return d


def _image(seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).random((3, *HW), dtype=np.float32))


def test_flip_tta_is_exact_for_a_symmetric_input_and_mirror_equivariant():
    m = Skewed().eval()
    x = _image()
    sym = 0.5 * (x + x.flip(-1))  # exactly mirror-symmetric up to the order of the addition
    sym = torch.where(torch.arange(HW[1]) < HW[1] // 2, sym, sym.flip(-1))
    assert torch.equal(sym, sym.flip(-1))
    plain = infer_images(m, [sym])[0]
    tta = infer_images(m, [sym], tta="flip")[0]
    # for a symmetric input the TTA output is the mean of the prediction and its mirror: exactly symmetric
    assert torch.equal(tta, tta.flip(-1))
    torch.testing.assert_close(tta, 0.5 * (plain + plain.flip(-1)), rtol=0, atol=0)
    assert not torch.allclose(plain, plain.flip(-1))  # the model itself is not symmetric (the test can fail)
    # any input: TTA of the mirrored image is the mirrored TTA, bit for bit
    a = infer_images(m, [x.flip(-1)], tta="flip")[0]
    b = infer_images(m, [x], tta="flip")[0].flip(-1)
    assert torch.equal(a, b)
    assert not torch.allclose(infer_images(m, [x])[0], infer_images(m, [x], tta="flip")[0])
    assert torch.equal(infer_images(m, [x], tta="none")[0], infer_images(m, [x])[0])


def test_flip_tta_passes_each_images_focal_to_both_passes():
    m = Skewed(canonical=10.0).eval()
    x = [_image(1), _image(2)]
    infer_images(m, x, fx=[20.0, 40.0], tta="flip")
    assert len(m.focals) == 2 and all(torch.equal(f, torch.tensor([20.0, 40.0])) for f in m.focals)


def test_bad_tta_values_are_refused(tmp_path):
    m = Skewed().eval()
    with pytest.raises(ValueError, match="tta must be 'none' or 'flip'"):
        infer_images(m, [_image()], tta="rotate")
    with pytest.raises(OptionError, match="tta must be none or flip"):
        predict_paths(m, [tmp_path], tmp_path / "out", tta="hflip", progress=False)


def test_evaluate_and_predict_with_tta(tmp_path, tiny_model):
    m = Skewed().eval()
    rng = np.random.default_rng(0)
    ds = [make_sample((rng.random((*HW, 3)) * 255).astype(np.uint8), rng.uniform(1, 3, HW).astype(np.float32),
                      {"dataset": "t", "name": f"s{i}", "min_depth": 0.1, "max_depth": 10.0}) for i in range(2)]
    plain = evaluate(m, ds, progress=False)
    tta = evaluate(m, ds, progress=False, tta="flip")
    assert tta["tta"] == "flip" and "tta" not in plain and tta["abs_rel"] != plain["abs_rel"]
    # predict: the TTA is part of each frame's key, so switching it recomputes; the depth is the TTA's
    torch.manual_seed(0)
    model_dir = tmp_path / "model"
    create_model("engine_tiny", input_size=(24, 32)).save_pretrained(model_dir)
    write_rgb(tmp_path / "in" / "a.png", (rng.random((24, 32, 3)) * 255).astype(np.uint8))
    out = tmp_path / "out"
    first = predict_paths(m, [tmp_path / "in"], out, save=("npy",), progress=False)
    again = predict_paths(m, [tmp_path / "in"], out, save=("npy",), progress=False, tta="flip")
    assert (first["processed"], again["processed"], again["recomputed"]) == (1, 1, 1)
    runner = CliRunner()
    res = runner.invoke(app, ["predict", str(model_dir), str(tmp_path / "in"), "--out", str(tmp_path / "o2"),
                              "--save", "npy", "--tta", "flip", "--no-progress"])
    assert res.exit_code == 0, res.output
    bad = runner.invoke(app, ["eval", str(model_dir), "--data", f"folder:{tmp_path}", "--tta", "twice"])
    assert bad.exit_code == 2 and "--tta must be none or flip" in bad.output
