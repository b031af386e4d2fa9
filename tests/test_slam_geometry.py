"""Pure parts of rtdepth.slam: Umeyama, evo's ATE/RPE against direct computations, TUM files, 7-Scenes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rtdepth.slam import Trajectory, VOConfig, VisualOdometry, ate, ate_direct, read_tum, rpe, write_tum
from rtdepth.slam.geometry import (backproject, inverse, matrix_to_rodrigues, project, rodrigues_to_matrix,
                                   umeyama)


def _random_trajectory(n: int, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    pos = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    rots = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.03, (n, 3)), axis=0)).as_matrix()
    poses[:, :3, :3], poses[:, :3, 3] = rots, pos
    return Trajectory(np.arange(n) * 0.1, poses)


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 3))
    R = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    t, s = np.array([1.0, -2.0, 0.5]), 1.7
    y = s * x @ R.T + t
    R2, t2, s2 = umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(R2, R, atol=1e-10)
    np.testing.assert_allclose(t2, t, atol=1e-10)
    assert s2 == pytest.approx(s, abs=1e-10)
    assert umeyama(x, y)[2] == 1.0  # no scale without with_scale


def test_evo_ate_matches_direct_umeyama_rmse():
    ref = _random_trajectory(40)
    rng = np.random.default_rng(2)
    est_poses = ref.poses.copy()
    G = rodrigues_to_matrix([0.2, 0.1, -0.4], [3.0, 1.0, -2.0])
    est_poses = np.einsum("ij,njk->nik", G, est_poses)
    est_poses[:, :3, 3] = 0.6 * est_poses[:, :3, 3] + rng.normal(0, 0.005, (40, 3))
    est = Trajectory(ref.timestamps, est_poses)
    for align, scale in (("se3", False), ("sim3", True)):
        direct = ate_direct(est.positions, ref.positions, with_scale=scale)
        assert ate(est, ref, align)["rmse"] == pytest.approx(direct, rel=1e-9)
    # with a scale error, only Sim(3) alignment removes it
    assert ate(est, ref, "sim3")["rmse"] < 0.02 < ate(est, ref, "se3")["rmse"]
    assert ate(est, ref, "sim3")["scale"] == pytest.approx(1 / 0.6, rel=0.02)


def test_rpe_zero_under_a_global_transform_and_one_rotation_jump():
    n = 11
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 3] = np.stack([np.arange(n) * 0.1, np.zeros(n), np.zeros(n)], 1)  # pure translations
    ref = Trajectory(np.arange(n, dtype=float), poses)
    G = rodrigues_to_matrix([0.0, 0.7, 0.2], [1.0, 2.0, 3.0])
    moved = Trajectory(ref.timestamps, np.einsum("ij,njk->nik", G, poses))
    r = rpe(moved, ref)
    assert r["trans_rmse"] < 1e-12 and r["rot_rmse"] < 1e-6
    theta = 3.0  # degrees, applied from frame k on (est_i = ref_i · R for i >= k)
    R = rodrigues_to_matrix([0, 0, np.radians(theta)], [0, 0, 0])
    jumped = poses.copy()
    jumped[5:] = jumped[5:] @ R
    r = rpe(Trajectory(ref.timestamps, jumped), ref)
    # only the step 4→5 has a rotation error θ; the others' errors are pure translations
    assert r["rot_rmse"] == pytest.approx(theta / np.sqrt(n - 1), rel=1e-6)


def test_tum_round_trip(tmp_path):
    traj = _random_trajectory(12, seed=3)
    path = write_tum(tmp_path / "t.txt", traj)
    back = read_tum(path)
    np.testing.assert_allclose(back.timestamps, traj.timestamps, atol=1e-6)
    np.testing.assert_allclose(back.poses, traj.poses, atol=1e-7)
    assert ate(path, traj)["rmse"] < 1e-6  # a TUM path is accepted wherever a trajectory is
    (tmp_path / "bad.txt").write_text("0 1 2 3 0 0 0\n")
    with pytest.raises(ValueError, match=r"bad.txt:1: expected 8 fields"):
        read_tum(tmp_path / "bad.txt")


def test_projection_round_trip_and_rodrigues():
    K = np.array([[200.0, 0, 127.5], [0, 210.0, 95.5], [0, 0, 1]])
    uv = np.array([[0.0, 0.0], [100.3, 50.7], [255.0, 191.0]])
    z = np.array([1.0, 2.5, 7.0])
    np.testing.assert_allclose(project(backproject(uv, z, K), K), uv, atol=1e-12)
    T = rodrigues_to_matrix([0.1, -0.2, 0.3], [1, 2, 3])
    rv, tv = matrix_to_rodrigues(T)
    np.testing.assert_allclose(rodrigues_to_matrix(rv, tv), T, atol=1e-12)
    np.testing.assert_allclose(inverse(T) @ T, np.eye(4), atol=1e-12)


def test_config_and_input_checks():
    with pytest.raises(ValueError, match="refine"):
        VOConfig(refine="magic")
    with pytest.raises(ValueError, match="min_inliers"):
        VOConfig(min_inliers=3)
    with pytest.raises(ValueError, match="unknown VOConfig option"):
        VOConfig.from_dict({"n_feature": 10})
    vo = VisualOdometry(np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]]))
    with pytest.raises(ValueError, match="rgb must be a uint8 HxWx3"):
        vo.track(np.zeros((48, 64), np.uint8), np.zeros((48, 64), np.float32), 0.0)
    with pytest.raises(ValueError, match="depth must be an HxW array matching rgb"):
        vo.track(np.zeros((48, 64, 3), np.uint8), np.zeros((40, 64), np.float32), 0.0)
    # bad content is a reported loss, never an exception
    r = vo.track(np.zeros((48, 64, 3), np.uint8), np.ones((48, 64), np.float32), 0.0)
    assert not r.ok and "blank image" in r.reason
    noise = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    r = vo.track(noise, np.zeros((48, 64), np.float32), 1.0)
    assert not r.ok and "no valid depth" in r.reason
    assert len(vo.trajectory) == 2


def test_sevenscenes_reader(tmp_path):
    import cv2

    from rtdepth.data.readers import load_dataset

    seq = tmp_path / "seq-01"
    seq.mkdir()
    rgb = np.full((6, 8, 3), 120, np.uint8)
    depth = np.full((6, 8), 1500, np.uint16)
    depth[0, 0], depth[1, 1] = 65535, 0
    pose = rodrigues_to_matrix([0.1, 0.2, 0.3], [1, 2, 3])
    for i in range(2):
        cv2.imwrite(str(seq / f"frame-{i:06d}.color.png"), rgb)
        cv2.imwrite(str(seq / f"frame-{i:06d}.depth.png"), depth)
        np.savetxt(seq / f"frame-{i:06d}.pose.txt", pose)
    ds = load_dataset("7scenes", str(tmp_path))
    assert len(ds) == 2
    s = ds[1]
    d = s["depth"][0].numpy()
    assert d[0, 0] == 0 and d[1, 1] == 0 and d[2, 2] == pytest.approx(1.5)
    np.testing.assert_allclose(s["pose"].numpy(), pose, atol=1e-6)
    assert s["K"][0, 0] == 585.0 and s["meta"]["timestamp"] == pytest.approx(1 / 30)


# --- rtdepth.slam.geometry by value, function by function ------------------------------------------------------
def test_check_K_and_check_pose_accept_and_refuse():
    from rtdepth.slam.geometry import check_K, check_pose

    K = check_K([[500, 0, 320], [0, 400, 240], [0, 0, 1]])
    assert K.dtype == np.float64 and K[0, 0] == 500.0
    with pytest.raises(ValueError, match=r"^K must be a finite 3x3 intrinsic matrix, got shape \(2, 3\)$"):
        check_K(np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"finite 3x3 intrinsic matrix, got shape \(3, 3\)"):
        check_K(np.full((3, 3), np.nan))
    for fx, fy in ((0.0, 1.0), (1.0, 0.0), (-1.0, 1.0)):
        with pytest.raises(ValueError, match=rf"^K must have positive focal lengths, got fx={fx}, fy={fy}$"):
            check_K([[fx, 0, 1], [0, fy, 1], [0, 0, 1]])
    T = np.eye(4)
    T[3] = [5e-7, 0, 0, 1 + 5e-7]  # within the tolerance of 1e-6
    assert check_pose(T).dtype == np.float64
    assert check_pose(np.eye(4, dtype=np.int64)).dtype == np.float64
    with pytest.raises(ValueError, match=r"^cam must be a finite 4x4 matrix, got shape \(3, 4\)$"):
        check_pose(np.eye(4)[:3], "cam")
    with pytest.raises(ValueError, match=r"^pose must be a finite 4x4 matrix, got shape \(4, 4\)$"):
        check_pose(np.full((4, 4), np.inf))
    T[3] = [0, 0, 1e-3, 1]
    with pytest.raises(ValueError, match=r"^cam: last row must be \[0, 0, 0, 1\], got \[0.0, 0.0, 0.001, 1.0\]$"):
        check_pose(T, "cam")


def test_backproject_project_and_sample_depth_by_hand():
    from rtdepth.slam.geometry import sample_depth

    K = np.array([[500.0, 0, 320], [0, 400.0, 240], [0, 0, 1]])  # fx ≠ fy, cx ≠ cy
    P = backproject([[420.0, 140.0], [320.0, 240.0]], [2.0, 3.0], K)
    np.testing.assert_allclose(P, [[100 * 2 / 500, -100 * 2 / 400, 2.0], [0.0, 0.0, 3.0]], atol=1e-15)
    grid = backproject(np.array([[[420.0, 140.0]], [[320.0, 240.0]]]), np.array([[2.0], [3.0]]), K)  # [2,1,·]
    np.testing.assert_array_equal(grid, P)  # any layout of N pixels and N depths is flattened first
    np.testing.assert_allclose(project([[0.4, -0.5, 2.0], [1.0, 1.0, 4.0]], K),
                               [[420.0, 140.0], [500 / 4 + 320, 400 / 4 + 240]], atol=1e-12)
    depth = np.arange(1, 13, dtype=np.float32).reshape(3, 4)  # H=3, W=4, no zero inside
    uv = np.array([[1.4, 0.6], [3.4, 2.4], [-0.6, 1.0], [3.6, 1.0], [1.0, -0.6], [1.0, 2.6], [0.0, 0.0],
                   [0.0, 2.0], [3.0, 0.0]])
    np.testing.assert_array_equal(sample_depth(depth, uv), [6.0, 12.0, 0.0, 0.0, 0.0, 0.0, 1.0, 9.0, 4.0])
    assert sample_depth(depth, np.array([[2.0, 1.0]])).dtype == np.float64


def test_transform_inverse_and_orthonormalize_by_hand():
    from rtdepth.slam.geometry import orthonormalize, transform_points

    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90° about z
    T[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_allclose(transform_points(T, np.array([[1.0, 0, 0], [0, 1.0, 1.0]])),
                               [[1.0, 3.0, 3.0], [0.0, 2.0, 4.0]])
    Ti = inverse(T)
    np.testing.assert_allclose(Ti[:3, :3], np.array(T[:3, :3]).T)
    np.testing.assert_allclose(Ti[:3, 3], [-2.0, 1.0, -3.0])  # −Rᵀt
    np.testing.assert_array_equal(Ti[3], [0, 0, 0, 1])
    noisy = T.copy()
    noisy[:3, :3] += 1e-3 * np.random.default_rng(0).normal(size=(3, 3))
    noisy[3] = [0.1, 0, 0, 1.0]
    before = noisy.copy()
    o = orthonormalize(noisy)
    np.testing.assert_array_equal(noisy, before)  # the input is not touched
    np.testing.assert_allclose(o[:3, :3] @ o[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(o[:3, :3]) == pytest.approx(1.0) and np.abs(o[:3, :3] - T[:3, :3]).max() < 3e-3
    np.testing.assert_array_equal(o[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(o[:3, 3], T[:3, 3])
    flip = np.diag([1.0, 1.0, -1.0, 1.0])  # a reflection: the nearest rotation, never a det −1 matrix
    of = orthonormalize(flip)
    assert np.linalg.det(of[:3, :3]) == pytest.approx(1.0)
    np.testing.assert_allclose(of[:3, :3] @ of[:3, :3].T, np.eye(3), atol=1e-12)


def test_rotation_angle_and_motion_size_by_hand():
    from rtdepth.slam.geometry import motion_size, rotation_angle_deg

    for deg in (0.0, 30.0, 90.0, 180.0):
        R = Rotation.from_rotvec(np.radians(deg) * np.array([1.0, 2.0, 2.0]) / 3).as_matrix()
        assert rotation_angle_deg(R) == pytest.approx(deg, abs=1e-6)
    assert rotation_angle_deg(np.eye(3) * (1 + 1e-9)) == 0.0  # trace a hair above 3: clipped, not NaN
    T = rodrigues_to_matrix([0.0, 0.0, np.radians(45.0)], [3.0, 4.0, 0.0])
    assert motion_size(T) == pytest.approx((5.0, 45.0))


def test_rodrigues_against_scipy_small_and_near_pi():
    rng = np.random.default_rng(3)
    for rv in [rng.normal(size=3) for _ in range(4)] + [np.array([0.0, 0.0, 2.5])]:
        T = rodrigues_to_matrix(rv, [1.0, -2.0, 0.5])
        np.testing.assert_allclose(T[:3, :3], Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)
        np.testing.assert_array_equal(T[:3, 3], [1.0, -2.0, 0.5])
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
        r2, t2 = matrix_to_rodrigues(T)
        np.testing.assert_allclose(rodrigues_to_matrix(r2, t2), T, atol=1e-10)
        if np.linalg.norm(rv) < np.pi:
            np.testing.assert_allclose(r2, rv, atol=1e-10)
    np.testing.assert_array_equal(rodrigues_to_matrix([0.0, 0.0, 1e-13], [0, 0, 0]), np.eye(4))
    edge = rodrigues_to_matrix([0.0, 0.0, 1e-12], [0, 0, 0])  # θ = 1e-12 is not below the cut: the formula
    assert edge[1, 0] == np.sin(1e-12) and edge[0, 1] == -np.sin(1e-12)
    r0, t0 = matrix_to_rodrigues(rodrigues_to_matrix([0, 0, 0], [1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(r0, np.zeros(3))
    np.testing.assert_array_equal(t0, [1.0, 2.0, 3.0])
    for axis in (np.array([1.0, 2.0, 2.0]) / 3, np.array([0.0, -0.6, 0.8]), np.array([1.0, 0.0, 0.0])):
        for angle in (np.pi, np.pi - 1e-7):  # the symmetric-part branch
            R = Rotation.from_rotvec(angle * axis).as_matrix()
            T = np.eye(4)
            T[:3, :3] = R
            rv, _ = matrix_to_rodrigues(T)
            assert np.linalg.norm(rv) == pytest.approx(angle, abs=1e-6)  # arccos near -1: ~1e-9
            np.testing.assert_allclose(Rotation.from_rotvec(rv).as_matrix(), R, atol=1e-6)


def test_umeyama_reflection_case_and_errors():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(20, 3))
    y = x * np.array([1.0, 1.0, -1.0])  # a mirror image: the best rotation, not the reflection
    R, t, s = umeyama(x, y, with_scale=True)
    assert np.linalg.det(R) == pytest.approx(1.0) and s < 1.0
    x2 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    R, t, s = umeyama(x2, 2.0 * x2 + [1.0, 2.0, 3.0], with_scale=True)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(t, [1.0, 2.0, 3.0], atol=1e-12)
    assert s == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"two \[N,3\] point sets of the same shape, got \(4, 3\) and \(3, 3\)"):
        umeyama(x2, x2[:3])
    with pytest.raises(ValueError, match=r"same shape, got \(4, 2\) and \(4, 2\)"):
        umeyama(x2[:, :2], x2[:, :2])
    with pytest.raises(ValueError, match=r"^umeyama needs at least 3 points, got 2$"):
        umeyama(x2[:2], x2[:2])
    R, t, s = umeyama(x2[:3], x2[:3])  # three points are enough
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


def test_geometry_at_the_edges_of_its_ranges():
    """Rounding just past ±1 in the angle's cosine, a focal below one pixel, integer input, a reflection with
    distinct singular values, and the near-π branch's sign convention and translation."""
    from rtdepth.slam.geometry import check_K, orthonormalize, rotation_angle_deg

    assert check_K([[0.5, 0, 1], [0, 0.5, 1], [0, 0, 1]])[0, 0] == 0.5  # a sub-pixel focal is still positive
    half_turn = np.diag([-1.0, -1.0, 1.0]) * (1 + 1e-12)  # cos θ a hair below −1
    assert rotation_angle_deg(half_turn) == 180.0
    assert rotation_angle_deg(np.eye(3) * (1 + 1e-12)) == 0.0
    T = np.eye(4)
    T[:3, :3] = half_turn
    T[:3, 3] = [1.0, 2.0, 3.0]
    rv, tv = matrix_to_rodrigues(T)
    np.testing.assert_allclose(rv, [0.0, 0.0, np.pi], atol=1e-9)  # w = 0: the axis is taken positive
    assert tv.shape == (3,) and tv.tolist() == [1.0, 2.0, 3.0]
    T[:3, :3] = np.eye(3) * (1 + 1e-12)
    assert matrix_to_rodrigues(T)[0].tolist() == [0.0, 0.0, 0.0]
    k = np.array([0.0, 0.6, 0.8])
    R = 2 * np.outer(k, k) - np.eye(3)  # π about k; R[0, 0] = −1 nudged below: diag((R + I)/2)[0] < 0
    R[0, 0] -= 4e-16
    T[:3, :3] = R
    rv, _ = matrix_to_rodrigues(T)
    assert np.isfinite(rv).all() and np.linalg.norm(rv) == pytest.approx(np.pi)
    np.testing.assert_allclose(Rotation.from_rotvec(rv).as_matrix(), 2 * np.outer(k, k) - np.eye(3), atol=1e-7)
    o = orthonormalize(np.array([[1, -1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))  # integers
    np.testing.assert_allclose(o[:3, :3], Rotation.from_euler("z", 45, degrees=True).as_matrix(), atol=1e-12)
    o = orthonormalize(np.diag([3.0, 2.0, -1.0, 1.0]))  # det < 0: flip the smallest singular direction
    np.testing.assert_allclose(o[:3, :3], np.eye(3), atol=1e-12)
