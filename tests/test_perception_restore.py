"""Restoration: every kind's restorer raises PSNR on held-out frames, a clean frame passes through
unchanged, dtype conventions, the kernels and filters against references."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio as psnr

from rtdepth.data.synthetic import render_sequence
from rtdepth.perception import DEGRADATIONS, QualityReport, degrade, load_restorer, restore
from rtdepth.perception import classical_restore as C
from rtdepth.perception.degradations import convolve, disk_kernel, line_kernel
from rtdepth.perception.report import one_hot
from rtdepth.perception.restoration import auto_methods, deconvolved


@pytest.fixture(scope="module")
def frames():
    """Two held-out frames (seeds never used in training): one indoor, one outdoor, with depth."""
    return [next(iter(render_sequence("indoor", 1, (192, 256), seed=4244))),
            next(iter(render_sequence("outdoor", 1, (192, 256), seed=4245)))]


def _oracle(kind: str, severity: int) -> QualityReport:
    return QualityReport(1 - severity / 5, one_hot(kind), kind, severity, "oracle")


@pytest.mark.parametrize("kind", DEGRADATIONS)
def test_restoration_improves_psnr_on_each_kind(frames, kind):
    _check_gain(frames, kind, "classical")


@pytest.mark.parametrize("kind", DEGRADATIONS)
def test_assess_then_restore_pipeline_helps_or_abstains(frames, kind):
    """The whole front-end (shipped assessor → ``auto``): a gain on every non-blur kind; on blur, where
    ``auto`` deconvolves with the *assessed* kernel (one severity step under it) or abstains, at most a small
    loss (docs/PERCEPTION.md: real defocus gains 2-5 dB, synthetic blur loses up to 0.3 dB at severity 4)."""
    gains = []
    for i, f in enumerate(frames):
        x = f.rgb.astype(np.float32) / 255
        y = degrade(x, kind, 4, 11 + i, depth=f.depth)
        z = restore(y)
        gains.append(psnr(x, z, data_range=1) - psnr(x, y, data_range=1))
    if kind in deconvolved():
        assert min(gains) > -0.5, gains
    else:
        assert np.mean(gains) > 0.05, gains


# the kinds where the shipped learned restorer gains on held-out frames (docs/PERCEPTION.md); it does not
# (yet) deblur or deblock
@pytest.mark.parametrize("kind", ["noise", "low_light", "haze", "rain"])
def test_learned_restorer_improves_psnr(frames, kind):
    _check_gain(frames, kind, "learned")


def test_auto_uses_a_known_method_for_every_kind():
    methods = auto_methods()
    assert set(methods) == set(DEGRADATIONS) and set(methods.values()) <= {"classical", "learned"}


def _check_gain(frames, kind, method):
    gains = []
    for i, f in enumerate(frames):
        x = f.rgb.astype(np.float32) / 255
        y = degrade(x, kind, 4, 11 + i, depth=f.depth)
        z = restore(y, _oracle(kind, 4), method=method)
        gains.append(psnr(x, z, data_range=1) - psnr(x, y, data_range=1))
    assert np.mean(gains) > 0.2, gains


def test_clean_frame_passes_through_unchanged(frames):
    x8 = frames[0].rgb
    clean = QualityReport(1.0, one_hot("clean"), "clean", 0, "oracle")
    for img in (x8, x8.astype(np.float32) / 255):
        for method in ("auto", "classical", "learned"):
            out = restore(img, clean, method=method)
            assert out.dtype == img.dtype and out is not img
            np.testing.assert_array_equal(out, img)


def test_uint8_in_uint8_out_and_bad_method(frames):
    y = (degrade(frames[0].rgb, "noise", 3, 0) * 255).round().astype(np.uint8)
    out = restore(y, _oracle("noise", 3), method="classical")
    assert out.dtype == np.uint8 and out.shape == y.shape
    with pytest.raises(ValueError, match="method must be one of"):
        restore(y, _oracle("noise", 3), method="magic")


def test_learned_restorer_odd_sizes_and_torch_agrees(frames):
    x = frames[1].rgb[:101, :143].astype(np.float32) / 255
    y = degrade(x, "haze", 3, 0, depth=frames[1].depth[:101, :143])
    a = load_restorer("learned")(y, _oracle("haze", 3))
    b = load_restorer("learned", backend="torch")(y, _oracle("haze", 3))
    assert a.shape == x.shape
    np.testing.assert_allclose(a, b, atol=2e-3)


def test_wiener_and_richardson_lucy_invert_a_known_blur():
    rng = np.random.default_rng(0)
    import cv2
    x = cv2.GaussianBlur(rng.random((96, 96, 3)).astype(np.float32), (0, 0), 1.5)
    x = (x - x.min()) / (x.max() - x.min())
    for k in (line_kernel(9, 30.0), disk_kernel(2.5)):
        y = np.clip(convolve(x, k), 0, 1)
        assert psnr(x, C.wiener(y, k, 1e-2), data_range=1) > psnr(x, y, data_range=1) + 1
        assert psnr(x, C.richardson_lucy(y, k, 30), data_range=1) > psnr(x, y, data_range=1) + 2


def test_motion_angle_recovers_the_blur_direction():
    rng = np.random.default_rng(1)
    x = np.repeat(rng.random((128, 128, 1)).astype(np.float32), 3, axis=2)
    for angle in (0.0, 45.0, 90.0, 135.0):
        est = C.motion_angle(convolve(x, line_kernel(15, angle)))
        assert abs((est - angle + 90) % 180 - 90) < 8, (angle, est)


def test_guided_filter_preserves_constants_and_edges():
    guide = np.zeros((64, 64), np.float32)
    guide[:, 32:] = 1.0
    src = guide + np.random.default_rng(0).normal(0, 0.1, guide.shape).astype(np.float32)
    q = C.guided_filter(guide, src, radius=4, eps=1e-4)
    assert np.abs(q - guide)[:, :28].mean() < 0.03 and np.abs(q - guide)[:, 36:].mean() < 0.03
    np.testing.assert_allclose(C.guided_filter(guide, np.full_like(guide, 0.3), 4, 1e-3), 0.3, atol=1e-5)
