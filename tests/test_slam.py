"""rtdepth.slam on rendered sequences (exact poses and depth) and on the real fixtures.

Bounds: the synthetic indoor camera moves ~3 cm and ~1-3° per frame; ground-truth depth makes the dense
point-to-plane refinement nearly exact, so the 12-frame ATE bound is ATE_BOUND = 1 cm (measured: well under
1 mm). A TSDF of 2 cm voxels rendered back at a fused pose must reach 20 dB PSNR against the frame.
"""

from __future__ import annotations

import importlib.util
import json
import os

import numpy as np
import pytest

from rtdepth.slam import TSDFMap, Trajectory, VisualOdometry, ate, rpe
from rtdepth.slam.run import SlamConfig, SlamRunner, run_slam
from rtdepth.slam.sequence import SlamFrame

ATE_BOUND = 0.01
N_FRAMES = 12


@pytest.fixture(scope="module")
def indoor():
    from rtdepth.data.synthetic.sequence import SequenceRenderer

    return list(SequenceRenderer("indoor", N_FRAMES, (192, 256), seed=0))


def _reference(frames) -> Trajectory:
    return Trajectory(np.arange(len(frames), dtype=float), np.array([f.pose for f in frames]))


def _track(frames, scale: float = 1.0) -> VisualOdometry:
    vo = VisualOdometry(frames[0].K, initial_pose=frames[0].pose)
    for i, f in enumerate(frames):
        vo.track(f.rgb, f.depth * scale, float(i))
    return vo


def test_vo_recovers_rendered_poses(indoor):
    vo = _track(indoor)
    assert all(r.ok for r in vo.results)
    ref = _reference(indoor)
    assert ate(vo.trajectory, ref)["rmse"] < ATE_BOUND
    assert rpe(vo.trajectory, ref)["rot_rmse"] < 0.1
    assert vo.results[0].keyframe and sum(r.keyframe for r in vo.results) < N_FRAMES


def test_depth_scaled_by_two_sim3_within_bound_se3_not(indoor):
    vo = _track(indoor, scale=2.0)
    ref = _reference(indoor)
    sim3, se3 = ate(vo.trajectory, ref, "sim3"), ate(vo.trajectory, ref, "se3")
    assert sim3["rmse"] < ATE_BOUND < se3["rmse"]
    assert sim3["scale"] == pytest.approx(0.5, rel=0.02)


def test_tsdf_renders_back_the_frame(indoor, tmp_path):
    from rtdepth.slam.mapeval import view_stats

    f0 = indoor[0]
    H, W = f0.depth.shape
    m = TSDFMap(f0.K, W, H, voxel_size=0.02, depth_trunc=5.0)
    held = 6
    for i, f in enumerate(indoor):
        if i != held:
            m.integrate(f.rgb, f.depth, f.pose)
    fused = view_stats(*m.render(indoor[4].pose), indoor[4].rgb, indoor[4].depth)
    assert fused["psnr"] > 20.0 and fused["coverage"] > 0.9 and fused["depth_l1"] < 0.05
    unseen = view_stats(*m.render(indoor[held].pose), indoor[held].rgb, indoor[held].depth)
    assert unseen["psnr"] > 18.0
    # a pose looking away from the scene renders (almost) nothing
    away = indoor[4].pose.copy()
    away[:3, :3] = away[:3, :3] @ np.diag([-1.0, 1.0, -1.0])
    assert (m.render(away)[1] > 0).mean() < (m.render(indoor[4].pose)[1] > 0).mean()
    paths = m.save(tmp_path / "map")
    import open3d as o3d

    assert len(o3d.io.read_triangle_mesh(str(paths["mesh"])).triangles) > 1000
    assert len(o3d.io.read_point_cloud(str(paths["cloud"])).points) > 1000


def test_corrupt_frames_complete_and_are_reported(indoor, tmp_path):
    runner = SlamRunner(indoor[0].K, (192, 256), "sensor", SlamConfig(eval_every=0))
    for i, f in enumerate(indoor):
        rgb, depth = f.rgb, f.depth
        if i == 4:
            rgb = np.zeros_like(rgb)  # a black frame
        if i == 7:
            depth = np.zeros_like(depth)  # depth dropped out
        frame = SlamFrame(i, float(i), rgb, depth, f.pose, f"f{i}")
        if i == 9:
            frame = SlamFrame(i, float(i), None, None, f.pose, "f9", error="truncated PNG")
        runner.step(frame)
    metrics = runner.finish(tmp_path / "run")
    bad = {b["index"]: b["reason"] for b in metrics["bad_frames"]}
    assert set(bad) == {4, 7, 9}
    assert "blank image" in bad[4] and "no valid depth" in bad[7] and "unreadable" in bad[9]
    assert metrics["tracked"] == N_FRAMES - 3
    assert metrics["errors"]["ate_se3"]["rmse"] < 2 * ATE_BOUND  # the lost frames carry predicted poses
    assert len(runner.trajectory) == N_FRAMES
    lines = (tmp_path / "run" / "frames.jsonl").read_text().splitlines()
    assert len(lines) == N_FRAMES and json.loads(lines[4])["bad"]


def test_cli_on_a_synth_folder(tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app
    from rtdepth.data.synthetic import render_dataset

    root = render_dataset(tmp_path / "synth", scene="indoor", sequences=1, frames=8, size=(192, 256), seed=1,
                          progress=False)
    victim = sorted((root / "rgb").glob("*.png"))[5]
    victim.write_bytes(b"\x89PNG not really")  # an unreadable frame
    cli = CliRunner()
    res = cli.invoke(app, ["slam", str(root), "--out", str(tmp_path / "out"), "--eval-every", "4", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "ATE" in res.output
    out = tmp_path / "out"
    for name in ("trajectory.txt", "groundtruth.txt", "metrics.json", "frames.jsonl", "report.md",
                 "trajectory.png", "map/mesh.ply", "map/cloud.ply"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert [b["index"] for b in metrics["bad_frames"]] == [5]
    assert metrics["map"]["views"] >= 1 and metrics["map"]["psnr"] > 15
    assert set(metrics["ms_per_frame"]) >= {"depth", "vo", "fusion"}
    res = cli.invoke(app, ["slam", str(root), "--out", str(tmp_path / "o2"), "--map", "gs"])
    assert res.exit_code == 2 and "gsplat" in res.output
    res = cli.invoke(app, ["slam", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o3")])
    assert res.exit_code == 2 and "no such sequence" in res.output


@pytest.mark.slow
def test_model_depth_source_runs(indoor, tmp_path):
    """A depth model (the shipped SPEED through ONNX Runtime) drives the same loop."""
    from pathlib import Path

    from rtdepth.slam.sequence import FrameSequence

    model = Path(__file__).resolve().parents[1] / "src/rtdepth/assets/models/speed_synth_indoor"
    frames = indoor[:6]
    seq = FrameSequence("synthetic", "indoor", frames[0].K, (192, 256), list(range(6)),
                        lambda k, i: SlamFrame(k, float(k), frames[i].rgb, frames[i].depth, frames[i].pose, str(i)),
                        True, depth_range=(0.1, 10.0))
    metrics = run_slam(seq, str(model), tmp_path / "out", SlamConfig(eval_every=3), backend="onnxruntime")
    assert "onnxruntime" in metrics["depth_source"]
    assert metrics["frames"] == 6 and metrics["tracked"] == 6
    # measured (ORT, 1 thread): ATE Sim(3) 2.1 cm, SE(3) 3.2 cm, Sim(3) scale 0.66, RPE rotation 0.85°, against
    # the ~3 cm per frame the camera moves; the bounds are about twice that
    err = metrics["errors"]
    assert err["ate_sim3"]["rmse"] < 0.04 and err["ate_se3"]["rmse"] < 0.065, err
    assert 0.4 < err["ate_sim3"]["scale"] < 1.0 and err["rpe"]["rot_rmse"] < 2.0, err


HIDE_PERCEPTION = """
import sys
class _Hide:  # a checkout without the optional perception layer: importing it fails as it would there
    def find_spec(self, name, path=None, target=None):
        if name == "rtdepth.perception" or name.startswith("rtdepth.perception."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _Hide())
from rtdepth.slam import SlamRunner  # the SLAM layer itself imports without perception
from rtdepth.slam.sources import Restorer
try:
    Restorer()
except ImportError as err:
    print("ImportError:", err)
else:
    print("no error")
"""


def test_restore_without_perception_is_a_clear_error():
    """In a child process whose import system hides ``rtdepth.perception`` (it is always present here)."""
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run([sys.executable, "-c", HIDE_PERCEPTION], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("ImportError: --restore needs the rtdepth.perception package (assess/restore), "
                           "which is not installed in this checkout (No module named 'rtdepth.perception"), line


@pytest.mark.skipif(importlib.util.find_spec("rtdepth.perception") is None, reason="rtdepth.perception absent")
def test_restore_runs_before_depth_and_odometry(indoor):
    from rtdepth.perception import degrade

    runner = SlamRunner(indoor[0].K, (192, 256), "sensor", SlamConfig(map="none", restore=True))
    for i, f in enumerate(indoor[:4]):
        rgb = f.rgb
        if i == 2:
            rgb = (degrade(f.rgb / 255.0, "noise", 3, seed=i) * 255).round().astype(np.uint8)
        runner.step_arrays(rgb, f.depth, float(i), f.pose)
    assert all("restore" in lg.ms for lg in runner.logs)
    assert all(lg.restored for lg in runner.logs)  # each frame carries its assessed label
    assert runner.summary()["tracked"] == 4


# --- real fixtures (skip when ../shared is absent) -----------------------------------------------------------
@pytest.mark.slow
def test_tum_fixture_end_to_end(real_fixtures, tmp_path):
    metrics = run_slam(real_fixtures / "tum_fr1_desk", "sensor", tmp_path / "tum", SlamConfig(eval_every=4))
    err = metrics["errors"]
    assert metrics["tracked"] == metrics["frames"] == 9
    assert err["ate_se3"]["rmse"] < 0.02 and err["rpe"]["rot_rmse"] < 0.5  # the goal
    assert metrics["map"]["views"] == 2


@pytest.mark.slow
def test_sevenscenes_end_to_end(real_fixtures, tmp_path):
    root = real_fixtures.parents[1] / "data" / "real" / "7scenes_400"
    if not root.is_dir():
        pytest.skip(f"{root} not found")
    metrics = run_slam(root, "sensor", tmp_path / "7s", SlamConfig(eval_every=0, map="none"), size=(240, 320),
                       max_frames=20)
    assert metrics["tracked"] >= 18
    assert metrics["errors"]["ate_se3"]["rmse"] < 0.05


def test_a_depth_source_switch_is_tracked_with_the_old_depth_and_reanchored(indoor):
    """The depth source changes at frame 6 (the same scene in other units: ×1.25). Tracked with the new depth
    against the old keyframe, frame 6 fails the depth-scale check; tracked through ``SlamRunner.track`` with
    the old source's depth as its ``reference`` it is reliable, exact, becomes the keyframe with the new depth,
    and the frames after it move in the new units (steps ×1.25) and stay reliable."""
    from rtdepth.slam.geometry import inverse
    from rtdepth.slam.health import Reason

    def run(reanchor: bool):
        runner = SlamRunner(indoor[0].K, (192, 256), None, SlamConfig(map="none", eval_every=0))
        out = []
        for i, g in enumerate(indoor):
            f = SlamFrame(i, float(i), g.rgb, g.depth, g.pose, f"f{i}")
            runner.begin(f)
            ref = (f.rgb, f.depth) if reanchor and i == 6 else None
            out.append(runner.track(f, f.rgb, f.depth * (1.25 if i >= 6 else 1.0), reference=ref))
        return runner, out

    _, plain = run(False)
    assert Reason.SCALE_DRIFT in plain[6].reasons and not plain[6].reliable
    runner, res = run(True)
    assert all(r.ok and r.reliable for r in res), [(r.index, r.reason) for r in res if not r.reliable]
    assert res[6].keyframe and runner.vo.keyframe.index >= 6
    est, gt = runner.trajectory.poses, [f.pose for f in indoor]
    assert np.linalg.norm(est[6][:3, 3] - gt[6][:3, 3]) < ATE_BOUND
    for k in range(8, N_FRAMES):
        step_est = np.linalg.norm((inverse(est[6]) @ est[k])[:3, 3])
        step_gt = np.linalg.norm((inverse(gt[6]) @ gt[k])[:3, 3])
        assert step_est == pytest.approx(1.25 * step_gt, rel=0.05)
