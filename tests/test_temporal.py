"""Temporal filter (scale/shift alignment + EMA, flow warping) and the flicker metric (warp error with GT poses)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
import torch

from rtdepth.data.synthetic import SequenceRenderer
from rtdepth.engine.temporal import (StreamPredictor, TemporalFilter, fit_scale_shift, iter_video_depth,
                                     warp_by_flow)
from rtdepth.metrics.temporal import finalize_flicker, flicker_sums, merge_flicker_sums, sequence_flicker


def test_fit_scale_shift_recovers_affine_map():
    rng = np.random.default_rng(0)
    src = rng.uniform(1, 5, (20, 30))
    s, b = fit_scale_shift(src, 1.7 * src - 0.4)
    assert s == pytest.approx(1.7, abs=1e-12) and b == pytest.approx(-0.4, abs=1e-12)
    assert fit_scale_shift(np.zeros((4, 4)), np.ones((4, 4))) == (1.0, 0.0)  # no valid pixel
    s, b = fit_scale_shift(np.full((4, 4), 2.0), np.full((4, 4), 3.0))  # constant source: shift only
    assert (s, b) == (1.0, pytest.approx(1.0))
    with pytest.raises(ValueError, match="same shape"):
        fit_scale_shift(src, src[:1])


def _orthogonal_noise(D: np.ndarray, seed: int) -> np.ndarray:
    """Zero-mean noise uncorrelated with D, so the least-squares fit of D to D + e is exactly (1, 0)."""
    e = np.random.default_rng(seed).normal(0, 0.05, D.shape)
    A = np.stack([D.ravel(), np.ones(D.size)], 1)
    e = e.ravel() - A @ np.linalg.lstsq(A, e.ravel(), rcond=None)[0]
    return e.reshape(D.shape)


def test_ema_filter_hand_values():
    rng = np.random.default_rng(1)
    D = rng.uniform(1, 4, (24, 32))
    f = TemporalFilter("ema", alpha=0.25, reset=0.5)
    np.testing.assert_allclose(f(D), D, rtol=0, atol=1e-6)  # first frame passes through
    e = _orthogonal_noise(D, 2)
    # state D aligned to D + e is D itself (s = 1, b = 0): output = α(D + e) + (1 − α) D = D + α e
    np.testing.assert_allclose(f(D + e), D + 0.25 * e, atol=1e-5)
    assert f.last["scale"] == pytest.approx(1.0, abs=1e-6) and f.last["shift"] == pytest.approx(0.0, abs=1e-6)
    # a global scale change is absorbed by the alignment: the output takes the current scale at once
    g = TemporalFilter("ema", alpha=0.25)
    g(D)
    np.testing.assert_allclose(g(2.0 * D), 2.0 * D, rtol=1e-5)


def test_ema_filter_resets_where_prediction_disagrees():
    D = np.full((10, 10), 2.0)
    D[:, 5:] = 4.0
    f = TemporalFilter("ema", alpha=0.5, reset=0.15)
    f(D)
    cur = D.copy()
    cur[0, 0] = 3.0  # +50 %: a disocclusion, not noise
    out = f(cur)
    assert out[0, 0] == pytest.approx(3.0)  # taken as is
    assert f.last["reset_fraction"] == pytest.approx(0.01)


def test_flow_mode_follows_motion_without_ghosting():
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur((rng.random((96, 128)) * 255).astype(np.float32), (0, 0), 2.0)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    rgb = lambda g: np.repeat(g[..., None], 3, 2)  # noqa: E731
    depth = 1.0 + np.tile(np.linspace(0, 3, 128, dtype=np.float32), (96, 1))
    shift = 3
    img1, img2 = rgb(tex), rgb(np.roll(tex, shift, axis=1))
    d1, d2 = depth, np.roll(depth, shift, axis=1)
    inner = (slice(10, -10), slice(15, -15))
    flow_f, ema_f = TemporalFilter("flow", alpha=0.3), TemporalFilter("ema", alpha=0.3, reset=1.0)
    flow_f(d1, img1)
    ema_f(d1, img1)
    out_flow, out_ema = flow_f(d2, img2), ema_f(d2, img2)
    err_flow = np.abs(out_flow - d2)[inner] / d2[inner]
    err_ema = np.abs(out_ema - d2)[inner] / d2[inner]
    assert np.median(err_flow) < 0.01  # the warped state matches the moved scene
    assert np.median(err_ema) > 3 * np.median(err_flow)  # without flow, the old frame lags behind
    # warp_by_flow itself: a constant flow of +shift samples shift pixels to the right
    w = warp_by_flow(d2, np.dstack([np.full((96, 128), shift, np.float32), np.zeros((96, 128), np.float32)]))
    np.testing.assert_allclose(w[:, :-shift - 1], np.roll(d2, -shift, axis=1)[:, :-shift - 1], atol=1e-5)


def test_filter_argument_checks():
    with pytest.raises(ValueError, match="temporal mode"):
        TemporalFilter("kalman")
    with pytest.raises(ValueError, match="alpha"):
        TemporalFilter("ema", alpha=0.0)
    with pytest.raises(ValueError, match="needs the frame's RGB"):
        TemporalFilter("flow")(np.ones((4, 4)))
    d = np.random.default_rng(0).uniform(1, 2, (4, 4)).astype(np.float32)
    assert TemporalFilter("off")(d) is not None and np.array_equal(TemporalFilter("off")(d), d)


def _flicker_loop(pp, pc, gp, gc, K, T0, T1, occ=0.03):
    """Per-pixel reference of the warp error (independent of the vectorised code)."""
    H, W = gc.shape
    Kinv = np.linalg.inv(K)
    M = np.linalg.inv(T0) @ T1
    Minv = np.linalg.inv(M)
    errs = []
    for v in range(H):
        for u in range(W):
            z = gc[v, u]
            if not (np.isfinite(z) and z > 0 and np.isfinite(pc[v, u]) and pc[v, u] > 0):
                continue  # invalid: not finite or not positive
            X = M[:3, :3] @ (Kinv @ np.array([u, v, 1.0]) * z) + M[:3, 3]
            if X[2] <= 1e-6:
                continue
            p = K @ X
            x, y = p[0] / p[2], p[1] / p[2]
            if not (0 <= x <= W - 1 and 0 <= y <= H - 1):
                continue
            g = gp[int(np.rint(y)), int(np.rint(x))]
            if not (g > 0 and abs(g - X[2]) <= occ * X[2]):
                continue
            x0, y0 = min(int(np.floor(x)), W - 2), min(int(np.floor(y)), H - 2)
            ax, ay = x - x0, y - y0
            d = ((1 - ay) * ((1 - ax) * pp[y0, x0] + ax * pp[y0, x0 + 1])
                 + ay * ((1 - ax) * pp[y0 + 1, x0] + ax * pp[y0 + 1, x0 + 1]))
            if not (np.isfinite(d) and d > 0):
                continue
            Y = Minv[:3, :3] @ (Kinv @ np.array([x, y, 1.0]) * d) + Minv[:3, 3]
            errs.append(abs(pc[v, u] - Y[2]) / z)
    return np.mean(errs), len(errs)


@pytest.fixture(scope="module")
def sequence():
    r = SequenceRenderer("indoor", 4, (48, 64), seed=3)
    return [r.frame(i) for i in range(4)]


def test_flicker_matches_per_pixel_loop(sequence):
    a, b = sequence[0], sequence[1]
    rng = np.random.default_rng(5)
    pp = a.depth * rng.uniform(0.9, 1.1, a.depth.shape)
    pc = b.depth * rng.uniform(0.9, 1.1, b.depth.shape)
    sums = flicker_sums(pp, pc, a.depth, b.depth, b.K, a.pose, b.pose)
    ref, n = _flicker_loop(pp, pc, a.depth.astype(np.float64), b.depth.astype(np.float64), b.K, a.pose, b.pose)
    assert sums["count"] == n and n > 0.5 * a.depth.size
    assert finalize_flicker(sums)["flicker"] == pytest.approx(ref, rel=1e-9)


def test_flicker_of_ground_truth_is_near_zero(sequence):
    gts = [f.depth for f in sequence]
    res = sequence_flicker(gts, gts, [f.K for f in sequence], [f.pose for f in sequence])
    assert res["pairs"] == 3 and res["flicker"] < 0.01


def test_flicker_of_scale_jump_on_still_camera_is_the_jump(sequence):
    D, K, T = sequence[0].depth, sequence[0].K, sequence[0].pose
    sums = [flicker_sums(s0 * D, s1 * D, D, D, K, T, T) for s0, s1 in ((1.0, 1.1), (1.1, 0.95))]
    assert finalize_flicker(sums[0])["flicker"] == pytest.approx(0.1, rel=1e-6)
    assert finalize_flicker(merge_flicker_sums(sums))["flicker"] == pytest.approx(0.125, rel=1e-6)
    with pytest.raises(ValueError, match="at least two frames"):
        sequence_flicker([D], [D], [K], [T])


class _Affine(torch.nn.Module):
    """A stand-in depth model: depth = 1 + 2 · mean colour (deterministic, any size)."""

    input_size = (24, 32)

    def forward(self, x):
        return 1.0 + 2.0 * x.mean(1, keepdim=True)


def test_stream_predictor_and_video(tmp_path):
    rng = np.random.default_rng(0)
    frames = [cv2.GaussianBlur((rng.random((48, 64, 3)) * 255).astype(np.uint8), (0, 0), 4) for _ in range(3)]
    path = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()
    model = _Affine()
    raw = [StreamPredictor(model, "off")(f) for f in frames]
    assert raw[0].shape == (48, 64) and 1.0 <= raw[0].min() and raw[0].max() <= 3.0
    out = list(iter_video_depth(model, path, temporal="off"))
    assert [i for i, _, _ in out] == [0, 1, 2]
    for (_, rgb, d), f in zip(out, frames):
        assert np.abs(rgb.astype(int) - f).mean() < 4  # MJPG is lossy
        np.testing.assert_allclose(d, StreamPredictor(model, "off")(rgb), atol=1e-6)
    filtered = list(iter_video_depth(model, path, temporal="ema", alpha=0.5, reset=10.0))
    np.testing.assert_allclose(filtered[0][2], out[0][2], atol=1e-6)  # the first frame passes through
    assert np.abs(filtered[1][2] - out[1][2]).max() > 1e-3  # later frames are blended with the state
    with pytest.raises(ValueError, match="cannot open video"):
        list(iter_video_depth(model, tmp_path / "missing.avi"))


def test_flicker_occlusion_tolerance_two_frames_and_messages():
    """A still camera, a block that moved nearer between the frames: occluded at the default 3 % tolerance (no
    error counted), counted when the tolerance is loosened; two frames are enough."""
    from rtdepth.metrics.temporal import _bilinear

    H, W = 12, 16
    K = np.array([[20.0, 0, 8], [0, 20.0, 6], [0, 0, 1]])
    T = np.eye(4)
    gc = np.full((H, W), 2.0)
    gp = gc.copy()
    gp[4:8, 4:8] = 2.5  # 25 % off: not the same surface
    pp, pc = gc.copy(), gc.copy()
    pc[4:8, 4:8] = 3.0  # relative error 0.5 there, 0 elsewhere
    n = flicker_sums(pp, pc, gc, gc, K, T, T)["count"]  # every pixel whose warp lands inside (edges may not)
    tight = sequence_flicker([pp, pc], [gp, gc], [K, K], [T, T])
    assert tight["flicker"] == 0.0 and tight["pixels"] == n - 16 and tight["pairs"] == 1.0
    loose = sequence_flicker([pp, pc], [gp, gc], [K, K], [T, T], occlusion=0.3)
    assert loose["flicker"] == pytest.approx(0.5 * 16 / n) and loose["pixels"] == n
    with pytest.raises(ValueError, match=r"^preds, gts, Ks and poses must have the same length, got 2, 2, 1, 2$"):
        sequence_flicker([pp, pc], [gp, gc], [K], [T, T])
    with pytest.raises(ValueError, match=r"^gt_cur must be a depth map \[H,W\], got shape \(1, 12, 16\)$"):
        flicker_sums(pp, pc, gp, gc[None], K, T, T)
    with pytest.raises(ValueError, match=r"^pred_prev has shape \(12, 15\), expected \(12, 16\) like the other "
                                         r"depth maps$"):
        flicker_sums(pp[:, :15], pc, gp, gc, K, T, T)
    img = np.arange(12.0).reshape(3, 4)
    assert _bilinear(img, np.array([3.0, 0.0, 1.5]), np.array([2.0, 0.0, 0.5])).tolist() == [11.0, 0.0, 3.5]


@pytest.mark.parametrize("still", [False, True])
def test_flicker_matches_the_loop_with_holes_near_depth_and_frame_edges(sequence, still):
    """The per-pixel loop again, on inputs that reach every branch: invalid (0, NaN, negative) pixels in all
    four maps, depths below 1 m, and (still camera) warps that land exactly on the first and last columns."""
    a, b = sequence[0], sequence[1]
    rng = np.random.default_rng(7)
    gp, gc = 0.3 * a.depth.astype(np.float64), 0.3 * b.depth.astype(np.float64)  # 0.3 – 3 m
    pp = gp * rng.uniform(0.9, 1.1, gp.shape)
    pc = gc * rng.uniform(0.9, 1.1, gc.shape)
    for m, bad in ((gc, 0.0), (pc, np.nan), (pc, -1.0), (pp, 0.0), (pp, np.nan), (gp, 0.0)):
        m[rng.random(m.shape) < 0.04] = bad
    T0 = a.pose if not still else b.pose
    sums = flicker_sums(pp, pc, gp, gc, b.K, T0, b.pose)
    ref, n = _flicker_loop(pp, pc, gp, gc, b.K, T0, b.pose)
    assert sums["count"] == n and n > 0.5 * gc.size
    assert finalize_flicker(sums)["flicker"] == pytest.approx(ref, rel=1e-9)


def test_flicker_sums_refuses_each_bad_argument():
    K, T = np.eye(3), np.eye(4)
    d = np.ones((6, 8))
    for i, name in enumerate(("pred_prev", "pred_cur", "gt_prev")):
        args = [d, d, d, d]
        args[i] = np.ones((6, 7))
        with pytest.raises(ValueError, match=rf"^{name} has shape \(6, 7\), expected \(6, 8\) like the other"):
            flicker_sums(*args, K, T, T)
    for bad_k, bad_t0, bad_t1 in ((np.eye(4), T, T), (K, np.eye(3), T), (K, T, np.eye(3))):
        with pytest.raises(ValueError, match=rf"^K must be 3x3 and poses 4x4, got {re.escape(str(bad_k.shape))}, "
                                             rf"{re.escape(str(bad_t0.shape))}, {re.escape(str(bad_t1.shape))}$"):
            flicker_sums(d, d, d, d, bad_k, bad_t0, bad_t1)
    for occ in (0.0, -0.1):
        with pytest.raises(ValueError, match=rf"^occlusion tolerance must be positive, got {occ}$"):
            flicker_sums(d, d, d, d, K, T, T, occ)
    assert finalize_flicker({"err_sum": 0.0, "count": 0.0, "pairs": 2.0})["flicker"] != \
        finalize_flicker({"err_sum": 0.0, "count": 0.0, "pairs": 2.0})["flicker"]  # NaN when no pixel
    assert finalize_flicker({"err_sum": 3.0, "count": 1.0, "pairs": 1.0}) == {"flicker": 3.0, "pixels": 1.0,
                                                                               "pairs": 1.0}


def test_flicker_computes_in_float64_whatever_the_input_precision(sequence):
    """Samples carry float32 depth, K and poses: the warp is computed in float64 all the same."""
    a, b = sequence[0], sequence[1]
    f32 = [np.asarray(x, np.float32) for x in (a.depth * 1.05, b.depth, a.depth, b.depth, b.K, a.pose, b.pose)]
    f64 = [x.astype(np.float64) for x in f32]
    s32, s64 = flicker_sums(*f32), flicker_sums(*f64)
    assert s32["count"] == s64["count"] and s32["err_sum"] == s64["err_sum"]
