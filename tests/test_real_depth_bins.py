"""benchmarks/real_depth_bins.py: the per-depth-bin δ1 and median ratio, computed by hand."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from real_depth_bins import bin_table, markdown, plot  # noqa: E402


def test_bins_by_hand():
    truth = np.array([1.0, 1.0, 2.0, 4.0])
    ratio = np.array([1.1, 1.3, 0.5, 0.9])  # δ1 holds for 1.1 and 0.9 only (1/0.5 = 2, 1.3 > 1.25)
    rows = bin_table(truth, ratio, bins=(0.0, 1.5, 3.0, 10.0))
    assert rows[0] == {"lo": None, "hi": None, "share": 1.0, "d1": 0.5, "median_ratio": pytest.approx(1.0)}
    assert rows[1]["share"] == 0.5 and rows[1]["d1"] == 0.5 and rows[1]["median_ratio"] == pytest.approx(1.2)
    assert rows[2] == {"lo": 1.5, "hi": 3.0, "share": 0.25, "d1": 0.0, "median_ratio": 0.5}
    assert rows[3]["d1"] == 1.0 and rows[3]["median_ratio"] == 0.9
    empty = bin_table(truth, ratio, bins=(0.0, 5.0, 8.0))[2]
    assert empty["share"] == 0.0 and empty["d1"] is None
    text = markdown({"sets": {"s": {"m": rows}}})
    assert "| m | 0.500 / 1.00 | 0.500 / 1.20 | 0.000 / 0.50 | 1.000 / 0.90 |" in text


def test_plot_writes_a_png(tmp_path):
    rows = bin_table(np.array([1.0, 2.0, 4.0]), np.array([1.1, 0.7, 0.5]), bins=(0.0, 1.5, 3.0, 10.0))
    out = tmp_path / "bins.png"
    plot({"sets": {"a": {"m": rows}, "b": {"m": rows}}}, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
