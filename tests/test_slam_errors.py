"""rtdepth.slam.errors by value: ATE statistics, alignments and RPE pairs computed by hand on tiny trajectories,
timestamp association limits, the metrics.json bundle, and the writable-HOME guard for evo."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rtdepth.slam import Trajectory, ate, ate_direct, rpe, trajectory_errors
from rtdepth.slam.errors import ensure_writable_home


def _line(xs, times=None, rotations=None, zigzag: float = 1.0) -> Trajectory:
    """Camera centres at (x_i, zigzag·(i mod 2), 0) (not collinear: Umeyama needs rank 2), identity rotations
    unless given, timestamps 0, 1, 2, ... unless given."""
    n = len(xs)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = xs
    poses[:, 1, 3] = zigzag * (np.arange(n) % 2)
    if rotations is not None:
        poses[:, :3, :3] = rotations
    return Trajectory(np.arange(n, dtype=float) if times is None else np.asarray(times, float), poses)


def test_ate_statistics_by_hand_without_alignment():
    ref = _line([0.0, 1.0, 2.0, 3.0])
    est = Trajectory(ref.timestamps, ref.poses.copy())
    est.poses[:, 2, 3] = [0.0, 1.0, 2.0, 3.0]  # per-pose errors e = 0, 1, 2, 3 (along z)
    r = ate(est, ref, "none")
    e = np.array([0.0, 1.0, 2.0, 3.0])
    assert r["rmse"] == pytest.approx(np.sqrt(np.mean(e ** 2)))  # sqrt(14/4)
    assert (r["mean"], r["median"], r["max"]) == pytest.approx((1.5, 1.5, 3.0))
    assert r["std"] == pytest.approx(np.sqrt(1.25))  # population std of 0..3
    assert (r["n"], r["align"], r["scale"]) == (4, "none", 1.0)
    assert set(r) == {"rmse", "mean", "median", "max", "std", "n", "align", "scale"}


def test_ate_alignment_recovers_the_transform_and_scale():
    rng = np.random.default_rng(0)
    ref = _line(np.arange(6.0))
    ref.poses[:, 1:3, 3] = rng.normal(0, 1, (6, 2))
    R = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    t = np.array([1.0, 2.0, -1.0])
    est_poses = ref.poses.copy()
    est_poses[:, :3, :3] = R @ ref.poses[:, :3, :3]
    est_poses[:, :3, 3] = 2.0 * ref.poses[:, :3, 3] @ R.T + t  # est = 2·R·ref + t
    est = Trajectory(ref.timestamps, est_poses)
    sim3, se3 = ate(est, ref, "sim3"), ate(est, ref, "se3")
    assert sim3["rmse"] < 1e-9 and sim3["scale"] == pytest.approx(0.5) and sim3["align"] == "sim3"
    np.testing.assert_allclose(sim3["rotation"], R.T, atol=1e-9)  # the estimate is mapped onto the reference
    np.testing.assert_allclose(sim3["translation"], -0.5 * R.T @ t, atol=1e-9)
    assert np.shape(se3["rotation"]) == (3, 3) and np.shape(se3["translation"]) == (3,)
    assert se3["scale"] == 1.0 and se3["rmse"] > 0.5  # a rigid fit cannot remove the factor 2
    assert se3["rmse"] == pytest.approx(ate_direct(est.positions, ref.positions), rel=1e-9)
    assert ate_direct(est.positions, ref.positions) > 0.5 and ate_direct(est.positions, ref.positions, True) < 1e-9


def test_association_by_timestamp_and_minimum_poses():
    ref = _line(np.arange(5.0))
    late = _line(np.arange(5.0), times=np.arange(5.0) + 0.02)
    with pytest.raises(ValueError, match=r"^cannot associate the trajectories by timestamp \(max_diff=0.01 s\)"):
        ate(late, ref)
    with pytest.raises(ValueError, match=r"max_diff=0.01 s"):
        rpe(late, ref)
    partly = _line(np.arange(5.0), times=[0.0, 1.0, 2.02, 3.02, 4.02])
    with pytest.raises(ValueError, match=r"^only 2 poses associate within 0.01 s; need at least 3$"):
        ate(partly, ref)
    assert ate(late, ref, max_diff=0.05)["n"] == 5 and rpe(late, ref, max_diff=0.05)["n"] == 4
    assert ate(_line([0.0, 1.0, 2.0]), _line([0.0, 1.0, 2.0]))["n"] == 3  # three poses are enough
    with pytest.raises(ValueError, match=r"^only 2 poses associate within 0.2 s; need at least 3$"):
        ate(_line([0.0, 1.0]), _line([0.0, 1.0]), max_diff=0.2)
    with pytest.raises(ValueError, match=r"^estimate trajectory needs at least 2 poses, got 1$"):
        ate(_line([0.0]), ref)
    with pytest.raises(ValueError, match=r"^reference trajectory needs at least 2 poses, got 1$"):
        rpe(ref, _line([0.0]))
    for fn in (ate, rpe):
        with pytest.raises(ValueError, match=r"align must be one of \('se3', 'sim3', 'none'\), got 'bad'"):
            fn(ref, ref, align="bad")


def test_rpe_pairs_and_scale_by_hand():
    ref = _line(np.arange(5.0))
    est = _line(2.0 * np.arange(5.0), zigzag=2.0)  # every step (1, ±1) twice as long: error √2 per step
    r = rpe(est, ref)
    assert (r["trans_rmse"], r["trans_mean"], r["rot_rmse"], r["rot_mean"]) == pytest.approx((2 ** .5, 2 ** .5, 0, 0))
    assert (r["n"], r["delta"], r["align"], r["scale"]) == (4, 1, "se3", 1.0)
    r2 = rpe(est, ref, delta=2)  # consecutive pairs 2 frames apart: (0, 2), (2, 4) — not all pairs (3)
    assert (r2["n"], r2["delta"]) == (2, 2) and r2["trans_rmse"] == pytest.approx(2.0)  # steps (2, 0)
    s = rpe(est, ref, align="sim3")  # scaled by 1/2 first: no error left
    assert s["scale"] == pytest.approx(0.5) and s["trans_rmse"] < 1e-9 and s["align"] == "sim3"
    n = rpe(est, ref, align="none")
    assert n["scale"] == 1.0 and n["trans_rmse"] == pytest.approx(2 ** .5)
    assert set(r) == {"delta", "align", "scale", "trans_rmse", "trans_mean", "rot_rmse", "rot_mean", "n"}


def test_rpe_rotation_in_degrees():
    rot = np.tile(np.eye(3), (5, 1, 1))
    rot[2] = Rotation.from_euler("z", 10, degrees=True).as_matrix()  # one frame turned by 10°
    r = rpe(_line(np.zeros(5), rotations=rot, zigzag=0.0), _line(np.zeros(5), zigzag=0.0))
    e = np.array([0.0, 10.0, 10.0, 0.0])  # the pairs (1, 2) and (2, 3) see it
    assert r["rot_rmse"] == pytest.approx(np.sqrt(np.mean(e ** 2))) and r["rot_mean"] == pytest.approx(5.0)


def test_trajectory_errors_bundles_both_alignments():
    ref = _line(np.arange(5.0))
    est = _line(2.0 * np.arange(5.0), times=np.arange(5.0) + 0.02, zigzag=2.0)
    out = trajectory_errors(est, ref, max_diff=0.05)
    assert set(out) == {"ate_se3", "ate_sim3", "rpe", "rpe_sim3"}
    assert out["ate_se3"] == ate(est, ref, "se3", 0.05) and out["ate_sim3"] == ate(est, ref, "sim3", 0.05)
    assert out["rpe"] == rpe(est, ref, 1, "se3", 0.05) and out["rpe_sim3"] == rpe(est, ref, 1, "sim3", 0.05)
    assert out["rpe"]["delta"] == 1 and out["rpe_sim3"]["scale"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="max_diff=0.01 s"):
        trajectory_errors(est, ref)


def test_ensure_writable_home(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    ensure_writable_home()
    assert os.environ["HOME"] == str(tmp_path)  # a writable folder is kept
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for bad in (str(tmp_path / "missing"), str(a_file), None):
        if bad is None:
            monkeypatch.delenv("HOME")
        else:
            monkeypatch.setenv("HOME", bad)
        ensure_writable_home()
        home = os.environ["HOME"]
        assert home != bad and os.path.isdir(home) and os.path.basename(home).startswith("rtdepth-home-")
        os.rmdir(home)
