"""Training recipe of the front-end: label weights, base-frame JPEG, the replay buffer, fine-tuning from a
model folder, and the per-kind ``auto`` choice recorded as data."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from rtdepth.perception import DEGRADATIONS, LABELS
from rtdepth.perception import restoration as R
from rtdepth.perception.frames import FrameSet
from rtdepth.perception.modelio import load_net, save_net
from rtdepth.perception.nets import ASSESSOR_VARIANTS, AssessorNet
from rtdepth.perception.registry import get_kind
from rtdepth.perception.training import (SampleBuffer, build_net, distillation_loss, draw, init_from,
                                         parse_base_jpeg, parse_label_weights, train)


def _pool(n: int = 3, h: int = 48, w: int = 64) -> FrameSet:
    rng = np.random.default_rng(0)  # smooth random frames (coarse noise, bilinearly upsampled): JPEG-friendly
    imgs = np.stack([cv2.resize((rng.random((6, 8, 3)) * 255).astype(np.uint8), (w, h)) for _ in range(n)])
    return FrameSet(imgs, np.full((n, h, w), 2.0, np.float32), names=[str(i) for i in range(n)], source="t")


def test_label_weights_and_base_jpeg_parsing():
    w = parse_label_weights("clean=2,defocus=0.5")
    expected = np.ones(len(LABELS))
    expected[0], expected[LABELS.index("defocus")] = 2, 0.5
    np.testing.assert_allclose(w, expected / expected.sum())
    np.testing.assert_allclose(parse_label_weights(None), np.full(len(LABELS), 1 / len(LABELS)))
    with pytest.raises(ValueError, match="fog"):
        parse_label_weights("fog=2")
    assert parse_base_jpeg("0.5:70-95") == (0.5, 70, 95)
    assert parse_base_jpeg(None)[0] == 0.0
    for bad in ("0.5", "2:70-95", "0.5:95-70", "x:1-2"):
        with pytest.raises(ValueError, match="base-jpeg"):
            parse_base_jpeg(bad)


def test_draw_respects_label_weights_and_compresses_clean_frames_mildly():
    pool = _pool()
    only_clean = np.zeros(len(LABELS))
    only_clean[0] = 1.0
    x, y, labels, sevs = draw(pool, np.random.default_rng(1), 6, None, only_clean, (1.0, 80, 80))
    assert (labels == 0).all() and (sevs == 0).all()
    np.testing.assert_array_equal(x, y)  # clean: the input is the (compressed) target
    raw = pool.images.astype(np.float32) / 255
    # every frame was re-encoded: its nearest raw frame (or mirror) is close, but not identical
    for j in range(6):
        xj = x[j].transpose(1, 2, 0)
        err = min(np.abs(xj - r).mean() for i in range(3) for r in (raw[i], raw[i][:, ::-1]))
        assert 0 < err < 0.02, err


def test_sample_buffer_refresh_and_crops_keep_labels_with_their_frames():
    pool = _pool()
    buf = SampleBuffer(pool, np.random.default_rng(2), 8, None, (0.0, 95, 95))
    assert buf.x.shape == (8, 3, 48, 64) and buf.x.dtype == np.float16
    before = buf.x.copy()
    buf.refresh(3)
    assert (np.abs(buf.x.astype(np.float32) - before).reshape(8, -1).max(1) > 0).sum() <= 3
    x, y, labels, sevs = buf.sample(5, 32)
    assert x.shape == y.shape == (5, 3, 32, 32) and x.dtype == np.float32
    assert labels.shape == sevs.shape == (5,)
    assert ((labels == 0) == (sevs == 0)).all()  # clean has severity 0, a degradation 1..5
    for j in np.flatnonzero(labels == 0):
        np.testing.assert_array_equal(x[j], y[j])


def test_fine_tuning_from_a_model_folder_with_the_buffer(tmp_path):
    init = save_net(AssessorNet(), tmp_path / "init", "assessor", onnx_size=(48, 64))
    res = train("assessor", _pool(), tmp_path / "run", steps=2, batch=4, crop=32, minutes=5, init=init,
                buffer=6, reuse=2, log_every=1)
    assert res["done"] and res["step"] == 2
    net, cfg = load_net(tmp_path / "run" / "model")
    assert cfg["arch"] == "assessor"
    with pytest.raises(ValueError, match="a assessor model, but training a restorer"):
        train("restorer", _pool(), tmp_path / "run2", steps=1, batch=2, crop=32, minutes=1, init=init)


def test_init_from_another_variant_copies_exactly_the_matching_tensors(tmp_path):
    """``assessor_fast`` keeps ``assessor_tiny``'s strided layers and head: those are copied, the separable
    layers keep their fresh initialisation."""
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    src = AssessorNet(ASSESSOR_VARIANTS["assessor_tiny"])
    folder = save_net(src, tmp_path / "tiny", "assessor", onnx_size=(48, 64))
    torch.manual_seed(1)
    net = build_net("assessor", "assessor_fast")
    fresh = {k: v.clone() for k, v in net.state_dict().items()}
    copied, total = init_from(net, folder, "assessor")
    theirs, mine = src.state_dict(), net.state_dict()
    same = [k for k in mine if not k.startswith(("features.3.", "features.5."))]  # the two changed blocks
    assert copied == len(same) and total == len(mine) and 0 < copied < total
    for k in mine:
        want = theirs[k] if k in same else fresh[k]
        assert torch.equal(mine[k], want), k
    assert "features.0.0.weight" in same and "head.2.bias" in same  # strided stem and the head
    # features.3.1 is a BatchNorm2d(48) in both, but it follows another layer: not copied
    assert torch.equal(mine["features.3.1.running_var"], fresh["features.3.1.running_var"])
    with pytest.raises(ValueError, match="not a assessor variant"):
        build_net("assessor", "assessor_huge")


def test_distillation_loss_by_hand_and_a_distilled_run(tmp_path):
    """Student logits (0, 0), teacher (ln 3, 0): at T = 1, KL(0.75, 0.25 ‖ 0.5, 0.5) = 0.75·ln 1.5 + 0.25·ln 0.5;
    at T = 2 the teacher is softened to (√3, 1)/(√3 + 1) and the KL scaled by T² = 4."""
    torch = pytest.importorskip("torch")
    s, t = torch.zeros(1, 2), torch.tensor([[np.log(3.0), 0.0]])
    assert float(distillation_loss(s, t, 1.0)) == pytest.approx(0.75 * np.log(1.5) + 0.25 * np.log(0.5), rel=1e-5)
    q = np.array([np.sqrt(3.0), 1.0]) / (np.sqrt(3.0) + 1.0)
    assert float(distillation_loss(s, t, 2.0)) == pytest.approx(4 * float((q * np.log(q / 0.5)).sum()), rel=1e-5)
    assert float(distillation_loss(t, t, 2.0)) == pytest.approx(0.0, abs=1e-7)
    teacher = save_net(AssessorNet(), tmp_path / "teacher", "assessor", onnx_size=(48, 64))
    res = train("assessor", _pool(), tmp_path / "run", steps=2, batch=4, crop=32, minutes=5, log_every=1,
                variant="assessor_fast", teacher=teacher, distill=1.0)
    assert res["done"]
    with pytest.raises(ValueError, match="distillation is for the assessor"):
        train("restorer", _pool(), tmp_path / "r", steps=1, batch=2, crop=32, minutes=1, teacher=teacher, distill=1.0)


def test_training_writes_snapshots_for_selection(tmp_path):
    res = train("assessor", _pool(), tmp_path / "run", steps=3, batch=4, crop=32, minutes=5, log_every=1,
                variant="assessor_fast", snapshot_every=2)
    assert res["done"]
    net, cfg = load_net(tmp_path / "run" / "step_2")
    assert cfg["config"]["extra"] == "separable" and (tmp_path / "run" / "step_2" / "model.onnx").is_file()
    assert not (tmp_path / "run" / "step_3").exists()  # the last step is the final model, not a snapshot


def test_auto_choice_is_the_better_measured_method(tmp_path):
    table = {"a": {"noise/1": {"classical": [30.0, 0.9], "learned": [28.0, 0.8]},
                   "haze/1": {"classical": [15.0, 0.7], "learned": [16.0, 0.6]}},
             "b": {"noise/1": {"classical": [20.0, 0.5], "learned": [23.0, 0.6]},
                   "haze/1": {"classical": [15.0, 0.7], "learned": [15.0, 0.6]}}}
    got = R.choose_auto_methods(table)
    # noise: classical 25.0 vs learned 25.5 -> learned; haze: 15.0 vs 15.5 -> learned
    assert got["methods"] == {"noise": "learned", "haze": "learned"}
    assert got["mean_psnr"]["noise"] == {"classical": 25.0, "learned": 25.5}
    table["b"]["haze/1"]["learned"] = [14.0, 0.6]  # tie (15.0 each) goes to classical
    assert R.choose_auto_methods(table)["methods"]["haze"] == "classical"


def test_shipped_auto_choice_is_consistent_with_its_numbers(tmp_path):
    doc = json.loads(R.AUTO_FILE.read_text())
    assert R.auto_methods() == R.load_auto_methods() == doc["methods"]
    for k in DEGRADATIONS:
        p = doc["mean_psnr"][k]
        assert doc["methods"][k] == ("learned" if p["learned"] > p["classical"] else "classical"), k
    bad = tmp_path / "auto.json"
    bad.write_text(json.dumps({"methods": {"noise": "learned"}}))  # kinds it lacks: each record's default
    assert R.load_auto_methods(bad) == {k: "learned" if k == "noise" else get_kind(k).auto for k in DEGRADATIONS}
    bad.write_text(json.dumps({"methods": {"snow": "classical"}}))
    with pytest.raises(ValueError, match="unknown kinds"):
        R.load_auto_methods(bad)
    bad.write_text(json.dumps({"methods": {k: "magic" for k in DEGRADATIONS}}))
    with pytest.raises(ValueError, match="'classical' or 'learned'"):
        R.load_auto_methods(bad)
    bad.write_text("{")
    with pytest.raises(ValueError, match="cannot read"):
        R.load_auto_methods(bad)
