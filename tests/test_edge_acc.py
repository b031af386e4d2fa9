"""EdgeAcc (RASE-Net's name): F1 of depth-jump edges (Canny on log depth, thresholds in relative jumps)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from rtdepth.metrics import structure_metrics
from rtdepth.metrics.structure import StructureConfig, jump_edges


def step(ratio: float, h: int = 24, w: int = 48, col: int = 20, near: float = 2.0) -> np.ndarray:
    d = np.full((h, w), near)
    d[:, col:] = near * ratio
    return d


def test_jump_threshold_is_a_relative_depth_jump():
    """An ideal step from d to d·r responds with log r: 20 % jumps are edges, 5 % ones are not, at any depth."""
    ones = np.ones((24, 48), bool)
    for near in (0.5, 3.0, 40.0):
        e = jump_edges(step(1.2, near=near), ones)
        cols = np.nonzero(e.any(axis=0))[0]
        # the two sides of a symmetric step (nearly) tie under non-maximum suppression; border rows dropped
        assert set(cols) <= {19, 20} and e[1:-1, 19:21].any(axis=1).all() and not e[[0, -1]].any()
        assert not jump_edges(step(1.05, near=near), ones).any()
    # the strong threshold is log(1 + edge_jump): a 5 % step fires with edge_jump = 4 %
    assert jump_edges(step(1.05), ones, jump=0.04).any()
    # a step blurred by σ_b responds with log r·σ/√(σ² + σ_b²): 20 % blurred by 4 px is log(1.2)·0.45 < log 1.1
    blurred = cv2.GaussianBlur(np.log(step(1.2)), (0, 0), 4.0, borderType=cv2.BORDER_REFLECT)
    assert not jump_edges(np.exp(blurred), ones).any()


def _rendered_depths() -> list[np.ndarray]:
    import tempfile

    from rtdepth.data import load_dataset
    from rtdepth.data.synthetic import render_dataset

    with tempfile.TemporaryDirectory() as tmp:
        render_dataset(tmp, scene="indoor", sequences=2, frames=2, size=(96, 128), seed=11, split="test",
                       progress=False)
        ds = load_dataset("folder", tmp, split="test")
        return [ds[i]["depth"][0].numpy().astype(np.float64) for i in range(len(ds))]


def test_blurred_ground_truth_scores_strictly_lower_the_more_it_is_blurred():
    depths = _rendered_depths()
    scores = {}
    for sigma in (0, 1, 2, 4):
        vals = []
        for g in depths:
            p = g if sigma == 0 else cv2.GaussianBlur(g, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
            vals.append(structure_metrics(p, g)["edge_acc"])
        scores[sigma] = float(np.mean(vals))
    assert scores[0] == 1.0
    assert scores[0] > scores[1] > scores[2] > scores[4] > 0, scores


def test_edge_acc_is_invariant_to_the_depth_unit_and_nan_without_gt_edges():
    g = step(1.5)
    p = step(1.5, col=21)
    a = structure_metrics(p, g)["edge_acc"]
    assert a == 1.0 and structure_metrics(1000 * p, 1000 * g)["edge_acc"] == a  # metres or millimetres
    assert structure_metrics(step(1.5, col=24), g)["edge_acc"] == 0.0             # 4 px off: no match
    assert math.isnan(structure_metrics(g, np.full_like(g, 3.0))["edge_acc"])     # flat gt: no edge
    assert structure_metrics(np.full_like(g, 3.0), g)["edge_acc"] == 0.0          # flat prediction
    with pytest.raises(ValueError, match="edge_jump"):
        StructureConfig(edge_jump=0.0)
