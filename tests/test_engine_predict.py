"""Prediction: images, folders and videos in; colour PNG, 16-bit PNG, .npy, PLY out; bad files skipped; resumable."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.io import read_depth_png, read_rgb, write_rgb
from rtdepth.engine import load_any, make_camera, predict_paths
from rtdepth.engine.colormap import colorize
from rtdepth.engine.ply import depth_to_points, intrinsics_from_fov, read_ply, write_ply
from rtdepth.models import create_model
from test_engine_support import scene, tiny_model  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")


@pytest.fixture()
def model_dir(tmp_path, tiny_model):
    torch.manual_seed(0)
    create_model("engine_tiny", input_size=(24, 32)).save_pretrained(tmp_path / "model")
    return tmp_path / "model"


def _inputs(tmp_path):
    rng = np.random.default_rng(0)
    write_rgb(tmp_path / "in" / "a.png", scene(rng, (30, 40))[0])
    write_rgb(tmp_path / "in" / "b.jpg", scene(rng, (24, 32))[0])
    write_rgb(tmp_path / "folder" / "x.png", scene(rng, (24, 32))[0])
    write_rgb(tmp_path / "folder" / "sub" / "y.png", scene(rng, (48, 64))[0])
    (tmp_path / "folder" / "notes.txt").write_text("not an image")
    (tmp_path / "in" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 10)
    video = tmp_path / "in" / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (32, 24))
    assert writer.isOpened()
    for i in range(3):
        writer.write(cv2.cvtColor(scene(rng, (24, 32))[0], cv2.COLOR_RGB2BGR))
    writer.release()
    return [tmp_path / "in" / "a.png", tmp_path / "in" / "b.jpg", tmp_path / "in" / "broken.png",
            tmp_path / "folder", video, tmp_path / "in" / "missing.png"]


def test_predict_images_folder_video_and_skips_bad_files(tmp_path, model_dir):
    model = load_any(model_dir)
    out = tmp_path / "out"
    res = predict_paths(model, _inputs(tmp_path), out, save=("color", "png16", "npy", "ply"), batch_size=2,
                        progress=False)
    names = ["a", "b", "x", "sub/y", "clip_000000", "clip_000001", "clip_000002"]
    assert (res["processed"], res["skipped"], res["failed"]) == (7, 0, 2)
    assert any("broken.png" in e and "cannot decode" in e for e in res["errors"])
    assert any("missing.png" in e for e in res["errors"])
    for n in names:
        for suffix in ("_color.png", "_depth.png", ".npy", ".ply"):
            assert (out / f"{n}{suffix}").is_file(), n + suffix
    # the outputs agree with each other and with model.predict at the image's own resolution
    rgb = read_rgb(tmp_path / "in" / "a.png")
    depth = np.load(out / "a.npy")
    expected = model.predict(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)[0, 0].numpy()
    assert depth.shape == (30, 40) and np.allclose(depth, expected, atol=1e-5)
    mm = read_depth_png(out / "a_depth.png", 1000.0)
    assert np.abs(mm - depth).max() <= 0.0005 + 1e-6  # millimetre rounding
    assert read_rgb(out / "a_color.png").shape == (30, 40, 3)
    xyz, cols = read_ply(out / "a.ply")
    assert xyz.shape == (30 * 40, 3) and np.allclose(xyz[:, 2], depth.ravel(), atol=1e-6)
    assert np.array_equal(cols, rgb.reshape(-1, 3))
    assert np.load(out / "sub" / "y.npy").shape == (48, 64)
    manifest = json.loads((out / "predictions.json").read_text())
    assert sorted(f["name"] for f in manifest["frames"]) == sorted(names)
    assert manifest["intrinsics"]["source"] == "assumed" and manifest["intrinsics"]["horizontal_fov_deg"] == 60
    clip = next(f for f in manifest["frames"] if f["name"] == "clip_000001")
    assert clip["frame"] == 1 and clip["files"]["npy"] == "clip_000001.npy"


def test_predict_is_resumable_and_overwrite_recomputes(tmp_path, model_dir):
    model = load_any(model_dir)
    inputs = [tmp_path / "folder"]
    _inputs(tmp_path)
    out = tmp_path / "out"
    first = predict_paths(model, inputs, out, save=("npy",), progress=False)
    assert first["processed"] == 2
    (out / "x.npy").unlink()
    stamp = (out / "sub" / "y.npy").stat().st_mtime_ns
    again = predict_paths(model, inputs, out, save=("npy",), progress=False)
    assert (again["processed"], again["skipped"]) == (1, 1)  # only the missing output is recomputed
    assert (out / "sub" / "y.npy").stat().st_mtime_ns == stamp
    assert len(json.loads((out / "predictions.json").read_text())["frames"]) == 2
    forced = predict_paths(model, inputs, out, save=("npy",), overwrite=True, progress=False)
    assert (forced["processed"], forced["skipped"]) == (2, 0)


def test_ply_round_trip_and_back_projection(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3)).astype(np.float32)
    cols = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    write_ply(tmp_path / "c.ply", pts, cols)
    raw = (tmp_path / "c.ply").read_bytes()
    header = raw[: raw.index(b"end_header")].decode()
    assert "format binary_little_endian 1.0" in header and "element vertex 50" in header
    assert "property uchar red" in header and len(raw) - raw.index(b"end_header\n") - 11 == 50 * 15
    xyz, rgb = read_ply(tmp_path / "c.ply")
    assert np.array_equal(xyz, pts) and np.array_equal(rgb, cols)
    write_ply(tmp_path / "p.ply", pts)
    assert read_ply(tmp_path / "p.ply")[1] is None
    # back-projection by hand: K with f = 10, c = (2, 1)
    K = np.array([[10.0, 0, 2.0], [0, 10.0, 1.0], [0, 0, 1]])
    depth = np.zeros((3, 5), np.float32)
    depth[1, 2] = 4.0   # the principal point → on the optical axis
    depth[2, 4] = 5.0   # u − cx = 2, v − cy = 1 → X = 2·5/10 = 1, Y = 1·5/10 = 0.5
    points, _ = depth_to_points(depth, K)
    assert points.tolist() == [[0.0, 0.0, 4.0], [1.0, 0.5, 5.0]]  # zeros (invalid) are dropped
    K60 = intrinsics_from_fov(640, 480, 60.0)
    assert K60[0, 0] == pytest.approx(320 / math.tan(math.radians(30))) and K60[0, 2] == 319.5
    with pytest.raises(ValueError, match="not a PLY file"):
        (tmp_path / "bad.ply").write_bytes(b"hello")
        read_ply(tmp_path / "bad.ply")


def test_colorize_near_is_hot_and_invalid_is_black():
    depth = np.array([[1.0, 5.0, 9.0, 0.0]], np.float32)
    gray = colorize(depth, "gray", vmin=1.0, vmax=9.0)
    assert gray[0, :, 0].tolist() == [255, 128, 0, 0]
    turbo = colorize(depth, "turbo", vmin=1.0, vmax=9.0)
    assert turbo[0, 0, 0] > turbo[0, 0, 2] and turbo[0, 2, 2] > turbo[0, 2, 0]  # near red, far blue
    assert turbo[0, 3].tolist() == [0, 0, 0]
    for cmap in ("plasma", "magma"):
        assert colorize(depth, cmap).shape == (1, 4, 3)
    with pytest.raises(ValueError, match="colormap must be one of"):
        colorize(depth, "jet")


def test_camera_options():
    cam = make_camera(fx=100.0, cy=10.0)
    K = cam.K(64, 48)
    assert K[0, 0] == K[1, 1] == 100.0 and K[0, 2] == 31.5 and K[1, 2] == 10.0
    assert cam.describe()["source"] == "given"
    assert make_camera().assumed and make_camera(fov=90.0).K(100, 50)[0, 0] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="need fx") as err:  # the engine names parameters, the CLI flags
        make_camera(cx=3.0)
    assert err.value.with_names(lambda n: f"--{n}") == "--fy/--cx/--cy need --fx (or give --fov alone)"
    with pytest.raises(ValueError, match="not both"):
        make_camera(fx=1.0, fov=60.0)


def test_predict_command(tmp_path, model_dir):
    _inputs(tmp_path)
    runner = CliRunner()
    out = tmp_path / "out"
    res = runner.invoke(app, ["predict", str(model_dir), str(tmp_path / "in" / "a.png"),
                              str(tmp_path / "in" / "broken.png"), "--out", str(out), "--save", "png16,ply",
                              "--fx", "50", "--colormap", "magma", "--no-progress"], terminal_width=200)
    assert res.exit_code == 1, res.output  # some inputs failed: documented exit code 1
    assert "1 frame(s) written" in res.output and "1 failed" in res.output and "cannot decode" in res.output
    assert (out / "a_depth.png").is_file() and (out / "a.ply").is_file() and not (out / "a_color.png").exists()
    manifest = json.loads((out / "predictions.json").read_text())
    assert manifest["intrinsics"] == {"source": "given", "fx": 50.0, "fy": 50.0, "cx": "image centre",
                                      "cy": "image centre"}
    res = runner.invoke(app, ["predict", str(model_dir), str(tmp_path / "in" / "broken.png"), "--out", str(out),
                              "--no-progress"])
    assert res.exit_code == 1  # nothing could be processed
    res = runner.invoke(app, ["predict", str(model_dir), str(tmp_path / "in" / "a.png"), "--out", str(out),
                              "--save", "png16,exr"])
    assert res.exit_code == 2 and "unknown output(s) ['exr']" in res.output


# --- issue 9: resume keyed by what produced a file; crash-safe manifest; every entry accounted for ----------
def _depth_of(model, path):
    rgb = read_rgb(path)
    return model.predict(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)[0, 0].numpy()


def _video(path, n, size=(24, 32), seed=0):
    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (size[1], size[0]))
    assert writer.isOpened()
    for _ in range(n):
        writer.write(cv2.cvtColor(scene(rng, size)[0], cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_rerun_with_another_model_or_another_source_of_the_same_stem_recomputes(tmp_path, tiny_model):
    torch.manual_seed(0)
    model_a = create_model("engine_tiny", input_size=(24, 32)).eval()
    torch.manual_seed(1)
    model_b = create_model("engine_tiny", input_size=(24, 32)).eval()
    rng = np.random.default_rng(3)
    write_rgb(tmp_path / "x.jpg", scene(rng, (24, 32))[0])
    write_rgb(tmp_path / "x.png", scene(rng, (30, 40))[0])
    out = tmp_path / "out"
    first = predict_paths(model_a, [tmp_path / "x.jpg"], out, save=("npy",), progress=False)
    assert (first["processed"], first["recomputed"]) == (1, 0)
    assert np.allclose(np.load(out / "x.npy"), _depth_of(model_a, tmp_path / "x.jpg"), atol=1e-6)
    # the same model again: done; another model: recomputed, and the manifest says why
    assert predict_paths(model_a, [tmp_path / "x.jpg"], out, save=("npy",), progress=False)["skipped"] == 1
    res = predict_paths(model_b, [tmp_path / "x.jpg"], out, save=("npy",), progress=False)
    assert (res["processed"], res["skipped"], res["recomputed"]) == (1, 0, 1)
    assert np.allclose(np.load(out / "x.npy"), _depth_of(model_b, tmp_path / "x.jpg"), atol=1e-6)
    entry = json.loads((out / "predictions.json").read_text())["frames"][0]
    assert entry["computed_because"] == "model changed" and entry["source"].endswith("x.jpg")
    # another image of the same stem: recomputed at its own size
    res = predict_paths(model_b, [tmp_path / "x.png"], out, save=("npy",), progress=False)
    assert (res["processed"], res["recomputed"]) == (1, 1)
    assert np.load(out / "x.npy").shape == (30, 40)
    assert json.loads((out / "predictions.json").read_text())["frames"][0]["computed_because"] == "source changed"
    # the source rewritten in place (same path, new content): recomputed
    write_rgb(tmp_path / "x.png", scene(rng, (30, 40))[0])
    assert predict_paths(model_b, [tmp_path / "x.png"], out, save=("npy",), progress=False)["recomputed"] == 1
    assert np.allclose(np.load(out / "x.npy"), _depth_of(model_b, tmp_path / "x.png"), atol=1e-6)
    # other options: recomputed, and files of the replaced entry that are not rewritten are removed
    res = predict_paths(model_b, [tmp_path / "x.png"], out, save=("color",), progress=False)
    assert res["recomputed"] == 1 and (out / "x_color.png").is_file() and not (out / "x.npy").exists()
    res = predict_paths(model_b, [tmp_path / "x.png"], out, save=("color",), colormap="gray", progress=False)
    assert res["recomputed"] == 1
    # an output damaged on disk is recomputed
    (out / "x_color.png").write_bytes(b"x")
    assert predict_paths(model_b, [tmp_path / "x.png"], out, save=("color",), colormap="gray",
                         progress=False)["recomputed"] == 1
    assert read_rgb(out / "x_color.png").shape == (30, 40, 3)


def test_predict_reports_folder_videos_broken_and_looping_links(tmp_path, model_dir):
    model = load_any(model_dir)
    folder = tmp_path / "in"
    rng = np.random.default_rng(0)
    write_rgb(folder / "a.png", scene(rng, (24, 32))[0])
    _video(folder / "sub" / "clip.avi", 2)
    (folder / "notes.txt").write_text("not an image")
    (folder / "gone.png").symlink_to(tmp_path / "nowhere.png")
    (folder / "loop.png").symlink_to(folder / "loop.png")
    (folder / "sub" / "up").symlink_to(folder, target_is_directory=True)  # a cycle
    res = predict_paths(model, [folder], tmp_path / "out", save=("npy",), progress=False)
    assert (res["processed"], res["failed"]) == (3, 3)
    assert {f.name for f in (tmp_path / "out" / "sub").iterdir()} == {"clip_000000.npy", "clip_000001.npy"}
    text = "\n".join(res["errors"])
    assert "gone.png: broken symbolic link" in text and "loop.png: symbolic link loop" in text
    assert "up: symbolic link to one of its parent folders" in text
    assert res["ignored"] == [f"{folder / 'notes.txt'}: neither an image nor a video"]
    manifest = json.loads((tmp_path / "out" / "predictions.json").read_text())
    assert manifest["counts"]["failed"] == 3 and len(manifest["errors"]) == 3 and len(manifest["ignored"]) == 1
    # the output folder inside an input folder is not read back as input
    res = predict_paths(model, [tmp_path / "in"], folder / "depth", save=("npy",), progress=False)
    res2 = predict_paths(model, [tmp_path / "in"], folder / "depth", save=("npy",), progress=False)
    assert res2["skipped"] == res["processed"] == 3 and res2["processed"] == 0
    assert any("the output folder" in i for i in res2["ignored"])


def test_rgba_gray_and_16bit_images_are_converted_and_depth_maps_refused(tmp_path, model_dir, caplog):
    from PIL import Image

    model = load_any(model_dir)
    rgb = scene(np.random.default_rng(5), (24, 32))[0]
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    cv2.imwrite(str(tmp_path / "opaque.png"), np.dstack([bgr, np.full((24, 32), 255, np.uint8)]))
    half = np.dstack([bgr, np.full((24, 32), 128, np.uint8)])
    cv2.imwrite(str(tmp_path / "half.png"), half)
    cv2.imwrite(str(tmp_path / "gray.png"), bgr[..., 1])
    cv2.imwrite(str(tmp_path / "deep.png"), bgr.astype(np.uint16) * 257)  # 16-bit RGB, v·257 → v exactly
    Image.fromarray(np.dstack([rgb[..., 0], np.full((24, 32), 255, np.uint8)]), "LA").save(tmp_path / "la.png")
    cv2.imwrite(str(tmp_path / "depthmap.png"), np.full((24, 32), 1234, np.uint16))
    (tmp_path / "fake.png").write_text("hello")
    assert np.array_equal(read_rgb(tmp_path / "opaque.png"), rgb)
    assert np.array_equal(read_rgb(tmp_path / "deep.png"), rgb)
    assert np.array_equal(read_rgb(tmp_path / "gray.png"), np.repeat(rgb[..., 1:2], 3, axis=2))
    assert np.array_equal(read_rgb(tmp_path / "half.png"), np.round(rgb * (128 / 255)).astype(np.uint8))
    assert np.array_equal(read_rgb(tmp_path / "la.png"), np.repeat(rgb[..., :1], 3, axis=2))
    caplog.clear()
    with caplog.at_level("WARNING", logger="rtdepth.data.io"):
        res = predict_paths(model, [tmp_path], tmp_path / "out", save=("npy",), progress=False)
    assert (res["processed"], res["failed"]) == (5, 2)
    assert any("depthmap.png: single-channel 16-bit image" in e for e in res["errors"])
    assert any("fake.png: cannot decode image" in e for e in res["errors"])
    notes = [r.getMessage() for r in caplog.records]
    assert sum("RGBA image converted" in n for n in notes) == 1  # opaque.png and half.png: said once
    assert sum("grayscale image converted" in n for n in notes) == 1
    assert sum("16-bit image converted" in n for n in notes) == 1


def test_prefetch_and_writer_keep_order_bound_queues_and_propagate_errors():
    from rtdepth.engine.pipeline import AsyncWriter, prefetch

    assert list(prefetch(iter(range(100)), depth=3)) == list(range(100))

    def boom():
        yield 1
        yield 2
        raise OSError("disk on fire")

    got = []
    with pytest.raises(OSError, match="disk on fire"):
        for x in prefetch(boom(), depth=1):
            got.append(x)
    assert got == [1, 2]  # items before the error are delivered first
    written = []

    def write(x):
        if x == 5:
            raise RuntimeError("cannot write 5")
        written.append(x)

    w = AsyncWriter(write, depth=2)
    with pytest.raises(RuntimeError, match="cannot write 5"):
        for i in range(50):
            w.submit(i)
        w.close()
    w.close()
    assert written == [0, 1, 2, 3, 4]  # in order, nothing after the failure
    with AsyncWriter(written.append, depth=1) as w:
        for i in range(10):
            w.submit(100 + i)
    assert written[5:] == list(range(100, 110))


_KILL_DRIVER = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import test_engine_support as s
s.register_tiny()
forward = s.TinyNet.forward_logits
def slow(self, x):
    time.sleep(0.01)  # about 10 ms a frame, so that the kill lands mid-video
    return forward(self, x)
s.TinyNet.forward_logits = slow
from rtdepth.cli import app
app(sys.argv[2:])
"""


def test_manifest_lists_every_frame_after_sigkill_mid_video_and_rerun(tmp_path, model_dir):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    n = 120
    video = _video(tmp_path / "clip.avi", n)
    out = tmp_path / "out"
    journal = out / "predictions.journal.jsonl"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1] / "src"),
                                                         os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", _KILL_DRIVER, str(Path(__file__).parent), "predict",
                             str(model_dir), str(video), "--out", str(out), "--save", "npy,png16",
                             "--batch-size", "1", "--no-progress"], env=env, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.is_file() and journal.read_text().count("\n") >= 15:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    done_before = journal.read_text().count("\n")
    assert 15 <= done_before < n and not (out / "predictions.json").exists()
    model = load_any(model_dir)
    # the rerun batches as the killed run did (a batch of 4 rounds a conv differently in the last float bit)
    res = predict_paths(model, [video], out, save=("npy", "png16"), batch_size=1, progress=False)
    assert res["skipped"] == done_before and res["processed"] == n - done_before and res["failed"] == 0
    manifest = json.loads((out / "predictions.json").read_text())
    assert [f["name"] for f in manifest["frames"]] == [f"clip_{i:06d}" for i in range(n)]
    assert not journal.exists()  # folded into the index
    # every file of the killed-and-resumed run equals, byte for byte, an uninterrupted run's
    full = tmp_path / "full"
    predict_paths(model, [video], full, save=("npy", "png16"), batch_size=1, progress=False)
    full_frames = json.loads((full / "predictions.json").read_text())["frames"]
    assert [f["files"] for f in full_frames] == [f["files"] for f in manifest["frames"]]
    for f in manifest["frames"]:
        assert np.load(out / f["files"]["npy"]).shape == (24, 32)
        for rel in f["files"].values():
            assert (out / rel).read_bytes() == (full / rel).read_bytes(), rel


def test_model_identity_and_a_torn_journal(tmp_path, model_dir):
    from rtdepth.engine.inference import model_identity
    from rtdepth.engine.ledger import PredictionLedger

    a, b = load_any(model_dir), load_any(model_dir)
    assert model_identity(a) == model_identity(b) and model_identity(a).startswith("torch:")
    with torch.no_grad():
        next(b.parameters())[0].flatten()[0] += 1e-3
    assert model_identity(a) != model_identity(b)
    assert model_identity(lambda x: x) is None  # unknown: never reused
    from rtdepth.deploy.runtime import TorchRuntime

    rt = TorchRuntime(load_any(model_dir), mode="eager")
    assert model_identity(rt) == model_identity(TorchRuntime(load_any(model_dir), mode="eager"))
    assert model_identity(rt).endswith(model_identity(a)) and "torch/eager" in model_identity(rt)

    out = tmp_path / "out"
    write_rgb(tmp_path / "a.png", scene(np.random.default_rng(0), (24, 32))[0])
    predict_paths(a, [tmp_path / "a.png"], out, save=("npy",), progress=False)
    entry = json.loads((out / "predictions.json").read_text())["frames"][0]
    (out / "predictions.journal.jsonl").write_text(json.dumps({**entry, "name": "b"}) + "\n" + '{"name": "c", "fi')
    ledger = PredictionLedger(out)  # a kill mid-line leaves a torn last line: ignored without a warning
    assert set(ledger.entries) == {"a", "b"} and ledger.unreadable == []
    ledger.record({**entry, "name": "d"})  # appended lines start after the cut, on a line of their own
    ledger.close()
    again = PredictionLedger(out)
    assert set(again.entries) == {"a", "b", "d"}
    with pytest.raises(ValueError, match="another prediction run is writing into this folder"):
        PredictionLedger(out)  # one writer per folder at a time
    again.close()
    (out / "predictions.json").write_text("{not json")
    res = predict_paths(a, [tmp_path / "a.png"], out, save=("npy",), progress=False)
    assert res["processed"] == 1  # an unreadable index is not trusted


def test_overlapped_and_serial_runs_write_the_same_files(tmp_path, model_dir):
    model = load_any(model_dir)
    inputs = _inputs(tmp_path)
    a = predict_paths(model, inputs, tmp_path / "a", save=("npy", "png16"), batch_size=3, progress=False)
    b = predict_paths(model, inputs, tmp_path / "b", save=("npy", "png16"), batch_size=3, progress=False,
                      overlap=False)
    assert {k: a[k] for k in ("processed", "failed")} == {k: b[k] for k in ("processed", "failed")} == \
        {"processed": 7, "failed": 2}
    fa = json.loads((tmp_path / "a" / "predictions.json").read_text())["frames"]
    fb = json.loads((tmp_path / "b" / "predictions.json").read_text())["frames"]
    assert [f["name"] for f in fa] == [f["name"] for f in fb]
    for f in fa:
        for rel in f["files"].values():
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
