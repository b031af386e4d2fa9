"""Degeneracy of dense point-to-plane odometry (rtdepth.slam.degeneracy): a single plane leaves three
directions unconstrained, a corner of three planes none; remapping keeps the dense solution only along the
constrained ones; the VO reports a texture-less wall as lost instead of sliding along it."""

from __future__ import annotations

import numpy as np
import pytest

from rtdepth.slam.degeneracy import degenerate_directions, plane_information, remap
from rtdepth.slam.geometry import rodrigues_to_matrix
from rtdepth.slam.vo import VisualOdometry, VOConfig

K = np.array([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]])
H, W = 96, 128


def _rays() -> np.ndarray:
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    return np.dstack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]])


def _corner() -> np.ndarray:
    """Depth of a camera looking into a room corner: walls x = 0.6, y = 0.5 (floor), back wall z = 3."""
    r = _rays()
    t = np.full((H, W), 3.0)
    with np.errstate(divide="ignore"):
        for axis, dist in ((0, 0.6), (1, 0.5)):
            hit = np.where(r[..., axis] > 0, dist / r[..., axis], np.inf)
            t = np.minimum(t, hit)
    return t  # the ray's z component is 1, so its parameter is the depth


def test_a_plane_has_three_free_directions_a_corner_none():
    Hp, s, n = plane_information(np.full((H, W), 2.0), K)
    assert s == pytest.approx(2.0) and n > 1000
    ev, constrained, ratio = degenerate_directions(Hp, 5e-3)
    assert constrained.shape[1] == 3 and ratio < 1e-6
    # the free directions: in-plane translations (x, y) and the rotation about the normal (z)
    free = np.eye(6) - constrained @ constrained.T
    assert free[3, 3] == pytest.approx(1, abs=1e-6) and free[4, 4] == pytest.approx(1, abs=1e-6)
    assert free[2, 2] == pytest.approx(1, abs=1e-6) and free[5, 5] == pytest.approx(0, abs=1e-6)
    _, constrained, ratio = degenerate_directions(plane_information(_corner(), K)[0], 5e-3)
    assert constrained.shape[1] == 6 and ratio > 5e-3


def test_remap_keeps_the_constrained_part_only():
    Hp, s, _ = plane_information(np.full((H, W), 2.0), K)
    _, constrained, _ = degenerate_directions(Hp, 5e-3)
    pred = rodrigues_to_matrix(np.array([0.0, 0.1, 0.0]), np.array([1.0, 0.0, 0.0]))
    delta = rodrigues_to_matrix(np.zeros(3), np.array([0.1, 0.02, 0.05]))  # slides in x, y; moves in z
    out = np.linalg.inv(pred) @ remap(pred, pred @ delta, constrained, s)
    assert out[:3, 3] == pytest.approx([0.0, 0.0, 0.05], abs=1e-9)
    assert np.allclose(remap(pred, pred @ delta, np.eye(6), s), pred @ delta)  # nothing degenerate: unchanged


def test_vo_reports_a_textureless_wall_as_lost():
    rng = np.random.default_rng(0)
    textured = (rng.uniform(0, 255, (H // 4, W // 4, 3))).astype(np.uint8).repeat(4, 0).repeat(4, 1)
    ramp = np.repeat(np.linspace(90, 110, W, dtype=np.float32)[None, :, None], H, 0).repeat(3, 2).astype(np.uint8)
    # a wall at 2 m with a shallow 3 cm bump: exactly planar, Open3D's ICP fails outright (a singular system);
    # the bump makes it solvable but ill-conditioned, which is where it slides (the rendered-wall case)
    yy, xx = np.mgrid[:H, :W]
    wall = (2.0 - 0.03 * np.exp(-((xx - 90) ** 2 + (yy - 30) ** 2) / 50.0)).astype(np.float32)
    vo = VisualOdometry(K, VOConfig(min_matches=10, min_inliers=8))
    for t in range(2):
        assert vo.track(textured, wall, float(t)).ok  # textured: features, PnP
    res = vo.track(ramp, wall, 2.0)  # the same wall without texture: only dense ICP is left
    assert not res.ok and "degenerate geometry (3 of 6" in res.reason and res.method == "dense-remapped"
    assert np.isfinite(res.pose).all()
    off = VisualOdometry(K, VOConfig(min_matches=10, min_inliers=8, degenerate_ratio=0.0))
    for t in range(2):
        off.track(textured, wall, float(t))
    assert off.track(ramp, wall, 2.0).method == "dense"  # without the check the slide is accepted
