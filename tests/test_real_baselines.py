"""The flat baseline of benchmarks/real_zero_shot.py (every pixel at the frame's own ground-truth median) and
the per-frame figures of benchmarks/real_examples.py, computed by hand."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from real_examples import frame_metrics  # noqa: E402

from rtdepth.metrics import MetricAccumulator  # noqa: E402


def test_flat_oracle_is_each_frames_median_everywhere():
    """A median-aligned constant is the frame's ground-truth median at every pixel, whatever the constant."""
    gts = [np.array([[1.0, 2.0], [3.0, 0.0]]), np.array([[2.0, 2.0], [4.0, 8.0]])]  # 0: invalid
    acc = MetricAccumulator(min_depth=1e-3, max_depth=10.0, align="median")
    by_hand_rel, by_hand_d1 = [], []
    for g in gts:
        t = g[g > 0]
        m = np.median(t)  # 2.0 and 3.0
        by_hand_rel.append(np.mean(np.abs(m - t) / t))
        by_hand_d1.append(np.mean(np.maximum(m / t, t / m) < 1.25))
        gt = torch.from_numpy(g).float()[None, None]
        acc.update(torch.full_like(gt, 7.3), gt)
    out = acc.compute()
    # frame 1: |2-1|/1, 0, |2-3|/3 → 4/9; frame 2: |3-2|/2 ×2, |3-4|/4, |3-8|/8 → 0.46875
    assert by_hand_rel == pytest.approx([4 / 9, 0.46875])
    assert float(out["abs_rel"]) == pytest.approx(np.mean(by_hand_rel), rel=1e-5)
    assert float(out["d1"]) == pytest.approx(np.mean(by_hand_d1), rel=1e-5)


def test_frame_metrics_by_hand():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[1.2, 1.0], [4.0, 9.0]])  # the invalid pixel's 9 m is ignored
    a, d1 = frame_metrics(pred, gt)
    assert a == pytest.approx((0.2 + 0.5 + 0.0) / 3)
    assert d1 == pytest.approx(2 / 3)  # 1.2 and 4.0 within ×1.25; 1.0 vs 2.0 not
