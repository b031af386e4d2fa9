"""Lens undistortion (rtdepth.data.readers.undistort) with TUM fr1's published coefficients: the model against
OpenCV's, a straight line bent by the lens made straight again, depth sampled without mixing, and the TUM
reader undistorting by default."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from rtdepth.data.readers import load_dataset
from rtdepth.data.readers.tum import CAMERAS
from rtdepth.data.readers.undistort import Undistorter, distort_points, has_distortion

(FX, FY, CX, CY), DIST = CAMERAS["fr1"]
K = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]])
H, W = 480, 640


def _pixels_to_normalised(uv: np.ndarray) -> np.ndarray:
    return np.stack([(uv[:, 0] - CX) / FX, (uv[:, 1] - CY) / FY], axis=1)


def test_model_matches_opencv_and_round_trips():
    rng = np.random.default_rng(0)
    uv = np.stack([rng.uniform(0, W, 500), rng.uniform(0, H, 500)], axis=1)
    xy = _pixels_to_normalised(uv)
    # our closed form = cv2.projectPoints with the same coefficients
    P = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, np.array(DIST))
    mine = distort_points(xy, DIST) * [FX, FY] + [CX, CY]
    np.testing.assert_allclose(mine, ref.reshape(-1, 2), atol=1e-9)
    # cv2.undistortPoints inverts it (iteratively): back to the pinhole pixels within 0.01 px
    back = cv2.undistortPoints(mine.reshape(-1, 1, 2), K, np.array(DIST),
                               criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
    np.testing.assert_allclose(back.reshape(-1, 2) * [FX, FY] + [CX, CY], uv, atol=0.01)
    assert has_distortion(DIST) and not has_distortion([0.0] * 5) and not has_distortion(None)
    with pytest.raises(ValueError, match="5 finite numbers"):
        Undistorter(K, [0.1, 0.2])


def _distorted(pinhole_img: np.ndarray, interp: int) -> np.ndarray:
    """What the fr1 lens shows of a pinhole image: each distorted pixel looks up its undistorted point."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    und = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), K, np.array(DIST), P=K).reshape(H, W, 2)
    return cv2.remap(pinhole_img, und[..., 0], und[..., 1], interp, borderMode=cv2.BORDER_CONSTANT)


def _line_residual(img: np.ndarray) -> float:
    """Max distance (px) of a bright line's per-column centroid from its least-squares straight line."""
    cols = np.arange(60, W - 60)
    w = img[:, cols].astype(np.float64)
    y = (w * np.arange(H)[:, None]).sum(0) / np.maximum(w.sum(0), 1e-9)
    a, b = np.polyfit(cols, y, 1)
    return float(np.abs(y - (a * cols + b)).max())


def test_a_straight_line_bent_by_the_lens_is_straight_again():
    pinhole = np.zeros((H, W), np.uint8)
    cv2.line(pinhole, (0, 20), (W - 1, 30), 255, 3, lineType=cv2.LINE_AA)  # near the top: strong distortion
    assert _line_residual(pinhole) < 0.1
    bent = _distorted(pinhole, cv2.INTER_LINEAR)
    assert _line_residual(bent) > 1.4  # the fr1 lens bends it (measured 1.6 px off its best straight line)
    rgb, _ = Undistorter(K, DIST)(np.dstack([bent] * 3))
    assert _line_residual(rgb[:, :, 0]) < 0.15  # straight again up to the two resamplings


def test_depth_is_sampled_not_mixed():
    depth = np.where(np.arange(W)[None, :] < W // 2, 1.0, 3.0).astype(np.float32) * np.ones((H, 1), np.float32)
    rgb = np.zeros((H, W, 3), np.uint8)
    _, und = Undistorter(K, DIST)(rgb, depth)
    assert set(np.unique(und).tolist()) <= {0.0, 1.0, 3.0}  # nearest: no 2.0 m pixels at the edge
    assert (und > 0).mean() > 0.9
    with pytest.raises(ValueError, match="differ in size"):
        Undistorter(K, DIST)(rgb, depth[:10])


def _tum_sequence(root: Path) -> tuple[np.ndarray, np.ndarray]:
    from rtdepth.data.io import write_rgb

    rng = np.random.default_rng(1)
    seq = root / "rgbd_dataset_freiburg1_test"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    raw = rng.integers(5000, 15000, (H, W), dtype=np.uint16)
    write_rgb(seq / "rgb" / "1.000000.png", rgb)
    cv2.imwrite(str(seq / "depth" / "1.000000.png"), raw)
    (seq / "rgb.txt").write_text("1.000000 rgb/1.000000.png\n")
    (seq / "depth.txt").write_text("1.000000 depth/1.000000.png\n")
    return rgb, raw.astype(np.float32) / 5000.0


def test_tum_reader_undistorts_fr1_by_default(tmp_path):
    rgb, depth = _tum_sequence(tmp_path)
    s = load_dataset("tum", str(tmp_path))[0]
    assert s["meta"]["undistorted"] and s["meta"]["distortion"] == list(DIST)
    want_rgb, want_depth = Undistorter(K, DIST)(rgb, depth)
    got_rgb = (s["image"].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(got_rgb, want_rgb)
    np.testing.assert_allclose(s["depth"][0].numpy(), want_depth, atol=1e-6)
    raw = load_dataset("tum", str(tmp_path), undistort=False)[0]
    assert not raw["meta"]["undistorted"]
    np.testing.assert_allclose(raw["depth"][0].numpy(), depth, atol=1e-6)
    # the SLAM input takes the reader's undistorted frames and does not undistort them twice
    from rtdepth.slam.sequence import open_sequence

    seq = open_sequence(tmp_path / "rgbd_dataset_freiburg1_test")
    frame = next(iter(seq))
    np.testing.assert_array_equal(frame.rgb, want_rgb)
    assert seq.distortion == list(DIST)
    assert np.array_equal(next(iter(open_sequence(tmp_path / "rgbd_dataset_freiburg1_test", undistort=False))).rgb,
                          rgb)
