"""Dataset readers: each kind is read back from tiny files written here in that dataset's own format."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from rtdepth.data import DataError, load_dataset, validate_sample
from rtdepth.data.readers.common import read_list_file
from rtdepth.data.readers.kitti import KittiDataset
from rtdepth.data.readers.trajectory import PoseTable, associate, quaternion_to_rotation

RNG = np.random.default_rng(1234)


# ----------------------------------------------------------------------------------------- writers
def put_rgb(path: Path, rgb: np.ndarray) -> np.ndarray:
    """Write uint8 RGB (PNG or JPEG by extension) with OpenCV; return what a reader must get back."""
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if path.suffix.lower() in (".jpg", ".jpeg"):  # lossy: the decoded pixels are the reference
        return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return rgb


def put_u16(path: Path, raw: np.ndarray) -> np.ndarray:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert raw.dtype == np.uint16 and raw.ndim == 2
    assert cv2.imwrite(str(path), raw)
    return raw


def rand_rgb(h: int, w: int) -> np.ndarray:
    return RNG.integers(0, 256, (h, w, 3), dtype=np.uint8)


def rand_depth_raw(h: int, w: int, hi: int = 60000, holes: float = 0.25) -> np.ndarray:
    raw = RNG.integers(1, hi, (h, w)).astype(np.uint16)
    raw[RNG.random((h, w)) < holes] = 0
    return raw


def expected_depth(raw: np.ndarray, scale: float) -> np.ndarray:
    return raw.astype(np.float32) / np.float32(scale)


def check_image(sample: dict, rgb: np.ndarray) -> None:
    expect = torch.from_numpy(rgb.astype(np.float32).transpose(2, 0, 1) / 255.0)
    assert torch.equal(sample["image"], expect)


def check_depth(sample: dict, raw: np.ndarray, scale: float) -> None:
    depth = sample["depth"][0].numpy()
    np.testing.assert_array_equal(depth, expected_depth(raw, scale))
    assert ((depth == 0) == (raw == 0)).all()


# ----------------------------------------------------------------------------------------- folder
def make_folder(root: Path, names=("a", "b", "c"), jpg=("c",), with_meta=True) -> dict:
    """The synthetic renderer's layout; returns what was written, by name."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.json").write_text(json.dumps(
        {"name": "synth-test", "min_depth": 0.1, "max_depth": 20.0, "depth_scale": 1000, "classes": ["car", "tree"]}))
    written = {}
    for k, name in enumerate(names):
        h, w = 6, 8
        rgb = put_rgb(root / "rgb" / f"{name}.{'jpg' if name in jpg else 'png'}", rand_rgb(h, w))
        raw = put_u16(root / "depth" / f"{name}.png", rand_depth_raw(h, w, hi=20000))
        inst = np.zeros((h, w), np.uint16)
        inst[1:3, 2:5] = k + 1
        inst[4:, :2] = 7
        put_u16(root / "instances" / f"{name}.png", inst)
        K = [[50.0 + k, 0, 4.0], [0, 51.0, 3.0], [0, 0, 1]]
        pose = np.eye(4)
        pose[:3, 3] = [k, 2 * k, 0.5]
        meta = {"K": K, "pose": pose.tolist(), "instances": {str(k + 1): "car", "7": "tree"},
                "sequence": "seq0", "frame": len(names) - 1 - k}
        if with_meta:
            (root / "meta").mkdir(exist_ok=True)
            (root / "meta" / f"{name}.json").write_text(json.dumps(meta))
        written[name] = dict(rgb=rgb, raw=raw, inst=inst, K=np.array(K), pose=pose, meta=meta)
    return written


def test_folder_reads_every_field_exactly(tmp_path):
    root = tmp_path / "synth"
    written = make_folder(root)
    put_rgb(root / "rgb" / "no_depth.png", rand_rgb(6, 8))  # an image without depth is not a sample
    ds = load_dataset("folder", str(root))
    assert len(ds) == 3 and ds.items == ["a", "b", "c"]
    for i, name in enumerate(ds.items):
        s = ds[i]
        validate_sample(s)
        w = written[name]
        check_image(s, w["rgb"])
        check_depth(s, w["raw"], 1000)
        assert s["instances"].dtype == torch.int32
        np.testing.assert_array_equal(s["instances"].numpy(), w["inst"])
        np.testing.assert_allclose(s["K"].numpy(), w["K"])
        np.testing.assert_allclose(s["pose"].numpy(), w["pose"])
        m = s["meta"]
        assert m["dataset"] == "synth-test" and m["name"] == name
        assert (m["min_depth"], m["max_depth"], m["depth_scale"]) == (0.1, 20.0, 1000.0)
        assert m["classes"] == ["car", "tree"]
        assert m["sequence"] == "seq0" and m["frame"] == w["meta"]["frame"]
        assert m["instance_classes"] == {i + 1: "car", 7: "tree"}


def test_folder_splits(tmp_path):
    root = tmp_path / "synth"
    make_folder(root, names=("a", "b", "c", "d"))
    (root / "train.txt").write_text("a\nb\n\n# a comment\n")
    (root / "test.txt").write_text("c.png\nb\n")
    assert load_dataset("folder", str(root), split="train").items == ["a", "b"]
    assert load_dataset("folder", str(root), split="test").items == ["c", "b"]
    assert load_dataset("folder", str(root)).items == ["a", "b", "c"]  # union, d is in no split
    with pytest.raises(DataError, match=r"val\.txt"):
        load_dataset("folder", str(root), split="val")


def test_folder_sequences_and_transform(tmp_path):
    root = tmp_path / "synth"
    make_folder(root, jpg=())
    ds = load_dataset("folder", str(root), transform=lambda s: {**s, "depth": s["depth"] * 2})
    assert ds.sequences() == ["seq0"]
    assert ds.frames_of("seq0") == [2, 1, 0]  # frame numbers run opposite to the names
    with pytest.raises(KeyError, match="nope"):
        ds.frames_of("nope")
    raw = load_dataset("folder", str(root))
    assert torch.equal(ds[0]["depth"], raw[0]["depth"] * 2)
    assert torch.equal(ds[0]["image"], raw[0]["image"])
    with pytest.raises(TypeError, match="transform"):
        load_dataset("folder", str(root), transform="flip")


def test_folder_without_meta_files_and_bad_json(tmp_path):
    root = tmp_path / "plain"
    make_folder(root, with_meta=False)
    s = load_dataset("folder", str(root))[0]
    assert "K" not in s and "pose" not in s and "sequence" not in s["meta"]
    (root / "meta").mkdir()
    (root / "meta" / "a.json").write_text(json.dumps({"K": [[1, 0], [0, 1]]}))
    with pytest.raises(DataError, match=r"a\.json.*'K' must be 3x3"):
        load_dataset("folder", str(root))[0]
    (root / "dataset.json").write_text(json.dumps({"min_depth": 0.1, "max_depth": 10}))
    with pytest.raises(DataError, match=r"dataset\.json.*depth_scale"):
        load_dataset("folder", str(root))
    with pytest.raises(DataError, match="not found"):
        load_dataset("folder", str(tmp_path / "missing"))


# ----------------------------------------------------------------------------------------- bad files
def _break(root: Path, what: str) -> Path:
    """Damage sample "a" of a folder dataset; return the file the error must name."""
    rgb, depth = root / "rgb" / "a.png", root / "depth" / "a.png"
    if what == "missing depth":
        depth.unlink()
        return depth
    if what in ("truncated depth", "truncated rgb"):
        path = depth if what == "truncated depth" else rgb
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        return path
    if what == "truncated jpeg":
        rgb.unlink()
        jpg = root / "rgb" / "a.jpg"
        put_rgb(jpg, rand_rgb(40, 40))
        put_u16(depth, rand_depth_raw(40, 40))
        data = jpg.read_bytes()
        jpg.write_bytes(data[: len(data) // 2])
        return jpg
    if what == "16-bit gray rgb":  # a depth map where a photograph should be (8-bit gray is converted)
        cv2.imwrite(str(rgb), np.full((6, 8), 128, np.uint16))
        return rgb
    if what == "uint8 depth":
        cv2.imwrite(str(depth), np.full((6, 8), 9, np.uint8))
        return depth
    if what == "3-channel depth":
        cv2.imwrite(str(depth), np.full((6, 8, 3), 9, np.uint16))
        return depth
    if what == "size mismatch":
        put_u16(depth, rand_depth_raw(5, 8))
        return depth
    if what == "instances size mismatch":
        path = root / "instances" / "a.png"
        put_u16(path, np.zeros((6, 9), np.uint16))
        return path
    raise AssertionError(what)


@pytest.mark.parametrize("what", ["missing depth", "truncated depth", "truncated rgb", "truncated jpeg",
                                  "16-bit gray rgb", "uint8 depth", "3-channel depth", "size mismatch",
                                  "instances size mismatch"])
def test_bad_files_raise_data_error_naming_the_file(tmp_path, what):
    root = tmp_path / "synth"
    make_folder(root, names=("a",), jpg=(), with_meta=False)
    bad = _break(root, what)
    ds = load_dataset("folder", str(root), split=None) if what != "missing depth" else None
    if ds is None:  # discovery skips an image without depth; a split file that lists it must fail
        (root / "train.txt").write_text("a\n")
        ds = load_dataset("folder", str(root), split="train")
    with pytest.raises(DataError) as err:
        ds[0]
    assert str(bad) in str(err.value)


def test_list_file_errors_name_file_and_line(tmp_path):
    path = tmp_path / "split.txt"
    path.write_text("# header\na b 1.0\na b c d\n")
    with pytest.raises(DataError, match=r"split\.txt:3: expected 2\.\.3 fields, got 4"):
        read_list_file(path, min_fields=2, max_fields=3)


def test_shared_reader_helpers(tmp_path):
    from rtdepth.data.io import depth_to_uint16, read_depth_png, read_id_png, write_depth_png
    from rtdepth.data.readers.common import check_root, first_list_file, listed_name, option_file

    assert listed_name("/2011_09_26/drive/image_02/data/0000000069.png") == "2011_09_26/drive/image_02/data/0000000069"
    assert listed_name("scene/rgb_00045.jpg") == "scene/rgb_00045"
    (tmp_path / "eigen_test_files.txt").write_text("x\n")
    assert first_list_file(tmp_path, "test", ("{split}.txt", "eigen_{split}_files.txt")) == tmp_path / "eigen_test_files.txt"
    assert first_list_file(tmp_path, "train", ("{split}.txt",)) is None
    assert option_file(tmp_path, "eigen_test_files.txt", "split file") == tmp_path / "eigen_test_files.txt"
    with pytest.raises(DataError, match=r"nope\.txt: KITTI split file not found"):
        option_file(tmp_path, "nope.txt", "KITTI split file")
    with pytest.raises(DataError, match="missing: DIML root folder not found"):
        check_root(tmp_path / "missing", "DIML root folder")
    assert check_root(tmp_path / "eigen_test_files.txt", "NYU root", folder=False).is_file()
    # depth scale: written and read back in millimetres; a zero or negative scale is refused, not a division by 0
    depth = np.array([[0.0, 1.234], [65.535, np.nan]], np.float32)
    write_depth_png(tmp_path / "d.png", depth, 1000.0)
    np.testing.assert_allclose(read_depth_png(tmp_path / "d.png", 1000.0), [[0.0, 1.234], [65.535, 0.0]], atol=1e-6)
    for bad in (0.0, -256.0, float("nan")):
        with pytest.raises(ValueError, match="depth_scale"):
            read_depth_png(tmp_path / "d.png", bad)
        with pytest.raises(ValueError, match="depth_scale"):
            depth_to_uint16(depth, bad)
    # instance ids: uint8 and uint16 masks read as int32; other dtypes name the file
    ids = np.array([[0, 3], [255, 7]], np.uint8)
    cv2.imwrite(str(tmp_path / "m8.png"), ids)
    cv2.imwrite(str(tmp_path / "m16.png"), ids.astype(np.uint16) * 257)
    assert read_id_png(tmp_path / "m8.png").dtype == np.int32
    np.testing.assert_array_equal(read_id_png(tmp_path / "m8.png"), ids)
    np.testing.assert_array_equal(read_id_png(tmp_path / "m16.png"), ids.astype(np.int32) * 257)
    cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(DataError, match=r"rgb\.png: instance mask PNG must be single-channel"):
        read_id_png(tmp_path / "rgb.png")


# ----------------------------------------------------------------------------------------- KITTI
P2 = np.array([[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1, 0.002745884]])
P3 = np.array([[721.5377, 0, 609.5593, -339.5242], [0, 721.5377, 172.854, 2.199936], [0, 0, 1, 0.002729905]])


def make_kitti(root: Path) -> dict:
    """KITTI raw + annotated depth, BTS layout, one date folder with its calibration."""
    date, drive = "2011_09_26", "2011_09_26_drive_0002_sync"
    calib = root / "raw" / date / "calib_cam_to_cam.txt"
    calib.parent.mkdir(parents=True)
    fmt = lambda m: " ".join(f"{v:.12e}" for v in m.ravel())  # noqa: E731
    calib.write_text(f"calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
                     f"P_rect_00: {fmt(np.eye(3, 4))}\nP_rect_02: {fmt(P2)}\nP_rect_03: {fmt(P3)}\n")
    h, w = 375, 1242
    yy, xx = np.mgrid[0:h, 0:w]
    out = {}
    for cam, frame in (("image_02", "0000000069"), ("image_03", "0000000069"), ("image_02", "0000000070")):
        rgb = np.stack([(xx % 256), (yy % 256), ((xx + yy) % 256)], -1).astype(np.uint8)
        rgb[0, 0] = (len(out), 0, 0)
        put_rgb(root / "raw" / date / drive / cam / "data" / f"{frame}.png", rgb)
        raw = np.zeros((h, w), np.uint16)
        raw[200:, ::3] = (RNG.integers(256, 80 * 256, (h - 200, (w + 2) // 3))).astype(np.uint16)
        if frame != "0000000070":
            put_u16(root / "gt" / drive / "proj_depth" / "groundtruth" / cam / f"{frame}.png", raw)
        out[(cam, frame)] = (rgb, raw)
    lines = [
        f"{date}/{drive}/image_02/data/0000000069.png {drive}/proj_depth/groundtruth/image_02/0000000069.png 721.5377",
        f"{date}/{drive}/image_02/data/0000000070.png None 721.5377",
        f"/{date}/{drive}/image_03/data/0000000069.png "
        f"/{drive}/proj_depth/groundtruth/image_03/0000000069.png 721.5377",
    ]
    (root / "eigen_test_files_with_gt.txt").write_text("\n".join(lines) + "\n")
    return out


def test_kitti_depth_calibration_and_none_lines(tmp_path):
    written = make_kitti(tmp_path)
    ds = load_dataset("kitti", str(tmp_path), split="test", data_path="raw", gt_path="gt")
    assert len(ds) == 2 and ds.num_without_depth == 1
    s = ds[0]
    validate_sample(s)
    rgb, raw = written[("image_02", "0000000069")]
    check_image(s, rgb)
    check_depth(s, raw, 256)
    np.testing.assert_allclose(s["K"].numpy(), P2[:, :3], rtol=1e-6)
    assert s["meta"]["K_source"] == "calib" and s["meta"]["has_depth"]
    assert (s["meta"]["min_depth"], s["meta"]["max_depth"]) == (1e-3, 80.0)
    s3 = ds[1]  # image_03 with leading slashes (BTS writes them, they are still relative)
    check_depth(s3, written[("image_03", "0000000069")][1], 256)
    np.testing.assert_allclose(s3["K"].numpy(), P3[:, :3], rtol=1e-6)
    assert ds.sequences() == ["2011_09_26_drive_0002_sync/image_02", "2011_09_26_drive_0002_sync/image_03"]

    kept = load_dataset("kitti", str(tmp_path), split="test", data_path="raw", gt_path="gt", require_depth=False)
    assert len(kept) == 3
    none = kept[1]
    assert not none["meta"]["has_depth"] and float(none["depth"].abs().sum()) == 0.0
    check_image(none, written[("image_02", "0000000070")][0])


def test_kitti_kb_crop(tmp_path):
    written = make_kitti(tmp_path)
    ds = load_dataset("kitti", str(tmp_path), split="test", data_path="raw", gt_path="gt", kb_crop=True)
    s = ds[0]
    rgb, raw = written[("image_02", "0000000069")]
    top, left = 375 - 352, (1242 - 1216) // 2
    assert s["image"].shape == (3, 352, 1216) and s["depth"].shape == (1, 352, 1216)
    check_image(s, rgb[top:, left:left + 1216])
    check_depth(s, raw[top:, left:left + 1216], 256)
    K = P2[:, :3].copy()
    K[0, 2] -= left
    K[1, 2] -= top
    np.testing.assert_allclose(s["K"].numpy(), K, rtol=1e-6)


def test_kitti_flat_split_focal_intrinsics_and_split_discovery(tmp_path):
    rgb = put_rgb(tmp_path / "img.png", rand_rgb(10, 16))
    raw = put_u16(tmp_path / "dep.png", rand_depth_raw(10, 16))
    split = tmp_path / "one.txt"
    split.write_text("img.png dep.png 700.5\n")
    for ds in (load_dataset("kitti", str(split)), load_dataset("kitti", str(tmp_path)),
               KittiDataset(tmp_path, split_file="one.txt")):
        s = ds[0]
        check_image(s, rgb)
        check_depth(s, raw, 256)
        np.testing.assert_allclose(s["K"].numpy(), [[700.5, 0, 7.5], [0, 700.5, 4.5], [0, 0, 1]])
        assert s["meta"]["K_source"] == "focal"
    (tmp_path / "two.txt").write_text("img.png dep.png\n")
    with pytest.raises(DataError, match="several split files"):
        load_dataset("kitti", str(tmp_path))
    s = load_dataset("kitti", str(tmp_path), split_file="two.txt")[0]
    assert "K" not in s and s["meta"]["K_source"] == "none"
    with pytest.raises(DataError, match="eigen_val_files_with_gt.txt"):
        load_dataset("kitti", str(tmp_path), split="val")
    (tmp_path / "bad.txt").write_text("img.png dep.png f=700\n")
    with pytest.raises(DataError, match=r"bad\.txt:1: focal"):
        load_dataset("kitti", str(tmp_path), split_file="bad.txt")
    with pytest.raises(DataError, match="KB crop"):
        load_dataset("kitti", str(tmp_path), split_file="one.txt", kb_crop=True)[0]


# ----------------------------------------------------------------------------------------- NYU
NYU_K = np.array([[518.8579, 0, 325.5825], [0, 519.4696, 253.7362], [0, 0, 1]])


def test_nyu_sync_layout_discovery_and_split_file(tmp_path):
    root = tmp_path / "sync"
    rgb1 = put_rgb(root / "kitchen_0028b" / "rgb_00045.jpg", rand_rgb(480, 640))
    raw1 = put_u16(root / "kitchen_0028b" / "sync_depth_00045.png", rand_depth_raw(480, 640, hi=10000))
    rgb2 = put_rgb(root / "bathroom" / "rgb_00002.jpg", rand_rgb(24, 32))
    raw2 = put_u16(root / "bathroom" / "sync_depth_00002.png", rand_depth_raw(24, 32, hi=10000))
    put_rgb(root / "bathroom" / "rgb_00003.jpg", rand_rgb(24, 32))  # no depth: not a pair
    ds = load_dataset("nyu", str(root))
    assert [it.name for it in ds.items] == ["bathroom/rgb_00002", "kitchen_0028b/rgb_00045"]
    s2, s1 = ds[0], ds[1]
    validate_sample(s1)
    check_image(s1, rgb1)
    check_depth(s1, raw1, 1000)
    np.testing.assert_allclose(s1["K"].numpy(), NYU_K, rtol=1e-6)
    check_depth(s2, raw2, 1000)
    assert "K" not in s2 and s2["meta"]["K_source"] == "none"  # not 640x480: the NYU K does not apply
    assert (s1["meta"]["min_depth"], s1["meta"]["max_depth"]) == (1e-3, 10.0)
    # BTS split file: leading slash, focal column
    (root / "nyudepthv2_train_files_with_gt.txt").write_text(
        "/kitchen_0028b/rgb_00045.jpg /kitchen_0028b/sync_depth_00045.png 518.8579\n")
    tr = load_dataset("nyu", str(root), split="train")
    assert len(tr) == 1 and tr.items[0].name == "kitchen_0028b/rgb_00045"
    check_depth(tr[0], raw1, 1000)
    # a split given as a folder (BTS's official_splits/test)
    put_rgb(root / "test" / "office" / "rgb_00001.jpg", rand_rgb(24, 32))
    put_u16(root / "test" / "office" / "sync_depth_00001.png", rand_depth_raw(24, 32))
    assert [it.name for it in load_dataset("nyu", str(root), split="test").items] == ["test/office/rgb_00001"]
    with pytest.raises(DataError, match="'val'"):
        load_dataset("nyu", str(root), split="val")


def write_labeled_mat(path: Path, images: np.ndarray, depths: np.ndarray, labels: np.ndarray,
                      instances: np.ndarray, names: list[str]) -> None:
    """A MATLAB v7.3 file as MATLAB writes it: 512-byte user block, column-major (reversed) axes."""
    import h5py

    with h5py.File(path, "w", userblock_size=512) as f:
        f["images"] = images.transpose(0, 3, 2, 1)  # [N,H,W,3] -> [N,3,W,H]
        f["depths"] = depths.transpose(0, 2, 1)  # [N,H,W] -> [N,W,H]
        f["labels"] = labels.transpose(0, 2, 1)
        f["instances"] = instances.transpose(0, 2, 1)
        refs = f.create_group("#refs#")
        names_ds = f.create_dataset("names", (1, len(names)), dtype=h5py.ref_dtype)
        for k, name in enumerate(names):
            refs[f"n{k}"] = np.array([[ord(c)] for c in name], dtype=np.uint16)
            names_ds[0, k] = refs[f"n{k}"].ref


def test_nyu_labeled_mat(tmp_path):
    scipy_io = pytest.importorskip("scipy.io")
    n, h, w = 4, 6, 8
    images = RNG.integers(0, 256, (n, h, w, 3), dtype=np.uint8)
    depths = RNG.uniform(0.5, 9.5, (n, h, w)).astype(np.float32)
    depths[1, 0, 0], depths[1, 0, 1] = np.nan, np.inf
    labels = np.zeros((n, h, w), np.uint16)
    instances = np.zeros((n, h, w), np.uint8)
    labels[2, 0:2, 0:2], instances[2, 0:2, 0:2] = 3, 1  # class 3, its instance 1
    labels[2, 3:5, 0:2], instances[2, 3:5, 0:2] = 3, 2  # class 3, instance 2: another object
    labels[2, 0:2, 5:8], instances[2, 0:2, 5:8] = 1, 1  # class 1, instance 1
    mat = tmp_path / "nyu_depth_v2_labeled.mat"
    write_labeled_mat(mat, images, depths, labels, instances, ["bed", "chair", "cup"])
    scipy_io.savemat(tmp_path / "splits.mat", {"trainNdxs": np.array([[1], [2], [4]]), "testNdxs": np.array([[3]])})

    ds = load_dataset("nyu", str(tmp_path))
    assert ds.layout == "mat" and len(ds) == 4
    for i in range(n):
        s = ds[i]
        validate_sample(s)
        check_image(s, images[i])
        expect = np.where(np.isfinite(depths[i]), depths[i], 0)
        np.testing.assert_array_equal(s["depth"][0].numpy(), expect)
    s = ds[2]
    # objects in sorted (label, instance) order: (1,1) -> 1, (3,1) -> 2, (3,2) -> 3
    ids = s["instances"].numpy()
    assert ids[0, 6] == 1 and ids[0, 0] == 2 and ids[3, 0] == 3 and ids[5, 7] == 0
    assert s["meta"]["instance_classes"] == {1: "bed", 2: "cup", 3: "cup"}
    assert "K" not in s and s["meta"]["K_source"] == "none"  # 8x6 frames: the 640x480 K does not apply

    test = load_dataset("nyu", str(mat), split="test")
    assert test.items == [2] and test[0]["meta"]["name"] == "labeled_00002"
    assert load_dataset("nyu", str(tmp_path), split="train").items == [0, 1, 3]
    assert load_dataset("nyu", str(tmp_path), indices=[3, 0]).items == [3, 0]
    with pytest.raises(ValueError, match="indices"):
        load_dataset("nyu", str(tmp_path), indices=[4])
    # a spawned DataLoader worker gets a pickled copy: the open HDF5 handle is dropped and reopened
    copy = pickle.loads(pickle.dumps(test))
    assert copy.mat._file is None and torch.equal(copy[0]["image"], ds[2]["image"])


def test_nyu_mat_shape_errors(tmp_path):
    import h5py

    bad = tmp_path / "nyu_depth_v2_labeled.mat"
    with h5py.File(bad, "w") as f:
        f["images"] = np.zeros((2, 3, 8, 6), np.uint8)
        f["depths"] = np.zeros((2, 6, 8), np.float32)  # H and W not transposed like images
    with pytest.raises(DataError, match=r"nyu_depth_v2_labeled\.mat.*'depths' shape"):
        load_dataset("nyu", str(tmp_path))


# ----------------------------------------------------------------------------------------- DIML
def test_diml_layout_splits_and_scale(tmp_path):
    written = {}
    for split, scene, stem in (("train", "16. Billiard Hall", "in_b_00_01"), ("train", "office", "in_o_01_07"),
                               ("test", "kitchen", "in_k_02_03")):
        base = tmp_path / split / "HR" / scene
        rgb = put_rgb(base / "color" / f"{stem}_c.png", rand_rgb(9, 16))
        raw = put_u16(base / "depth_filled" / f"{stem}_depth_filled.png", rand_depth_raw(9, 16, hi=10000))
        written[f"{split}/{scene}/{stem}"] = (rgb, raw)
    ds = load_dataset("diml", str(tmp_path))
    assert [it.name for it in ds.items] == [
        "train/16. Billiard Hall/in_b_00_01", "train/office/in_o_01_07", "test/kitchen/in_k_02_03"]
    for i, item in enumerate(ds.items):
        s = ds[i]
        validate_sample(s)
        check_image(s, written[item.name][0])
        check_depth(s, written[item.name][1], 1000)
        assert (s["meta"]["min_depth"], s["meta"]["max_depth"]) == (1e-3, 10.0)
    test = load_dataset("diml", str(tmp_path), split="test")
    assert [it.name for it in test.items] == ["test/kitchen/in_k_02_03"]
    assert test[0]["meta"]["scene"] == "kitchen"
    check_depth(load_dataset("diml", str(tmp_path), split="test", depth_scale=256)[0],
                written["test/kitchen/in_k_02_03"][1], 256)
    hr = load_dataset("diml", str(tmp_path / "train" / "HR"))  # root = one resolution folder
    assert [it.name for it in hr.items] == ["16. Billiard Hall/in_b_00_01", "office/in_o_01_07"]
    with pytest.raises(DataError, match="LR"):
        load_dataset("diml", str(tmp_path), split="test", resolution="LR")
    depth = tmp_path / "test" / "HR" / "kitchen" / "depth_filled" / "in_k_02_03_depth_filled.png"
    depth.unlink()
    with pytest.raises(DataError, match="in_k_02_03_depth_filled.png"):
        test[0]


# ----------------------------------------------------------------------------------------- TUM
def reference_associate(first: dict, second: dict, offset: float, max_difference: float) -> list:
    """TUM's associate.py, verbatim in logic: all pairs, sorted, greedy."""
    first_keys, second_keys = list(first), list(second)
    potential = [(abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys
                 if abs(a - (b + offset)) < max_difference]
    potential.sort()
    matches = []
    for _, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_associate_matches_tums_associate_py(seed):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, 3, 90)).round(6)
    b = np.sort(rng.uniform(0, 3, 80)).round(6)
    ref = reference_associate({t: None for t in a}, {t: None for t in b}, 0.0, 0.02)
    got = [(a[i], b[j]) for i, j in associate(a, b, 0.02)]
    assert got == ref and len(got) > 10


def test_quaternion_to_rotation_against_scipy():
    rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    for q in RNG.normal(size=(5, 4)):
        np.testing.assert_allclose(quaternion_to_rotation(q), rotation.from_quat(q).as_matrix(), atol=1e-12)
    s = np.sqrt(0.5)
    np.testing.assert_allclose(quaternion_to_rotation([0, 0, s, s]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def make_tum(seq: Path) -> dict:
    """A TUM sequence: comments, unequal rgb/depth timestamps, a depth frame too far for its image."""
    rgb_t = ["1.000000", "1.033000", "1.066000", "1.100000", "1.500000"]
    dep_t = ["1.010000", "1.028000", "1.045000", "1.079000", "1.130000", "1.560000"]
    written = {}
    for t in rgb_t:
        written[("rgb", t)] = put_rgb(seq / "rgb" / f"{t}.png", rand_rgb(6, 8))
    for t in dep_t:
        written[("depth", t)] = put_u16(seq / "depth" / f"{t}.png", rand_depth_raw(6, 8))
    header = "# color images\n# file: 'rgbd_dataset_freiburg2_xyz.bag'\n# timestamp filename\n"
    (seq / "rgb.txt").write_text(header + "".join(f"{t} rgb/{t}.png\n" for t in rgb_t))
    (seq / "depth.txt").write_text(header.replace("color images", "depth maps")
                                   + "".join(f"{t} depth/{t}.png\n" for t in dep_t))
    # ground truth: 100 Hz from 0.99 to 1.08 s, rotating about z at 10 degrees per 0.01 s, moving along x
    lines = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    for k in range(10):
        t, angle = 0.99 + 0.01 * k, np.deg2rad(10 * k)
        lines.append(f"{t:.4f} {k * 0.1:.4f} 0.5 1.0 0 0 {np.sin(angle / 2):.12f} {np.cos(angle / 2):.12f}")
    (seq / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    return written


def rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_tum_association_depth_intrinsics_and_poses(tmp_path):
    seq = tmp_path / "rgbd_dataset_freiburg2_xyz"
    written = make_tum(seq)
    ds = load_dataset("tum", str(seq), undistort=False)  # the raw pixels (undistortion: tests/test_undistort.py)
    # greedy closest pairs < 0.02 s: 1.033-1.028 (0.005), 1.000-1.010 (0.010), then 1.033-1.045 (0.012) is
    # refused (1.033 is used), 1.066-1.079 (0.013); 1.100 (1.130 is 0.03 away) and 1.500 stay unpaired
    pairs = [(it.rgb_time, it.depth_time) for it in ds.items]
    assert pairs == [("1.000000", "1.010000"), ("1.033000", "1.028000"), ("1.066000", "1.079000")]
    for i, (t_rgb, t_dep) in enumerate(pairs):
        s = ds[i]
        validate_sample(s)
        check_image(s, written[("rgb", t_rgb)])
        check_depth(s, written[("depth", t_dep)], 5000)
        np.testing.assert_allclose(s["K"].numpy(), [[520.9, 0, 325.1], [0, 521.0, 249.7], [0, 0, 1]], rtol=1e-6)
        m = s["meta"]
        assert m["camera"] == "fr2" and m["distortion"] == [0.2312, -0.7849, -0.0033, -0.0001, 0.9172]
        assert m["frame"] == i and m["name"] == f"{seq.name}/{t_rgb}" and m["timestamp"] == float(t_rgb)
        assert (m["min_depth"], m["max_depth"]) == (1e-3, 10.0)
    # t = 1.000: exactly on a ground-truth sample (k = 1): 10 degrees, x = 0.1
    p0 = ds[0]["pose"].double().numpy()
    np.testing.assert_allclose(p0[:3, :3], rot_z(10), atol=1e-6)
    np.testing.assert_allclose(p0[:3, 3], [0.1, 0.5, 1.0], atol=1e-6)
    # t = 1.033: between 1.03 (40 deg, x .4) and 1.04 (50 deg, x .5), u = 0.3 -> 43 deg, x = 0.43
    p1 = ds[1]["pose"].double().numpy()
    np.testing.assert_allclose(p1[:3, :3], rot_z(43), atol=1e-6)
    np.testing.assert_allclose(p1[:3, 3], [0.43, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(p1[3], [0, 0, 0, 1])
    assert ds[1]["meta"]["pose_source"] == "interpolated"
    near = load_dataset("tum", str(seq), pose="nearest")
    np.testing.assert_allclose(near[1]["pose"].double().numpy()[:3, :3], rot_z(40), atol=1e-6)
    assert near[1]["meta"]["pose_source"] == "nearest"
    # with a 0.05 s tolerance 1.100 pairs with 1.130, but the ground truth ends at 1.08: no pose within 0.015 s
    wide = load_dataset("tum", str(seq), tolerance=0.05, pose_tolerance=0.015)
    last = wide[len(wide) - 1]
    assert last["meta"]["timestamp"] == 1.1 and "pose" not in last and not last["meta"]["has_pose"]
    assert len(wide) == 4 and wide.num_without_pose == 1
    strict = load_dataset("tum", str(seq), tolerance=0.05, pose_tolerance=0.015, require_pose=True)
    assert len(strict) == len(wide) - wide.num_without_pose
    assert ds.sequences() == [seq.name] and ds.frames_of(seq.name) == [0, 1, 2]


def test_tum_camera_option_folder_of_sequences_and_errors(tmp_path):
    make_tum(tmp_path / "rgbd_dataset_freiburg2_xyz")
    make_tum(tmp_path / "my_fr3_office")
    both = load_dataset("tum", str(tmp_path))
    assert both.sequences() == ["my_fr3_office", "rgbd_dataset_freiburg2_xyz"] and len(both) == 6
    fr3 = load_dataset("tum", str(tmp_path), split="my_fr3_office")
    assert fr3[0]["meta"]["camera"] == "fr3" and fr3[0]["meta"]["distortion"] == [0.0] * 5
    forced = load_dataset("tum", str(tmp_path), split="my_fr3_office", camera="freiburg1")
    np.testing.assert_allclose(forced[0]["K"].numpy()[0], [517.306, 0, 318.643], rtol=1e-6)
    with pytest.raises(ValueError, match="camera"):
        load_dataset("tum", str(tmp_path), camera="kinect")
    with pytest.raises(DataError, match="nope"):
        load_dataset("tum", str(tmp_path), split="nope")
    seq = tmp_path / "my_fr3_office"
    put_u16(seq / "depth" / "1.010000.png", rand_depth_raw(6, 9))
    with pytest.raises(DataError, match=r"1\.010000\.png.*9x6"):
        fr3[0]
    (seq / "groundtruth.txt").write_text("1.0 0 0 0 0 0 0\n")
    with pytest.raises(DataError, match=r"groundtruth\.txt:1: expected 8 fields"):
        load_dataset("tum", str(seq))


def test_pose_table_slerp_halfway():
    s = np.sqrt(0.5)
    table = PoseTable(np.array([0.0, 1.0]), np.array([[0, 0, 0], [2, 0, 0]]), np.array([[0, 0, 0, 1], [0, 0, s, s]]))
    T, how = table.pose_at(0.5, tolerance=1.0)
    assert how == "interpolated"
    np.testing.assert_allclose(T[:3, :3], rot_z(45), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [1, 0, 0])
    assert table.pose_at(0.5, tolerance=0.4) == (None, "none")
    assert table.pose_at(1.3, tolerance=0.4)[1] == "nearest"


# ----------------------------------------------------------------------------------------- real data
@pytest.mark.real
def test_real_tum_fr1_desk(real_fixtures):
    seq = real_fixtures / "tum_fr1_desk"
    ds = load_dataset("tum", str(seq))
    assert len(ds) == 9
    listed = [line.split() for line in (seq / "associations.txt").read_text().splitlines() if line.strip()]
    assert [(it.rgb_time, it.depth_time) for it in ds.items] == [(f[0], f[2]) for f in listed]
    for i in (0, 4, 8):
        s = ds[i]
        validate_sample(s)
        assert s["meta"]["camera"] == "fr1" and s["meta"]["has_pose"]
        valid = s["depth"][s["depth"] > 0]
        assert valid.numel() > 0.5 * s["depth"].numel()
        assert 0.4 < float(valid.min()) and float(valid.max()) < 5.0
        R = s["pose"].double()[:3, :3]
        torch.testing.assert_close(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5, rtol=0)
        assert abs(float(torch.linalg.det(R)) - 1) < 1e-5
    batch = next(iter(DataLoader(ds, batch_size=3)))
    assert batch["pose"].shape == (3, 4, 4)


@pytest.mark.real
def test_real_kitti_frame(real_fixtures, tmp_path):
    kitti = real_fixtures / "kitti"
    split = tmp_path / "eigen_test_files_with_gt.txt"
    split.write_text(f"{kitti / 'rgb_0000000005.png'} {kitti / 'depth_0000000005.png'} 707.0493\n")
    s = load_dataset("kitti", str(tmp_path), split="test")[0]
    validate_sample(s)
    assert s["image"].shape == (3, 375, 1242)
    valid = s["depth"] > 0
    assert 0.15 < float(valid.float().mean()) < 0.25
    d = s["depth"][valid]
    # the annotated ground truth is not capped: a few far points (max 84.9 m) lie beyond the 80 m that
    # the evaluation protocol keeps; the reader passes them through unchanged
    assert float(torch.quantile(d, 0.99)) < 80.0 and float(d.max()) < 90.0 and float(d.min()) > 1.0
    assert s["meta"]["max_depth"] == 80.0
    assert s["meta"]["K_source"] == "focal" and float(s["K"][0, 0]) == pytest.approx(707.0493)
    cropped = load_dataset("kitti", str(tmp_path), split="test", kb_crop=True)[0]
    assert cropped["depth"].shape == (1, 352, 1216)


@pytest.mark.real
def test_real_nyu_frame(real_fixtures):
    ds = load_dataset("nyu", str(real_fixtures / "nyu"))
    assert len(ds) == 1
    s = ds[0]
    validate_sample(s)
    assert s["image"].shape == (3, 480, 640)
    valid = s["depth"][s["depth"] > 0]
    assert 0.5 < valid.numel() / s["depth"].numel() < 0.95  # raw projected depth has holes
    assert 0.3 < float(valid.min()) and float(valid.max()) < 10.0
    np.testing.assert_allclose(s["K"].numpy(), NYU_K, rtol=1e-6)
