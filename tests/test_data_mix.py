"""Mixed training sources (``data.mix``): sizes, per-source intrinsics, epochs, rendering and errors."""

from __future__ import annotations

import pytest
import torch

from rtdepth.engine.config import ConfigError, validate_config
from rtdepth.engine.data import MixedDataset, build_train_dataset, collate_samples, prepare_data

SIZE = (48, 64)  # rendered H, W
TRAIN = (32, 48)  # training H, W


def _cfg(tmp_path, **mix):
    return validate_config({"data": {
        "kind": "folder", "root": str(tmp_path / "a"), "train_split": "train", "size": f"{TRAIN[1]}x{TRAIN[0]}",
        "augment": "ori+flip",
        "synthetic": {"scene": "indoor", "sequences": 1, "frames": 3, "size": f"{SIZE[1]}x{SIZE[0]}", "seed": 1,
                      "split": "train"},
        "mix": [{"kind": "folder", "root": str(tmp_path / "b"), "split": "train", **mix,
                 "synthetic": {"scene": "indoor", "sequences": 1, "frames": 2, "size": f"{SIZE[1]}x{SIZE[0]}",
                               "seed": 2, "split": "train", "world": "rich"}}]}}).data


def test_mix_concatenates_sources_with_their_own_cameras(tmp_path):
    cfg = _cfg(tmp_path, repeat=2)
    prepare_data(cfg)  # renders both roots
    assert (tmp_path / "a").is_dir() and (tmp_path / "b").is_dir()
    ds = build_train_dataset(cfg, TRAIN, seed=0)
    assert isinstance(ds, MixedDataset) and len(ds) == 3 + 2 * 2
    ds.set_epoch(3)
    assert all(part.epoch == 3 for part in ds.datasets)
    items = [ds[i] for i in range(len(ds))]
    assert all(tuple(s["image"].shape) == (3, *TRAIN) and tuple(s["depth"].shape) == (1, *TRAIN) for s in items)
    # resizing 64 -> 48 wide scales fx by 0.75; the rich world draws its own field of view per sequence
    from rtdepth.data import load_dataset

    fx_a = float(load_dataset("folder", tmp_path / "a", split="train")[0]["K"][0, 0])
    fx_b = float(load_dataset("folder", tmp_path / "b", split="train")[0]["K"][0, 0])
    assert float(items[0]["K"][0, 0]) == pytest.approx(fx_a * TRAIN[1] / SIZE[1], rel=1e-5)
    assert float(items[3]["K"][0, 0]) == pytest.approx(fx_b * TRAIN[1] / SIZE[1], rel=1e-5)
    assert fx_a != pytest.approx(fx_b, rel=1e-3)
    # the repeated source lists the same frames twice (same augmentation: one seed per source)
    assert torch.equal(items[3]["depth"], items[5]["depth"])
    batch = collate_samples(items[2:6])
    assert tuple(batch["K"].shape) == (4, 3, 3) and len(batch["meta"]) == 4


def test_mix_errors_name_the_source(tmp_path):
    with pytest.raises(ConfigError, match=r"data.mix.0.repeat"):
        _cfg(tmp_path, repeat=0)
    with pytest.raises(ConfigError, match=r"data.mix.0.root"):
        validate_config({"data": {"mix": [{"kind": "folder"}]}})
    cfg = validate_config({"data": {"root": str(tmp_path), "mix": [{"root": str(tmp_path / "missing")}]}}).data
    with pytest.raises(FileNotFoundError, match=r"data.mix\[0\].root: .*missing does not exist"):
        prepare_data(cfg)
