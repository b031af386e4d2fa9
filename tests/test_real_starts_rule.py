"""benchmarks/real_starts.py's selection rule and the RealSense validation reader, and real_zero_shot's constant
baseline, by hand."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from real_data import realsense_val  # noqa: E402
from real_starts import VAL, decide  # noqa: E402
from real_zero_shot import constant_depth  # noqa: E402


def _row(abs_rel: float, run: bool) -> dict:
    return {"run": run, VAL: {"model": {"abs_rel": abs_rel}}}


def test_the_rule_selects_the_lowest_run_and_ships_it_only_below_the_bar_minus_the_margin():
    rows = {"shipped": _row(0.40, False), "peer": _row(0.35, False), "a": _row(0.33, True), "b": _row(0.30, True)}
    d = decide({"rows": rows}, ["shipped", "peer"], 0.03)
    assert (d["selected"], d["bar"], d["ships"]) == ("b", "peer", True)  # 0.30 <= 0.35 - 0.03
    rows["b"] = _row(0.33, True)
    rows["a"] = _row(0.325, True)
    d = decide({"rows": rows}, ["shipped", "peer"], 0.03)
    assert (d["selected"], d["ships"]) == ("a", False)  # 0.325 > 0.32: within the noise margin, nothing ships
    assert decide({"rows": {"shipped": _row(0.4, False)}}, ["shipped"], 0.03)["selected"] is None


def test_realsense_reader_pairs_the_association_lines(tmp_path):
    import cv2

    (tmp_path / "rgb").mkdir()
    (tmp_path / "depths").mkdir()
    for i, mm in ((2, 1500), (5, 2500)):
        cv2.imwrite(str(tmp_path / "rgb" / f"rgb{i:05d}.png"), np.full((6, 8, 3), 100, np.uint8))
        cv2.imwrite(str(tmp_path / "depths" / f"depth{i:05d}.png"), np.full((6, 8), mm, np.uint16))
    (tmp_path / "associations.txt").write_text("0.1 rgb/rgb00002.png 0.1 depths/depth00002.png\n"
                                               "0.2 rgb/rgb00005.png 0.2 depths/depth00005.png\n")
    ds = realsense_val(tmp_path)
    assert len(ds) == 2
    s = ds[1]
    assert float(s["depth"].max()) == pytest.approx(2.5) and float(s["K"][0, 0]) == 615.0
    assert s["meta"]["max_depth"] == 10.0
    (tmp_path / "associations.txt").write_text("0.1 rgb/rgb00002.png\n")
    with pytest.raises(ValueError, match=r"associations.txt:1: expected 't rgb t depth'"):
        realsense_val(tmp_path)


def test_constant_baseline_depth():
    class M:
        def __init__(self, lo: float, hi: float) -> None:
            self.min_depth, self.max_depth = lo, hi

    assert constant_depth({"train_median_depth": 1.9}, M(0.1, 10)) == 1.9
    assert constant_depth({}, M(0.5, 80)) == pytest.approx(40 ** 0.5)  # a trained range's geometric mean
    assert constant_depth({}, M(1e-3, 18.283)) is None  # fastdepth_nyu: no training median, no training range
