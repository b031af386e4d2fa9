"""Odometry back-ends by name (``slam/odometry.py``): the shipped variants, and a dummy registered in one place
that the runner, ``run_slam`` and ``rtdepth slam --odometry`` all see."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.slam import SlamConfig, run_slam
from rtdepth.slam.odometry import _BACKENDS, Odometry, build_odometry, odometry_names
from rtdepth.slam.vo import VisualOdometry, VOConfig


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    from rtdepth.data.synthetic import render_dataset

    root = tmp_path_factory.mktemp("odo") / "indoor"
    render_dataset(root, scene="indoor", sequences=1, frames=4, size=(96, 128), seed=3)
    return root


def test_the_shipped_back_ends_are_variants_of_one_tracker():
    assert {"orb_icp", "orb_pnp", "orb_icp_fast"} <= set(odometry_names())
    import numpy as np

    K = np.array([[100.0, 0, 64], [0, 100.0, 48], [0, 0, 1]])
    pnp = build_odometry("orb_pnp", K, VOConfig())
    fast = build_odometry("orb_icp_fast", K, VOConfig())
    assert isinstance(pnp, VisualOdometry) and pnp.config.refine == "none"
    assert fast.config.refine_scale == 0.5 and fast.config.n_features == 500 and not fast.config.two_way
    with pytest.raises(ValueError, match="odometry must be one of"):
        SlamConfig(odometry="nope")


def test_a_registered_back_end_is_used_everywhere(sequence, tmp_path):
    calls: list[int] = []

    class Counting(VisualOdometry):
        def track(self, rgb, depth, timestamp=None):
            calls.append(1)
            return super().track(rgb, depth, timestamp)

    dummy = Odometry("counting", lambda K, cfg, pose: Counting(K, cfg, initial_pose=pose), "counts its steps")
    with _BACKENDS.registered(dummy):
        assert "counting" in odometry_names()
        m = run_slam(sequence, "sensor", tmp_path / "api", SlamConfig(odometry="counting", map="none",
                                                                     eval_every=0))
        assert len(calls) == m["frames"] == 4
        res = CliRunner().invoke(app, ["slam", str(sequence), "--depth", "sensor", "--odometry", "counting",
                                       "--map", "none", "--eval-every", "0", "--out", str(tmp_path / "cli"),
                                       "--no-progress"])
        assert res.exit_code in (0, 1), res.output  # 1: the run's health verdict, not the back-end
        assert len(calls) == 8
        bad = CliRunner().invoke(app, ["slam", str(sequence), "--odometry", "nope", "--out", str(tmp_path / "x")])
        assert bad.exit_code == 2 and "counting" in bad.output and "orb_pnp" in bad.output
    assert "counting" not in odometry_names()
