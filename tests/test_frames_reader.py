"""The ``frames`` reader (colour/ + depth/ pairs, one camera): hand-written files with known values, its
errors, and the two real sets in that layout (../shared/data/real/, skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from rtdepth.data import load_dataset
from rtdepth.data.io import DataError

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


def _write(root: Path, stems: list[str], depth_ext: str = ".png") -> dict[str, np.ndarray]:
    (root / "color").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(exist_ok=True)
    raws = {}
    for k, stem in enumerate(stems):
        rgb = np.full((6, 8, 3), 10 * k, np.uint8)
        rgb[..., 0] = 200  # red channel: checks RGB (not BGR) order
        cv2.imwrite(str(root / "color" / f"{stem}.png"), rgb[..., ::-1])
        raw = np.arange(48, dtype=np.uint16).reshape(6, 8) * 100 + k
        cv2.imwrite(str(root / "depth" / f"{stem}{depth_ext}"), raw)
        raws[stem] = raw
    return raws


def test_pairs_by_stem_in_numeric_order_with_depth_in_metres(tmp_path: Path):
    raws = _write(tmp_path, ["10", "2", "1"], depth_ext=".pgm")
    ds = load_dataset("frames", str(tmp_path), intrinsics=[500.0, -490.0, 4.0, 3.0], depth_scale=5000.0)
    assert [s for _, s, _, _ in ds.items] == ["1", "2", "10"]
    s = ds[2]
    assert s["meta"]["name"] == f"{tmp_path.name}/10" and s["meta"]["frame"] == 2
    np.testing.assert_allclose(s["depth"][0].numpy(), raws["10"].astype(np.float32) / 5000.0, rtol=1e-6)
    assert float(s["image"][0].mean()) == pytest.approx(200 / 255, abs=1e-6)  # RGB order kept
    K = s["K"].double().numpy()
    np.testing.assert_allclose(K, [[500.0, 0, 4.0], [0, 490.0, 3.0], [0, 0, 1]])  # |fy|: rows run down
    assert float(s["depth"][0, 0, 0]) == 0.0  # raw 0 stays 0: invalid
    assert len(load_dataset("frames", str(tmp_path), split="::2", intrinsics=[5, 5, 4, 3])) == 2


def test_clear_errors(tmp_path: Path):
    _write(tmp_path, ["a", "b"])
    with pytest.raises(ValueError, match="intrinsics"):
        load_dataset("frames", str(tmp_path))
    with pytest.raises(ValueError, match="four finite"):
        load_dataset("frames", str(tmp_path), intrinsics=[1.0, 2.0])
    with pytest.raises(ValueError, match="no named splits"):
        load_dataset("frames", str(tmp_path), split="train", intrinsics=[5, 5, 4, 3])
    with pytest.raises(ValueError, match="frames split ':5:2'"):
        load_dataset("frames", str(tmp_path), split=":5:2", intrinsics=[5, 5, 4, 3])
    (tmp_path / "depth" / "b.png").unlink()
    with pytest.raises(DataError, match="colour frame 'b' has no partner"):
        load_dataset("frames", str(tmp_path), intrinsics=[5, 5, 4, 3])
    with pytest.raises(DataError, match="no depth folder"):
        load_dataset("frames", str(tmp_path), intrinsics=[5, 5, 4, 3], depth_dir="missing")


@pytest.mark.parametrize("name, intrinsics, scale, ext, depth_range", [
    ("nyu_like_5", [518.0, 519.0, 325.5, 253.5], 1000.0, ".pgm", (0.713, 9.823)),  # SOURCE.md's min / max
    ("icl_nuim_5", [481.2, -480.0, 319.5, 239.5], 5000.0, ".png", (0.711, 4.283)),
])
def test_real_sets(name: str, intrinsics: list[float], scale: float, ext: str, depth_range: tuple[float, float]):
    root = REAL / name
    if not root.is_dir():
        pytest.skip(f"{root} not found (the real frames live beside the repository in shared/)")
    ds = load_dataset("frames", str(root), intrinsics=intrinsics, depth_scale=scale)
    assert len(ds) == 5
    depths = []
    for i in range(5):  # frame i is file i+1, decoded here independently of the reader
        s = ds[i]
        raw = cv2.imread(str(root / "depth" / f"{i + 1}{ext}"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(s["depth"][0].numpy(), raw.astype(np.float32) / np.float32(scale))
        assert s["image"].shape == (3, 480, 640)
        depths.append(raw[raw > 0] / scale)
    allv = np.concatenate(depths)
    assert (float(allv.min()), float(allv.max())) == pytest.approx(depth_range, abs=1e-3)
