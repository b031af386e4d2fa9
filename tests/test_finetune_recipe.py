"""Tests of the fine-tuning options for real frames: the ``focal`` augmentation (a longer lens, depth kept),
a lower learning rate for the encoder (``optim.encoder_lr_mult``) and frozen BatchNorm statistics
(``train.freeze_bn``)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pytest
import torch
from torch import nn

from rtdepth.data.augment import AugmentedDataset, apply_technique, focal, scale
from rtdepth.data.sample import make_sample
from rtdepth.engine import Trainer, load_config
from rtdepth.engine.config import OptimConfig
from rtdepth.engine.optim import build_optimizer, parameter_groups
from rtdepth.models import DepthModel, registry
from test_engine_support import write_folder_dataset

H, W, FX = 32, 48, 40.0


def _sample(seed: int = 0) -> dict:
    g = np.random.default_rng(seed)
    depth = g.uniform(1.0, 8.0, size=(H, W)).astype(np.float32)
    rgb = g.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    K = np.array([[FX, 0, 22.0], [0, FX, 17.0], [0, 0, 1]], dtype=np.float32)
    return make_sample(rgb, depth, {"dataset": "t", "name": "n", "min_depth": 0.0, "max_depth": 10.0}, K=K)


def test_focal_keeps_depth_and_projects_points_where_drawn():
    """A point (X, Y, Z) seen through K' = diag(s, s, 1)-scaled K lands at s·(u − c) + c with depth Z."""
    src = _sample()
    s = 1.5
    out = focal(src, s)
    cu, cv = (W - 1) / 2, (H - 1) / 2
    Kp = out["K"].double().numpy()
    assert Kp[0, 0] == pytest.approx(s * FX) and Kp[1, 1] == pytest.approx(s * FX)
    assert Kp[0, 2] == pytest.approx(s * 22.0 + (1 - s) * cu) and Kp[1, 2] == pytest.approx(s * 17.0 + (1 - s) * cv)
    # every valid output depth is an input depth (nearest, not divided): the camera did not move
    vals_in = set(np.round(src["depth"].numpy().ravel(), 5))
    d = out["depth"][0].numpy()
    assert (d > 0).all()  # s > 1 draws from inside the frame only
    assert set(np.round(d.ravel(), 5)) <= vals_in
    # back-projecting with K' gives points whose reprojection with the original K is the source pixel
    vv, uu = np.nonzero(d > 0)
    z = d[vv, uu].astype(np.float64)
    X = (uu - Kp[0, 2]) / Kp[0, 0] * z
    Y = (vv - Kp[1, 2]) / Kp[1, 1] * z
    K0 = src["K"].double().numpy()
    u0, v0 = K0[0, 0] * X / z + K0[0, 2], K0[1, 1] * Y / z + K0[1, 2]
    ui, vi = np.clip(np.round(u0).astype(int), 0, W - 1), np.clip(np.round(v0).astype(int), 0, H - 1)
    # the depth drawn at the output pixel is the source depth at the reprojected pixel (where nearest
    # sampling is unambiguous: the reprojection is not near a half-pixel tie)
    clear = (np.abs(u0 - np.floor(u0) - 0.5) > 0.1) & (np.abs(v0 - np.floor(v0) - 0.5) > 0.1)
    assert clear.sum() > 100
    np.testing.assert_allclose(src["depth"][0].numpy()[vi, ui][clear], z[clear], rtol=1e-6)
    # same warp and K as scale(), which also divides depth by s (so a canonical label d·f_c/f would move by
    # 1/s² there, by 1/s here)
    sc = scale(src, s)
    torch.testing.assert_close(sc["K"], out["K"], rtol=0, atol=0)
    torch.testing.assert_close(sc["image"], out["image"], rtol=0, atol=0)
    torch.testing.assert_close(sc["depth"] * s, out["depth"], rtol=1e-6, atol=0)


def test_focal_zoom_out_leaves_an_invalid_border_and_keeps_depth_inside():
    """s < 1 (a wider lens): the frame shrinks to s·(W, H) about the centre; outside it nothing was seen
    (depth 0, black), inside every depth is an input depth, and fx, fy scale by s."""
    src = _sample(1)
    s = 0.5
    out = focal(src, s)
    assert float(out["K"][0, 0]) == pytest.approx(s * FX) and float(out["K"][1, 1]) == pytest.approx(s * FX)
    d = out["depth"][0].numpy()
    img = out["image"].numpy()
    cu, cv = (W - 1) / 2, (H - 1) / 2
    vv, uu = np.mgrid[0:H, 0:W]
    # source coordinates of each output pixel: u = (u' − c_u)/s + c_u; outside [−0.5, W − 0.5) is unseen
    us, vs = (uu - cu) / s + cu, (vv - cv) / s + cv
    outside = (us < -1) | (us > W) | (vs < -1) | (vs > H)
    inside = (us > 0.5) & (us < W - 1.5) & (vs > 0.5) & (vs < H - 1.5)
    assert outside.any() and inside.any()
    assert (d[outside] == 0).all() and (img[:, outside] == 0).all()
    assert (d[inside] > 0).all()
    assert set(np.round(d[inside], 5)) <= set(np.round(src["depth"].numpy().ravel(), 5))
    # the valid area is about s² of the frame
    assert (d > 0).mean() == pytest.approx(s * s, abs=0.08)


def test_focal_recipe_draws_from_focal_range_and_is_deterministic():
    base = [_sample(i) for i in range(4)]
    ds = AugmentedDataset(base, "ori+focal", mode="random", p=1.0, seed=3, focal_range=(1.2, 1.3))
    a, b = ds[2], ds[2]
    assert a["meta"]["augment"].startswith("focal(")
    ratio = float(a["K"][0, 0]) / FX
    assert 1.2 <= ratio <= 1.3
    torch.testing.assert_close(a["image"], b["image"], rtol=0, atol=0)
    with pytest.raises(ValueError, match="focal_range"):
        AugmentedDataset(base, "focal", focal_range=(0.0, 1.0))
    with pytest.raises(ValueError, match="positive"):
        focal(base[0], -1.0)
    out = apply_technique("focal", base[0], np.random.default_rng(0))
    assert 1.0 <= float(out["K"][0, 0]) / FX <= 1.4  # the default range


# --- a tiny model with an encoder and BatchNorm ----------------------------------------------------------
class TinyBN(DepthModel):
    def __init__(self, input_size: Sequence[int] = (24, 32), min_depth: float = 0.1, max_depth: float = 10.0) -> None:
        super().__init__(input_size=tuple(input_size), output_stride=2, min_depth=min_depth, max_depth=max_depth)
        self.encoder = nn.Sequential(nn.Conv2d(3, 8, 3, stride=2, padding=1), nn.BatchNorm2d(8), nn.ReLU())
        self.decoder = nn.Conv2d(8, 1, 3, padding=1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(x))


def engine_tiny_bn(input_size: Sequence[int] = (24, 32), min_depth: float = 0.1, max_depth: float = 10.0) -> TinyBN:
    """Test-only model: a conv + BatchNorm encoder and a conv decoder."""
    return TinyBN(input_size=input_size, min_depth=min_depth, max_depth=max_depth)


@pytest.fixture()
def tiny_bn(monkeypatch):
    monkeypatch.setitem(registry._ENTRY_POINTS, "engine_tiny_bn", engine_tiny_bn)
    monkeypatch.setitem(registry._TAGS, "engine_tiny_bn", {"test"})


def test_parameter_groups_split_encoder_and_rest():
    m = TinyBN()
    groups = parameter_groups(m, 0.1, 1e-3)
    assert [g["lr"] for g in groups] == [pytest.approx(1e-3), pytest.approx(1e-4)]
    assert {id(p) for p in groups[1]["params"]} == {id(p) for p in m.encoder.parameters()}
    assert len(groups[0]["params"]) + len(groups[1]["params"]) == len(list(m.parameters()))
    opt = build_optimizer(m, OptimConfig(lr=1e-3, encoder_lr_mult=0.1))
    assert [g["lr"] for g in opt.param_groups] == [pytest.approx(1e-3), pytest.approx(1e-4)]
    assert len(build_optimizer(m, OptimConfig(lr=1e-3)).param_groups) == 1  # mult 1: one group, as before
    with pytest.raises(ValueError, match="no 'encoder'"):
        parameter_groups(nn.Linear(2, 2), 0.1, 1e-3)


def test_trainer_encoder_lr_and_frozen_batchnorm(tiny_bn, tmp_path: Path):
    root = write_folder_dataset(tmp_path / "data", n_train=4, n_val=2)
    base = ["model.name=engine_tiny_bn", "loss.name=l1", "optim.lr=1e-2", "train.batch_size=2",
            "train.num_workers=0", "train.tensorboard=false", "sched.name=none", "train.epochs=1",
            f"data.root={root}"]
    cfg = load_config(None, [*base, f"out={tmp_path / 'a'}", "optim.encoder_lr_mult=0.25", "train.freeze_bn=true"])
    trainer = Trainer(cfg, progress=False)
    assert [g["lr"] for g in trainer.optimizer.param_groups] == [pytest.approx(1e-2), pytest.approx(2.5e-3)]
    bn = trainer.model.encoder[1]
    mean0, var0, n0 = bn.running_mean.clone(), bn.running_var.clone(), int(bn.num_batches_tracked)
    w0 = bn.weight.detach().clone()
    trainer.train()
    torch.testing.assert_close(bn.running_mean, mean0, rtol=0, atol=0)  # statistics frozen
    torch.testing.assert_close(bn.running_var, var0, rtol=0, atol=0)
    assert int(bn.num_batches_tracked) == n0
    assert not torch.equal(bn.weight.detach(), w0)  # the affine part still learns
    # without freeze_bn the statistics move
    free = Trainer(load_config(None, [*base, f"out={tmp_path / 'b'}"]), progress=False)
    free.train()
    assert not torch.equal(free.model.encoder[1].running_mean, mean0)
