"""``rtdepth adapt``: the time split, the refusals, a short run to a model folder and report, resume, metric scale.

The recordings are small synthetic rooms (``render_dataset``) written in the ``frames`` layout, with the depth
PNGs at half the reader's scale, so the "sensor" says every depth is twice the rendered one: the shipped
synthetic model starts off by ×0.5, and only the recording's own depth can make the adapted model metric.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.camera import make_camera
from rtdepth.data.io import read_depth_png, write_depth_png
from rtdepth.engine import adapt as A
from rtdepth.models.canonical import input_focal

FRAMES = 24
SENSOR_FACTOR = 2.0  # the recording's depth = this × the rendered depth
#: the recipe with a small batch, so that a few steps take seconds on one core
SMALL = {**A.RECIPE, "train.batch_size": 2, "train.log_every": 1}
START = "speed_synth_indoor"


def _write_frames(src: Path, dst: Path, n: int, factor: float = SENSOR_FACTOR, zero_depth: bool = False) -> Path:
    info = json.loads((src / "dataset.json").read_text())
    names = sorted(p.stem for p in (src / "rgb").glob("*.png"))[:n]
    (dst / "color").mkdir(parents=True)
    (dst / "depth").mkdir()
    for k, name in enumerate(names):
        shutil.copy(src / "rgb" / f"{name}.png", dst / "color" / f"{k}.png")
        d = read_depth_png(src / "depth" / f"{name}.png", info["depth_scale"]) * factor
        write_depth_png(dst / "depth" / f"{k}.png", np.zeros_like(d) if zero_depth else d, 1000.0)
    return dst


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> tuple[Path, list[float]]:
    from rtdepth.data.synthetic import render_dataset

    root = render_dataset(tmp_path_factory.mktemp("synth") / "room", scene="indoor", sequences=1, frames=FRAMES,
                          size=(96, 128), seed=3, split="train", progress=False)
    meta = json.loads(next((root / "meta").glob("*.json")).read_text())
    K = np.asarray(meta["K"], dtype=float)
    return root, [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]


@pytest.fixture(scope="module")
def recording(rendered, tmp_path_factory) -> Path:
    return _write_frames(rendered[0], tmp_path_factory.mktemp("rec") / "rec", FRAMES)


def _camera(rendered):
    fx, fy, cx, cy = rendered[1]
    return make_camera(fx, fy, cx, cy)


def _cli(*args: str):
    return CliRunner().invoke(app, ["adapt", *map(str, args)])


# --- the time split ---------------------------------------------------------------------------------------------
def test_time_split_holds_out_the_last_frames_with_a_gap():
    train, test = A.time_split(400, 0.25, 5)
    assert test == list(range(300, 400))  # the last quarter, in time order
    assert train == list(range(295))  # the 5 frames before it dropped
    assert not set(train) & set(test)
    train, test = A.time_split(58, 0.25, 5)
    assert (test[0], test[-1], len(test)) == (43, 57, 15) and train[-1] == 37


@pytest.mark.parametrize("n, frac, gap", [(20, 0.5, 1), (30, 0.25, 15)])
def test_time_split_refuses_too_little_training(n, frac, gap):
    with pytest.raises(A.AdaptError, match="training frames"):
        A.time_split(n, frac, gap)


def test_plan_steps_fits_the_budget():
    assert A.plan_steps(600, 60, 2.0, 40) == 250
    assert A.plan_steps(60, 70, 2.0, 10) == 1  # over budget already: one step, not a negative count


def test_training_scale_makes_a_mis_scaled_model_metric_on_its_training_frames(recording, rendered):
    """A model off by ×0.5 (the sensor reads 2× the rendered depth): the scale measured on 7 training frames,
    folded in, brings each frame's median ratio's median to 1 (by hand: the median of 7 per-frame ratios)."""
    from rtdepth.models import load_model

    rec = A.open_recording(recording, camera=_camera(rendered))
    frames = list(range(0, 14, 2))
    model = load_model(START)
    f_in = input_focal(rec.fx, rec.size[1], model.input_size[1])

    def ratios() -> list[float]:
        out = []
        for i in frames:
            s = rec.dataset[i]
            p, g, v = A._predict(model, s), np.asarray(s["depth"])[0], np.asarray(s["depth"])[0] > 0
            out.append(float(np.median(p[v]) / np.median(g[v])))
        return out

    A.calibrate_scale(model, 1.0, f_in)  # the fixed-camera model as a canonical one, output unchanged
    by_hand = ratios()
    assert np.median(by_hand) < 0.7  # deliberately mis-scaled
    scale, measured = A.training_scale(model, rec.dataset, frames, progress=False)
    np.testing.assert_allclose(measured, by_hand, rtol=1e-6)
    assert scale == pytest.approx(1.0 / np.median(by_hand), rel=1e-6)  # odd count: median(1/r) = 1/median(r)
    A.calibrate_scale(model, scale, f_in)
    assert abs(np.median(ratios()) - 1.0) < 0.05
    assert np.median(ratios()) == pytest.approx(1.0, abs=1e-4)


# --- the time budget: a fake clock, so the step count and the schedule are known by hand --------------------------
class _Clock:
    """``perf_counter`` for the trainer: every call advances 0.5 s, so each step (t0, t1, t2) costs exactly 1 s."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        self.now += 0.5
        return self.now


def _timed_trainer(recording, rendered, out: Path, budget: float, resume: bool = False):
    import torch
    from torch.utils.data import Subset

    from rtdepth.engine.trainer import Trainer
    from rtdepth.models import load_model

    rec = A.open_recording(recording, camera=_camera(rendered))
    start = out.parent / "start"
    if not start.is_dir():
        model = load_model(START)
        A.calibrate_scale(model, 2.0, input_focal(rec.fx, rec.size[1], model.input_size[1]))
        model.save_pretrained(start)
    cfg = A.run_config(start, out, rec, 1000, 4, {**SMALL, "optim.lr": 1e-4, "sched.min_lr": 1e-6},
                       max_time_s=budget)
    torch.manual_seed(0)
    return Trainer(cfg, resume=resume, progress=False, verbose=False, train_set=Subset(rec.dataset, range(12)))


def test_a_time_budget_stops_the_run_and_ends_the_schedule(recording, rendered, tmp_path, monkeypatch):
    import math

    from rtdepth.engine import trainer as T

    monkeypatch.setattr(T, "time", _Clock())
    trainer = _timed_trainer(recording, rendered, tmp_path / "run", budget=10.5)
    summary = trainer.train()
    # 1 s per step: after 10 steps the next would end at 11 s > 10.5 s, so it never starts
    assert summary["finished"] and summary["steps"] == 10 and summary["train_time_s"] == pytest.approx(10.0)
    assert summary["epochs"] == 3  # 4 + 4 + 2 steps: the last epoch cut short by the clock, not by the 1000 steps
    # the cosine runs over the larger of the step and the time fractions: the lr logged at step k (the next
    # step's) is set inside step k, when (k − 1) s are on the clock (its own second is added after it)
    lrs = [float(r["lr"]) for r in csv.DictReader((tmp_path / "run" / "log.csv").open()) if r["phase"] == "train"]
    lo, hi = 1e-6, 1e-4
    want = [lo + (hi - lo) * 0.5 * (1 + math.cos(math.pi * max(k / 1000, (k - 1) / 10.5))) for k in range(1, 11)]
    np.testing.assert_allclose(lrs, want, rtol=1e-6)
    assert (tmp_path / "run" / "model" / "model.safetensors").is_file()


def test_a_time_budget_run_resumes_exactly(recording, rendered, tmp_path, monkeypatch):
    from rtdepth.engine import trainer as T

    monkeypatch.setattr(T, "time", _Clock())
    straight = _timed_trainer(recording, rendered, tmp_path / "a" / "run", budget=10.5).train()
    assert _timed_trainer(recording, rendered, tmp_path / "b" / "run", budget=10.5).train(
        stop_after_epoch=1)["finished"] is False
    resumed = _timed_trainer(recording, rendered, tmp_path / "b" / "run", budget=10.5, resume=True).train()
    assert resumed["finished"] and resumed["steps"] == straight["steps"] == 10
    assert resumed["train_time_s"] == pytest.approx(10.0)  # the clock of the first session is carried over
    again = _timed_trainer(recording, rendered, tmp_path / "b" / "run", budget=10.5, resume=True).train()
    assert again["steps"] == 10  # a spent budget stays spent: the checkpoint keeps the last step's time
    a, b = _losses(tmp_path / "a" / "run"), _losses(tmp_path / "b" / "run")
    assert [s for s, _ in b] == list(range(1, 11))
    np.testing.assert_allclose([v for _, v in b], [v for _, v in a], rtol=1e-5)


def test_calibration_multiplies_the_output_exactly():
    import torch

    from rtdepth.models import load_model
    from rtdepth.models.predict import predict_depth

    x = torch.rand(1, 3, 96, 128)
    cam = make_camera(fx=100.0)
    for name in ("fastdepth_nyu_metric", "speed_synth_indoor"):  # canonical, and fixed-camera made canonical
        m = load_model(name)
        before = predict_depth(m, x, cam)[0]
        A.calibrate_scale(m, 1.7, input_focal(100.0, 128, m.input_size[1]))
        after = predict_depth(m, x, cam)[0]
        torch.testing.assert_close(after, 1.7 * before, rtol=1e-5, atol=1e-6)
        assert m.model_config["canonical_focal"] == m.canonical_focal  # saved with the model


# --- refusals through the CLI (exit 2, one line) ----------------------------------------------------------------
def test_refuses_too_few_frames(rendered, tmp_path):
    rec = _write_frames(rendered[0], tmp_path / "short", 12)
    fx, fy, cx, cy = rendered[1]
    r = _cli(rec, "--out", tmp_path / "m", "--fx", fx, "--fy", fy, "--cx", cx, "--cy", cy)
    assert r.exit_code == 2, r.output
    assert "12 frame(s); adapt needs at least 20" in r.output and "Traceback" not in r.output


def test_refuses_a_recording_without_valid_depth(rendered, tmp_path):
    rec = _write_frames(rendered[0], tmp_path / "nodepth", FRAMES, zero_depth=True)
    r = _cli(rec, "--out", tmp_path / "m", "--fx", rendered[1][0])
    assert r.exit_code == 2, r.output
    assert "no valid depth" in r.output


def test_refuses_unknown_intrinsics_without_fx(recording, tmp_path):
    r = _cli(recording, "--out", tmp_path / "m")
    assert r.exit_code == 2, r.output
    assert "--fx" in r.output and "Traceback" not in r.output


def test_refuses_a_folder_that_is_no_recording(tmp_path):
    (tmp_path / "empty").mkdir()
    r = _cli(tmp_path / "empty", "--out", tmp_path / "m")
    assert r.exit_code == 2 and "pass --kind" in r.output


# --- a run: model folder, report, metric scale --------------------------------------------------------------------
@pytest.fixture(scope="module")
def adapted(recording, rendered, tmp_path_factory):
    out = tmp_path_factory.mktemp("adapted") / "model"
    result = A.adapt(recording, out, camera=_camera(rendered), start=START, held_out=0.25, gap=2, max_steps=3,
                     recipe=SMALL, progress=False, log=lambda s: None)
    return result


def test_run_writes_a_loadable_model_folder_and_report(adapted):
    import torch

    from rtdepth.models import load_model

    out = adapted.out
    m = load_model(out)
    assert tuple(m.predict(torch.rand(3, 96, 128), fx=100.0).shape) == (1, 1, 96, 128)
    record = json.loads((out / "adapt.json").read_text())
    assert record["start"] == START and record["steps"] == 3
    assert record["held_out_frames"] == [18, 23] and record["train_frames"] == [0, 15]
    assert set(record["held_out"]) == {"flat", "start", "calibrated", "fine_tuned", "adapted"}
    final = record["final_calibration"]
    assert final["frames"] == list(range(16))  # every training frame (fewer than CALIBRATION_FRAMES), none held out
    assert m.canonical_focal == pytest.approx(adapted.plan.canonical_focal / final["scale"])  # folded in
    report = (out / "report.md").read_text()
    assert "| adapted (fine-tuned × the final scale) |" in report and "report.png" in report
    assert (out / "report.png").stat().st_size > 1000


def test_held_out_frames_are_never_trained_on(adapted):
    plan = json.loads((A.run_dir_of(adapted.out) / A.PLAN_NAME).read_text())
    train, test = set(plan["train_frames"]), set(plan["held_out_frames"])
    assert not train & test
    assert max(train) + plan["gap"] < min(test) and max(test) == FRAMES - 1


def test_adapted_model_is_metric_for_the_recordings_sensor(adapted, recording, rendered):
    """The start model sees the sensor's ×2 depth as ~×0.5; the saved model's median ratio on the training frames
    (predicted here from OUT) is within 5 % of 1, and on the held-out frames it is far closer to 1 than the start's.

    (The held-out part of this recording is +12 % off its training part for every model, start included:
    the calibration is measured where the sensor's depth may be used, and that is the training part.)"""
    from rtdepth.models import load_model

    before = adapted.plan.before
    assert before["start"]["median_ratio"] < 0.7  # the test would be empty if the start were already metric
    assert adapted.plan.scale == pytest.approx(1 / before["start"]["median_ratio"], rel=0.15)
    model, rec = load_model(adapted.out), A.open_recording(recording, camera=_camera(rendered))
    ratios = []
    for i in adapted.plan.calibration_frames:
        s = rec.dataset[i]
        p, g = A._predict(model, s), np.asarray(s["depth"])[0]
        ratios.append(float(np.median(p[g > 0]) / np.median(g[g > 0])))
    assert abs(np.median(ratios) - 1.0) < 0.05
    assert abs(np.log(adapted.after["median_ratio"])) < 0.3 * abs(np.log(before["start"]["median_ratio"]))
    # the held-out "fine_tuned" row is the adapted output divided by the final scale, exactly
    ratio = adapted.after["median_ratio"] / adapted.final["fine_tuned"]["median_ratio"]
    assert ratio == pytest.approx(adapted.final["scale"], rel=1e-5)
    assert adapted.after["abs_rel"] < before["start"]["abs_rel"]


def test_refuses_to_overwrite_without_resume(adapted, recording, rendered):
    with pytest.raises(A.AdaptError, match="--resume"):
        A.adapt(recording, adapted.out, camera=_camera(rendered), start=START, max_steps=1, log=lambda s: None)


# --- interrupt and resume -------------------------------------------------------------------------------------------
def _losses(run: Path) -> list[tuple[int, float]]:
    with (run / "log.csv").open() as f:
        return [(int(r["step"]), float(r["loss"])) for r in csv.DictReader(f) if r["phase"] == "train"]


def test_resume_continues_the_interrupted_run(recording, rendered, tmp_path):
    kw = dict(camera=_camera(rendered), start=START, gap=2, max_steps=4, recipe=SMALL, checkpoint_steps=2,
              progress=False, log=lambda s: None)
    out = tmp_path / "m"
    assert A.adapt(recording, out, stop_after_epoch=1, **kw) is None  # interrupted after the first checkpoint
    assert not (out / "adapt.json").exists()
    with pytest.raises(A.AdaptError, match="--resume"):
        A.adapt(recording, out, **kw)
    r = _cli(recording, "--out", out, "--resume", "--no-progress")
    assert r.exit_code == 0, r.output
    assert json.loads((out / "adapt.json").read_text())["steps"] == 4
    whole = tmp_path / "w"
    A.adapt(recording, whole, **kw)  # the same run without the interruption
    resumed, straight = _losses(A.run_dir_of(out)), _losses(A.run_dir_of(whole))
    assert [s for s, _ in resumed] == [1, 2, 3, 4]
    np.testing.assert_allclose([v for _, v in resumed], [v for _, v in straight], rtol=1e-5)


def test_a_minutes_budget_trains_until_the_time_is_spent(recording, rendered, tmp_path):
    """``--minutes`` (no ``--max-steps``): the training stops on its time budget, not on a step count."""
    import time

    t0 = time.perf_counter()
    r = A.adapt(recording, tmp_path / "m", camera=_camera(rendered), start=START, gap=2, minutes=0.5,
                recipe=SMALL, progress=False, log=lambda s: None)
    wall = time.perf_counter() - t0
    budget, sps, trained = r.plan.train_budget_s, r.plan.seconds_per_step, r.summary["train_time_s"]
    assert budget is not None and 0 < budget < 30
    assert r.summary["finished"] and r.summary["steps"] < A.STEP_CAP_FACTOR * r.plan.steps  # not the step bound
    assert budget - 10 * sps < trained <= budget + 10 * sps  # the steps' times vary on a shared machine
    assert wall < 30 * 1.5


def test_cli_max_steps_run(recording, rendered, tmp_path):
    fx, fy, cx, cy = rendered[1]
    r = _cli(recording, "--out", tmp_path / "m", "--fx", fx, "--fy", fy, "--cx", cx, "--cy", cy, "--start", START,
             "--max-steps", 1, "--gap", 2, "--no-progress")
    assert r.exit_code == 0, r.output
    assert "held-out abs_rel" in r.output and (tmp_path / "m" / "model.safetensors").is_file()


def test_detect_kind_knows_the_reader_layouts(tmp_path, rendered):
    tum = tmp_path / "tum"
    tum.mkdir()
    (tum / "rgb.txt").write_text("# t path\n")
    (tum / "depth.txt").write_text("# t path\n")
    seven = tmp_path / "7s" / "seq-01"
    seven.mkdir(parents=True)
    (seven / "frame-000000.color.png").write_bytes(b"")
    frames = tmp_path / "fr"
    (frames / "color").mkdir(parents=True)
    (frames / "depth").mkdir()
    assert [A.detect_kind(p) for p in (tum, seven.parent, seven, frames, rendered[0])] == [
        "tum", "7scenes", "7scenes", "frames", "folder"]


def test_a_folder_recording_uses_its_own_intrinsics(rendered):
    rec = A.open_recording(rendered[0])  # the synthetic folder layout: K in every frame's meta
    assert rec.kind == "folder" and rec.camera_source == "reader" and len(rec) == FRAMES
    assert rec.fx == pytest.approx(rendered[1][0])
