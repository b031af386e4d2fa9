"""Shared fixtures of the engine tests (a tiny registered model, tiny datasets on disk and in memory), and
the tests of the engine's training-data plumbing (resize/crop with intrinsics, keyed crops, batching)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.data import Dataset

from rtdepth.data.io import write_depth_png, write_rgb
from rtdepth.data.sample import make_sample, validate_sample
from rtdepth.engine.data import FitDataset, collate_samples, crop_sample, resize_sample, valid_mask
from rtdepth.models import DepthModel, registry


# --- a tiny model ----------------------------------------------------------------------------------------
class TinyNet(DepthModel):
    """Two 3×3 convs at stride 2 and a head: output at half resolution, optional dropout, no BatchNorm."""

    def __init__(self, input_size: Sequence[int] = (24, 32), min_depth: float = 0.1, max_depth: float = 10.0,
                 width: int = 8, dropout: float = 0.0, refine: Sequence[str] = ()) -> None:
        super().__init__(input_size=tuple(input_size), output_stride=2, min_depth=min_depth, max_depth=max_depth,
                         refine=refine)
        self.body = nn.Sequential(nn.Conv2d(3, width, 3, stride=2, padding=1), nn.ReLU(),
                                  nn.Conv2d(width, width, 3, padding=1), nn.ReLU(), nn.Dropout2d(dropout))
        self.head = nn.Conv2d(width, 1, 3, padding=1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x))


def engine_tiny(input_size: Sequence[int] = (24, 32), min_depth: float = 0.1, max_depth: float = 10.0,
                width: int = 8, dropout: float = 0.0, refine: Sequence[str] = ()) -> TinyNet:
    """Test-only model of the engine tests (a few hundred parameters)."""
    return TinyNet(input_size=input_size, min_depth=min_depth, max_depth=max_depth, width=width,
                   dropout=dropout, refine=refine)


def register_tiny(monkeypatch: pytest.MonkeyPatch | None = None) -> None:
    """Register ``engine_tiny`` (for the test only with ``monkeypatch``, so that the registry that other
    test modules parametrize over at collection time never contains it)."""
    if monkeypatch is None:
        registry._ENTRY_POINTS.setdefault("engine_tiny", engine_tiny)
        registry._TAGS.setdefault("engine_tiny", {"test"})
    else:
        monkeypatch.setitem(registry._ENTRY_POINTS, "engine_tiny", engine_tiny)
        monkeypatch.setitem(registry._TAGS, "engine_tiny", {"test"})


@pytest.fixture()
def tiny_model(monkeypatch):
    """Use in a module with ``pytestmark = pytest.mark.usefixtures("tiny_model")``."""
    register_tiny(monkeypatch)


pytestmark = pytest.mark.usefixtures("tiny_model")


# --- tiny data -----------------------------------------------------------------------------------------
def scene(rng: np.random.Generator, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A learnable scene: a far plane and a nearer box; brightness encodes inverse depth. (rgb, depth, ins)."""
    h, w = size
    depth = np.full((h, w), rng.uniform(3.0, 8.0), dtype=np.float32)
    depth += np.linspace(0, 1.0, h, dtype=np.float32)[:, None]
    ins = np.zeros((h, w), dtype=np.int32)
    y0, x0 = rng.integers(0, h // 2), rng.integers(0, w // 2)
    depth[y0:y0 + h // 3, x0:x0 + w // 3] = rng.uniform(1.0, 2.5)
    ins[y0:y0 + h // 3, x0:x0 + w // 3] = 1
    gray = 1.0 / depth
    rgb = np.stack([gray, gray * 0.8, 1.0 - gray * 0.5], axis=2)
    rgb = np.clip(rgb + rng.normal(0, 0.02, rgb.shape), 0, 1)
    return (rgb * 255).round().astype(np.uint8), depth, ins


def write_folder_dataset(root: Path, n_train: int = 8, n_val: int = 3, size: tuple[int, int] = (24, 32),
                         seed: int = 0) -> Path:
    """The folder layout (dataset.json, rgb/, depth/, instances/, meta/, train.txt, val.txt) of tiny scenes."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.json").write_text(json.dumps({"name": "tiny", "min_depth": 0.1, "max_depth": 10.0,
                                                   "depth_scale": 1000.0, "classes": ["box"]}))
    names = [f"f{i:03d}" for i in range(n_train + n_val)]
    h, w = size
    K = [[w * 0.8, 0, (w - 1) / 2], [0, w * 0.8, (h - 1) / 2], [0, 0, 1]]
    for name in names:
        rgb, depth, ins = scene(rng, size)
        write_rgb(root / "rgb" / f"{name}.png", rgb)
        write_depth_png(root / "depth" / f"{name}.png", depth, 1000.0)
        (root / "meta").mkdir(exist_ok=True)
        (root / "meta" / f"{name}.json").write_text(json.dumps({"K": K, "instances": {"1": "box"}}))
    (root / "train.txt").write_text("\n".join(names[:n_train]) + "\n")
    (root / "val.txt").write_text("\n".join(names[n_train:]) + "\n")
    return root


class ListDataset(Dataset):
    def __init__(self, samples: list[dict[str, Any]]) -> None:
        self.samples = samples

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.samples[i]


def make_samples(n: int, size: tuple[int, int] = (24, 32), seed: int = 0, with_K: bool = True) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        rgb, depth, ins = scene(rng, size)
        h, w = size
        K = np.array([[20.0, 0, (w - 1) / 2], [0, 21.0, (h - 1) / 2], [0, 0, 1]]) if with_K else None
        out.append(make_sample(rgb, depth, {"dataset": "tiny", "name": f"s{i}", "min_depth": 0.1,
                                            "max_depth": 10.0}, instances=ins, K=K))
    return out


# --- tests of rtdepth.engine.data ------------------------------------------------------------------------
def test_resize_sample_scales_intrinsics_about_pixel_centres():
    s = make_samples(1, size=(24, 32))[0]
    r = resize_sample(s, (12, 16))
    validate_sample(r)
    K, K0 = r["K"], s["K"]
    assert torch.isclose(K[0, 0], K0[0, 0] * 0.5) and torch.isclose(K[1, 1], K0[1, 1] * 0.5)
    # cx' = (cx + 0.5)·s − 0.5: the centre of a 32-wide image (15.5) maps to the centre of a 16-wide one (7.5)
    assert K[0, 2].item() == pytest.approx(7.5) and K[1, 2].item() == pytest.approx(5.5)
    # nearest: depth and instance values are a subset of the originals (no blending across the box edge)
    assert set(r["depth"].unique().tolist()) <= set(s["depth"].unique().tolist())
    assert r["instances"].dtype == torch.int32 and set(r["instances"].unique().tolist()) <= {0, 1}
    assert r["meta"] == s["meta"]


def test_crop_sample_shifts_principal_point_and_slices_every_field():
    s = make_samples(1, size=(24, 32))[0]
    c = crop_sample(s, 3, 5, (16, 20))
    validate_sample(c)
    assert torch.equal(c["image"], s["image"][:, 3:19, 5:25])
    assert torch.equal(c["depth"], s["depth"][:, 3:19, 5:25])
    assert torch.equal(c["instances"], s["instances"][3:19, 5:25])
    assert c["K"][0, 2].item() == pytest.approx(s["K"][0, 2].item() - 5)
    assert c["K"][1, 2].item() == pytest.approx(s["K"][1, 2].item() - 3)
    with pytest.raises(ValueError, match="s0.*does not fit"):
        crop_sample(s, 10, 0, (16, 20))


def test_fit_dataset_crops_are_keyed_by_seed_epoch_index():
    base = ListDataset(make_samples(4, size=(24, 32)))
    a, b = FitDataset(base, (16, 16), "crop", seed=3), FitDataset(base, (16, 16), "crop", seed=3)
    a.set_epoch(1)
    b.set_epoch(1)
    for i in (2, 0, 3):  # any access order: an item depends only on (seed, epoch, index)
        assert torch.equal(a[i]["image"], b[i]["image"])
    crops_by_epoch = []
    for e in range(4):
        a.set_epoch(e)
        crops_by_epoch.append(a[1]["K"][:2, 2].tolist())
    assert len({tuple(c) for c in crops_by_epoch}) > 1  # the crop moves from epoch to epoch
    small = FitDataset(base, (30, 16), "crop")
    with pytest.raises(ValueError, match="'s0'.*smaller than the crop 16x30"):
        small[0]


def test_collate_keeps_meta_as_list_and_names_mismatched_samples():
    samples = make_samples(3)
    samples[1]["meta"]["extra"] = {"only": "here"}  # dicts with different keys cannot go through default_collate
    batch = collate_samples(samples)
    assert batch["image"].shape == (3, 3, 24, 32) and batch["instances"].shape == (3, 24, 32)
    assert batch["K"].shape == (3, 3, 3) and [m["name"] for m in batch["meta"]] == ["s0", "s1", "s2"]
    odd = make_samples(1, size=(16, 16), seed=1)[0]
    with pytest.raises(ValueError, match=r"'image'.*samples \['s0', 's0'\]"):
        collate_samples([samples[0], odd])


def test_valid_mask_uses_each_samples_range():
    depth = torch.tensor([0.0, 0.05, 0.5, 5.0, 20.0]).view(1, 1, 1, 5).repeat(2, 1, 1, 1)
    meta = [{"min_depth": 0.1, "max_depth": 10.0}, {"min_depth": 1.0, "max_depth": 80.0}]
    m = valid_mask(depth, meta)
    assert m[0, 0, 0].tolist() == [False, False, True, True, False]
    assert m[1, 0, 0].tolist() == [False, False, False, True, True]
