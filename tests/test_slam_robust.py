"""rtdepth.slam robustness: what a bad run, a bad solve or a diverged step does — a reason, never a crash.

- the summary of a run whose trajectory cannot be aligned (evo's degenerate-Umeyama GeometryException);
- an empty TSDF map saved (nothing written) and a run whose every frame is lost;
- the two-way reprojection refinement given NaN points or a NaN start pose;
- the fusion guard: a tracked step that jumps is not fused into the map; the VO's scale-free jump check.
"""

from __future__ import annotations

import numpy as np
import pytest

from rtdepth.slam import TSDFMap
from rtdepth.slam.ba import refine_two_way, two_way_residuals
from rtdepth.slam.geometry import backproject, project, rodrigues_to_matrix, transform_points
from rtdepth.slam.run import SlamConfig, SlamRunner, fusion_check
from rtdepth.slam.sequence import SlamFrame
from rtdepth.slam.vo import TrackResult, VisualOdometry

K = np.array([[120.0, 0, 63.5], [0, 120.0, 47.5], [0, 0, 1]])


@pytest.fixture(scope="module")
def frames():
    from rtdepth.data.synthetic.sequence import SequenceRenderer

    return list(SequenceRenderer("indoor", 4, (96, 128), seed=3))


def _moving(n: int) -> list[np.ndarray]:
    poses = []
    for i in range(n):
        p = np.eye(4)
        p[0, 3] = 0.1 * i
        poses.append(p)
    return poses


def test_summary_survives_a_degenerate_alignment(frames):
    # the same image four times: the estimate stands still while the reference moves -> every estimated
    # position is identical and evo's Umeyama raises GeometryException (not a ValueError)
    f = frames[0]
    runner = SlamRunner(f.K, f.rgb.shape[:2], "sensor", SlamConfig(map="none", eval_every=0))
    for i, pose in enumerate(_moving(4)):
        runner.step(SlamFrame(i, float(i), f.rgb, f.depth, pose, f"f{i}"))
    out = runner.summary()
    assert out["tracked"] == 4
    assert "GeometryException" in out["errors"]["error"] and "Umeyama" in out["errors"]["error"]


def test_empty_map_saves_nothing(tmp_path):
    m = TSDFMap(K, 128, 96)
    assert m.empty and m.save(tmp_path / "map") == {}
    assert not (tmp_path / "map").exists()
    m.integrate(np.full((96, 128, 3), 128, np.uint8), np.full((96, 128), 50.0, np.float32), np.eye(4))
    assert m.empty  # all depth beyond depth_trunc (4 m): nothing fused, still empty
    rgb, depth = m.render(np.eye(4))
    assert rgb.shape == (96, 128, 3) and not depth.any()
    assert len(m.mesh().triangles) == 0 and len(m.point_cloud().points) == 0


def test_run_with_every_frame_lost_finishes(frames, tmp_path):
    f = frames[0]
    runner = SlamRunner(f.K, f.rgb.shape[:2], "sensor", SlamConfig(eval_every=0))
    for i, pose in enumerate(_moving(3)):
        runner.step(SlamFrame(i, float(i), np.zeros_like(f.rgb), f.depth, pose, f"f{i}"))
    metrics = runner.finish(tmp_path / "run")
    assert metrics["tracked"] == 0 and len(metrics["bad_frames"]) == 3
    assert metrics["map"]["files"] == {} and "empty map" in metrics["map"]["note"]
    assert (tmp_path / "run" / "metrics.json").is_file()


def _two_view(rng: np.random.Generator):
    T = rodrigues_to_matrix(np.array([0.01, -0.02, 0.015]), np.array([0.05, 0.01, -0.02]))
    uv_kf = rng.uniform([5, 5], [120, 90], size=(40, 2))
    X_kf = backproject(uv_kf, rng.uniform(1.0, 3.0, 40), K)
    uv_cur = project(transform_points(T, X_kf), K)
    return T, X_kf, uv_kf, uv_cur


def test_two_way_refinement_drops_nan_matches():
    T, X_kf, uv_kf, uv_cur = _two_view(np.random.default_rng(0))
    X_cur = transform_points(T, X_kf)
    X_kf_bad, X_cur_bad = X_kf.copy(), X_cur.copy()
    X_kf_bad[:5] = np.nan
    X_cur_bad[5:8] = np.inf  # (numpy warns on the NaN products in the unguarded call below)
    start = rodrigues_to_matrix(np.zeros(3), np.array([0.03, 0.0, 0.0]))
    with pytest.raises(ValueError):  # what scipy does with them: the bug this guards against
        from scipy.optimize import least_squares

        least_squares(two_way_residuals, np.zeros(6), args=(K, X_kf_bad, uv_cur, X_cur_bad, uv_kf))
    out = refine_two_way(start, K, X_kf_bad, uv_cur, X_cur_bad, uv_kf)
    assert np.isfinite(out).all()
    assert np.abs(out[:3, 3] - T[:3, 3]).max() < 1e-4  # the finite matches still give the exact pose


def test_two_way_refinement_keeps_a_pose_it_cannot_refine():
    T, X_kf, uv_kf, uv_cur = _two_view(np.random.default_rng(1))
    nan_start = np.full((4, 4), np.nan)
    assert np.isnan(refine_two_way(nan_start, K, X_kf, uv_cur, X_kf, uv_kf)).all()  # unchanged, no raise
    start = rodrigues_to_matrix(np.zeros(3), np.array([0.02, 0.0, 0.0]))
    all_nan = np.full_like(X_kf, np.nan)
    assert np.array_equal(refine_two_way(start, K, all_nan, uv_cur, all_nan, uv_kf), start)


def test_fusion_check_values():
    a = np.eye(4)
    b = np.eye(4)
    b[2, 3] = 0.3
    assert fusion_check(a, b, 1.0, 30.0) is None
    assert fusion_check(None, b, 1.0, 30.0) is None  # the first frame
    assert "jump of 0.30 m" in fusion_check(a, b, 0.2, 30.0)
    c = rodrigues_to_matrix(np.array([0.0, np.radians(40.0), 0.0]), np.zeros(3))
    assert "40.0 deg" in fusion_check(a, c, 1.0, 30.0)
    assert "not finite" in fusion_check(a, np.full((4, 4), np.nan), 1.0, 30.0)
    with pytest.raises(ValueError, match="fuse_max_step"):
        SlamConfig(fuse_max_step=(0.0, 30.0))


def test_a_diverged_step_is_not_fused(frames, monkeypatch):
    runner = SlamRunner(frames[0].K, frames[0].rgb.shape[:2], "sensor", SlamConfig(eval_every=0))
    runner.step(SlamFrame(0, 0.0, frames[0].rgb, frames[0].depth, frames[0].pose, "f0"))
    assert runner.logs[-1].fused and runner.map.frames == 1
    vo = runner.vo
    real = vo.track

    def jumping(rgb, depth, t):  # the odometry "tracks" the frame but its pose is 10 m off
        res = real(rgb, depth, t)
        far = res.pose.copy()
        far[:3, 3] += [10.0, 0.0, 0.0]
        vo._poses[-1] = far
        return TrackResult(far, True, False, res.n_matches, res.n_inliers)

    monkeypatch.setattr(vo, "track", jumping)
    _, log = runner.step(SlamFrame(1, 1.0, frames[1].rgb, frames[1].depth, frames[1].pose, "f1"))
    assert log.ok and not log.fused and "fusion skipped: jump of 9.9" in log.fusion_note  # 10 m minus the true step
    assert runner.map.frames == 1
    assert runner.summary()["fusion_skipped"][0]["index"] == 1


def test_vo_reports_a_translation_jump(frames):
    vo = VisualOdometry(frames[0].K, initial_pose=frames[0].pose)
    vo.track(frames[0].rgb, frames[0].depth, 0.0)
    med = vo.keyframe.median_depth
    assert med == pytest.approx(float(np.median(frames[0].depth[frames[0].depth > 0])), rel=1e-3)
    near = frames[0].pose.copy()
    near[:3, 3] += [0.2 * med, 0, 0]
    far = frames[0].pose.copy()
    far[:3, 3] += [0.8 * med, 0, 0]
    assert vo._jump(near) is None
    assert "median depth" in vo._jump(far)
    assert "implausible jump" in vo._jump(frames[0].pose @ rodrigues_to_matrix(np.array([0, 1.0, 0]), np.zeros(3)))


def test_model_source_gets_the_cameras_focal(frames):
    import torch

    from rtdepth.slam.sources import ModelDepth, load_depth_source

    f = frames[0]

    class Canonical:  # depth = f_in / 100 m everywhere: what a canonical-camera model does with the focal
        input_size = f.rgb.shape[:2]  # the frame's own size: the focal at the input is the camera's fx
        canonical_focal = 100.0

        def __call__(self, x, focal=None):
            f_in = torch.as_tensor(focal).reshape(-1, 1, 1, 1)
            return torch.full((x.shape[0], 1, *x.shape[-2:]), -1.0) if focal is None else \
                torch.ones(x.shape[0], 1, *x.shape[-2:]) * f_in / 100.0

    class Plain:  # a fixed-camera model: called without the focal
        input_size = (32, 48)

        def __call__(self, x):
            return torch.full((x.shape[0], 1, *x.shape[-2:]), 2.0)

    runner = SlamRunner(f.K, f.rgb.shape[:2], Canonical(), SlamConfig(map="none", eval_every=0))
    assert np.allclose(runner.source(f.rgb, f), f.K[0, 0] / 100.0)
    plain = ModelDepth(Plain(), "plain")
    plain.bind_camera(f.K)
    assert np.allclose(plain(f.rgb, f), 2.0)
    with pytest.raises(ValueError, match="backend must be one of"):
        load_depth_source("src/rtdepth/assets/models/speed_synth_indoor", backend="tensorflow")


def test_a_video_above_the_pixel_limit_is_refused_before_decoding(tmp_path, monkeypatch):
    import cv2

    from rtdepth.slam.sequence import open_sequence

    path = tmp_path / "v.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for _ in range(2):
        w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()
    monkeypatch.setenv("RTDEPTH_MAX_PIXELS", "1000")  # the one limit of every reader, configured
    with pytest.raises(ValueError, match=r"v\.mp4: image is 64x48 = 3072 pixels; the limit is 1000 pixels"):
        open_sequence(path, intrinsics="50,50,32,24")
    monkeypatch.delenv("RTDEPTH_MAX_PIXELS")
    assert len(open_sequence(path, intrinsics="50,50,32,24")) == 2
