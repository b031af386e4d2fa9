"""Tests for rtdepth.data.augment: exact effects of every augmentation, recipes, the dataset wrapper.

The samples are built here (a 32×48 textured scene: a box of known depth in front of a wall), independent of
the synthetic renderer.
"""

from __future__ import annotations

import copy
import json

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, Dataset

from rtdepth.data.augment import (
    AugmentedDataset,
    apply_technique,
    brightness,
    color,
    crop,
    cutflip,
    cutflip_d,
    cutflip_l,
    cutflip_r,
    depth_proposals,
    ensure_instances,
    fit_to_frame,
    gamma,
    gaussian_noise,
    hflip,
    mask,
    mask_scale,
    parse_recipe,
    paste_objects,
    random_crop,
    rotate,
    scale,
    thing_ids,
    translate,
)
from rtdepth.data.io import DataError
from rtdepth.data.sample import make_sample, validate_sample

H, W = 32, 48
FX = 40.0
CX, CY = (W - 1) / 2, (H - 1) / 2


def K_matrix(fx: float = FX, cx: float = CX, cy: float = CY) -> np.ndarray:
    return np.array([[fx, 0, cx], [0, fx, cy], [0, 0, 1]], dtype=np.float32)


def scene(
    name: str,
    box: tuple[int, int, int, int],
    box_depth: float,
    wall_depth: float,
    box_id: int = 2,
    box_class: str = "box",
    seed: int = 0,
    pose: bool = True,
) -> dict:
    """A textured wall (id 1, class 'wall') with a box (rows y0..y1, cols x0..x1 inclusive) in front."""
    g = np.random.default_rng(seed)
    y0, y1, x0, x1 = box
    image = g.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), wall_depth, np.float32)
    depth[y0 : y1 + 1, x0 : x1 + 1] = box_depth
    ins = np.ones((H, W), np.int32)
    ins[y0 : y1 + 1, x0 : x1 + 1] = box_id
    meta = {
        "dataset": "test",
        "name": name,
        "min_depth": 0.1,
        "max_depth": 10.0,
        "instance_classes": {1: "wall", box_id: box_class},
    }
    P = np.eye(4, dtype=np.float32)
    if pose:
        P[:3, 3] = [0.5, -0.2, 1.0]
    return make_sample(image, depth, meta, instances=ins, K=K_matrix(), pose=P if pose else None)


@pytest.fixture
def dst() -> dict:
    return scene("dst", (11, 20, 18, 29), 2.0, 5.0, box_id=2, box_class="box", seed=1)


@pytest.fixture
def src() -> dict:
    return scene("src", (3, 10, 32, 43), 3.0, 6.0, box_id=5, box_class="car", seed=2)


class ListDataset(Dataset):
    """A contract dataset over prebuilt samples; each access returns a deep copy."""

    def __init__(self, samples: list[dict], root: str | None = None) -> None:
        self.samples = samples
        if root is not None:
            self.root = root

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict:
        return copy.deepcopy(self.samples[i])


def base_dataset(n: int = 4) -> ListDataset:
    samples = []
    for k in range(n):
        y0, x0 = 2 + 3 * k, 4 + 9 * k
        samples.append(scene(f"s{k}", (y0, y0 + 7, x0, x0 + 9), 1.5 + 0.5 * k, 6.0, box_id=2 + k, seed=10 + k))
    return ListDataset(samples)


def assert_same(a: dict, b: dict, keys=("image", "depth", "instances", "K", "pose")) -> None:
    for key in keys:
        assert (key in a) == (key in b), key
        if key in a:
            assert torch.equal(a[key], b[key]), key


def project(K: torch.Tensor, P: np.ndarray) -> np.ndarray:
    q = K.double().numpy() @ P
    return q[:2] / q[2]


# -- recipes ----------------------------------------------------------------------------------------


def test_parse_recipe_canonical_names_and_aliases():
    assert parse_recipe("ori+flip+mask+cutflip") == ["ori", "flip", "mask", "cutflip"]
    assert parse_recipe("Ori. + Flip + Mask-Scale + CF") == ["ori", "flip", "mask_scale", "cutflip"]
    assert parse_recipe("ori+sca+rot+tr+noi+flip+mask+mask_scale+cf") == [
        "ori", "scale", "rotate", "translate", "noise", "flip", "mask", "mask_scale", "cutflip",
    ]
    assert parse_recipe(["cutflip_l", "CutFlip-D", "bright", "colour"]) == ["cutflip_l", "cutflip_d", "brightness", "color"]


@pytest.mark.parametrize(
    "bad, match",
    [
        ("ori+flop", r"unknown augmentation 'flop'; valid names: ori, flip, .*cutflip_d"),
        ("ori++flip", "empty entry"),
        ("", "empty augmentation recipe"),
        ("flip+hflip", "names 'flip' twice"),
    ],
)
def test_parse_recipe_bad_names(bad, match):
    with pytest.raises(ValueError, match=match):
        parse_recipe(bad)


# -- geometric ----------------------------------------------------------------------------------------


def test_hflip_exact_and_twice_is_identity(dst):
    out = hflip(dst)
    assert torch.equal(out["image"], torch.flip(dst["image"], dims=[-1]))
    assert torch.equal(out["depth"], torch.flip(dst["depth"], dims=[-1]))
    assert torch.equal(out["instances"], torch.flip(dst["instances"], dims=[-1]))
    assert out["K"][0, 0] == FX and out["K"][1, 2] == dst["K"][1, 2]
    assert_same(hflip(out), dst)
    validate_sample(out)


def test_hflip_K_projects_mirrored_point():
    s = scene("k", (11, 20, 18, 29), 2.0, 5.0)
    s["K"] = torch.from_numpy(K_matrix(cx=20.0, cy=14.0))  # off-centre principal point
    out = hflip(s)
    P = np.array([0.3, -0.1, 2.0])
    u, v = project(s["K"], P)
    u2, v2 = project(out["K"], P * [-1, 1, 1])
    assert u2 == pytest.approx(W - 1 - u) and v2 == pytest.approx(v)
    # and the pose reproduces the world point of the mirrored camera point
    Pw = (s["pose"].double().numpy() @ np.r_[P, 1])[:3]
    Pw2 = (out["pose"].double().numpy() @ np.r_[P * [-1, 1, 1], 1])[:3]
    np.testing.assert_allclose(Pw, Pw2, atol=1e-6)


def test_scale_divides_depth_and_keeps_geometry(dst):
    s = 2.0
    out = scale(dst, s)
    assert out["K"][0, 0] == pytest.approx(s * FX) and out["K"][1, 1] == pytest.approx(s * FX)
    # principal point at the image centre stays; depth values are input values / s (nearest) or 0
    assert out["K"][0, 2] == pytest.approx(CX) and out["K"][1, 2] == pytest.approx(CY)
    vals = set(torch.unique(out["depth"]).tolist())
    assert vals <= {2.0 / s, 5.0 / s, 0.0}
    # the box (120 px at 2 m) becomes ~4× larger at 1 m
    box_area = int((out["depth"] == 1.0).sum())
    assert abs(box_area - 4 * 120) <= 2 * (20 + 24)
    # a 3-D point of the box: P/s projects with K' to s·(u − c) + c, where depth' = Z/s is drawn
    P = np.array([0.05, 0.02, 2.0])
    u, v = project(dst["K"], P)
    u2, v2 = project(out["K"], P / s)
    assert u2 == pytest.approx(s * (u - CX) + CX) and v2 == pytest.approx(s * (v - CY) + CY)
    assert float(out["depth"][0, int(round(v2)), int(round(u2))]) == pytest.approx(P[2] / s)
    assert float(dst["depth"][0, int(round(v)), int(round(u))]) == pytest.approx(P[2])


def test_scale_back_projection_is_similarity():
    """Back-projecting every valid output pixel with K' gives the source cloud scaled by 1/s."""
    g = np.random.default_rng(3)
    depth = g.uniform(1.0, 8.0, size=(H, W)).astype(np.float32)
    s_in = make_sample(np.zeros((H, W, 3), np.uint8), depth, {"dataset": "t", "name": "n", "min_depth": 0, "max_depth": 10},
                       K=K_matrix(fx=35.0, cx=22.0, cy=17.0))
    s = 1.6
    out = scale(s_in, s)
    Kp = out["K"].double().numpy()
    vv, uu = np.nonzero(out["depth"][0].numpy() > 0)
    z2 = out["depth"][0].numpy()[vv, uu].astype(np.float64)
    P2 = np.linalg.inv(Kp) @ np.stack([uu, vv, np.ones_like(uu)]) * z2
    # the source pixel each output pixel samples (nearest) is the inverse map of the pixel centre
    us, vs = (uu - CX) / s + CX, (vv - CY) / s + CY
    P = np.linalg.inv(s_in["K"].double().numpy()) @ np.stack([us, vs, np.ones_like(us)]) * (z2 * s)
    np.testing.assert_allclose(P2, P / s, rtol=1e-5, atol=1e-6)
    # and the depth drawn there is a source value / s from a pixel within half a pixel of (us, vs)
    ui, vi = np.clip(np.round(us).astype(int), 0, W - 1), np.clip(np.round(vs).astype(int), 0, H - 1)
    near = np.zeros_like(z2, dtype=bool)
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            near |= np.isclose(depth[np.clip(vi + dv, 0, H - 1), np.clip(ui + du, 0, W - 1)] / s, z2, rtol=1e-6)
    assert near.all()


def test_rotation_nearest_creates_no_new_depth_values():
    g = np.random.default_rng(4)
    depth = np.round(g.uniform(0.5, 9.0, size=(H, W)), 2).astype(np.float32)
    depth[5:9, 5:9] = 0  # an invalid hole must not be interpolated into valid
    ins = g.integers(0, 7, size=(H, W)).astype(np.int32)
    s = make_sample(g.integers(0, 256, (H, W, 3), dtype=np.uint8), depth,
                    {"dataset": "t", "name": "r", "min_depth": 0, "max_depth": 10}, instances=ins, K=K_matrix())
    for deg in (2.5, -1.3, 17.0):
        out = rotate(s, deg)
        assert set(torch.unique(out["depth"]).tolist()) <= set(np.unique(depth).tolist()) | {0.0}
        assert set(torch.unique(out["instances"]).tolist()) <= set(np.unique(ins).tolist())
        assert torch.equal(out["K"], s["K"])
        assert out["meta"]["rotation_deg"] == pytest.approx(deg)
        validate_sample(out)
    big = rotate(s, 17.0)
    assert float(big["depth"][0, 0, 0]) == 0.0 and int(big["instances"][0, 0]) == 0  # rotated in from outside


def test_rotation_is_a_camera_roll(dst):
    deg = 2.5
    out = rotate(dst, deg)
    M = cv2.getRotationMatrix2D((CX, CY), deg, 1.0)
    P = np.array([0.1, 0.05, 2.0])  # a point of the box
    u, v = project(dst["K"], P)
    Pw = dst["pose"].double().numpy() @ np.r_[P, 1]
    Pc2 = np.linalg.inv(out["pose"].double().numpy()) @ Pw
    assert Pc2[2] == pytest.approx(P[2])  # a roll keeps Z: depth unchanged
    np.testing.assert_allclose(project(out["K"], Pc2[:3]), M @ [u, v, 1], atol=1e-4)
    u2, v2 = M @ [u, v, 1]
    assert float(out["depth"][0, int(round(v2)), int(round(u2))]) == 2.0


def test_translate_and_crop_exact(dst):
    out = translate(dst, 5, -3)
    assert torch.equal(out["image"][:, : H - 3, 5:], dst["image"][:, 3:, : W - 5])
    assert torch.equal(out["depth"][:, : H - 3, 5:], dst["depth"][:, 3:, : W - 5])
    assert (out["depth"][:, :, :5] == 0).all() and (out["depth"][:, H - 3 :, :] == 0).all()
    assert (out["instances"][:, :5] == 0).all()
    assert out["K"][0, 2] == pytest.approx(CX + 5) and out["K"][1, 2] == pytest.approx(CY - 3)

    c = crop(dst, 4, 6, 20, 30)
    assert torch.equal(c["image"], dst["image"][:, 4:24, 6:36])
    assert torch.equal(c["depth"], dst["depth"][:, 4:24, 6:36])
    assert torch.equal(c["instances"], dst["instances"][4:24, 6:36])
    P = np.array([0.1, 0.05, 2.0])
    np.testing.assert_allclose(project(c["K"], P), project(dst["K"], P) - [6, 4], atol=1e-5)
    r = random_crop(dst, (16, 24), rng=0)
    assert tuple(r["image"].shape) == (3, 16, 24) and tuple(r["instances"].shape) == (16, 24)
    with pytest.raises(ValueError, match="does not fit"):
        crop(dst, 20, 0, 20, 10)


# -- photometric -------------------------------------------------------------------------------------


def test_photometric_values():
    img = np.full((H, W, 3), 0.25, np.float32)
    s = make_sample(img, np.full((H, W), 3.0, np.float32), {"dataset": "t", "name": "p", "min_depth": 0, "max_depth": 9})
    assert torch.allclose(brightness(s, 1.2)["image"], torch.full((3, H, W), 0.3))
    assert torch.allclose(brightness(s, 10.0)["image"], torch.ones(3, H, W))  # clipped
    assert torch.allclose(gamma(s, 0.5)["image"], torch.full((3, H, W), 0.5))
    c = color(s, (2.0, 1.0, 0.0))["image"]
    assert torch.allclose(c[:, 0, 0], torch.tensor([0.5, 0.25, 0.0]))
    grey = color(s, (2.0, 1.0, 0.0), saturation=0.0)["image"]
    assert torch.allclose(grey[:, 0, 0], torch.full((3,), 0.299 * 0.5 + 0.587 * 0.25))
    n1 = gaussian_noise(s, 0.05, rng=7)
    n2 = gaussian_noise(s, 0.05, rng=7)
    assert torch.equal(n1["image"], n2["image"])
    assert float((n1["image"] - 0.25).std()) == pytest.approx(0.05, rel=0.1)
    for out in (n1, brightness(s, 0.9), gamma(s, 1.1), color(s, (0.9, 1.0, 1.1), 0.5)):
        assert torch.equal(out["depth"], s["depth"])


# -- RMS Mask / Mask-Scale ------------------------------------------------------------------------------


def test_thing_ids_exclude_stuff(src):
    assert thing_ids(src, stuff=["wall"]) == [5]
    assert thing_ids(src, stuff=["WALL", "car"]) == []
    assert thing_ids(src) == [1, 5]  # no stuff list: every object is a thing
    assert thing_ids(src, stuff=["wall"], min_area=97) == []  # the car covers 8×12 = 96 px


def test_mask_pastes_exact_pixels_with_new_ids(dst, src):
    out = mask(dst, src, stuff=["wall"])
    region = src["instances"] == 5
    assert torch.equal(out["image"][:, region], src["image"][:, region])
    assert torch.equal(out["depth"][0][region], src["depth"][0][region])
    assert torch.equal(out["image"][:, ~region], dst["image"][:, ~region])
    assert torch.equal(out["depth"][0][~region], dst["depth"][0][~region])
    new_ids = torch.unique(out["instances"][region]).tolist()
    assert len(new_ids) == 1 and new_ids[0] not in torch.unique(dst["instances"]).tolist() and new_ids[0] == 3
    assert out["meta"]["instance_classes"][3] == "car"
    assert torch.equal(out["instances"][~region], dst["instances"][~region])
    validate_sample(out)


def test_mask_paste_over_vs_respect_occlusion(dst):
    # a source object at 3 m overlapping the target's box at 2 m (rows 11..20, cols 18..29)
    behind = scene("behind", (15, 25, 24, 35), 3.0, 6.0, box_id=4, box_class="car", seed=5)
    region = behind["instances"] == 4
    overlap = region & (dst["instances"] == 2)
    assert overlap.sum() > 0
    over = mask(dst, behind, stuff=["wall"])
    assert (over["depth"][0][region] == 3.0).all()  # the paper's cut and paste: in front everywhere
    occ = mask(dst, behind, stuff=["wall"], respect_occlusion=True)
    assert (occ["depth"][0][overlap] == 2.0).all()  # hidden behind the nearer box
    assert (occ["depth"][0][region & ~overlap] == 3.0).all()  # nearer than the 5 m wall: written
    assert torch.equal(occ["image"][:, overlap], dst["image"][:, overlap])


def test_mask_scale_s2_halves_depth_and_quadruples_area(dst, src):
    out = paste_objects(dst, src, [5], scale=2.0)
    new = out["instances"] == 3
    assert int(new.sum()) == 4 * 96  # nearest ×2: every source pixel becomes a 2×2 block
    assert torch.unique(out["depth"][0][new]).tolist() == [1.5]  # 3 m / 2
    rows, cols = torch.nonzero(new, as_tuple=True)
    # centre (6.5, 37.5) scaled by 2 would leave the frame: shifted to fit, touching the top and right edges
    assert (int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())) == (0, 15, 24, 47)
    # the random version with a degenerate range is the same operation
    out2 = mask_scale(dst, src, rng=0, scale_range=(2.0, 2.0), stuff=["wall"])
    assert_same(out, out2)
    # shrinking: depth doubles, area quarters
    small = paste_objects(dst, src, [5], scale=0.5)
    sm = small["instances"] == 3
    assert int(sm.sum()) == 24 and torch.unique(small["depth"][0][sm]).tolist() == [6.0]


def test_paste_errors(dst, src):
    with pytest.raises(ValueError, match=r"ids \[7\] are not objects of source 'src'"):
        paste_objects(dst, src, [7])
    nomask = dict(src)
    nomask.pop("instances")
    with pytest.raises(ValueError, match="has no 'instances'"):
        paste_objects(dst, nomask, [5])
    small = crop(src, 0, 0, 16, 16)
    with pytest.raises(ValueError, match="must have the same"):
        paste_objects(dst, small, [1])


# -- CutFlip -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("width", [48, 47])
def test_cutflip_l_and_r(width):
    s = crop(scene("c", (11, 20, 5, 14), 2.0, 5.0, seed=3), 0, 0, H, width)
    h = width // 2
    out = cutflip_l(s)
    j = torch.arange(h)
    for key in ("image", "depth"):
        assert torch.equal(out[key][..., width - 1 - j], s[key][..., j])  # right = mirrored left
        assert torch.equal(out[key][..., : width - h], s[key][..., : width - h])  # left (and middle) kept
    # copied objects get fresh ids; background stays 0; classes carried
    right, left = out["instances"][:, width - h :], s["instances"][:, :h].flip(-1)
    assert torch.equal(right != 0, left != 0)
    assert set(torch.unique(right).tolist()).isdisjoint(set(torch.unique(s["instances"]).tolist()))
    assert torch.equal(out["K"], s["K"])
    out_r = cutflip_r(s)
    for key in ("image", "depth"):
        assert torch.equal(out_r[key][..., j], s[key][..., width - 1 - j])
    assert_same(cutflip(s, "L"), out)


def test_cutflip_d_combines_two_samples(dst, src):
    h = W // 2
    j = torch.arange(h)
    out = cutflip_d(dst, src, "l")
    for key in ("image", "depth"):
        assert torch.equal(out[key][..., :h], dst[key][..., :h])
        assert torch.equal(out[key][..., W - 1 - j], src[key][..., j])  # B's left half, mirrored
    out_r = cutflip_d(dst, src, "r")
    for key in ("image", "depth"):
        assert torch.equal(out_r[key][..., h:], dst[key][..., h:])
        assert torch.equal(out_r[key][..., j], src[key][..., W - 1 - j])  # B's right half, mirrored
    # B's car (id 5, cols 32..43) lands on the left with a new id and class 'car'
    new = set(torch.unique(out_r["instances"][:, :h]).tolist()) - {0}
    assert new.isdisjoint({1, 2}) and any(out_r["meta"]["instance_classes"][i] == "car" for i in new)
    plain = cutflip_d(dst, src, "l", mirror=False)
    assert torch.equal(plain["depth"][..., h:], src["depth"][..., h:])
    with pytest.raises(ValueError, match="side must be 'l' or 'r'"):
        cutflip(dst, "d")


# -- objects for datasets without masks ------------------------------------------------------------


def test_depth_proposals_find_box_in_front_of_wall():
    depth = np.full((H, W), 5.0, np.float32)
    depth[8:20, 10:26] = 2.0
    depth[22:30, 34:44] = 3.0  # a second, farther box
    prop = depth_proposals(torch.from_numpy(depth)[None]).numpy()
    assert prop.dtype == np.int32 and sorted(np.unique(prop).tolist()) == [0, 1, 2]
    box = np.zeros((H, W), bool)
    box[8:20, 10:26] = True
    ids = np.unique(prop[box])
    assert ids.tolist() == [1]
    assert np.array_equal(prop == 1, box)  # the proposal covers exactly the box
    # a tilted floor-like ramp with no discontinuity yields no proposal
    ramp = np.tile(np.linspace(2.0, 8.0, H, dtype=np.float32)[:, None], (1, W))
    assert depth_proposals(ramp).max() == 0


def test_ensure_instances_from_mask_dir_and_proposals(tmp_path, dst):
    s = dict(dst)
    s.pop("instances")
    m = np.zeros((H, W), np.uint8)
    m[2:6, 3:9] = 7
    cv2.imwrite(str(tmp_path / "dst.png"), m)
    out = ensure_instances(s, tmp_path)
    assert out["instances"].dtype == torch.int32 and int((out["instances"] == 7).sum()) == 24
    assert "instances" not in s
    cv2.imwrite(str(tmp_path / "wide.png"), (m.astype(np.uint16) * 1000))
    wide = ensure_instances({**s, "meta": {**s["meta"], "name": "wide"}}, tmp_path)
    assert torch.unique(wide["instances"]).tolist() == [0, 7000]
    prop = ensure_instances(s)
    box = dst["instances"] == 2
    assert torch.equal(prop["instances"] != 0, box)
    with pytest.raises(DataError, match="nope.png: instance mask not found"):
        ensure_instances({**s, "meta": {**s["meta"], "name": "nope"}}, tmp_path)


# -- purity -------------------------------------------------------------------------------------------


def test_functions_never_modify_inputs(dst, src):
    before_d, before_s = copy.deepcopy(dst), copy.deepcopy(src)
    fns = [
        lambda: hflip(dst), lambda: rotate(dst, 2.0), lambda: scale(dst, 1.3), lambda: translate(dst, 2, 1),
        lambda: crop(dst, 1, 1, 20, 20), lambda: gaussian_noise(dst, 0.1, 0), lambda: brightness(dst, 1.1),
        lambda: gamma(dst, 0.9), lambda: color(dst, (1.1, 0.9, 1.0), 0.5), lambda: mask(dst, src),
        lambda: mask_scale(dst, src, 0), lambda: cutflip(dst, "l"), lambda: cutflip_d(dst, src, "r"),
    ]
    for fn in fns:
        fn()
        assert_same(dst, before_d)
        assert_same(src, before_s)
        assert dst["meta"] == before_d["meta"] and src["meta"] == before_s["meta"]


# -- dataset wrapper ---------------------------------------------------------------------------------


def test_expand_mode_length_and_order():
    base = base_dataset(3)
    ds = AugmentedDataset(base, "ori+flip+cutflip_l+mask", mode="expand", seed=1, stuff_classes=["wall"])
    assert len(ds) == 3 * 4
    for j in range(3):
        assert_same(ds[j], base[j])
        assert ds[j]["meta"]["augment"] == ""
        assert_same(ds[3 + j], hflip(base[j]))
        assert_same(ds[6 + j], cutflip_l(base[j]))
        assert ds.technique_of(9 + j) == "mask"
        m = ds[9 + j]
        assert m["meta"]["augment"].startswith("paste(src=s")
        src_name = m["meta"]["augment"].split("src=")[1].split(";")[0]
        assert src_name != f"s{j}"  # the second sample is another item
        k = int(src_name[1:])
        assert_same(m, mask(base[j], base[k], stuff=["wall"]))
    assert_same(ds[-1], ds[11])
    with pytest.raises(IndexError):
        ds[12]


def test_random_mode_probability_extremes():
    base = base_dataset(3)
    none = AugmentedDataset(base, "ori+flip+rotate+noise", mode="random", p=0.0)
    allf = AugmentedDataset(base, "ori+flip", mode="random", p=1.0)
    assert len(none) == 3
    for j in range(3):
        assert_same(none[j], base[j])
        assert_same(allf[j], hflip(base[j]))
        assert allf[j]["meta"]["augment"] == "hflip"


def test_random_mode_uses_a_fixed_order():
    base = base_dataset(2)
    a = AugmentedDataset(base, "cutflip_l+flip", mode="random", p=1.0)
    b = AugmentedDataset(base, "flip+cutflip_l", mode="random", p=1.0)
    for j in range(2):
        expected = hflip(cutflip_l(base[j]))  # synthetic first, then geometric, as RANDOM_ORDER says
        assert_same(a[j], expected)
        assert_same(b[j], expected)
        assert not torch.equal(a[j]["image"], cutflip_l(hflip(base[j]))["image"])


def test_determinism_epochs_and_workers():
    base = base_dataset(4)
    recipe = "ori+flip+mask+mask_scale+cutflip+rotate+noise+bright"
    a = AugmentedDataset(base, recipe, p=0.7, seed=3, stuff_classes=["wall"])
    b = AugmentedDataset(base, recipe, p=0.7, seed=3, stuff_classes=["wall"])
    for i in range(len(a)):
        x, y = a[i], b[i]
        assert_same(x, y)
        assert x["meta"] == y["meta"]
    logs0 = [a[i]["meta"]["augment"] for i in range(4)]
    a.set_epoch(1)
    logs1 = [a[i]["meta"]["augment"] for i in range(4)]
    assert logs0 != logs1
    b.set_epoch(1)
    main = [b[i] for i in range(4)]
    loader = DataLoader(b, batch_size=None, num_workers=2, shuffle=False)
    for x, y in zip(loader, main):
        assert_same(x, y)
        assert x["meta"]["augment"] == y["meta"]["augment"]


def test_stuff_from_dataset_json_and_proposals(tmp_path):
    (tmp_path / "dataset.json").write_text(json.dumps({"name": "t", "stuff": ["wall", "floor"]}))
    base = ListDataset(base_dataset(2).samples, root=str(tmp_path))
    ds = AugmentedDataset(base, "mask", mode="expand")
    assert ds.stuff == ("wall", "floor")
    out = ds[0]
    pasted = set(torch.unique(out["instances"]).tolist()) - set(torch.unique(base[0]["instances"]).tolist())
    assert len(pasted) == 1  # only the box, never the wall
    # without instance masks, objects come from depth proposals
    bare = [dict((k, v) for k, v in s.items() if k != "instances") for s in base.samples]
    out2 = AugmentedDataset(ListDataset(bare), "mask", mode="expand")[0]
    box1 = base[1]["instances"] == 3
    assert torch.equal(out2["depth"][0][box1], base[1]["depth"][0][box1])
    assert "instances" not in out2


def test_cutflip_recipe_draws_a_variant_and_options_are_checked():
    base = base_dataset(2)
    ds = AugmentedDataset(base, "cutflip", mode="expand", seed=0)
    seen = set()
    for e in range(12):
        ds.set_epoch(e)
        seen.add(ds[0]["meta"]["augment"][:9])
    assert seen == {"cutflip_l", "cutflip_r", "cutflip_d"}
    only_l = AugmentedDataset(base, "cf", mode="expand", cutflip_variants=["l"])
    assert_same(only_l[1], cutflip_l(base[1]))
    with pytest.raises(ValueError, match=r"unknown augmentation option\(s\) \['rotation'\]; valid: \['rotate_degrees'"):
        AugmentedDataset(base, "rotate", rotation=3)
    with pytest.raises(ValueError, match="mode must be one of"):
        AugmentedDataset(base, "flip", mode="all")
    with pytest.raises(ValueError, match="p must lie in"):
        AugmentedDataset(base, "flip", p=1.5)
    with pytest.raises(ValueError, match="mask_scale_range must satisfy min <= max"):
        AugmentedDataset(base, "mask_scale", mask_scale_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="needs a second sample"):
        apply_technique("mask", base[0], np.random.default_rng(0))


def test_sources_of_another_size_are_centred(dst, src):
    big = fit_to_frame(src, H + 4, W + 6)  # padded by 2 rows / 3 columns each side
    assert tuple(big["image"].shape) == (3, H + 4, W + 6)
    assert torch.equal(big["depth"][:, 2 : 2 + H, 3 : 3 + W], src["depth"]) and (big["depth"][:, :2] == 0).all()
    assert big["K"][0, 2] == pytest.approx(CX + 3)
    assert_same(fit_to_frame(big, H, W), src)
    ds = AugmentedDataset(ListDataset([dst, big]), "mask", mode="expand", stuff_classes=["wall"])
    assert_same(ds[0], mask(dst, src, stuff=["wall"]))


def test_crop_size_option_and_contract():
    base = base_dataset(2)
    ds = AugmentedDataset(base, "ori+scale+translate+rotate+gamma+color", mode="expand", crop_size=(24, 40))
    for i in range(len(ds)):
        out = ds[i]
        validate_sample(out)
        assert tuple(out["image"].shape) == (3, 24, 40)
        assert "rotation_deg" in out["meta"]


def test_bad_sample_error_names_key():
    s = scene("bad", (1, 2, 1, 2), 2.0, 5.0)
    s["depth"] = s["depth"][0]
    with pytest.raises(ValueError, match=r"hflip: sample\['depth'\] must be a float32 tensor \[1,32,48\]"):
        hflip(s)
