"""Tracking health (rtdepth.slam.health): each check on hand-made cases, the run's verdict, and the case of
the issue — 7-Scenes with a synthetic-only depth model is flagged, with the sensor's depth it is not."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rtdepth.slam.health import (Check, HealthConfig, Reason, confidence, depth_consistency, failed_reasons,
                                 run_status, step_checks)
from rtdepth.slam.run import SlamConfig, run_slam

K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
H, W = 120, 160
MODEL = Path(__file__).resolve().parents[1] / "src/rtdepth/assets/models/speed_synth_indoor"


def _T(t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = t
    return T


def _texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    import cv2

    g = cv2.GaussianBlur(rng.uniform(0, 255, (H, W)).astype(np.float32), (0, 0), 2.0)
    return np.clip((g - g.mean()) * 4 + 128, 0, 255).astype(np.uint8)


def test_check_margin_score_and_confidence():
    low = Check(0.4, 0.5, True, Reason.DEPTH_INCONSISTENT)  # at least 0.5: fails, margin 0.8, score 0.4
    assert not low.passed and low.margin == pytest.approx(0.8) and low.score == pytest.approx(0.4)
    fast = Check(1.5, 3.0, False, Reason.TOO_FAST)  # at most 3: margin 2, score 1
    assert fast.passed and fast.score == 1.0
    at = Check(3.0, 3.0, False, Reason.TOO_FAST)  # exactly at the threshold passes with score 0.5
    assert at.passed and at.score == 0.5
    checks = {"a": low, "b": fast}
    assert confidence(checks) == pytest.approx(0.4) and failed_reasons(checks) == [Reason.DEPTH_INCONSISTENT]
    assert confidence({}) == 1.0
    assert Reason("too few PnP inliers") is Reason.FEW_INLIERS and str(Reason.JUMP) == "implausible jump"


def test_depth_consistency_of_a_plane():
    z0, t = 2.0, 0.3
    kf = np.full((H, W), z0, np.float32)
    # the camera moved 0.3 m towards a fronto-parallel wall: it now sees the wall at 1.7 m
    cur = np.full((H, W), z0 - t, np.float32)
    T_cur_kf = _T((0, 0, -t))  # a keyframe point p maps to p - (0, 0, t) in the current camera
    good = depth_consistency(kf, cur, K, T_cur_kf, step=2)
    assert good["agree"] == 1.0 and good["log_scale"] == pytest.approx(0.0, abs=1e-6)
    assert 0.5 < good["overlap"] <= 1.0
    # the same depth with the step ignored (identity): every sample is 0.3 m off, beyond 5 % + 1 cm
    still = depth_consistency(kf, cur, K, np.eye(4), step=2)
    assert still["agree"] == 0.0 and still["log_scale"] == pytest.approx(np.log((z0 - t) / z0), rel=1e-6)
    # a depth source whose scale changed by 20 % between the frames
    scaled = depth_consistency(kf, 1.2 * kf, K, np.eye(4), step=2)
    assert scaled["agree"] == 0.0 and scaled["log_scale"] == pytest.approx(np.log(1.2), rel=1e-6)
    # a step that moves every point out of view: no overlap
    assert depth_consistency(kf, kf, K, _T((50.0, 0, 0)))["overlap"] == 0.0


def test_photometric_consistency_of_a_shift():
    """A texture moved 1.5 px to the right by a sideways camera step on a wall: the warp with the true step
    aligns it (small residual), no motion does not, and the opposite step is worse than no motion."""
    import cv2

    z0 = 2.0
    g = _texture()
    du = 1.5
    shifted = cv2.warpAffine(g, np.float32([[1, 0, du], [0, 1, 0]]), (W, H), borderMode=cv2.BORDER_REFLECT)
    depth = np.full((H, W), z0, np.float32)
    T = _T((du * z0 / K[0, 0], 0, 0))  # x' = x + t: pixels move by fx·t/z = du
    c = depth_consistency(depth, depth, K, T, step=2, gray_kf=g, gray_cur=shifted)
    assert c["photo"] < 0.25 * c["photo_static"]
    checks = step_checks(HealthConfig(), consistency=c)
    assert checks["photometric"].passed
    wrong = depth_consistency(depth, depth, K, _T((-du * z0 / K[0, 0], 0, 0)), step=2, gray_kf=g, gray_cur=shifted)
    assert not step_checks(HealthConfig(), consistency=wrong)["photometric"].passed


def test_motion_checks_for_the_frame_rate():
    cfg = HealthConfig()  # 3 m/s, 300 deg/s, 30 m/s^2
    dt = 1 / 30
    ok = step_checks(cfg, step=_T((0.01, 0, 0)), deviation=_T((0.002, 0, 0)), dt=dt)  # 0.3 m/s, 1.8 m/s^2
    assert not failed_reasons(ok)
    fast = step_checks(cfg, step=_T((0.2, 0, 0)), deviation=_T((0.05, 0, 0)), dt=dt)  # 6 m/s, 45 m/s^2
    assert set(failed_reasons(fast)) == {Reason.TOO_FAST, Reason.ACCELERATION}
    assert fast["speed"].value == pytest.approx(6.0) and fast["acceleration"].value == pytest.approx(45.0)
    from rtdepth.slam.geometry import rodrigues_to_matrix

    spin = step_checks(cfg, step=rodrigues_to_matrix(np.array([0, np.radians(12.0), 0]), np.zeros(3)), dt=dt)
    assert spin["angular_speed"].value == pytest.approx(360.0) and failed_reasons(spin) == [Reason.TOO_FAST_ROTATION]
    # the same step one second apart is slow
    assert not failed_reasons(step_checks(cfg, step=_T((0.2, 0, 0)), deviation=_T((0.05, 0, 0)), dt=1.0))
    ratio = step_checks(cfg, n_matches=200, n_inliers=40, fitness=0.9)
    assert failed_reasons(ratio) == [Reason.LOW_INLIER_RATIO] and ratio["inlier_ratio"].value == 0.2


def test_run_status_verdicts():
    good = {"ok": True, "reliable": True, "reasons": []}
    shaky = {"ok": True, "reliable": False, "reasons": [Reason.ACCELERATION.value]}
    lost = {"ok": False, "reliable": False, "reasons": [Reason.FEW_INLIERS.value]}
    blank = {"ok": False, "reliable": False, "bad": True, "reasons": [Reason.BLANK_IMAGE.value]}
    assert run_status([good] * 95 + [shaky] * 5 + [blank] * 30)["status"] == "ok"  # bad input not counted
    v = run_status([good] * 80 + [shaky] * 20)
    assert v["status"] == "uncertain" and "20 %" in v["reasons"][0] and "acceleration" in v["reasons"][0]
    assert run_status([good] * 40 + [shaky] * 60)["status"] == "failed"
    v = run_status([good] * 40 + [lost] * 60)
    assert v["status"] == "failed" and "60 % of the frames lost (>= 50 %): too few PnP inliers 60" in v["reasons"][0]
    assert v["counts"] == {"too few PnP inliers": 60}
    v = run_status([good] * 85 + [lost] * 15)  # tracked, but 15 % lost
    assert v["status"] == "uncertain" and "15 % of the frames lost (>= 10 %)" in v["reasons"][0]
    assert run_status([blank])["status"] == "failed"


def test_vo_flags_depth_whose_scale_flickers():
    """Rendered frames with exact depth are all reliable; the same frames with the depth scaled by a
    different factor each frame (a monocular model's flicker) are flagged."""
    from rtdepth.data.synthetic.sequence import SequenceRenderer
    from rtdepth.slam import VisualOdometry

    frames = list(SequenceRenderer("indoor", 10, (192, 256), seed=0))
    vo = VisualOdometry(frames[0].K, initial_pose=frames[0].pose)
    for i, f in enumerate(frames):
        vo.track(f.rgb, f.depth, i / 30)
    assert all(r.ok and r.reliable for r in vo.results), [r.reason for r in vo.results]
    assert min(r.confidence for r in vo.results) >= 0.5
    vo = VisualOdometry(frames[0].K, initial_pose=frames[0].pose)
    for i, f in enumerate(frames):  # the scale alternates 1, 1.25, 0.8, 1.25, 0.8, ...
        vo.track(f.rgb, f.depth * (1.0 if i == 0 else 1.25 if i % 2 else 0.8), i / 30)
    flagged = [r for r in vo.results[1:] if not r.reliable]
    assert len(flagged) >= 6, [r.reason for r in vo.results]
    assert all(r.confidence < 0.5 and r.reasons and isinstance(r.reasons[0], Reason) for r in flagged)
    assert any(Reason.SCALE_DRIFT in r.reasons or Reason.DEPTH_INCONSISTENT in r.reasons for r in flagged)


# --- the case on real frames ------------------------------------------------------------------------
N_REAL = 50


@pytest.fixture(scope="module")
def sevenscenes(real_fixtures) -> Path:
    root = real_fixtures.parents[1] / "data" / "real" / "7scenes_400" / "data"
    if not root.is_dir():
        pytest.skip(f"{root} not found")
    return root


def test_sevenscenes_sensor_depth_is_ok(sevenscenes):
    m = run_slam(sevenscenes, "sensor", None, SlamConfig(map="none", eval_every=0), size=(240, 320),
                 max_frames=N_REAL)
    assert m["health"]["status"] == "ok", m["health"]
    assert m["tracked"] == N_REAL and len(m["unreliable_frames"]) <= 2
    assert m["confidence_median"] > 0.8


def test_sevenscenes_synthetic_model_is_flagged_by_the_cli(sevenscenes, tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    if not MODEL.is_dir():
        pytest.skip(f"{MODEL} not found")
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["slam", str(sevenscenes), "--depth", str(MODEL), "--size", "320x240", "--out",
                                   str(out), "--max-frames", str(N_REAL), "--eval-every", "0", "--no-progress"])
    assert res.exit_code in (0, 1), res.output
    metrics = json.loads((out / "metrics.json").read_text())
    status = metrics["health"]["status"]
    assert status in ("uncertain", "failed")
    assert res.exit_code == (1 if status == "failed" else 0)
    assert f"status {status}" in res.output and f"warning: tracking {status.upper()}" in res.output
    assert metrics["tracked"] >= N_REAL - 2  # it "tracks" — the checks are what catch it
    frames = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    unreliable = [f for f in frames if f["ok"] and not f["reliable"]]
    assert len(unreliable) >= N_REAL // 2
    assert all(not f["fused"] and f["reasons"] and f["confidence"] < 0.5 for f in unreliable)
    assert {Reason(r) for f in unreliable for r in f["reasons"]}  # stored as Reason values
    assert (out / "confidence.png").is_file()
    assert f"**Status: {status.upper()}**" in (out / "report.md").read_text()


def test_tum_fixture_sensor_depth_is_ok(real_fixtures):
    m = run_slam(real_fixtures / "tum_fr1_desk", "sensor", None, SlamConfig(map="none", eval_every=0))
    assert m["health"]["status"] == "ok", m["health"]
    from rtdepth.slam import VOConfig

    off = run_slam(real_fixtures / "tum_fr1_desk", "sensor", None,
                   SlamConfig(vo=VOConfig(health=HealthConfig(enabled=False)), map="none", eval_every=0))
    assert off["health"]["checks_off"] and not off["unreliable_frames"]
