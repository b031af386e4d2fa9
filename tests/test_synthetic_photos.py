"""Real photo textures of the rich synthetic world (``rtdepth.data.synthetic.photos``)."""

from __future__ import annotations

import numpy as np
import pytest

from rtdepth.data.synthetic import dataset_info
from rtdepth.data.synthetic.photos import PHOTO_SIZE, PHOTOS, photo_bank, sample_photo, with_photo_textures
from rtdepth.data.synthetic.layouts import make_scene
from rtdepth.data.synthetic.sequence import SequenceRenderer
from rtdepth.data.synthetic.textures import PHOTO, ROAD, Material, MaterialTable, albedo


def test_bank_holds_the_bundled_photographs_in_linear_intensity():
    bank = photo_bank()
    assert bank.shape == (len(PHOTOS), PHOTO_SIZE, PHOTO_SIZE, 3) and bank.dtype == np.float32
    assert 0.0 <= bank.min() and bank.max() <= 1.0
    grey = [i for i, p in enumerate(PHOTOS) if not p[2]]
    colour = [i for i, p in enumerate(PHOTOS) if p[2]]
    assert all(np.array_equal(bank[i, ..., 0], bank[i, ..., 2]) for i in grey)
    assert all(np.abs(bank[i, ..., 0] - bank[i, ..., 2]).mean() > 0.01 for i in colour)
    assert all(bank[i].std() > 0.03 for i in range(len(PHOTOS)))  # real content, not a flat fill


def test_sample_is_exact_at_texels_and_mirrored_without_seams():
    bank = photo_bank()
    n = PHOTO_SIZE
    k = np.array([3, 8, 8])
    col = np.array([0, 17, n - 1])
    row = np.array([5, 100, 0])
    got = sample_photo(k, col / (n - 1), row / (n - 1))
    assert np.allclose(got, bank[k, row, col], atol=1e-6)
    x = np.linspace(-2.3, 3.1, 57, dtype=np.float32)
    y = np.full_like(x, 0.4)
    idx = np.full(x.shape, 8)
    assert np.allclose(sample_photo(idx, x, y), sample_photo(idx, -x, y), atol=1e-5)  # mirror at 0
    assert np.allclose(sample_photo(idx, x, y), sample_photo(idx, 2.0 - x, y), atol=1e-5)  # mirror at 1
    # continuous across a tile edge: neighbours 1e-4 photo widths apart differ by at most one texel step
    edge = np.array([1.0 - 1e-4, 1.0 + 1e-4], np.float32)
    a, b = sample_photo(np.array([0, 0]), edge, np.array([0.3, 0.3], np.float32))
    assert np.abs(a - b).max() < 1e-3
    with pytest.raises(ValueError, match="photo index"):
        sample_photo(np.array([len(PHOTOS)]), np.zeros(1), np.zeros(1))


def test_albedo_of_a_photo_material_is_the_tinted_photo():
    bank = photo_bank()
    n = PHOTO_SIZE
    scale = 2.0  # metres per photo
    table = MaterialTable([Material(PHOTO, (0.5, 1.0, 0.25), scale=scale, aux=7.0, grain=0.0),
                           Material(ROAD, (0.3, 0.3, 0.3), (0.9, 0.9, 0.9), aux=1.5, grain=0.0)])
    col = np.array([10, 200])
    row = np.array([40, 3])
    u = (col / (n - 1) * scale).astype(np.float32)
    v = (row / (n - 1) * scale).astype(np.float32)
    mat = np.array([0, 0])
    expected = bank[7, row, col] * np.array([0.5, 1.0, 0.25], np.float32)
    assert np.allclose(albedo(table, mat, u, v), expected, atol=1e-5)
    mixed = albedo(table, np.array([0, 1, 1, 0]), np.r_[u, u], np.r_[v, v])  # with another pattern beside it
    assert np.allclose(mixed[[0, 3]], expected, atol=1e-5)
    assert np.allclose(mixed[[2, 1]], albedo(table, np.array([1, 1]), u, v), atol=1e-6)


def test_photo_textures_replace_a_share_of_materials_deterministically():
    scene = make_scene("outdoor", 4, 0, 6)
    none = with_photo_textures(scene, np.random.default_rng(1), share=0.0)
    assert none.materials.materials == scene.materials.materials
    every = with_photo_textures(scene, np.random.default_rng(1), share=1.0)
    pats = every.materials.pattern
    road = scene.materials.pattern == ROAD
    assert road.any() and np.all(pats[road] == ROAD) and np.all(pats[~road] == PHOTO)
    aux = every.materials.aux[~road]
    assert np.all((aux >= 0) & (aux < len(PHOTOS)) & (aux == np.round(aux)))
    a = with_photo_textures(scene, np.random.default_rng(5))
    b = with_photo_textures(scene, np.random.default_rng(5))
    assert a.materials.materials == b.materials.materials
    assert 0 < int((a.materials.pattern == PHOTO).sum()) < len(scene.materials)
    assert a.prims is scene.prims and a.path is scene.path  # geometry and camera path are the scene's own
    with pytest.raises(ValueError, match="share"):
        with_photo_textures(scene, np.random.default_rng(0), share=1.5)


def test_rich_world_has_photo_materials_and_the_basic_world_none():
    rich = [SequenceRenderer("indoor", 2, (24, 32), seed=0, sequence=s, world="rich") for s in range(3)]
    basic = [SequenceRenderer("indoor", 2, (24, 32), seed=0, sequence=s) for s in range(3)]
    assert sum(int((r.scene.materials.pattern == PHOTO).sum()) for r in rich) > 0
    assert all(not (b.scene.materials.pattern == PHOTO).any() for b in basic)
    again = SequenceRenderer("indoor", 2, (24, 32), seed=0, sequence=1, world="rich")
    assert again.scene.materials.materials == rich[1].scene.materials.materials
    assert np.array_equal(again.frame(1).rgb, rich[1].frame(1).rgb)
    # a rich folder rendered before the photo textures is a different dataset (resume refuses to mix them)
    assert dataset_info("indoor", 3, 2, (24, 32), 0, None, "rich")["synthetic"]["photo_textures"] is True
    assert "photo_textures" not in dataset_info("indoor", 3, 2, (24, 32), 0, None)["synthetic"]
