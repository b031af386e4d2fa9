"""The 7-Scenes reader on the real frames in ../shared/data/real/7scenes_400 (skipped when absent), and its
pure parts (split parsing, edge masking, registration) on hand-made arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rtdepth.data import load_dataset
from rtdepth.data.io import DataError
from rtdepth.data.readers.sevenscenes import (mask_depth_edges, parse_frame_split, register_depth, registered_K,
                                              registration_matrix)
from rtdepth.data.readers.common import pinhole

ROOT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "7scenes_400"


@pytest.fixture(scope="module")
def root() -> Path:
    if not (ROOT / "data").is_dir():
        pytest.skip(f"7-Scenes frames not found at {ROOT} (they live beside the repository in shared/)")
    return ROOT


def test_split_syntax():
    assert parse_frame_split(None) == (None, None, None, 1)
    assert parse_frame_split("seq-01") == ("seq-01", None, None, 1)
    assert parse_frame_split(":0:300") == (None, 0, 300, 1)
    assert parse_frame_split("data:320::4") == ("data", 320, None, 4)
    for bad in (":a:3", ":5:5", "a:1", ":0:9:0", "a:1:2:3:4"):
        with pytest.raises(ValueError, match="7-Scenes split"):
            parse_frame_split(bad)


def test_edge_mask_hand_made():
    d = np.ones((6, 8), np.float32)
    d[:, 4:] = 2.0  # a jump between columns 3 and 4
    out = mask_depth_edges(d, margin=0)
    assert (out[:, 3:5] == 0).all() and (out[:, :3] == 1).all() and (out[:, 5:] == 2).all()
    out = mask_depth_edges(d, margin=1)
    assert (out[:, 2:6] == 0).all() and (out[:, :2] == 1).all() and (out[:, 6:] == 2).all()
    d[0, 0] = 0.0  # an invalid pixel is not an edge
    assert mask_depth_edges(d, 0, jump=1.0)[1:, :].min() > 0


def test_registration_maps_pixels_and_intrinsics_consistently():
    K = pinhole(585.0, 585.0, 320.0, 240.0)
    M = registration_matrix(K, 0.9, -8.0, 2.0)
    # a depth pixel at the principal point lands at (cx + tx, cy + ty); one 100 px right lands 90 px right of it
    assert M @ np.array([320.0, 240.0, 1.0]) == pytest.approx([312.0, 242.0])
    assert M @ np.array([420.0, 240.0, 1.0]) == pytest.approx([402.0, 242.0])
    Kc = registered_K(K, 0.9, -8.0, 2.0)
    assert Kc[0, 0] == pytest.approx(526.5) and Kc[0, 2] == pytest.approx(312.0) and Kc[1, 2] == pytest.approx(242.0)
    # the same 3-D point projects through K (depth pixel) and Kc (colour pixel) to pixels related by M
    X = np.array([0.3, -0.2, 2.0])
    ud, uc = K @ X / X[2], Kc @ X / X[2]
    assert M @ ud == pytest.approx(uc[:2])
    d = np.zeros((480, 640), np.float32)
    d[240, 420] = 1.5
    r = register_depth(d, K, 0.9, -8.0, 2.0)
    assert r[242, 402] == pytest.approx(1.5) and np.count_nonzero(r) >= 1


def test_reader_on_the_real_frames(root):
    ds = load_dataset("7scenes", str(root))
    assert len(ds) == 400
    s = ds[0]
    assert tuple(s["image"].shape) == (3, 480, 640) and tuple(s["depth"].shape) == (1, 480, 640)
    valid = s["depth"][s["depth"] > 0]
    assert 0.7 < float(valid.min()) and float(valid.max()) < 4.0  # SOURCE.md: 0.80–3.60 m over all frames
    assert float(s["K"][0, 0]) == 585.0 and s["meta"]["frame"] == 0 and s["meta"]["registered"] is False
    R = s["pose"][:3, :3].double().numpy()
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-3)  # KinectFusion poses: orthonormal to ~1e-4
    train, val = load_dataset("7scenes", str(root), split=":0:300"), load_dataset("7scenes", str(root), split=":320:")
    assert len(train) == 300 and len(val) == 80 and val[0]["meta"]["frame"] == 320
    every4 = load_dataset("7scenes", str(root), split=":322:400:4")
    assert [every4[i]["meta"]["frame"] for i in (0, 1)] == [322, 326] and len(every4) == 20
    with pytest.raises(DataError, match="no frames"):
        load_dataset("7scenes", str(root), split=":500:600")


def _edge_agreement(sample) -> float:
    import cv2

    gray = (sample["image"].mean(0).numpy() * 255).astype(np.float32)
    ec = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    d = sample["depth"][0].numpy()
    ld = np.log(np.where(d > 0, d, np.median(d[d > 0])))
    ed = np.minimum(np.hypot(cv2.Sobel(ld, cv2.CV_32F, 1, 0), cv2.Sobel(ld, cv2.CV_32F, 0, 1)), 1.0) * (d > 0)
    return float((ec * ed)[40:-40, 40:-40].sum() / ec[40:-40, 40:-40].sum())


def test_registration_aligns_depth_edges_with_colour_edges(root):
    """On frames the registration was not fitted on (it used every 10th frame), the registered depth's edges
    coincide better with the colour edges than the raw depth's."""
    raw = load_dataset("7scenes", str(root), split=":5:400")
    reg = load_dataset("7scenes", str(root), split=":5:400", register=True, edge_margin=0)
    for i in (0, 150, 300):  # frames 5, 155, 305
        assert _edge_agreement(reg[i]) > 1.1 * _edge_agreement(raw[i])
    assert float(reg[0]["K"][0, 0]) == pytest.approx(585.0 * 0.91)
