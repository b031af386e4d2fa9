"""The synthetic RGB-D renderer: exact geometry, consistency of depth/K/poses across frames, determinism, the
folder layout, and the ``rtdepth synth`` command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rtdepth.data.io import read_depth_png, read_rgb, read_uint16_png
from rtdepth.data.synthetic import (
    CLASSES,
    INDOOR_OBJECTS,
    OUTDOOR_OBJECTS,
    STUFF,
    SequenceRenderer,
    make_scene,
    render_dataset,
    render_sequence,
    split_sequences,
)
from rtdepth.data.synthetic.camera import intrinsics, look_rotation, pose_matrix
from rtdepth.data.synthetic.geometry import (
    PrimitiveSet,
    box,
    concat_ranges,
    intersect_box,
    intersect_cylinder,
    intersect_sphere,
    sphere,
)
from rtdepth.data.synthetic.render import Renderer
from rtdepth.data.synthetic.scenes import CAMERA_CLEARANCE, Ground, PointLight, Room, Scene, SunLight
from rtdepth.data.synthetic.textures import SOLID, Material, MaterialTable, noise

SIZE = (192, 256)
FRAMES = 4


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> dict[str, Path]:
    """One sequence of FRAMES frames per scene kind, rendered once for the module."""
    base = tmp_path_factory.mktemp("synth")
    return {
        kind: render_dataset(base / kind, scene=kind, sequences=1, frames=FRAMES, size=SIZE, seed=0, progress=False)
        for kind in ("indoor", "outdoor")
    }


def _read_frame(root: Path, name: str):
    info = json.loads((root / "dataset.json").read_text())
    meta = json.loads((root / "meta" / f"{name}.json").read_text())
    depth = read_depth_png(root / "depth" / f"{name}.png", info["depth_scale"]).astype(np.float64)
    return depth, np.array(meta["K"]), np.array(meta["pose"]), meta


# ------------------------------------------------------------------------------------------------ geometry
def _walk_inside(o, d, t_max, inside) -> np.ndarray:
    """Independent check by sampling: the first sample parameter along each ray that is inside the shape."""
    ts = np.linspace(1e-4, t_max, 4001)
    pts = o[:, :, None] + d[:, :, None] * ts[None, None, :]  # (3, n, k)
    ins = inside(pts)
    first = np.where(ins.any(axis=1), ts[np.argmax(ins, axis=1)], np.inf)
    return first


@pytest.mark.parametrize(
    "kernel,inside",
    [
        (intersect_box, lambda p: np.abs(p).max(axis=0) <= 1.0),
        (intersect_sphere, lambda p: (p * p).sum(axis=0) <= 1.0),
        (intersect_cylinder, lambda p: (p[0] ** 2 + p[1] ** 2 <= 1.0) & (np.abs(p[2]) <= 1.0)),
    ],
    ids=["box", "sphere", "cylinder"],
)
def test_kernels_agree_with_ray_sampling(kernel, inside):
    rng = np.random.default_rng(0)
    n = 400
    o = rng.uniform(-4, 4, (3, n))
    o[:, np.abs(o).max(axis=0) < 1.5] *= 3.0  # start outside every unit shape
    target = rng.uniform(-1.2, 1.2, (3, n))  # aim near the shape: about half the rays hit
    d = target - o
    t = kernel(o, d, 1e-6)
    step = 2.0 / 4000
    first = _walk_inside(o, d, 2.0, inside)
    found = np.isfinite(first)
    hit = np.isfinite(t) & (t < 2.0 - step)
    assert 0.2 < hit.mean() < 0.95
    assert not (found & ~np.isfinite(t)).any()  # a sample inside the shape: the kernel must report a hit
    assert (hit & ~found).mean() < 0.02  # only grazing chords shorter than a step slip between the samples
    both = hit & found
    assert np.all(first[both] >= t[both] - 1e-9) and np.all(first[both] - t[both] <= step + 1e-9)
    # the hit point lies on the surface
    h = o[:, hit] + t[hit] * d[:, hit]
    if kernel is intersect_box:
        assert np.allclose(np.abs(h).max(axis=0), 1.0)
    elif kernel is intersect_sphere:
        assert np.allclose((h * h).sum(axis=0), 1.0)
    else:
        on_side = np.isclose(h[0] ** 2 + h[1] ** 2, 1.0) & (np.abs(h[2]) <= 1 + 1e-9)
        on_cap = np.isclose(np.abs(h[2]), 1.0) & (h[0] ** 2 + h[1] ** 2 <= 1 + 1e-9)
        assert np.all(on_side | on_cap)


def test_kernel_returns_exit_from_inside_and_respects_tmin():
    o = np.zeros((3, 1))
    d = np.array([[2.0], [0.0], [0.0]])
    assert intersect_box(o, d, 1e-6)[0] == pytest.approx(0.5)  # from the centre, exits at x = 1
    assert intersect_sphere(o, d, 1e-6)[0] == pytest.approx(0.5)
    o2 = np.array([[-3.0], [0.0], [0.0]])
    assert intersect_sphere(o2, d, 1e-6)[0] == pytest.approx(1.0)  # enters at x = -1
    assert intersect_sphere(o2, d, 1.5)[0] == pytest.approx(2.0)  # tmin beyond the entry: the exit


def test_concat_ranges_matches_loop():
    starts, lengths = np.array([5, 0, 10, 3]), np.array([3, 0, 2, 1])
    expected = np.concatenate([np.arange(s, s + n) for s, n in zip(starts, lengths)])
    assert np.array_equal(concat_ranges(starts, lengths), expected)
    assert concat_ranges(np.array([1]), np.array([0])).size == 0


def test_noise_is_tileable_and_in_range():
    x = np.linspace(0, 50, 200, dtype=np.float32)
    y = np.linspace(3, 70, 200, dtype=np.float32)
    assert np.allclose(noise(x, y), noise(x + 256, y - 512), atol=1e-5)
    n = noise(np.random.default_rng(1).uniform(0, 256, 5000), np.random.default_rng(2).uniform(0, 256, 5000))
    assert n.min() >= 0 and n.max() <= 1 and n.std() > 0.1


# ------------------------------------------------------------------------------------------------ hand-made scenes
def _grey(b=0.5):
    return MaterialTable([Material(SOLID, (b, b, b), grain=0.0)])


def _room_scene(prims, light_pos=(3.0, 2.0, 2.9)) -> Scene:
    room = Room(np.zeros(3), np.array([6.0, 4.0, 3.0]), np.arange(1, 7, dtype=np.int32), np.zeros(6, dtype=np.int32))
    classes = {1: "wall", 2: "wall", 3: "wall", 4: "wall", 5: "floor", 6: "ceiling", 7: "sphere", 8: "box"}
    return Scene("indoor", PrimitiveSet(prims), _grey(), classes, room,
                 PointLight(np.array(light_pos), 1.0, 0.3, 4.0), None, 0.8, 0.1, 10.0)


def test_depth_is_z_depth_and_exact_for_a_wall_and_a_sphere():
    H, W = 48, 64
    K = intrinsics((H, W), 0.8)
    scene = _room_scene([sphere((4.0, 2.0, 1.5), 0.5, material=0, instance=7)])
    pose = pose_matrix(look_rotation(0.0, 0.0), np.array([1.0, 2.0, 1.5]))  # looking along +x from x = 1
    out = Renderer(scene, K, (H, W)).render(pose)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    xn, yn = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    # the sphere (centre on the optical axis at z = 3): t = (3 − sqrt(9 − |d|²(9 − r²))) / |d|²
    dd = xn**2 + yn**2 + 1
    disc = 9 - dd * (9 - 0.25)
    on_sphere = disc > 1e-6
    t_sphere = (3 - np.sqrt(np.where(on_sphere, disc, 0))) / dd
    assert on_sphere.sum() > 100
    assert np.allclose(out.depth[on_sphere], t_sphere[on_sphere], rtol=1e-6)
    assert (out.instances[on_sphere] == 7).all()
    # the far wall x = 6 is fronto-parallel: z-depth 5 everywhere on it (a ray distance would grow outwards)
    on_wall = ~on_sphere & (np.abs(xn * 5) < 2 - 1e-6) & (np.abs(yn * 5) < 1.5 - 1e-6)
    assert on_wall.sum() > 500
    assert np.allclose(out.depth[on_wall], 5.0, rtol=1e-7)
    assert (out.instances[on_wall] == 2).all()  # face +x
    assert out.depth.min() > 0 and out.depth.max() <= 10


def test_ground_depth_matches_the_pinhole_formula():
    H, W, h = 40, 60, 1.6
    K = intrinsics((H, W), 0.58)
    scene = Scene("outdoor", PrimitiveSet([]), _grey(), {1: "road"}, Ground(1, 0),
                  SunLight(np.array([0.0, 0.0, 1.0]), 1.0, 0.3), None, 0.58, 0.5, 80.0)
    out = Renderer(scene, K, (H, W)).render(pose_matrix(look_rotation(0.3, 0.0), np.array([5.0, -2.0, h])))
    v = np.arange(H)
    below = v > K[1, 2]
    z = h * K[1, 1] / (v - K[1, 2])
    expected = np.where(below[:, None] & (z[:, None] <= 80) & (z[:, None] >= 0.5), z[:, None], 0.0) * np.ones((1, W))
    assert np.allclose(out.depth, expected, rtol=1e-6)
    assert (out.instances[~below] == 0).all() and (out.instances[below] == 1).all()  # sky = background


def test_cast_shadow_has_exactly_the_ambient_shade():
    # a plate floating at z = 1 under the light at (3, 2, 2.9); the camera between plate and floor, looking down
    plate = box((3.0, 2.0, 1.0), (0.6, 0.6, 0.02), material=0, instance=8)
    scene = _room_scene([plate])
    H, W = 32, 32
    K = intrinsics((H, W), 0.5)
    pose = pose_matrix(look_rotation(0.0, -np.radians(89.0)), np.array([3.0, 2.0, 0.6]))
    r = Renderer(scene, K, (H, W))
    out = r.render(pose)
    centre = out.rgb[H // 2, W // 2].astype(int)
    # floor under the plate: albedo 0.5 · ambient 0.3, no direct light
    assert np.all(np.abs(centre - round(255 * 0.5 * 0.3)) <= 1)
    # a lit floor point: albedo · (ambient + I n·l / (1 + (r / falloff)²)), here near (1, 1), clear of the plate
    lit = pose_matrix(look_rotation(0.0, -np.radians(89.0)), np.array([1.0, 1.0, 0.6]))
    out2 = r.render(lit)
    z = out2.depth[H // 2, W // 2]
    assert 0.55 < z < 0.65  # the floor, straight below (pitch −89°)
    ray = lit[:3, :3] @ np.linalg.inv(K) @ np.array([W // 2, H // 2, 1.0])
    p = lit[:3, 3] + z * ray
    lv = np.array([3.0, 2.0, 2.9]) - p
    dist = np.linalg.norm(lv)
    expected = 0.5 * (0.3 + 1.0 * (lv[2] / dist) / (1 + (dist / 4.0) ** 2))
    assert np.all(np.abs(out2.rgb[H // 2, W // 2].astype(int) - round(255 * expected)) <= 1)
    # the direct test: points under the plate are occluded, points off to the side are not
    o = pose[:3, 3]
    pts = np.array([[3.0, 2.0, 0.0], [3.3, 1.8, 0.0], [0.5, 0.5, 0.0], [5.5, 3.5, 0.0]]).T - o[:, None]
    assert r._occluded(pts, o, np.full(4, -1)).tolist() == [True, True, False, False]
    sun = Scene("indoor", scene.prims, scene.materials, scene.instance_classes, scene.background,
                SunLight(np.array([0.0, 0.0, 1.0]), 1.0, 0.3), None, 0.5, 0.1, 10.0)
    assert Renderer(sun, K, (H, W))._occluded(pts, o, np.full(4, -1)).tolist() == [True, True, False, False]


def test_textures_move_with_the_geometry():
    """A checker-and-noise wall seen fronto-parallel at 5 m; the camera slides sideways by exactly 10 pixels'
    worth at that depth, so the wall's image must shift by exactly 10 columns (shading is view-independent)."""
    from rtdepth.data.synthetic.textures import CHECKER

    H, W = 40, 64
    K = intrinsics((H, W), 0.8)
    scene = _room_scene([])
    scene.materials = MaterialTable([Material(CHECKER, (0.9, 0.8, 0.7), (0.1, 0.2, 0.3), scale=0.3, grain=0.3)])
    r = Renderer(scene, K, (H, W))
    shift = 10 * 5.0 / K[0, 0]  # metres that move a point at 5 m by 10 pixels
    a = r.render(pose_matrix(look_rotation(0.0, 0.0), np.array([1.0, 2.5, 1.5])))
    b = r.render(pose_matrix(look_rotation(0.0, 0.0), np.array([1.0, 2.5 - shift, 1.5])))  # image right = −y
    wall = (a.depth[:, 10:] == 5.0) & (b.depth[:, :-10] == 5.0)
    assert wall.sum() > 800
    diff = np.abs(a.rgb[:, 10:].astype(int) - b.rgb[:, :-10].astype(int)).max(axis=2)
    assert (diff[wall] <= 1).mean() > 0.99
    # while the image itself did change (the texture is not constant)
    assert (np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max(axis=2)[a.depth == 5.0] > 20).mean() > 0.2


# ------------------------------------------------------------------------------------------------ consistency
@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_depth_reprojects_onto_the_next_frame(datasets, kind):
    """Back-project frame t's written depth with K, move it by inv(pose_{t+1}) @ pose_t, project it, and
    compare its z with frame t+1's depth at the nearest pixel where visible.

    On grazing surfaces (the road a few metres ahead) depth changes by several per cent per pixel, so a point
    "agrees" when its error is within 0.5 % plus 1.5× the first-order change of frame t+1's depth over the
    rounding offset to the nearest pixel (central differences); the median is taken without that allowance."""
    root = datasets[kind]
    H, W = SIZE
    med, agree, covisible = [], [], []
    for t in range(FRAMES - 1):
        d0, K, T0, _ = _read_frame(root, f"{kind}_s000_f{t:04d}")
        d1, K1, T1, _ = _read_frame(root, f"{kind}_s000_f{t + 1:04d}")
        assert np.allclose(K, K1)
        v, u = np.nonzero(d0 > 0)
        z = d0[v, u]
        X = np.linalg.inv(K) @ np.stack([u * z, v * z, z])
        X1 = (np.linalg.inv(T1) @ T0 @ np.vstack([X, np.ones_like(z)]))[:3]
        uv = K @ X1
        uf, vf = uv[0] / uv[2], uv[1] / uv[2]
        u1, v1 = np.rint(uf).astype(int), np.rint(vf).astype(int)
        inb = (X1[2] > 0) & (u1 >= 1) & (u1 < W - 1) & (v1 >= 1) & (v1 < H - 1)
        uf, vf, u1, v1, zp = uf[inb], vf[inb], u1[inb], v1[inb], X1[2, inb]
        z1 = d1[v1, u1]
        ok = z1 > 0
        rel = (zp[ok] - z1[ok]) / z1[ok]
        vis = rel < 0.03  # beyond: hidden behind something nearer in frame t+1
        gu = (d1[v1, u1 + 1] - d1[v1, u1 - 1])[ok] / 2
        gv = (d1[v1 + 1, u1] - d1[v1 - 1, u1])[ok] / 2
        first_order = np.abs(gu * (uf - u1)[ok] + gv * (vf - v1)[ok]) / z1[ok]
        covisible.append(vis.mean())
        med.append(np.median(np.abs(rel[vis])))
        agree.append((np.abs(rel[vis]) <= 0.005 + 1.5 * first_order[vis]).mean())
    assert max(med) < 0.005, med
    assert min(agree) > 0.97, agree
    assert min(covisible) > 0.8, covisible


def test_colour_of_a_surface_point_is_the_same_in_the_next_frame(datasets):
    """Textures live on the surfaces (and shading is view-independent): co-visible points keep their colour."""
    root = datasets["indoor"]
    d0, K, T0, _ = _read_frame(root, "indoor_s000_f0001")
    d1, _, T1, _ = _read_frame(root, "indoor_s000_f0002")
    c0 = read_rgb(root / "rgb" / "indoor_s000_f0001.png").astype(int)
    c1 = read_rgb(root / "rgb" / "indoor_s000_f0002.png").astype(int)
    v, u = np.nonzero(d0 > 0)
    z = d0[v, u]
    X1 = (np.linalg.inv(T1) @ T0 @ np.vstack([np.linalg.inv(K) @ np.stack([u * z, v * z, z]), np.ones_like(z)]))[:3]
    uv = K @ X1
    u1, v1 = np.rint(uv[0] / uv[2]).astype(int), np.rint(uv[1] / uv[2]).astype(int)
    ok = (u1 >= 0) & (u1 < SIZE[1]) & (v1 >= 0) & (v1 < SIZE[0])
    ok[ok] &= np.abs(d1[v1[ok], u1[ok]] - X1[2, ok]) < 0.005 * X1[2, ok]
    diff = np.abs(c0[v[ok], u[ok]] - c1[v1[ok], u1[ok]]).max(axis=1)
    assert ok.sum() > 10000
    assert np.median(diff) <= 3
    # and the surfaces are textured, not flat: the floor varies in colour over the image
    inst = read_uint16_png(root / "instances" / "indoor_s000_f0001.png")
    meta = json.loads((root / "meta" / "indoor_s000_f0001.json").read_text())
    floor = [int(k) for k, c in meta["instances"].items() if c == "floor"]
    if floor:
        assert c0[inst == floor[0]].std(axis=0).max() > 5


# ------------------------------------------------------------------------------------------------ the dataset
@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_layout_meta_and_instances(datasets, kind):
    root = datasets[kind]
    info = json.loads((root / "dataset.json").read_text())
    assert info["classes"] == list(CLASSES) and info["classes"][0] == "background"
    assert set(info["stuff"]) == set(STUFF) <= set(CLASSES)
    assert info["depth_scale"] == {"indoor": 1000.0, "outdoor": 256.0}[kind]
    assert (info["min_depth"], info["max_depth"]) == {"indoor": (0.1, 10.0), "outdoor": (0.5, 80.0)}[kind]
    names = (root / "train.txt").read_text().split()
    assert names == [f"{kind}_s000_f{i:04d}" for i in range(FRAMES)]
    assert not (root / "val.txt").exists() and not (root / "test.txt").exists()
    for name in names:
        rgb = read_rgb(root / "rgb" / f"{name}.png")
        inst = read_uint16_png(root / "instances" / f"{name}.png")
        depth, K, pose, meta = _read_frame(root, name)
        assert rgb.shape == SIZE + (3,) and inst.shape == SIZE and depth.shape == SIZE
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3)) and np.isclose(np.linalg.det(pose[:3, :3]), 1)
        assert np.allclose(pose[3], [0, 0, 0, 1])
        assert meta["sequence"] == 0 and meta["frame"] == int(name[-4:])
        ids = set(np.unique(inst).tolist()) - {0}
        assert {int(k) for k in meta["instances"]} == ids
        assert set(meta["instances"].values()) <= set(CLASSES[1:])
        objects = INDOOR_OBJECTS if kind == "indoor" else OUTDOOR_OBJECTS
        assert set(meta["instances"].values()) - set(objects) <= set(STUFF)
        if kind == "indoor":  # closed room: every pixel valid, within 0.3–10 m
            assert (inst > 0).all() and depth.min() >= 0.3 and depth.max() <= 10.0
        else:  # sky is background with depth 0; valid depth within 0.5–80 m
            sky = inst == 0
            assert sky.any() and (depth[sky] == 0).all()
            assert depth[depth > 0].min() >= 0.5 and depth.max() <= 80.0 and (depth > 0).mean() > 0.5


@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_scene_content_respects_the_depth_range(kind):
    """Rendered without the range mask, every surface lies within 0.3–10 m indoors and beyond 0.5 m outdoors
    (so the written 0 means sky or farther than max_depth, never clipped near geometry)."""
    import dataclasses

    for seed in range(3):
        seq = SequenceRenderer(kind, 60, (48, 64), seed)
        raw = Renderer(dataclasses.replace(seq.scene, min_depth=0.0, max_depth=np.inf), seq.K, seq.size)
        for i in (0, 20, 40, 59):
            out = raw.render(seq.pose(i))
            d = out.depth[out.instances > 0]
            if kind == "indoor":
                assert d.min() >= 0.3 and d.max() <= 10.0 and (out.instances > 0).all()
            else:
                assert d.min() >= 0.5
                masked = seq.renderer.render(seq.pose(i))
                far = (masked.instances > 0) & (masked.depth == 0)
                assert np.all(out.depth[far] > 80.0)  # invalid pixels that show a surface: beyond 80 m


def test_look_rotation_is_a_proper_rotation_and_refuses_straight_down():
    R = look_rotation(0.7, -0.3, 0.1)
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(np.cross(R[:, 0], R[:, 1]), R[:, 2])  # right × down = forward (OpenCV axes)
    assert R[2, 2] == pytest.approx(np.sin(-0.3))  # forward's z is sin(pitch)
    with pytest.raises(ValueError, match="pitch must lie strictly within"):
        look_rotation(0.0, -np.pi / 2)


def test_folder_reader_reads_the_rendered_dataset(datasets):
    from rtdepth.data import load_dataset, validate_sample

    root = datasets["outdoor"]
    ds = load_dataset("folder", str(root), split="train")
    assert len(ds) == FRAMES
    s = ds[1]
    validate_sample(s)
    depth, K, pose, _ = _read_frame(root, "outdoor_s000_f0001")
    assert np.allclose(s["depth"][0].numpy(), depth, atol=1e-6)
    assert np.allclose(s["K"].numpy(), K) and np.allclose(s["pose"].numpy(), pose, atol=1e-6)


@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_every_object_class_occurs_and_objects_have_their_own_ids(kind):
    objects = INDOOR_OBJECTS if kind == "indoor" else OUTDOOR_OBJECTS
    seen = set()
    for seed in range(4):
        scene = make_scene(kind, seed, 0, 20)
        classes = scene.instance_classes
        seen |= set(classes.values())
        bg = scene.background
        bg_ids = set(bg.face_instance.tolist()) if kind == "indoor" else {bg.instance}
        prim_ids = set(np.unique(scene.prims.instance).tolist())
        # every id is used, by the background or by primitives; the background is stuff only
        assert bg_ids | prim_ids == set(classes) and 0 not in prim_ids
        assert {classes[i] for i in bg_ids} <= set(STUFF)
        # each object is its own instance: ids are unique per object, and objects never carry stuff classes
        obj_ids = [i for i, c in classes.items() if c in objects]
        assert len(obj_ids) >= 10 and set(obj_ids) <= prim_ids
        assert all(c in objects or c in STUFF for c in classes.values())
    assert set(objects) <= seen and len(objects) >= 6


def test_same_arguments_give_identical_files_and_seeds_differ(tmp_path):
    kw = dict(scene="indoor", sequences=3, frames=2, size=(48, 64), progress=False)
    a = render_dataset(tmp_path / "a", seed=5, **kw)
    b = render_dataset(tmp_path / "b", seed=5, **kw)
    c = render_dataset(tmp_path / "c", seed=6, **kw)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 1 + 3 + 4 * 6  # dataset.json, 3 split files, 4 files per sample
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    for name in ("indoor_s000_f0000", "indoor_s001_f0000", "indoor_s002_f0000"):
        assert (a / "depth" / f"{name}.png").read_bytes() != (c / "depth" / f"{name}.png").read_bytes()
    # re-rendering into the same folder is allowed and leaves identical bytes
    before = {f: (a / f).read_bytes() for f in files}
    render_dataset(a, seed=5, **kw)
    assert all((a / f).read_bytes() == before[f] for f in files)
    # scenes are drawn per (seed, sequence): seed 5 sequence 1 is not seed 6 sequence 0
    assert not np.array_equal(make_scene("indoor", 5, 1, 2).background.hi, make_scene("indoor", 6, 0, 2).background.hi)


def test_resume_skips_finished_frames_and_completes_the_rest(tmp_path):
    kw = dict(scene="outdoor", sequences=1, frames=3, size=(32, 48), seed=1, progress=False)
    root = render_dataset(tmp_path / "r", **kw)
    full = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    for sub in ("rgb", "depth", "instances"):
        (root / sub / "outdoor_s000_f0002.png").unlink()
    (root / "meta" / "outdoor_s000_f0002.json").unlink()
    kept = root / "rgb" / "outdoor_s000_f0000.png"
    kept.write_bytes(b"sentinel")  # a finished frame is not rewritten when resuming
    render_dataset(root, resume=True, **kw)
    assert kept.read_bytes() == b"sentinel"
    for rel, data in full.items():
        if "f0002" in str(rel):
            assert (root / rel).read_bytes() == data


def test_refuses_a_folder_with_other_content(tmp_path):
    kw = dict(scene="indoor", sequences=1, frames=1, size=(24, 32), progress=False)
    render_dataset(tmp_path / "x", seed=0, **kw)
    with pytest.raises(FileExistsError, match=r"different synthetic dataset \(seed=0 \(asked 1\)\)"):
        render_dataset(tmp_path / "x", seed=1, **kw)
    (tmp_path / "y").mkdir()
    (tmp_path / "y" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty and holds no dataset.json"):
        render_dataset(tmp_path / "y", **kw)
    (tmp_path / "z").mkdir()
    (tmp_path / "z" / "dataset.json").write_text(json.dumps({"name": "nyu", "depth_scale": 1000}))
    with pytest.raises(FileExistsError, match="not rendered by `rtdepth synth`"):
        render_dataset(tmp_path / "z", **kw)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(size=(0, 64)), r"size \(height, width\) = \(0, 64\) must lie in \[8, 4096\]"),
        (dict(size="256x192"), "size must be \\(height, width\\) as two integers, got '256x192'"),
        (dict(size=(48.0, 64)), "size must be \\(height, width\\) as two integers"),
        (dict(scene="forest"), "scene must be one of \\('indoor', 'outdoor'\\), got 'forest'"),
        (dict(frames=0), "frames must be an integer >= 1, got 0"),
        (dict(sequences=-1), "sequences must be an integer >= 1, got -1"),
        (dict(seed=-3), "seed must be an integer >= 0, got -3"),
        (dict(split="holdout"), "split must be one of \\('train', 'val', 'test'\\) or None, got 'holdout'"),
    ],
)
def test_bad_arguments_are_named(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        render_dataset(tmp_path / "bad", progress=False, **kwargs)
    assert not (tmp_path / "bad").exists()


def test_splits():
    assert split_sequences(10) == {"train": list(range(8)), "val": [8], "test": [9]}
    assert split_sequences(30) == {"train": list(range(26)), "val": [26], "test": [27, 28, 29]}
    assert split_sequences(3) == {"train": [0], "val": [1], "test": [2]}
    assert split_sequences(2) == {"train": [0, 1]}
    assert split_sequences(4, "val") == {"val": [0, 1, 2, 3]}


def test_split_option_names_every_sample_in_one_file(tmp_path):
    root = render_dataset(tmp_path / "s", scene="indoor", sequences=3, frames=2, size=(24, 32), split="test",
                          progress=False)
    assert [p.name for p in sorted(root.glob("*.txt"))] == ["test.txt"]
    assert len((root / "test.txt").read_text().split()) == 6


# ------------------------------------------------------------------------------------------------ the camera
@pytest.mark.parametrize("kind", ["indoor", "outdoor"])
def test_camera_moves_smoothly_and_keeps_clear_of_everything(kind):
    for seed in range(3):
        seq = SequenceRenderer(kind, 150, (24, 32), seed)
        poses = np.stack([seq.pose(i) for i in range(150)])
        c = poses[:, :3, 3]
        step = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert step.min() > 0.01 and step.max() < (0.08 if kind == "indoor" else 0.7)
        assert np.linalg.norm(np.diff(c, 2, axis=0), axis=1).max() < 0.01  # no jerks
        rel = np.einsum("nji,njk->nik", poses[:-1, :3, :3], poses[1:, :3, :3])
        angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
        assert angle.max() < 4.0
        fwd = poses[:, :3, 2]
        assert np.abs(np.degrees(np.arcsin(fwd[:, 2]))).max() < 30  # looks roughly forward, not up or down
        # distance from every camera centre to every primitive's bounding box (a superset of the shape)
        P = seq.scene.prims
        local = np.einsum("nji,mnj->mni", P.rotation, c[:, None, :] - P.center[None])
        dist = np.linalg.norm(np.maximum(np.abs(local) - P.scale[None], 0), axis=2)
        if kind == "indoor":
            assert dist.min() >= CAMERA_CLEARANCE - 1e-9
            room = seq.scene.background
            assert (c - room.lo).min() >= CAMERA_CLEARANCE and (room.hi - c).min() >= CAMERA_CLEARANCE
        else:
            assert dist.min() > 1.0
            assert np.all((c[:, 1] < 0) & (c[:, 1] > -3.5))  # in the right-hand lane


def test_render_sequence_in_memory_matches_the_written_files(datasets):
    frames = list(render_sequence("indoor", frames=2, size=SIZE, seed=0))
    assert [f.name for f in frames] == ["indoor_s000_f0000", "indoor_s000_f0001"]
    f = frames[1]
    assert f.rgb.dtype == np.uint8 and f.depth.dtype == np.float32 and f.instances.dtype == np.uint16
    root = datasets["indoor"]
    assert np.array_equal(read_rgb(root / "rgb" / f"{f.name}.png"), f.rgb)
    assert np.array_equal(read_uint16_png(root / "instances" / f"{f.name}.png"), f.instances)
    depth, K, pose, meta = _read_frame(root, f.name)
    assert np.abs(depth - f.depth).max() <= 0.5 / 1000 + 1e-7  # uint16 quantisation at depth_scale 1000
    assert np.array_equal(K, f.K) and np.array_equal(pose, f.pose)
    assert {int(k): v for k, v in meta["instances"].items()} == f.instance_classes


# ------------------------------------------------------------------------------------------------ the command
def test_cli_synth(tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    runner = CliRunner()
    out = tmp_path / "cli"
    res = runner.invoke(app, ["synth", str(out), "--scene", "outdoor", "--sequences", "3", "--frames", "2",
                              "--size", "40x30", "--seed", "2", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "wrote 6 frames" in res.output and "frames/s" in res.output
    assert read_rgb(out / "rgb" / "outdoor_s002_f0001.png").shape == (30, 40, 3)
    assert (out / "test.txt").read_text().split() == ["outdoor_s002_f0000", "outdoor_s002_f0001"]
    assert (out / "val.txt").read_text().split() == ["outdoor_s001_f0000", "outdoor_s001_f0001"]
    res = runner.invoke(app, ["synth", str(out), "--scene", "outdoor", "--sequences", "3", "--frames", "2",
                              "--size", "40x30", "--seed", "3", "--no-progress"])
    assert res.exit_code == 2 and "holds a different synthetic dataset (seed=2 (asked 3))" in res.stderr
    res = runner.invoke(app, ["synth", str(tmp_path / "bad"), "--size", "40by30"])
    assert res.exit_code == 2 and "size '40by30' is not of the form WIDTHxHEIGHT" in res.stderr
