"""Assessment: classical estimators on hand-computable images, the report contract, and the shipped
assessors' accuracy on a small fixed set of held-out frames (a regression guard)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rtdepth.data.synthetic import render_sequence
from rtdepth.perception import DEGRADATIONS, LABELS, QualityReport, assess, degrade, load_assessor
from rtdepth.perception import estimators as E
from rtdepth.perception.learned import report_from_outputs


def test_haar_hh_and_noise_sigma_by_hand():
    block = np.array([[1.0, 2.0], [3.0, 8.0]], np.float32)
    assert E.haar_hh(block)[0, 0] == pytest.approx((1 - 2 - 3 + 8) / 2)
    rng = np.random.default_rng(0)
    x = np.full((128, 128, 3), 0.5, np.float32) + rng.normal(0, 0.04, (128, 128, 3)).astype(np.float32)
    assert E.noise_sigma(x) == pytest.approx(0.04, rel=0.05)
    assert E.noise_sigma(np.full((32, 32, 3), 0.3, np.float32)) == 0.0


def test_laplacian_variance_dark_channel_blockiness_anisotropy():
    flat = np.full((64, 64, 3), 0.5, np.float32)
    assert E.laplacian_variance(flat) == 0.0
    img = np.zeros((40, 40, 3), np.float32)
    img[..., 0] = 1.0
    img[10, 10, 1:] = 0.0
    img[20, 20] = [0.9, 0.7, 0.6]  # min channel 0.6 inside a 15×15 window of zeros
    dc = E.dark_channel(img, 15)
    assert dc.max() == 0.0
    img2 = np.full((40, 40, 3), 0.6, np.float32)
    img2[20, 20] = [0.9, 0.7, 0.2]
    dc2 = E.dark_channel(img2, 5)
    assert dc2[20, 20] == pytest.approx(0.2) and dc2[20, 23] == pytest.approx(0.6) and dc2[22, 22] == pytest.approx(0.2)
    # an 8×8 block pattern: every jump sits on a block boundary
    blocks = np.kron(np.random.default_rng(1).random((8, 8)), np.ones((8, 8))).astype(np.float32)
    ramp = np.linspace(0, 1, 64, dtype=np.float32)[None].repeat(64, 0)
    assert E.blockiness(np.dstack([blocks] * 3)) > 10
    assert E.blockiness(np.dstack([ramp] * 3)) == pytest.approx(1.0, abs=1e-3)
    stripes = np.tile((np.arange(64) % 6 < 3).astype(np.float32), (64, 1))  # varies along x only
    assert E.blur_anisotropy(np.dstack([stripes] * 3)) == pytest.approx(1.0, abs=1e-6)


def test_report_contract():
    r = report_from_outputs(np.array([5.0] + [0.0] * 7), 2.0, "t", 1.0)
    assert r.primary == "clean" and r.severity == 0 and sum(r.probs.values()) == pytest.approx(1.0)
    assert r.score == pytest.approx(1 - (1 - r.probs["clean"]) * 2 / 5)
    d = r.to_dict()
    assert set(d) == {"score", "probs", "primary", "severity", "source", "ms", "details"}
    assert QualityReport.from_dict(d).primary == "clean"
    with pytest.raises(ValueError, match="severity"):
        QualityReport(0.5, {}, "noise", 0, "x")
    with pytest.raises(ValueError, match="primary"):
        QualityReport(0.5, {}, "fog", 1, "x")


@pytest.fixture(scope="module")
def fixed_set():
    """4 held-out synthetic frames (seed 4242, never used in training) × (clean + 7 kinds at severity 4)."""
    frames = list(render_sequence("indoor", 2, (192, 256), seed=4242)) + list(render_sequence("outdoor", 2, (192, 256), seed=4243))
    items = []
    for i, f in enumerate(frames):
        x = f.rgb.astype(np.float32) / 255
        items.append(("clean", x))
        items += [(k, degrade(x, k, 4, 77 + i, depth=f.depth)) for k in DEGRADATIONS]
    return items


def _accuracy(items, assessor) -> float:
    return float(np.mean([assess(x, assessor).primary == k for k, x in items]))


def test_learned_assessor_accuracy_regression_guard(fixed_set):
    acc = _accuracy(fixed_set, load_assessor("learned"))
    assert acc >= 0.9, acc


def test_classical_assessor_accuracy_regression_guard(fixed_set):
    acc = _accuracy(fixed_set, load_assessor("classical"))
    assert acc >= 30 / 32, acc  # measured 32/32 (deterministic estimators); two misses of margin


def test_onnx_runtime_matches_pytorch(fixed_set):
    ort_a, torch_a = load_assessor("learned"), load_assessor("learned", backend="torch")
    for _, x in fixed_set[:6]:
        lo, so = ort_a.raw(x)
        lt, st = torch_a.raw(x)
        np.testing.assert_allclose(lo, lt, atol=1e-3)
        assert so == pytest.approx(st, abs=1e-3)


def test_clean_logit_bias_multiplies_the_clean_odds_by_e_to_the_b(tmp_path):
    """``clean_logit_bias`` b in config.json: p'(clean)/(1 − p'(clean)) = e^b · p(clean)/(1 − p(clean)),
    the other classes keep their ratios."""
    import json

    import torch

    from rtdepth.perception.learned import LearnedAssessor
    from rtdepth.perception.modelio import save_net
    from rtdepth.perception.nets import AssessorNet

    torch.manual_seed(0)
    folder = save_net(AssessorNet(), tmp_path / "a", "assessor", onnx_size=(48, 64))
    x = np.random.default_rng(0).random((48, 64, 3)).astype(np.float32)
    r0 = LearnedAssessor(folder)(x)
    cfg = json.loads((folder / "config.json").read_text())
    cfg["clean_logit_bias"] = 1.5
    (folder / "config.json").write_text(json.dumps(cfg))
    r1 = LearnedAssessor(folder)(x)
    odds = lambda p: p / (1 - p)  # noqa: E731
    assert odds(r1.probs["clean"]) == pytest.approx(np.exp(1.5) * odds(r0.probs["clean"]), rel=1e-4)
    assert r1.probs["haze"] / r1.probs["noise"] == pytest.approx(r0.probs["haze"] / r0.probs["noise"], rel=1e-4)


def test_fast_variant_is_smaller_with_the_same_outputs():
    import torch

    from rtdepth.perception.nets import ASSESSOR_VARIANTS, AssessorConfig, AssessorNet

    tiny, fast = (AssessorNet(ASSESSOR_VARIANTS[k]) for k in ("assessor_tiny", "assessor_fast"))
    n = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    # an unstrided layer of C channels: 9·C² full weights (+ BN) against 9·C + C² separable ones
    assert n(tiny) - n(fast) == sum(9 * c * c - (9 * c + c * c) - 2 * c for c in (48, 64))
    logits, sev = fast.eval()(torch.rand(2, 3, 64, 96))
    assert logits.shape == (2, len(LABELS)) and sev.shape == (2,) and ((0 <= sev) & (sev <= 5)).all()
    with pytest.raises(ValueError, match="extra must be"):
        AssessorConfig(extra="dense")


def test_assess_accepts_uint8_any_size_and_names_bad_input():
    rng = np.random.default_rng(0)
    img = (rng.random((120, 160, 3)) * 255).astype(np.uint8)
    r = assess(img)
    assert r.primary in LABELS and 0 <= r.score <= 1 and r.ms > 0 and r.source == "learned/onnxruntime"
    with pytest.raises(ValueError, match=r"\[H,W,3\]"):
        assess(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="unknown assessor 'oracle'"):
        assess(img, "oracle")


def test_learned_assessor_keeps_sharp_real_frames_clean():
    """Undegraded 7-Scenes colour frames (libjpeg quality ~80, the held-out range 300-399): the sharper half
    (Laplacian variance at or above the frames' median) must stay clean — a false alarm sends a good frame
    through a restorer — and a frame of the blurrier half may only be called blurred, by motion or defocus
    (the hand-held camera's own blur), never noisy, dark, hazy, rainy or blocky; at most a quarter flagged (a
    regression guard; skipped without the data)."""
    from pathlib import Path

    import cv2

    from rtdepth.perception.frames import load_7scenes_frames

    root = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "7scenes_400" / "data"
    if not (root / "frame-000300.color.jpg").is_file():
        pytest.skip(f"7-Scenes frames not found at {root} (they live beside the repository in shared/)")
    fs = load_7scenes_frames(root, range(300, 400, 5))
    sharpness = np.array([cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32), cv2.CV_32F).var()
                          for img in fs.images])
    verdicts = np.array([assess(img, "learned").primary for img in fs.images])
    sharp = sharpness >= np.median(sharpness)
    assert (verdicts[sharp] == "clean").all(), list(zip(verdicts, sharpness.round()))
    assert set(verdicts) <= {"clean", "motion_blur", "defocus"}, list(verdicts)
    assert (verdicts != "clean").sum() <= len(verdicts) // 4, list(verdicts)
