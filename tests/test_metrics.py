"""rtdepth.metrics: hand-computed values, invalid-pixel invariance, crops, alignment, the accumulator's two
averages, and the structure metrics on constructed edge maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rtdepth.metrics import (DEPTH_KEYS, PROTOCOLS, STRUCTURE_KEYS, EmptyImageError, MetricAccumulator, canny,
                             depth_boundary_errors, depth_metrics, distance_to_edges, get_protocol,
                             structure_metrics)
from rtdepth.metrics.edges import gaussian_kernel1d
from rtdepth.metrics.protocols import garg_crop, kb_crop, nyu_eigen_crop
from rtdepth.metrics.structure import StructureConfig, depth_edges

L2 = math.log(2.0)


def half_step(h: int, w: int, col: int, lo: float = 2.0, hi: float = 4.0) -> np.ndarray:
    """A vertical step edge whose midpoint sits on ``col`` (so Canny puts it on exactly that column)."""
    x = np.arange(w)[None].repeat(h, 0)
    d = np.where(x < col, lo, hi).astype(np.float64)
    d[:, col] = 0.5 * (lo + hi)
    return d


def scene(seed: int, h: int = 32, w: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """A random dense prediction and a ground truth with boxes, holes (0) and a far region."""
    rng = np.random.default_rng(seed)
    gt = np.full((h, w), 6.0)
    for _ in range(3):
        r, c = rng.integers(0, h - 8), rng.integers(0, w - 8)
        gt[r:r + 8, c:c + 10] = rng.uniform(1.0, 5.0)
    gt += rng.uniform(0, 0.2, (h, w))
    gt[rng.random((h, w)) < 0.1] = 0.0
    pred = gt * rng.uniform(0.7, 1.4, (h, w)) + 0.3
    return pred, gt


# --- depth metrics by hand ---------------------------------------------------------------------------------
def test_depth_metrics_by_hand():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[2.0, 2.0], [3.0, 7.0]])  # valid pairs (2,1), (2,2), (3,4); (7,0) is invalid
    m = depth_metrics(pred, gt)
    e = [L2, 0.0, math.log(0.75)]
    e_mean = sum(e) / 3
    assert m["n_valid"] == 3
    assert m["abs_rel"] == pytest.approx((1 + 0 + 0.25) / 3)
    assert m["sq_rel"] == pytest.approx((1 + 0 + 0.25) / 3)
    assert m["rmse"] == pytest.approx(math.sqrt(2 / 3))
    assert m["mae"] == pytest.approx(2 / 3)
    assert m["rmse_log"] == pytest.approx(math.sqrt(sum(x * x for x in e) / 3))
    assert m["log10"] == pytest.approx((math.log10(2) + 0 + math.log10(4 / 3)) / 3)
    assert m["silog"] == pytest.approx(100 * math.sqrt(sum(x * x for x in e) / 3 - e_mean ** 2))
    # ratios 2, 1, 4/3 against 1.25, 1.5625, 1.953
    assert (m["d1"], m["d2"], m["d3"]) == pytest.approx((1 / 3, 2 / 3, 2 / 3))
    assert set(DEPTH_KEYS) <= set(m) and "scale" not in m


def test_depth_metrics_3x3_perfect_and_torch_equals_numpy():
    gt = np.arange(1, 10, dtype=np.float64).reshape(3, 3)
    m = depth_metrics(gt.copy(), gt)
    assert all(m[k] == pytest.approx(0.0, abs=1e-12) for k in ("abs_rel", "sq_rel", "rmse", "rmse_log", "silog"))
    assert m["d1"] == 1.0
    pred, g = scene(0)
    a = depth_metrics(pred, g)
    b = depth_metrics(torch.from_numpy(pred).float()[None], torch.from_numpy(g).float()[None, None])
    for k in DEPTH_KEYS:
        assert b[k] == pytest.approx(a[k], rel=1e-5)


def test_clamping_to_depth_range():
    gt = np.array([[40.0, 10.0]])
    pred = np.array([[200.0, 1e-6]])  # clamped to 80 and to 1e-3
    m = depth_metrics(pred, gt, protocol="none", max_depth=80.0)
    assert m["abs_rel"] == pytest.approx(((80 - 40) / 40 + (10 - 1e-3) / 10) / 2)


@pytest.mark.parametrize("protocol", ["none", "kitti_eigen", "nyu"])
def test_invalid_pixels_change_nothing(protocol):
    h, w = (96, 128) if protocol != "kitti_eigen" else (60, 200)
    rng = np.random.default_rng(1)
    gt = rng.uniform(0.5, 9.0, (h, w))
    gt[rng.random((h, w)) < 0.2] = 0.0
    gt[5, 7] = 500.0  # beyond every range that has a maximum
    pred = gt * rng.uniform(0.8, 1.25, (h, w)) + 0.05
    inst = (rng.random((h, w)) < 0.3).astype(np.int32)
    base_d = depth_metrics(pred, gt, protocol=protocol)
    base_s = structure_metrics(pred, gt, protocol=protocol, instances=inst)
    proto = get_protocol(protocol)
    r0, r1, c0, c1 = proto.crop_box(h, w)
    inside = np.zeros((h, w), bool)
    inside[r0:r1, c0:c1] = True
    lo, hi = proto.limits()
    invalid = ~(inside & (gt > lo) & (gt < hi))
    assert invalid.any()
    pred2 = pred.copy()
    pred2[invalid] = rng.uniform(0.01, 100.0, int(invalid.sum()))
    assert depth_metrics(pred2, gt, protocol=protocol) == base_d
    s2 = structure_metrics(pred2, gt, protocol=protocol, instances=inst)
    for k in STRUCTURE_KEYS:
        assert s2[k] == pytest.approx(base_s[k], nan_ok=True), k


def test_all_invalid_gives_nan_or_raises():
    gt = np.zeros((4, 5))
    m = depth_metrics(np.ones((4, 5)), gt)
    assert m["n_valid"] == 0 and all(math.isnan(m[k]) for k in DEPTH_KEYS)
    s = structure_metrics(np.ones((4, 5)), gt)
    assert all(math.isnan(s[k]) for k in STRUCTURE_KEYS)
    with pytest.raises(EmptyImageError, match="no valid ground-truth pixel"):
        depth_metrics(np.ones((4, 5)), gt, strict=True)
    # everything beyond NYU's 10 m is invalid too
    assert math.isnan(depth_metrics(np.ones((48, 64)), np.full((48, 64), 12.0), protocol="nyu")["rmse"])


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match=r"pred shape \(2, 3\) differs from gt shape \(4, 6\)"):
        depth_metrics(np.ones((2, 3)), np.ones((4, 6)))
    with pytest.raises(ValueError, match="gt must be one image"):
        depth_metrics(np.ones((3, 4)), np.ones((2, 3, 4)))
    pred = np.ones((3, 3))
    pred[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        depth_metrics(pred, np.ones((3, 3)))
    pred_nan_outside = np.ones((3, 3))
    pred_nan_outside[0, 0] = np.nan
    gt = np.ones((3, 3))
    gt[0, 0] = 0
    assert depth_metrics(pred_nan_outside, gt)["abs_rel"] == 0.0
    with pytest.raises(ValueError, match="unknown protocol 'kitti'"):
        depth_metrics(pred, gt, protocol="kitti")
    with pytest.raises(ValueError, match="align must be None or one of"):
        depth_metrics(gt, gt, align="mean")
    with pytest.raises(ValueError, match="0 < min_depth < max_depth"):
        depth_metrics(gt, gt, min_depth=5.0, max_depth=1.0)
    with pytest.raises(TypeError, match="pred must be a numpy array"):
        depth_metrics([[1.0]], gt)


# --- protocols -------------------------------------------------------------------------------------------
def test_crop_boxes():
    assert set(PROTOCOLS) == {"none", "kitti_eigen", "kitti_kb", "nyu"}
    # KITTI 375x1242: 0.40810811*375 = 153.04, 0.99189189*375 = 371.96, 0.0359*1242 = 44.6, 0.964*1242 = 1197.3
    assert garg_crop(375, 1242) == (153, 371, 44, 1197)
    assert kb_crop(375, 1242) == (23, 375, 13, 1229)
    assert kb_crop(352, 1216) == (0, 352, 0, 1216)
    assert nyu_eigen_crop(480, 640) == (45, 471, 41, 601)
    # half size: 22.5, 235.5, 20.5, 300.5 rounded half up
    assert nyu_eigen_crop(240, 320) == (23, 236, 21, 301)
    with pytest.raises(ValueError, match="kitti_kb needs images of at least 1216x352"):
        depth_metrics(np.ones((192, 640)), np.ones((192, 640)), protocol="kitti_kb")
    p = PROTOCOLS["kitti_eigen"]
    assert (p.min_depth, p.max_depth) == (1e-3, 80.0)
    assert PROTOCOLS["nyu"].max_depth == 10.0 and PROTOCOLS["none"].max_depth == math.inf


def test_nyu_crop_pixel_outside_does_not_count():
    gt = np.full((480, 640), 2.0)
    pred = gt.copy()
    pred[44, 300] = 9.0   # row 44: outside the Eigen crop
    pred[300, 40] = 9.0   # col 40: outside
    assert depth_metrics(pred, gt, protocol="nyu")["abs_rel"] == 0.0
    assert depth_metrics(pred, gt, protocol="none")["abs_rel"] > 0.0
    pred[45, 41] = 9.0    # the crop's first pixel counts
    m = depth_metrics(pred, gt, protocol="nyu")
    assert m["n_valid"] == 426 * 560
    assert m["abs_rel"] == pytest.approx(3.5 / (426 * 560))


def test_kitti_range_and_override():
    gt = np.zeros((375, 1242))
    gt[200, 100], gt[200, 101], gt[200, 102] = 79.9, 80.0, 30.0  # 80 itself is invalid (gt < max)
    gt[10, 100] = 30.0                                             # above both crops (Garg from 153, KB from 23)
    gt[100, 600] = 30.0                                            # inside the KB crop, above the Garg crop
    pred = np.full_like(gt, 40.0)
    m = depth_metrics(pred, gt, protocol="kitti_eigen")
    assert m["n_valid"] == 2
    assert m["abs_rel"] == pytest.approx((39.9 / 79.9 + 10 / 30) / 2)
    assert depth_metrics(pred, gt, protocol="kitti_eigen", max_depth=100.0)["n_valid"] == 3
    assert depth_metrics(pred, gt, protocol="kitti_kb")["n_valid"] == 3
    assert depth_metrics(pred, gt, protocol="none")["n_valid"] == 5


# --- alignment -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("align", ["median", "lstsq"])
def test_scale_alignment_recovers_scaled_prediction(align):
    _, gt = scene(2)
    m = depth_metrics(3.0 * gt, gt, align=align)
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert m["scale"] == pytest.approx(1 / 3) and m["shift"] == 0.0


def test_lstsq_scale_formula():
    gt = np.array([[1.0, 2.0, 3.0]])
    pred = np.array([[1.0, 1.0, 2.0]])
    # s = (1 + 2 + 6) / (1 + 1 + 4) = 1.5 ; median: 2 / 1 = 2
    assert depth_metrics(pred, gt, align="lstsq")["scale"] == pytest.approx(1.5)
    assert depth_metrics(pred, gt, align="median")["scale"] == pytest.approx(2.0)


def test_scale_shift_alignment_in_depth_and_disparity():
    _, gt = scene(3)
    m = depth_metrics(2.0 * gt + 1.0, gt, align="scale_shift")
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-9)
    assert (m["scale"], m["shift"]) == pytest.approx((0.5, -0.5))
    valid = gt > 0
    disp = np.where(valid, 2.0 / np.where(valid, gt, 1.0) + 0.5, 0.0)  # affine in inverse depth
    md = depth_metrics(disp, gt, align="scale_shift", align_space="disparity", max_depth=100.0)
    assert md["abs_rel"] == pytest.approx(0.0, abs=1e-9)
    assert (md["scale"], md["shift"]) == pytest.approx((0.5, -0.25))
    # an affine map of disparity is not affine in depth: aligning in the wrong space leaves an error
    assert depth_metrics(disp, gt, align="scale_shift", max_depth=100.0)["abs_rel"] > 0.01
    with pytest.raises(ValueError, match="finite max_depth"):
        depth_metrics(disp, gt, align="scale_shift", align_space="disparity")


def test_alignment_happens_before_clamping():
    _, gt = scene(4)
    gt = np.clip(gt, 0.0, 9.0)
    m = depth_metrics(100.0 * gt, gt, protocol="nyu", align="median")  # every raw value exceeds 10 m
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12)


# --- accumulator ---------------------------------------------------------------------------------------------
def _two_images():
    gt_a = np.array([[1.0, 1.0], [0.0, 0.0]])
    pr_a = np.array([[2.0, 2.0], [5.0, 5.0]])
    gt_b = np.full((2, 2), 2.0)
    pr_b = np.array([[2.0, 2.0], [2.0, 4.0]])
    return (pr_a, gt_a), (pr_b, gt_b)


def test_accumulator_image_vs_dataset_by_hand():
    (pa, ga), (pb, gb) = _two_images()
    img = MetricAccumulator(average="image")
    ds = MetricAccumulator(average="dataset")
    for acc in (img, ds):
        acc.update(pa, ga, name="a")
        acc.update(pb, gb, name="b")
        acc.update(np.ones((2, 2)), np.zeros((2, 2)), name="empty")
    # image A: 2 valid, |e| = 1, 1 ; image B: 4 valid, |e| = 0, 0, 0, 2
    r_img, r_ds = img.compute(), ds.compute()
    assert r_img["abs_rel"] == pytest.approx((1.0 + 0.25) / 2)
    assert r_ds["abs_rel"] == pytest.approx(3.0 / 6)
    assert r_img["mae"] == pytest.approx((1.0 + 0.5) / 2)
    assert r_ds["mae"] == pytest.approx(4.0 / 6)
    assert r_img["d1"] == pytest.approx((0.0 + 0.75) / 2)
    assert r_ds["d1"] == pytest.approx(3 / 6)
    assert r_img["rmse"] == pytest.approx(1.0) and r_ds["rmse"] == pytest.approx(1.0)
    # log errors: A = (l, l), B = (0, 0, 0, l)
    assert r_img["silog"] == pytest.approx(100 * (0 + math.sqrt(3) / 4 * L2) / 2)
    assert r_ds["silog"] == pytest.approx(100 * L2 / 2)
    for r in (r_img, r_ds):
        assert (r["count"], r["n_empty"], r["n_valid"]) == (3, 1, 6)
    assert [row["name"] for row in img.per_image] == ["a", "b", "empty"]
    assert math.isnan(img.per_image[2]["abs_rel"])
    assert img.per_image[0]["abs_rel"] == pytest.approx(1.0)


def test_dataset_average_equals_pooled_image():
    """Pooling running sums (with Chan's variance merge) equals the metrics of the images side by side."""
    (p1, g1), (p2, g2), (p3, g3) = scene(5), scene(6), scene(7)
    ds = MetricAccumulator(average="dataset", structure=True)
    for p, g in ((p1, g1), (p2, g2), (p3, g3)):
        ds.update(p, g)
    pooled = depth_metrics(np.hstack([p1, p2, p3]), np.hstack([g1, g2, g3]))
    r = ds.compute()
    for k in DEPTH_KEYS:
        assert r[k] == pytest.approx(pooled[k], rel=1e-10), k
    per = [structure_metrics(p, g) for p, g in ((p1, g1), (p2, g2), (p3, g3))]
    assert r["dbe_acc"] == pytest.approx(np.nanmean([s["dbe_acc"] for s in per]))


def test_accumulator_batches_torch_and_names():
    (pa, ga), (pb, gb) = _two_images()
    seq = MetricAccumulator(structure=True)
    seq.update(pa, ga)
    seq.update(pb, gb)
    bat = MetricAccumulator(structure=True)
    pred = torch.from_numpy(np.stack([pa, pb])[:, None])
    gt = torch.from_numpy(np.stack([ga, gb])[:, None])
    bat.update(pred, gt, name=["x", "y"])
    a, b = seq.compute(), bat.compute()
    assert a.keys() == b.keys()
    for k in a:
        assert b[k] == pytest.approx(a[k], nan_ok=True)
    assert [r["name"] for r in seq.per_image] == ["0", "1"]
    assert [r["name"] for r in bat.per_image] == ["x", "y"] and bat.count == 2
    with pytest.raises(ValueError, match="got 1 name"):
        bat.update(pred, gt, name="z")


def test_accumulator_refuses_other_resolution():
    acc = MetricAccumulator()
    with pytest.raises(ValueError, match=r"pred shape \(1, 1, 48, 64\) does not match gt shape \(1, 1, 192, 256\)"):
        acc.update(torch.ones(1, 1, 48, 64), torch.ones(1, 1, 192, 256))
    with pytest.raises(ValueError, match="average must be one of"):
        MetricAccumulator(average="pixel")


def test_accumulator_align_reports_mean_scale():
    _, g1 = scene(8)
    _, g2 = scene(9)
    acc = MetricAccumulator(align="median", average="dataset")
    acc.update(2.0 * g1, g1)
    acc.update(4.0 * g2, g2)
    r = acc.compute()
    assert r["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert r["scale"] == pytest.approx((0.5 + 0.25) / 2)


# --- structure metrics ---------------------------------------------------------------------------------------
def test_step_edge_shift_gives_dbe_equal_to_shift():
    gt = half_step(24, 48, 20)
    edges = depth_edges(gt, np.ones_like(gt, bool))
    assert np.array_equal(np.nonzero(edges.any(axis=0))[0], [20])
    assert edges[:, 20].sum() == 22  # every row but the two border rows
    m3 = structure_metrics(half_step(24, 48, 23), gt)
    assert m3["dbe_acc"] == pytest.approx(3.0) and m3["dbe_comp"] == pytest.approx(3.0)
    assert m3["edge_acc"] == 0.0
    m1 = structure_metrics(half_step(24, 48, 21), gt)
    assert m1["dbe_acc"] == pytest.approx(1.0) and m1["edge_acc"] == 1.0
    m0 = structure_metrics(gt.copy(), gt)
    assert (m0["dbe_acc"], m0["dbe_comp"], m0["edge_acc"], m0["grad_mae"], m0["edge_mae"]) == (0, 0, 1, 0, 0)


def test_canny_keeps_ties_of_a_symmetric_step():
    """A step between two columns gives two equal gradient maxima; non-maximum suppression keeps ties (≥),
    so every interior row has an edge on one of the two columns (where rounding puts it), none elsewhere."""
    gt = np.where(np.arange(40)[None].repeat(16, 0) < 20, 2.0, 4.0)
    e = depth_edges(gt, np.ones_like(gt, bool))
    assert e[1:-1, 19:21].any(axis=1).all()
    assert not e[:, :19].any() and not e[:, 21:].any() and not e[[0, -1]].any()


def test_depth_boundary_errors_by_hand():
    gt_e = np.zeros((20, 40), bool)
    gt_e[:10, 10] = True
    pr_e = np.zeros((20, 40), bool)
    pr_e[:10, 13] = True
    pr_e[:5, 30] = True  # 20 px from any gt edge: beyond θ = 10, excluded from accuracy, truncated in comp
    acc, comp = depth_boundary_errors(pr_e, gt_e)
    assert acc == pytest.approx(3.0)
    assert comp == pytest.approx((10 * 3 + 5 * 10 + 10 * 3) / 25)
    far = np.zeros((20, 40), bool)
    far[:, 35] = True
    assert depth_boundary_errors(far, gt_e) == (10.0, 10.0)   # no predicted edge near: θ
    a, c = depth_boundary_errors(pr_e, np.zeros_like(gt_e))
    assert math.isnan(a) and math.isnan(c)                    # no gt edge: undefined


def test_annotated_gt_edges_are_used():
    gt = half_step(24, 48, 20)
    annotated = np.zeros_like(gt, bool)
    annotated[1:-1, 25] = True
    m = structure_metrics(half_step(24, 48, 20), gt, gt_edges=annotated)
    assert m["dbe_acc"] == pytest.approx(5.0)


def test_foreground_d1_from_instances_and_from_near_half():
    gt = np.full((8, 8), 9.0)
    gt[2:5, 2:5] = 1.0                        # the near object; range mid-point 5 m
    pred = gt.copy()
    pred[gt == 9.0] = 20.0                    # background badly wrong
    inst = np.zeros((8, 8), np.int32)
    inst[2:5, 2:5] = 3
    assert structure_metrics(pred, gt, instances=inst)["fg_d1"] == 1.0
    assert structure_metrics(pred, gt)["fg_d1"] == 1.0
    assert depth_metrics(pred, gt)["d1"] == pytest.approx(9 / 64)
    pred2 = gt.copy()
    pred2[3, 3] = 2.0                         # one of the 9 foreground pixels wrong
    assert structure_metrics(pred2, gt)["fg_d1"] == pytest.approx(8 / 9)
    assert math.isnan(structure_metrics(pred, gt, instances=np.zeros((8, 8), np.int32))["fg_d1"])


def test_grad_mae_of_a_ramp_error_and_edge_mae_band():
    gt = half_step(16, 30, 12)
    x = np.arange(30)[None].repeat(16, 0)
    m = structure_metrics(gt + 0.5 * x + 1.0, gt)
    assert m["grad_mae"] == pytest.approx(0.5)   # ∂x e = 0.5 everywhere, ∂y e = 0
    assert structure_metrics(gt + 1.0, gt)["grad_mae"] == pytest.approx(0.0, abs=1e-12)
    pred = gt + 2.0
    pred[:, 11:14] = gt[:, 11:14] + 0.5          # the 3-px band around the gt edge at column 12
    assert structure_metrics(pred, gt)["edge_mae"] == pytest.approx(0.5)


def test_high_error_rate_by_hand():
    gt = np.ones((1, 10))
    pred = np.ones((1, 10))
    pred[0, :4] = [1.3, 1.2, 0.7, 0.76]          # relative errors 0.3, 0.2, 0.3, 0.24
    assert structure_metrics(pred, gt)["high_err_rate"] == pytest.approx(2 / 10)
    cfg = StructureConfig(her_threshold=0.1)
    assert structure_metrics(pred, gt, config=cfg)["high_err_rate"] == pytest.approx(4 / 10)


def test_structure_dataset_pooling_of_edge_counts():
    gt = half_step(24, 48, 20)
    acc = MetricAccumulator(structure=True, average="dataset")
    acc.update(half_step(24, 48, 21), gt)   # every edge within tolerance: P = R = 1
    acc.update(half_step(24, 48, 26), gt)   # none: P = R = 0
    r = acc.compute()
    assert r["edge_acc"] == pytest.approx(0.5)     # pooled P = R = 22/44
    assert r["dbe_acc"] == pytest.approx((1.0 + 6.0) / 2)


# --- the edge detector against independent implementations ------------------------------------------------
def test_gaussian_kernel_matches_scipy_radius():
    k = gaussian_kernel1d(math.sqrt(2.0))
    assert k.size == 13 and k.sum() == pytest.approx(1.0)
    assert k[6] / k[5] == pytest.approx(math.exp(0.25))


def test_distance_transform_matches_scipy():
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(10)
    edges = rng.random((40, 50)) < 0.02
    np.testing.assert_allclose(distance_to_edges(edges), ndimage.distance_transform_edt(~edges), atol=1e-4)
    assert np.isinf(distance_to_edges(np.zeros((3, 3), bool))).all()


def test_canny_matches_scikit_image():
    feature = pytest.importorskip("skimage.feature")
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(11)
    for _ in range(4):
        img = ndimage.gaussian_filter(rng.random((60, 80)), 2.0)
        img = (img - img.min()) / (img.max() - img.min())
        mask = rng.random(img.shape) > 0.05
        ours = canny(img, math.sqrt(2), 0.15, 0.3, mask)
        ref = feature.canny(img, sigma=math.sqrt(2), low_threshold=0.15, high_threshold=0.3, mask=mask)
        assert ours.sum() > 0 and np.array_equal(ours, ref)


# scikit-image 0.26 ``feature.canny(img, sigma=√2, low_threshold=0.15, high_threshold=0.3)`` of _golden_image(),
# 82 edge pixels, as np.packbits(edges).hex(): frozen so that the detector is checked where skimage is absent.
SKIMAGE_GOLDEN = (
    "0000000000000000000000000000000000000000007e0000018180000300c00006006000040020000400100004001000040010"
    "000400100004001000040010020400200c020060300300c0c000ff030000000c00000018000000600000038000000e00000030"
    "000000c00000030000000c000000700000004000000000000000")


def _golden_image() -> np.ndarray:
    r, c = np.mgrid[0:32, 0:32].astype(float)
    d = np.full((32, 32), 6.0)
    d[(r - 12.3) ** 2 + (c - 11.7) ** 2 < 7.5 ** 2] = 2.0   # a disc: every gradient direction
    d[c + 2 * r > 60] = 4.0                                   # an oblique half-plane
    d += 0.05 * np.sin(r / 3.0) * np.cos(c / 5.0)
    return (d - d.min()) / (d.max() - d.min())


def test_canny_matches_frozen_scikit_image_output():
    ref = np.unpackbits(np.frombuffer(bytes.fromhex(SKIMAGE_GOLDEN), np.uint8))[: 32 * 32].reshape(32, 32)
    assert ref.sum() == 82
    assert np.array_equal(canny(_golden_image(), math.sqrt(2), 0.15, 0.3), ref.astype(bool))


def test_canny_square_contour():
    img = np.zeros((30, 30))
    img[10:20, 10:20] = 1.0
    e = canny(img)
    assert e.any() and not e[:8].any() and not e[22:].any()   # edges only around the square
    assert not e[13:17, 13:17].any()                           # none inside the flat interior
    assert not canny(np.ones((30, 30))).any()


# --- alignment and crops at their edges, by value (what mutation testing found unguarded) ----------------------
def test_alignment_fits_and_their_degenerate_cases():
    from rtdepth.metrics.align import align_prediction, fit_scale_lstsq, fit_scale_median, fit_scale_shift

    assert fit_scale_median(np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 3.0])) == 1.0  # median(p) = 0
    assert fit_scale_median(np.array([1.0, 2.0, 4.0]), np.array([3.0, 5.0, 9.0])) == 2.5
    assert fit_scale_lstsq(np.zeros(3), np.ones(3)) == 1.0
    assert fit_scale_lstsq(np.array([0.5]), np.array([2.0])) == 4.0  # Σp² = 0.25 is a fit, not degenerate
    assert fit_scale_shift(np.full(3, 2.0), np.array([1.0, 2.0, 6.0])) == (0.0, 3.0)  # constant p: s = 0, t = ȳ
    s, t = fit_scale_shift(np.array([0.0, 0.5]), np.array([1.0, 2.0]))  # Σ(p − p̄)² = 0.125 < 1
    assert (s, t) == pytest.approx((2.0, 1.0))
    pred = np.array([[1.0, 2.0], [3.0, 4.0]])
    gt = 2.0 * pred
    valid = np.ones((2, 2), bool)
    out, s, t = align_prediction(pred, gt, valid, "median")  # depth space by default
    assert (s, t) == (2.0, 0.0) and np.array_equal(out, gt)
    for bad, match in ((dict(method="bogus"), r"^align must be None or one of \['median', 'lstsq', "
                                                r"'scale_shift'\], got 'bogus'$"),
                       (dict(method="lstsq", space="bogus"), r"^align_space must be one of \['depth', "
                                                             r"'disparity'\], got 'bogus'$"),
                       (dict(method="lstsq", space="disparity"),
                        r"^align_space='disparity' needs a finite max_depth \(disparities are capped at "
                        r"1/max_depth before inversion\); pass max_depth or use a protocol that sets one$")):
        with pytest.raises(ValueError, match=match):
            align_prediction(pred, gt, valid, **bad)
    # disparity: aligned s·p + t below 1/max_depth is capped there, so the depth never exceeds max_depth
    disp = np.array([[0.5, 0.25], [0.1, -0.2]])
    out, s, t = align_prediction(disp, 1.0 / np.array([[0.5, 0.25], [0.1, 0.0]]).clip(1e-9), np.array(
        [[True, True], [True, False]]), "lstsq", "disparity", max_depth=5.0)
    assert s == pytest.approx(1.0) and out[0, 0] == pytest.approx(2.0) and out[1, 1] == 5.0


def test_kb_crop_needs_both_sides():
    assert kb_crop(375, 1242) == (23, 375, 13, 1229)
    for h, w in ((351, 1242), (375, 1215)):
        with pytest.raises(ValueError, match=rf"^protocol kitti_kb needs images of at least 1216x352 \(WxH\), "
                                             rf"got {w}x{h}$"):
            kb_crop(h, w)


def _structured_batch(b: int = 3, h: int = 40, w: int = 48):
    """Step-edged scenes (a near box on a far wall), blurred and scaled predictions, instance maps, edge maps."""
    rng = np.random.default_rng(11)
    gt = np.full((b, 1, h, w), 6.0)
    inst = np.zeros((b, 1, h, w), np.int64)
    for i in range(b):
        r0, c0 = 8 + 3 * i, 10 + 4 * i
        gt[i, 0, r0:r0 + 16, c0:c0 + 18] = 2.0 + i
        inst[i, 0, r0:r0 + 16, c0:c0 + 18] = i + 1
    pred = gt * (1 + 0.05 * rng.standard_normal(gt.shape))
    pred[:, :, :, 1:] = 0.7 * pred[:, :, :, 1:] + 0.3 * pred[:, :, :, :-1]  # soften the edges a little
    gt[0, 0, :3, :5] = 0.0  # a few invalid pixels
    edges = np.abs(np.diff(gt, axis=-1, prepend=gt[..., :1])) > 0.5
    return pred, gt, inst, edges


@pytest.mark.parametrize("average", ["image", "dataset"])
def test_accumulator_with_structure_composes_the_per_image_sums(average):
    """A batch [B,1,H,W] with instances and edge maps gives what the per-image pieces give: each image's row is
    finalize(sums(prepare(image))), 'image' averages the rows, 'dataset' pools the sums (DBE: always per image)."""
    from rtdepth.metrics.depth import depth_sums, finalize_depth, merge_depth_sums, prepare_pair
    from rtdepth.metrics.structure import finalize_structure, merge_structure_sums, structure_sums

    pred, gt, inst, edges = _structured_batch()
    acc = MetricAccumulator(structure=True, average=average, align="median", max_depth=10.0)
    acc.update(torch.from_numpy(pred), torch.from_numpy(gt), instances=inst, gt_edges=edges)
    rows, d_tot, s_tot = [], None, None
    for i in range(3):
        prep = prepare_pair(pred[i, 0], gt[i, 0], max_depth=10.0, align="median")
        d, s = depth_sums(prep), structure_sums(prep, inst[i, 0], edges[i, 0], StructureConfig())
        rows.append({**finalize_depth(d), **finalize_structure(s), "scale": prep.scale, "shift": prep.shift})
        d_tot = d if d_tot is None else merge_depth_sums(d_tot, d)
        s_tot = s if s_tot is None else merge_structure_sums(s_tot, s)
    assert [r["name"] for r in acc.per_image] == ["0", "1", "2"]
    for got, want in zip(acc.per_image, rows):
        for k in acc.keys:
            assert got[k] == pytest.approx(want[k], nan_ok=True), k
    out = acc.compute()
    pooled = {**finalize_depth(d_tot), **finalize_structure(s_tot)}
    for k in acc.keys:
        mean = np.nanmean([r[k] for r in rows])
        want = pooled[k] if average == "dataset" and k not in ("dbe_acc", "dbe_comp", "scale", "shift") else mean
        assert out[k] == pytest.approx(want, nan_ok=True), k
    assert out["count"] == 3 and out["n_empty"] == 0 and out["n_valid"] == sum(r["n_valid"] for r in rows)
    assert any(out[k] != pytest.approx(np.nanmean([r[k] for r in rows])) for k in ("abs_rel", "rmse")) \
        == (average == "dataset")  # pooling differs from averaging here
    acc.update(pred[0], gt[0], instances=inst[0, 0], gt_edges=edges[0])  # names continue the count
    assert acc.per_image[-1]["name"] == "3"


def test_accumulator_counts_one_pixel_images_and_skips_empty_ones():
    acc = MetricAccumulator()
    gt1 = np.zeros((4, 4))
    gt1[1, 2] = 2.0  # one valid pixel
    acc.update(np.full((4, 4), 3.0), gt1, name="one")
    acc.update(np.full((4, 4), 3.0), np.zeros((4, 4)), name="none")
    out = acc.compute()
    assert out["abs_rel"] == pytest.approx(0.5) and out["n_valid"] == 1 and out["n_empty"] == 1
    assert out["count"] == 2
    with pytest.raises(ValueError, match=r"^instances must be \[H,W\] or \[B,H,W\] \(or \[B,1,H,W\]\) for a batch "
                                         r"of 2, got shape \(3, 4, 4\)$"):
        acc.update(np.ones((2, 1, 4, 4)), np.ones((2, 1, 4, 4)), instances=np.zeros((3, 4, 4)))
    with pytest.raises(ValueError, match=r"^gt_edges must be \[H,W\] or \[B,H,W\]"):
        acc.update(np.ones((2, 1, 4, 4)), np.ones((2, 1, 4, 4)), gt_edges=np.zeros((2, 2, 4, 4)))
    s = MetricAccumulator(structure=True)
    with pytest.raises(ValueError, match=r"^instances shape \(4, 5\) differs from gt shape \(4, 4\)$"):
        s.update(np.ones((4, 4)), np.ones((4, 4)), instances=np.zeros((4, 5)))


def test_merging_sum_records_with_empty_ones_and_dropping_per_image_dbe():
    from rtdepth.metrics.depth import depth_sums, finalize_depth, merge_depth_sums, prepare_pair
    from rtdepth.metrics.structure import crop_map, merge_structure_sums, structure_sums

    one = depth_sums(prepare_pair(np.array([[3.0]]), np.array([[2.0]])))
    empty = depth_sums(prepare_pair(np.array([[3.0]]), np.array([[0.0]])))
    both_empty = merge_depth_sums(empty, empty)
    assert both_empty["n"] == 0 and (both_empty["log_mean"], both_empty["log_m2"]) == (0.0, 0.0)
    assert math.isnan(finalize_depth(both_empty)["abs_rel"])
    for merged in (merge_depth_sums(empty, one), merge_depth_sums(one, empty)):
        assert merged == pytest.approx(one)
    pred, gt, inst, edges = _structured_batch(b=2)
    s = [structure_sums(prepare_pair(pred[i, 0], gt[i, 0]), inst[i, 0], edges[i, 0]) for i in range(2)]
    m = merge_structure_sums(s[0], s[1])
    assert "dbe_acc" not in m and "dbe_comp" not in m and m["n"] == s[0]["n"] + s[1]["n"]
    grid = np.arange(16).reshape(4, 4)
    np.testing.assert_array_equal(crop_map(grid[None, None], (1, 3, 0, 2), (4, 4), "instances"), grid[1:3, 0:2])
    np.testing.assert_array_equal(crop_map(grid, (0, 4, 1, 4), (4, 4), "gt_edges"), grid[:, 1:])
    with pytest.raises(ValueError, match=r"^instances shape \(2, 4, 4\) differs from gt shape \(4, 4\)$"):
        crop_map(np.stack([grid, grid]), (0, 4, 0, 4), (4, 4), "instances")


def test_delta_thresholds_are_strict_at_their_exact_ratios():
    """Ratios exactly 1.25, 1.25² = 1.5625 and 1.25³ = 1.953125 (exact in binary) do not count, 1.6 only for δ3."""
    from rtdepth.metrics.depth import depth_sums, finalize_depth, prepare_pair

    gt = np.array([[4.0, 16.0, 64.0, 10.0]])
    pred = np.array([[5.0, 25.0, 125.0, 16.0]])
    m = finalize_depth(depth_sums(prepare_pair(pred, gt)))
    assert (m["d1"], m["d2"], m["d3"]) == (0.0, 0.25, 0.75)


def test_accumulator_options_reach_every_image():
    from rtdepth.metrics.depth import depth_sums, finalize_depth, prepare_pair
    from rtdepth.metrics.structure import finalize_structure, structure_metrics, structure_sums

    assert MetricAccumulator().keys == DEPTH_KEYS  # no structure metrics unless asked
    with pytest.raises(ValueError, match=r"^align must be None or one of"):
        MetricAccumulator(align="bogus")
    with pytest.raises(ValueError, match=r"^align_space must be one of"):
        MetricAccumulator(align_space="bogus")
    for lo, hi in ((-1.0, None), (None, 1e-4)):  # each limit alone is checked at construction
        with pytest.raises(ValueError, match=r"^need 0 < min_depth < max_depth"):
            MetricAccumulator(min_depth=lo, max_depth=hi)
    with pytest.raises(ValueError, match=r"^pred must be \[H,W\], \[1,H,W\] or a batch \[B,1,H,W\], got shape "
                                         r"\(2, 3, 4, 4\)$"):
        MetricAccumulator().update(np.ones((2, 3, 4, 4)), np.ones((2, 1, 4, 4)))
    with pytest.raises(ValueError, match=r"^gt must be \[H,W\], \[1,H,W\] or a batch"):
        MetricAccumulator().update(np.ones((4, 4)), np.ones((2, 4, 4)))
    pred, gt, inst, edges = _structured_batch(b=1)
    p, g = pred[0, 0], gt[0, 0]
    half = inst[0, 0].copy()
    half[:, :20] = 0  # instances that are not the depth's own near region
    cfg = StructureConfig(dbe_theta=4.0)
    acc = MetricAccumulator(protocol="nyu", align="lstsq", align_space="disparity", max_depth=8.0,
                            structure=True, structure_config=cfg)
    acc.update(1.0 / p, g, instances=half[None], gt_edges=edges[0])
    prep = prepare_pair(1.0 / p, g, protocol="nyu", align="lstsq", align_space="disparity", max_depth=8.0)
    box = prep.box
    want = {**finalize_depth(depth_sums(prep)),
            **finalize_structure(structure_sums(prep, half[box[0]:box[1], box[2]:box[3]],
                                                edges[0, 0][box[0]:box[1], box[2]:box[3]].astype(bool), cfg))}
    assert prep.n_valid < g.size  # the Eigen crop and the range took pixels away
    for k in DEPTH_KEYS + STRUCTURE_KEYS:
        assert acc.per_image[0][k] == pytest.approx(want[k], nan_ok=True), k
    direct = structure_metrics(1.0 / p, g, instances=half, gt_edges=edges[0, 0], protocol="nyu", min_depth=0.5,
                               max_depth=8.0, align="lstsq", align_space="disparity", config=cfg)
    prep2 = prepare_pair(1.0 / p, g, protocol="nyu", min_depth=0.5, max_depth=8.0, align="lstsq",
                         align_space="disparity")
    want2 = finalize_structure(structure_sums(prep2, half[box[0]:box[1], box[2]:box[3]],
                                              edges[0, 0][box[0]:box[1], box[2]:box[3]].astype(bool), cfg))
    for k in STRUCTURE_KEYS:
        assert direct[k] == pytest.approx(want2[k], nan_ok=True), k
    for fn in (lambda e: acc.update(1.0 / p, g, gt_edges=e),
               lambda e: structure_metrics(p, g, gt_edges=e)):
        with pytest.raises(ValueError, match=r"^gt_edges shape \(40, 47\) differs from gt shape \(40, 48\)$"):
            fn(edges[0, 0][:, :47])
    with pytest.raises(ValueError, match=r"^instances shape \(40, 47\) differs"):
        structure_metrics(p, g, instances=half[:, :47])
    from rtdepth.metrics.structure import crop_map

    np.testing.assert_array_equal(crop_map(half[None], (0, 40, 0, 48), (40, 48), "instances"), half)


def test_structure_values_by_hand():
    """grad_mae of a linear error field a·x + b·y is |a| + |b| (Sobel/8 of a ramp is its slope); the foreground is
    the valid pixels below g_min + ½(g_max − g_min), its δ1 strict at 1.25; high_err_rate counts |e|/g > 0.25."""
    from rtdepth.metrics.structure import structure_metrics

    h, w = 8, 12
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    gt = np.full((h, w), 5.0)
    m = structure_metrics(gt + 0.01 * x + 0.02 * y, gt)
    assert m["grad_mae"] == pytest.approx(0.03, rel=1e-9)
    assert structure_metrics(gt + 0.02 * y, gt)["grad_mae"] == pytest.approx(0.02, rel=1e-9)
    gt = np.repeat(np.array([1.0] * 4 + [6.0] * 4 + [10.0] * 4)[None], h, axis=0)  # threshold 5.5: only the 1 m
    pred = gt.copy()
    pred[: h // 2, :4] = 1.25  # ratio 1.25 exactly: not within δ1, and |e|/g = 0.25 is not a high error
    pred[0, 8:] = 13.0  # |e|/g = 0.3 on four pixels
    m = structure_metrics(pred, gt)
    assert m["fg_d1"] == 0.5 and m["high_err_rate"] == pytest.approx(4 / (h * w))


def test_structure_config_reaches_every_edge_detector():
    """Thresholds that find no edge must change the results that depend on them (an independent effect, not a
    comparison with the same code): no jump edge → edge_acc NaN, no Canny edge → edge_mae NaN and a different
    DBE; and a foreground threshold hit exactly is excluded."""
    from rtdepth.metrics.structure import structure_metrics

    pred, gt, _, edges = _structured_batch(b=1)
    p, g = pred[0, 0], gt[0, 0]
    base = structure_metrics(p, g)
    assert np.isfinite(base["edge_acc"]) and np.isfinite(base["edge_mae"])
    assert math.isnan(structure_metrics(p, g, config=StructureConfig(edge_jump=50.0))["edge_acc"])
    blind = StructureConfig(canny_low=50.0, canny_high=100.0)  # no Canny edge at all
    assert math.isnan(structure_metrics(p, g, config=blind)["edge_mae"])
    with_gt = structure_metrics(p, g, gt_edges=edges[0, 0])  # annotated gt edges; predicted ones found or not
    blind_gt = structure_metrics(p, g, gt_edges=edges[0, 0], config=blind)
    assert with_gt["dbe_comp"] < 5.0 and blind_gt["dbe_comp"] == 10.0  # no predicted edge: θ, the cap
    gt2 = np.repeat(np.array([1.0] * 4 + [5.5] * 4 + [10.0] * 4)[None], 8, axis=0)  # 5.5 is the threshold itself
    pred2 = gt2.copy()
    pred2[:, 4:8] = 11.0
    assert structure_metrics(pred2, gt2)["fg_d1"] == 1.0  # only the 1 m columns are foreground


def test_canny_defaults_edges_of_its_ranges_and_messages():
    img = np.zeros((12, 12))
    img[:, 6:] = 1.0
    np.testing.assert_array_equal(canny(img), canny(img, math.sqrt(2.0), 0.15, 0.3))  # iBims-1's defaults
    assert canny(img).any()
    canny(img, 1.0, 0.0, 0.3)  # low may be 0
    canny(img, 1.0, 0.2, 0.2)  # low may equal high
    three = canny(np.array([[0.0, 0.0, 1.0]] * 3), 0.5)  # 3 px is enough: the centre pixel is an edge
    assert three.tolist() == [[False] * 3, [False, True, False], [False] * 3]
    assert not canny(np.array([[0.0, 1.0]] * 2), 0.5).any()  # 2 px is not
    with pytest.raises(ValueError, match=r"^canny expects a 2-D image, got shape \(2, 3, 3\)$"):
        canny(np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match=r"^need 0 <= low <= high, got low=0.4, high=0.3$"):
        canny(img, 1.0, 0.4, 0.3)
    with pytest.raises(ValueError, match=r"^canny mask shape \(12, 11\) differs from image shape \(12, 12\)$"):
        canny(img, mask=np.ones((12, 11), bool))
