"""Degradation synthesis: each kind's exact effect on known images, determinism, samples and meta."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
import torch

from rtdepth.perception import DEGRADATIONS, SEVERITY_TABLE, degrade, degrade_sample
from rtdepth.perception import degradations as D
from rtdepth.perception.estimators import noise_sigma


def textured(h: int = 96, w: int = 128, seed: int = 0) -> np.ndarray:
    """A smooth mid-grey texture in [0.3, 0.7] (so clipping never touches added noise of σ ≤ 0.05)."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.random((h, w, 3)).astype(np.float32), (0, 0), 4)
    base = (base - base.min()) / (base.max() - base.min())
    return (0.3 + 0.4 * base).astype(np.float32)


def test_haze_beta_zero_is_identity_and_model_is_exact():
    x = textured()
    depth = np.full(x.shape[:2], 4.0, np.float32)
    assert np.array_equal(D.haze(x, depth, 0.0, 0.9), x)
    y = D.haze(x, depth, 0.25, np.array([0.8, 0.85, 0.9]))
    t = np.exp(-0.25 * 4.0)
    expect = x * t + np.array([0.8, 0.85, 0.9]) * (1 - t)
    np.testing.assert_allclose(y, expect, atol=1e-6)
    # transmission falls with depth: a far pixel is closer to the airlight than a near one
    depth2 = depth.copy()
    depth2[:, 64:] = 40.0
    y2 = D.haze(x, depth2, 0.1, 0.9)
    assert np.abs(y2[:, 64:] - 0.9).mean() < np.abs(y2[:, :64] - 0.9).mean()


def test_haze_severity_sets_optical_depth_at_median_depth():
    x = textured()
    depth = np.full(x.shape[:2], 7.0, np.float32)
    for s in (1, 5):
        p = D.degradation_params("haze", s, 3, x.shape[:2], depth)
        assert p["beta"] == pytest.approx(SEVERITY_TABLE["haze"][s - 1]["k"] / 7.0)
        y = degrade(x, "haze", s, 3, depth=depth)
        t = np.exp(-p["beta"] * 7.0)
        np.testing.assert_allclose(y, x * t + np.array(p["airlight"]) * (1 - t), atol=1e-6)


def test_haze_beta_is_k_over_the_median_of_valid_depth():
    """Skewed depth with invalid pixels: median, not mean, and the zeros neither count nor divide."""
    depth = np.array([[0.0, 1.0, 2.0], [3.0, 10.0, 0.0]], np.float32)  # valid 1, 2, 3, 10: median 2.5, mean 4
    assert D.haze_beta(depth, 1.0) == pytest.approx(1 / 2.5)
    assert D.haze_beta(depth, 0.7) == pytest.approx(0.7 / 2.5)
    with pytest.raises(ValueError, match=r"some valid \(> 0\) pixels"):
        D.haze_beta(np.zeros((2, 3), np.float32), 1.0)
    # invalid pixels count as the farthest valid depth (10): degrade's beta uses 1, 2, 3, 10, 10, 10 -> 6.5
    filled = D._fill_invalid(depth)
    np.testing.assert_array_equal(filled, [[10.0, 1.0, 2.0], [3.0, 10.0, 10.0]])
    assert filled.dtype == np.float32 and depth[0, 0] == 0.0  # a copy: the input is untouched
    np.testing.assert_array_equal(D._fill_invalid(np.zeros((2, 2), np.float32)), np.zeros((2, 2)))
    big = np.tile(depth, (4, 3))  # 8×9 (degrade's minimum size), the same proportions: the same medians
    assert D.haze_beta(big, 1.0) == pytest.approx(1 / 2.5)
    x = textured(8, 9)
    p = D.degradation_params("haze", 2, 5, (8, 9), big)
    assert p["beta"] == pytest.approx(0.7 / 6.5) and p["depth_source"] == "sample"
    t = np.exp(-p["beta"] * np.tile(filled, (4, 3)))[..., None]
    np.testing.assert_allclose(degrade(x, "haze", 2, 5, depth=big), x * t + np.array(p["airlight"]) * (1 - t),
                               atol=1e-6)


def test_prior_depth_and_the_haze_it_sets_without_depth():
    """The ground-plane prior, inverse depth linear in the row, by hand: rows 1/20, 0.2, 0.35, 0.5."""
    prior = D.prior_depth(4, 3)
    np.testing.assert_allclose(prior[:, 0], [20.0, 5.0, 1 / 0.35, 2.0], rtol=1e-6)
    assert prior.shape == (4, 3) and prior.dtype == np.float32 and (prior == prior[:, :1]).all()
    np.testing.assert_allclose(D.prior_depth(3, 1, near=1.0, far=4.0)[:, 0], [4.0, 1 / 0.625, 1.0], rtol=1e-6)
    p = D.degradation_params("haze", 3, 1, (4, 3))  # median of the prior: (5 + 1/0.35) / 2
    assert p["beta"] == pytest.approx(1.05 / ((5.0 + 1 / 0.35) / 2)) and p["depth_source"] == "prior"
    x = textured(8, 8)
    p = D.degradation_params("haze", 3, 1, (8, 8))
    rows = 0.05 + 0.45 * np.arange(8) / 7  # inverse depth per row
    assert p["beta"] == pytest.approx(1.05 / ((1 / rows[3] + 1 / rows[4]) / 2))
    t = np.exp(-p["beta"] / rows)[:, None, None]
    np.testing.assert_allclose(degrade(x, "haze", 3, 1), x * t + np.array(p["airlight"]) * (1 - t), atol=1e-5)


def test_camera_motion_blur_fills_invalid_depth_with_the_farthest():
    x = textured(24, 32)
    K = np.array([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]])
    nxt = np.eye(4)
    nxt[:3, 3] = [0.05, 0.0, 0.02]
    depth = np.linspace(1.0, 4.0, 24 * 32, dtype=np.float32).reshape(24, 32)
    holed = depth.copy()
    holed[::3, ::5] = 0.0
    filled = np.where(holed > 0, holed, holed.max())
    blurred = D.camera_motion_blur(x, holed, K, np.eye(4), nxt)
    np.testing.assert_array_equal(blurred, D.camera_motion_blur(x, filled, K, np.eye(4), nxt))
    assert not np.array_equal(blurred, D.camera_motion_blur(x, depth, K, np.eye(4), nxt))
    np.testing.assert_array_equal(D.camera_motion_blur(x, np.zeros((24, 32), np.float32), K, np.eye(4), nxt),
                                  D.camera_motion_blur(x, np.ones((24, 32), np.float32), K, np.eye(4), nxt))
    near = D.camera_motion_blur(x, np.full((24, 32), 0.5, np.float32), K, np.eye(4), nxt)
    assert np.abs(near - x).mean() > np.abs(D.camera_motion_blur(x, np.ones((24, 32), np.float32), K, np.eye(4),
                                                                  nxt) - x).mean()  # 0.5 m is valid and nearer


def test_camera_motion_blur_defaults_precision_and_refusals():
    x = textured(24, 32)
    K = np.array([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]])
    pose = np.eye(4)
    turned = np.array([[0.99, -0.141, 0, 0.013], [0.141, 0.99, 0, 0.021], [0, 0, 1, 0.0], [0, 0, 0, 1]])
    nxt = np.eye(4)
    nxt[:3, 3] = [0.05, 0.01, 0.02]
    depth = np.linspace(1.0, 4.0, 24 * 32, dtype=np.float32).reshape(24, 32)
    y = D.camera_motion_blur(x, depth, K, turned, nxt)
    np.testing.assert_array_equal(y, D.camera_motion_blur(x, depth, K, turned, nxt, exposure=0.5, steps=12))
    assert not np.array_equal(y, D.camera_motion_blur(x, depth, K, turned, nxt, steps=13))
    # float32 K and poses (as samples carry them) are computed in float64: the same result
    y32 = D.camera_motion_blur(x, depth, K.astype(np.float32), turned.astype(np.float32),
                               nxt.astype(np.float32))
    y64 = D.camera_motion_blur(x, depth, K.astype(np.float32).astype(np.float64),
                               turned.astype(np.float32).astype(np.float64),
                               nxt.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(y32, y64)
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match=r"^exposure \(fraction of the frame interval\) must be in \(0, 1\], "
                                             rf"got {bad}$"):
            D.camera_motion_blur(x, depth, K, pose, nxt, exposure=bad)
    D.camera_motion_blur(x, depth, K, pose, nxt, exposure=1.0)  # 1 is allowed
    with pytest.raises(ValueError, match=r"^depth must be \[H,W\] = \[24, 32\] like the image, got \[24, 31\]$"):
        D.camera_motion_blur(x, depth[:, :31], K, pose, nxt)


def test_noise_and_low_light_by_value_with_the_same_random_stream():
    """Each noise model recomputed from its formula with a generator of the same seed: the same draws in the
    same order give the same image, so a sign, a scale or a clip that moves is seen pixel by pixel."""
    x = textured(16, 24)
    x[0, 0] = [-5e-5, 1 + 5e-5, 0.5]  # check_image lets ±1e-4 outside [0, 1] through: the models clip it
    r = np.random.default_rng(8)
    shot = r.poisson(np.clip(x.astype(np.float64), 0, 1) * 200.0) / 200.0
    expect = np.clip(shot + r.normal(0.0, 0.03, x.shape), 0, 1).astype(np.float32)
    np.testing.assert_array_equal(D.sensor_noise(x, 0.03, 200.0, np.random.default_rng(8)), expect)
    r = np.random.default_rng(8)
    gauss = np.clip(x.astype(np.float64) + r.normal(0.0, 0.02, x.shape), 0, 1).astype(np.float32)
    np.testing.assert_array_equal(D.sensor_noise(x, 0.02, None, np.random.default_rng(8)), gauss)
    e, g, peak, rs = 0.3, 1.6, 500.0, 0.006
    r = np.random.default_rng(9)
    y = e * np.clip(x.astype(np.float64), 0, 1) ** g
    y = r.poisson(y / e * (peak * e)) / (peak * e) * e  # shot noise at e·peak photons
    expect = np.clip(y + r.normal(0.0, rs, y.shape), 0, 1).astype(np.float32)
    got = D.low_light(x, e, g, peak, rs, np.random.default_rng(9))
    np.testing.assert_array_equal(got, expect)
    assert np.isfinite(got).all()


def test_haze_edges_copy_and_refusal():
    x = textured()
    same = D.haze(x, np.full(x.shape[:2], 3.0), 0.0, 0.9)
    assert same.dtype == np.float32 and same is not x and np.array_equal(same, x)
    same[0, 0] = 0.0
    assert x[0, 0, 0] != 0.0  # a copy, not a view
    one = D.haze(x, np.full(x.shape[:2], 3.0), 1.0, 0.9)  # β = 1 is a real haze
    np.testing.assert_allclose(one, x * np.exp(-3.0) + 0.9 * (1 - np.exp(-3.0)), atol=1e-6)
    with pytest.raises(ValueError, match=r"^haze beta must be >= 0, got -0.1$"):
        D.haze(x, np.ones(x.shape[:2]), -0.1, 0.9)


def test_convolve_is_a_true_convolution_with_reflected_borders():
    img = np.zeros((6, 7, 3), np.float32)
    img[0, 0] = 1.0  # an impulse in the corner
    img[3, 4] = 2.0
    k = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 3.0]], np.float32)  # no symmetry
    out = D.convolve(img, k)
    pad = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="symmetric")  # BORDER_REFLECT: edge pixel repeated
    expect = np.zeros_like(img)
    for i in range(6):
        for j in range(7):
            for a in range(3):
                for b in range(3):  # (k * x)(i, j) = Σ k(a, b) x(i − a + 1, j − b + 1)
                    expect[i, j] += k[a, b] * pad[i - a + 2, j - b + 2]
    np.testing.assert_allclose(out, expect, atol=1e-6)
    assert out.dtype == np.float32


def test_gaussian_noise_sigma_matches_wavelet_estimator_within_10_percent():
    x = textured(192, 256)
    assert noise_sigma(x) < 0.003  # the texture itself has almost no finest-scale energy
    for sigma in (0.01, 0.03, 0.05):
        y = D.sensor_noise(x, sigma, None, np.random.default_rng(1))
        assert noise_sigma(y) == pytest.approx(sigma, rel=0.10)


def test_poisson_gaussian_noise_has_the_predicted_sigma():
    x = np.full((192, 256, 3), 0.5, np.float32)
    for s in (1, 3, 5):
        p = SEVERITY_TABLE["noise"][s - 1]
        expect = np.sqrt(p["sigma"] ** 2 + 0.5 / p["peak"])  # var = σ² + x/peak
        y = degrade(x, "noise", s, 0)
        assert float((y - x).std()) == pytest.approx(expect, rel=0.05)
        assert noise_sigma(y) == pytest.approx(expect, rel=0.10)


def test_line_kernel_horizontal_is_a_box_and_blur_respects_direction():
    k = D.line_kernel(5, 0.0)
    assert k.shape == (5, 5) and k.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(k[2], 0.2, atol=1e-6)
    assert np.allclose(np.delete(k, 2, axis=0), 0)
    kv = D.line_kernel(5, 90.0)
    np.testing.assert_allclose(kv, k.T, atol=1e-6)
    # horizontal stripes are invariant under horizontal blur; vertical stripes are smoothed
    rows = np.tile((np.arange(64) % 8 < 4).astype(np.float32)[:, None, None], (1, 64, 3)) * 0.6 + 0.2
    np.testing.assert_allclose(D.motion_blur(rows, 7, 0.0), rows, atol=1e-6)
    cols = np.ascontiguousarray(rows.transpose(1, 0, 2))
    assert np.abs(D.motion_blur(cols, 7, 0.0) - cols).mean() > 0.05


def test_line_kernel_diagonal_by_hand_and_refusals():
    """45°, length 3: 192 midpoint samples t ∈ [−1.5, 1.5]; |t·cos 45°| ≥ 0.5 for 51 samples at each end, the
    90 in between stay in the centre pixel; counter-clockwise means up and to the right (row index falls)."""
    k = D.line_kernel(3.0, 45.0)
    np.testing.assert_array_equal(k, (np.array([[0, 0, 51], [0, 90, 0], [51, 0, 0]]) / 192).astype(np.float32))
    assert k.dtype == np.float32
    tiny = D.line_kernel(0.5, 30.0)  # sub-pixel: a 3×3 delta
    assert tiny.shape == (3, 3) and tiny[1, 1] == 1.0 and tiny.sum() == 1.0
    assert D.line_kernel(4.0, 0.0).shape == (5, 5) and D.line_kernel(5.0, 0.0).shape == (5, 5)
    for bad in (0, -2.0):
        with pytest.raises(ValueError, match=rf"^blur length must be > 0 px, got {bad}$"):
            D.line_kernel(bad, 0.0)


def test_disk_kernel_is_the_8x8_supersampled_coverage_and_refusals():
    r = 1.3
    k = D.disk_kernel(r)
    size = 2 * int(np.ceil(r)) + 1
    cover = np.zeros((size, size))
    for i in range(size):
        for j in range(size):
            for a in range(8):
                for b in range(8):
                    y, x = i + (a + 0.5) / 8 - size / 2, j + (b + 0.5) / 8 - size / 2
                    cover[i, j] += x * x + y * y <= r * r
    np.testing.assert_allclose(k, cover / cover.sum(), rtol=1e-6)
    assert k.dtype == np.float32 and k.shape == (5, 5)
    half = D.disk_kernel(0.5)  # below one pixel: still a kernel
    assert half.shape == (3, 3) and half[1, 1] == half.max() and half.sum() == pytest.approx(1.0)
    for bad in (0, -1.0):
        with pytest.raises(ValueError, match=rf"^defocus radius must be > 0 px, got {bad}$"):
            D.disk_kernel(bad)


def test_disk_kernel_is_normalised_symmetric_and_preserves_constants():
    k = D.disk_kernel(2.6)
    assert k.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(k, k.T, atol=1e-7)
    np.testing.assert_allclose(k, k[::-1, ::-1], atol=1e-7)
    flat = np.full((32, 32, 3), 0.4, np.float32)
    np.testing.assert_allclose(D.defocus_blur(flat, 3.0), flat, atol=1e-6)
    # an impulse spreads into the kernel itself
    imp = np.zeros((21, 21, 3), np.float32)
    imp[10, 10] = 1.0
    r = k.shape[0] // 2
    np.testing.assert_allclose(D.convolve(imp, k)[10 - r:11 + r, 10 - r:11 + r, 0], k, atol=1e-6)


def test_low_light_follows_exposure_times_gamma():
    x = np.full((128, 128, 3), 0.6, np.float32)
    for s in (1, 5):
        p = SEVERITY_TABLE["low_light"][s - 1]
        y = degrade(x, "low_light", s, 0)
        assert float(y.mean()) == pytest.approx(p["exposure"] * 0.6 ** p["gamma"], rel=0.03)


def test_rain_without_drops_is_the_veil_and_streaks_brighten():
    x = textured()
    y = D.rain(x, 0.0, 10.0, 90.0, 0.1, np.random.default_rng(0))
    np.testing.assert_allclose(y, x * 0.9 + 0.1 * 0.8, atol=1e-6)
    z = D.rain(x, 0.02, 10.0, 90.0, 0.0, np.random.default_rng(0))
    assert (z >= x - 1e-6).all() and (z > x + 0.05).mean() > 0.02  # screen blend only brightens


def test_rain_by_value_against_its_formula():
    """Drops (a uniform draw below the density, times a brightness drawn in [0.5, 1)), blurred by a σ = 0.6
    Gaussian, smeared by the line kernel into streaks of gain 0.9·length, screen-blended at 0.85, veiled."""
    x = textured(48, 64)
    density, length, angle, veil = 0.01, 9.0, 80.0, 0.07
    rng = np.random.default_rng(5)
    hit = rng.random((48, 64)) < density
    drops = hit.astype(np.float32) * rng.uniform(0.5, 1.0, (48, 64)).astype(np.float32)
    # a 7×7 Gaussian of σ = 0.6 (OpenCV's own size for float32: round(8σ + 1) | 1), then a true convolution
    drops = cv2.GaussianBlur(drops, (7, 7), 0.6, borderType=cv2.BORDER_REFLECT_101)
    line = cv2.flip(D.line_kernel(length, angle), -1)
    streaks = cv2.filter2D(drops, -1, line, borderType=cv2.BORDER_REFLECT) * length * 0.9
    s = np.clip(streaks * 0.85, 0, 1)[..., None]
    expect = np.clip((1 - (1 - x) * (1 - s)) * (1 - veil) + veil * 0.8, 0, 1)
    got = D.rain(x, density, length, angle, veil, np.random.default_rng(5))
    np.testing.assert_allclose(got, expect, atol=2e-6)
    assert hit.sum() > 10


def test_jpeg_quality_range():
    x = textured()
    for q in (1, 100, 0.6, 100.4):  # rounded to 1..100
        assert D.jpeg(x, q).shape == x.shape
    for q in (0, 101, 0.4, 100.6):
        with pytest.raises(ValueError, match=rf"^JPEG quality must be 1..100, got {q}$"):
            D.jpeg(x, q)


def test_jpeg_is_the_opencv_round_trip():
    x = textured()
    y = D.jpeg(x, 30)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(D.to_uint8(x), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 30])
    ref = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    np.testing.assert_array_equal(y, ref)
    assert np.abs(D.jpeg(x, 100) - x).max() < 0.02


@pytest.mark.parametrize("kind", DEGRADATIONS)
def test_every_kind_is_deterministic_bounded_and_grows_with_severity(kind):
    x = textured()
    depth = np.linspace(1, 8, x.shape[1], dtype=np.float32)[None].repeat(x.shape[0], 0)
    a = degrade(x, kind, 3, 5, depth=depth)
    np.testing.assert_array_equal(a, degrade(x, kind, 3, 5, depth=depth))
    assert a.dtype == np.float32 and a.shape == x.shape and a.min() >= 0 and a.max() <= 1
    err = [float(np.abs(degrade(x, kind, s, 5, depth=depth) - x).mean()) for s in (1, 3, 5)]
    assert err[0] < err[1] < err[2], err


def test_uint8_input_and_bad_inputs():
    x8 = D.to_uint8(textured())
    np.testing.assert_array_equal(degrade(x8, "defocus", 2, 0), degrade(x8.astype(np.float32) / 255, "defocus", 2, 0))
    with pytest.raises(ValueError, match=r"shape \[H,W,3\]"):
        degrade(np.zeros((3, 32, 32), np.float32), "noise", 1, 0)
    with pytest.raises(ValueError, match="severity must be an integer 1..5"):
        degrade(textured(), "noise", 6, 0)
    with pytest.raises(ValueError, match="unknown degradation 'fog'"):
        degrade(textured(), "fog", 1, 0)
    with pytest.raises(ValueError, match=r"must lie in \[0,1\]"):
        degrade(textured() * 2, "noise", 1, 0)
    with pytest.raises(ValueError, match="depth must be"):
        degrade(textured(), "haze", 1, 0, depth=np.ones((5, 5)))


def _sample(h=48, w=64):
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.random((h, w, 3)).astype(np.float32), (0, 0), 1.0)
    K = np.array([[50.0, 0, w / 2], [0, 50.0, h / 2], [0, 0, 1]], np.float32)
    return {"image": torch.from_numpy(img.transpose(2, 0, 1).copy()),
            "depth": torch.full((1, h, w), 2.0), "K": torch.from_numpy(K), "pose": torch.eye(4),
            "meta": {"dataset": "t", "name": "a"}}


def test_degrade_sample_records_meta_and_keeps_the_rest():
    s = _sample()
    out = degrade_sample(s, "haze", 2, 9)
    assert out["meta"]["degradation"]["kind"] == "haze" and out["meta"]["degradation"]["seed"] == 9
    assert out["meta"]["degradation"]["params"]["depth_source"] == "sample"
    assert "degradation" not in s["meta"]  # the input sample is not modified
    assert isinstance(out["image"], torch.Tensor) and out["image"].shape == s["image"].shape
    assert out["depth"] is s["depth"]
    ref = degrade(s["image"].numpy().transpose(1, 2, 0), "haze", 2, 9, depth=s["depth"].numpy()[0])
    np.testing.assert_allclose(out["image"].numpy().transpose(1, 2, 0), ref)


def test_camera_motion_blur_from_poses():
    s = _sample()
    x = s["image"].numpy().transpose(1, 2, 0)
    still = degrade_sample(s, "motion_blur", 5, 0, next_pose=np.eye(4))
    np.testing.assert_allclose(still["image"].numpy().transpose(1, 2, 0), x, atol=1e-5)
    # the camera moves 0.2 m along +x at depth 2 m: flow = -fx·tx/z = -5 px, purely horizontal
    nxt = np.eye(4)
    nxt[0, 3] = 0.2
    y = D.camera_motion_blur(x, s["depth"].numpy()[0], s["K"].numpy(), np.eye(4), nxt, exposure=1.0, steps=6)
    shifts = np.linspace(0, 1, 6) * -5.0
    u = np.arange(64, dtype=np.float32)
    expect = np.mean([cv2.remap(x, np.tile(u + np.float32(d), (48, 1)), np.tile(np.arange(48, dtype=np.float32)[:, None], (1, 64)),
                                cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT) for d in shifts], axis=0)
    np.testing.assert_allclose(y, expect, atol=1e-4)
    rec = degrade_sample(s, "motion_blur", 5, 0, next_pose=nxt)["meta"]["degradation"]
    assert rec["params"]["model"] == "camera_motion"


def test_degrade_sample_camera_motion_exposure_and_refusals():
    s = _sample()
    x = s["image"].numpy().transpose(1, 2, 0)
    nxt = np.eye(4)
    nxt[0, 3] = 0.2
    for sev in (2, 5):  # exposure = severity / 5 of the frame interval, recorded and used
        out = degrade_sample(s, "motion_blur", sev, 0, next_pose=nxt)
        assert out["meta"]["degradation"]["params"] == {"model": "camera_motion", "exposure": sev / 5}
        ref = D.camera_motion_blur(x, s["depth"].numpy()[0], s["K"].numpy(), np.eye(4), nxt, exposure=sev / 5)
        np.testing.assert_array_equal(out["image"].numpy().transpose(1, 2, 0), ref)
    # without next_pose, motion blur is the random line kernel; a next_pose does not turn other kinds into it
    line = degrade_sample(s, "motion_blur", 3, 4)["meta"]["degradation"]["params"]
    assert line == D.degradation_params("motion_blur", 3, 4, (48, 64))
    noisy = degrade_sample(s, "noise", 3, 4, next_pose=nxt)
    np.testing.assert_array_equal(noisy["image"].numpy().transpose(1, 2, 0), degrade(x, "noise", 3, 4))
    no_depth = {k: v for k, v in s.items() if k != "depth"}
    with pytest.raises(ValueError, match=r"^camera-motion blur needs the sample's \['depth'\]$"):
        degrade_sample(no_depth, "motion_blur", 3, 0, next_pose=nxt)
    with pytest.raises(ValueError, match=r"needs the sample's \['K', 'pose'\]$"):
        degrade_sample({**s, "K": None, "pose": None}, "motion_blur", 3, 0, next_pose=nxt)
    hazed = degrade_sample(no_depth, "haze", 2, 1)  # no depth: the ground-plane prior
    assert hazed["meta"]["degradation"]["params"]["depth_source"] == "prior"
    for bad in ({"depth": s["depth"]}, [s["image"]]):
        with pytest.raises(ValueError, match=r"^degrade_sample expects a sample dict with an 'image' \[3,H,W\]$"):
            degrade_sample(bad, "noise", 1, 0)
    for shape in ((48, 64, 3), (3, 48, 64, 1), (1, 48, 64)):
        with pytest.raises(ValueError, match="^" + re.escape(f"sample['image'] must be [3,H,W], got {list(shape)}")):
            degrade_sample({**s, "image": torch.zeros(shape)}, "noise", 1, 0)



def test_the_random_streams_are_pinned():
    """The documented draws, recomputed: a dataset degraded today is the same one tomorrow."""
    for seed in (0, 17):
        r = np.random.default_rng([seed, 7])
        assert D.degradation_params("motion_blur", 2, seed, (8, 8))["angle"] == float(r.uniform(0, 180))
        r = np.random.default_rng([seed, 7])
        assert D.degradation_params("rain", 2, seed, (8, 8))["angle"] == float(90 + r.uniform(-20, 20))
        r = np.random.default_rng([seed, 7])
        air = np.clip(r.uniform(0.75, 0.95) + r.normal(0, 0.02, 3), 0, 1)
        assert D.degradation_params("haze", 2, seed, (8, 8))["airlight"] == [float(v) for v in air]
        x = textured(16, 16)
        p = SEVERITY_TABLE["noise"][2]
        np.testing.assert_array_equal(degrade(x, "noise", 3, seed),
                                      D.sensor_noise(x, p["sigma"], p["peak"], np.random.default_rng([seed, 11])))


def test_check_image_messages_and_to_uint8_rounding():
    with pytest.raises(TypeError, match=r"^image must be a numpy array \[H,W,3\], got list$"):
        degrade([[0.5]], "noise", 1, 0)
    for shape in ((4, 64, 3), (64, 4, 3)):  # either side too short
        with pytest.raises(ValueError, match=rf"^image must be at least 8x8 pixels, got {shape[1]}x{shape[0]}$"):
            degrade(np.zeros(shape, np.float32), "noise", 1, 0)
    with pytest.raises(ValueError, match=r"^severity must be an integer 1..5, got True$"):
        degrade(textured(), "noise", True, 0)
    np.testing.assert_array_equal(D.to_uint8(np.array([-0.5, 0.0, 0.6, 1.0, 1.5])), [0, 0, 153, 255, 255])
    with pytest.raises(ValueError, match=r"^haze needs a depth map with some valid \(> 0\) pixels$"):
        D.haze_beta(np.zeros((2, 2)), 1.0)


def test_degrade_depth_layouts_and_message():
    x = textured(16, 16)
    d = np.linspace(1, 5, 256, dtype=np.float32).reshape(16, 16)
    np.testing.assert_array_equal(degrade(x, "haze", 3, 2, depth=d[None]), degrade(x, "haze", 3, 2, depth=d))
    with pytest.raises(ValueError, match=r"^depth must be \[H,W\] = \[16, 16\] like the image, got \[2, 16, 16\]$"):
        degrade(x, "haze", 3, 2, depth=np.stack([d, d]))
    with pytest.raises(ValueError, match=r"got \[1, 1, 16, 16\]$"):
        degrade(x, "haze", 3, 2, depth=d[None, None])


def test_degrade_sample_takes_grad_tensors_and_returns_float32():
    s = _sample()
    s["image"] = s["image"].clone().requires_grad_(True)  # straight from a training graph
    out = degrade_sample(s, "noise", 2, 3)
    assert out["image"].dtype == torch.float32 and not out["image"].requires_grad
    arr = degrade_sample({**s, "image": s["image"].detach().numpy().astype(np.float64)}, "noise", 2, 3)["image"]
    assert isinstance(arr, np.ndarray) and arr.dtype == np.float32
    np.testing.assert_array_equal(arr, out["image"].numpy())


def test_camera_motion_blur_near_depth_and_fractional_flow():
    """0.5 m away, the camera moves 5 cm: flow −fx·tx/z = −5 px at the end of the exposure, sampled at 5 steps
    (0, −1.25, …, −5 px: fractional shifts, so the bilinear interpolation shows)."""
    s = _sample()
    x = s["image"].numpy().transpose(1, 2, 0)
    nxt = np.eye(4)
    nxt[0, 3] = 0.05
    y = D.camera_motion_blur(x, np.full((48, 64), 0.5, np.float32), s["K"].numpy(), np.eye(4), nxt, exposure=1.0,
                             steps=5)
    u = np.arange(64, dtype=np.float32)
    rows = np.tile(np.arange(48, dtype=np.float32)[:, None], (1, 64))
    expect = np.mean([cv2.remap(x, np.tile(u + np.float32(d), (48, 1)), rows, cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REFLECT) for d in np.linspace(0, 1, 5) * -5.0], axis=0)
    np.testing.assert_allclose(y, expect, atol=1e-4)


def test_check_image_refusals_and_uint8_scaling():
    x8 = (np.arange(8 * 8 * 3) % 256).astype(np.uint8).reshape(8, 8, 3)
    out = D.check_image(x8)
    assert out.dtype == np.float32 and np.array_equal(out, x8.astype(np.float32) / np.float32(255))
    with pytest.raises(TypeError, match=r"^image must be uint8 or float in \[0,1\], got int16$"):
        D.check_image(x8.astype(np.int16))
    for bad in (np.inf, np.nan):
        img = np.full((8, 8, 3), 0.5, np.float32)
        img[0, 0, 0] = bad
        with pytest.raises(ValueError, match=r"^image contains NaN or inf$"):
            D.check_image(img)
    with pytest.raises(ValueError, match=r"^image \(float\) must lie in \[0,1\], got range \[-0.5, 0.5\]$"):
        D.check_image(np.full((8, 8, 3), 0.5, np.float32) - np.eye(8, dtype=np.float32)[..., None])


def test_shot_noise_clips_inputs_just_above_one():
    """With a huge photon count the shot noise is tiny, so a pixel at 1 + 5e-5 (let through by check_image) must
    be clipped to 1 before the draw, or its mean shows."""
    x = np.full((8, 8, 3), 1 + 5e-5, np.float32)
    one = np.ones((8, 8, 3), np.float32)
    np.testing.assert_array_equal(D.sensor_noise(x, 0.0, 1e12, np.random.default_rng(0)),
                                  D.sensor_noise(one, 0.0, 1e12, np.random.default_rng(0)))
    np.testing.assert_array_equal(D.low_light(x, 0.5, 1.5, 1e12, 0.0, np.random.default_rng(0)),
                                  D.low_light(one, 0.5, 1.5, 1e12, 0.0, np.random.default_rng(0)))


def test_haze_airlight_is_clipped_to_one():
    p = D.degradation_params("haze", 1, 5940, (8, 8))  # a seed whose draw exceeds 1 (found by search)
    r = np.random.default_rng([5940, 7])
    raw = r.uniform(0.75, 0.95) + r.normal(0, 0.02, 3)
    assert raw.max() > 1 and p["airlight"] == [float(v) for v in np.clip(raw, 0, 1)] and max(p["airlight"]) == 1.0


def test_degrade_sample_meta_is_a_deep_copy_and_optional():
    s = _sample()
    s["meta"]["info"] = {"a": 1}
    out = degrade_sample(s, "haze", 2, 9)
    assert out["meta"]["name"] == "a" and out["meta"]["info"] == {"a": 1} and out["meta"]["info"] is not s["meta"]["info"]
    assert out["meta"]["degradation"] == {"kind": "haze", "severity": 2, "seed": 9,
                                          "params": D.degradation_params("haze", 2, 9, (48, 64), s["depth"][0].numpy())}
    bare = {k: v for k, v in s.items() if k not in ("meta", "depth")}
    rec = degrade_sample(bare, "haze", 3, 1)["meta"]
    assert set(rec) == {"degradation"} and rec["degradation"]["params"] == D.degradation_params("haze", 3, 1, (48, 64))
