"""The rich synthetic world: per-sequence fields of view and per-frame camera effects, deterministic per seed."""

from __future__ import annotations

import numpy as np
import pytest

from rtdepth.data.synthetic.effects import INDOOR_HFOV, CameraEffects, apply_effects
from rtdepth.data.synthetic.sequence import SequenceRenderer

NONE = CameraEffects(blur_sigma=0.0, vignette=0.0, exposure=1.0, shot_noise=0.0, read_noise=0.0, gamma=1.0,
                     jpeg_quality=100)


def test_no_effects_is_the_identity_and_each_effect_does_what_it_says():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    assert np.abs(apply_effects(img, NONE, rng).astype(int) - img).max() <= 1  # 2.2 power and back, rounded
    grey = np.full((41, 61, 3), 128, np.uint8)
    v = apply_effects(grey, CameraEffects(**{**NONE.__dict__, "vignette": 0.4}), rng)
    # centre untouched, corner at gain 1 − 0.4 on linear intensity: 128·0.6^(1/2.2)
    assert v[20, 30, 0] == 128 and v[0, 0, 0] == pytest.approx(128 * 0.6 ** (1 / 2.2), abs=1)
    e = apply_effects(grey, CameraEffects(**{**NONE.__dict__, "exposure": 1.5}), rng)
    assert e[5, 5, 0] == pytest.approx(128 * 1.5 ** (1 / 2.2), abs=1)
    n = apply_effects(grey, CameraEffects(**{**NONE.__dict__, "read_noise": 0.02}), rng)
    assert 1.0 < n.astype(float).std() < 10.0
    j = apply_effects(img, CameraEffects(**{**NONE.__dict__, "jpeg_quality": 40}), rng)
    assert j.shape == img.shape and np.abs(j.astype(int) - img).mean() > 5  # noise does not survive JPEG
    with pytest.raises(ValueError, match="uint8"):
        apply_effects(img.astype(np.float32), NONE, rng)


def test_rich_world_is_deterministic_keeps_the_layout_and_varies_the_camera():
    a = SequenceRenderer("indoor", 4, (24, 32), seed=3, sequence=1, world="rich")
    b = SequenceRenderer("indoor", 4, (24, 32), seed=3, sequence=1, world="rich")
    basic = SequenceRenderer("indoor", 4, (24, 32), seed=3, sequence=1)
    fa, fb = a.frame(2), b.frame(2)
    assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.depth, fb.depth) and fa.effects == fb.effects
    assert np.array_equal(a.pose(2), basic.pose(2))  # same scene and path; only the camera differs
    assert fa.effects is not None and basic.frame(2).effects is None
    hfovs = []
    for s in range(6):
        K = SequenceRenderer("indoor", 1, (24, 32), seed=3, sequence=s, world="rich").K
        hfovs.append(np.degrees(2 * np.arctan(16 / K[0, 0])))
    assert all(INDOOR_HFOV[0] - 1e-6 <= h <= INDOOR_HFOV[1] + 1e-6 for h in hfovs) and np.ptp(hfovs) > 5
    with pytest.raises(ValueError, match="world"):
        SequenceRenderer("indoor", 1, (24, 32), seed=0, world="fancy")


# --- rich_parts: the rich world's changes one at a time (the per-change ablation) ------------------------
def test_rich_parts_keep_only_the_named_changes_with_the_full_worlds_draws():
    from rtdepth.data.synthetic.effects import RICH_PARTS

    args = ("indoor", 3, (48, 64), 0, 1)
    full, basic = SequenceRenderer(*args, "rich").frame(2), SequenceRenderer(*args, "basic").frame(2)
    every = SequenceRenderer(*args, "rich", list(RICH_PARTS)).frame(2)
    assert np.array_equal(every.rgb, full.rgb) and every.effects == full.effects  # all parts = the rich world
    jpeg = SequenceRenderer(*args, "rich", ["jpeg"]).frame(2)
    assert np.array_equal(jpeg.K, basic.K) and np.array_equal(jpeg.depth, basic.depth)  # no fov change
    assert jpeg.effects == {**NONE.to_dict(), "jpeg_quality": full.effects["jpeg_quality"]}
    fov = SequenceRenderer(*args, "rich", ["fov"]).frame(2)
    assert np.array_equal(fov.K, full.K) and not np.array_equal(fov.K, basic.K)
    assert fov.effects == NONE.to_dict()
    blur_noise = SequenceRenderer(*args, "rich", ["noise", "blur"])
    assert blur_noise.rich_parts == ("blur", "noise")  # sorted as RICH_PARTS
    with pytest.raises(ValueError, match="non-empty subset"):
        SequenceRenderer(*args, "rich", ["blurr"])
    with pytest.raises(ValueError, match="needs world='rich'"):
        SequenceRenderer(*args, "basic", ["jpeg"])


def test_rich_parts_are_recorded_and_another_selection_is_another_dataset(tmp_path):
    import json

    from rtdepth.data.synthetic import render_dataset

    out = render_dataset(tmp_path / "j", sequences=1, frames=1, size=(24, 32), progress=False, world="rich",
                         rich_parts="jpeg")
    syn = json.loads((out / "dataset.json").read_text())["synthetic"]
    assert syn["rich_parts"] == ["jpeg"] and syn["photo_textures"] is False
    with pytest.raises(FileExistsError, match="rich_parts"):
        render_dataset(out, sequences=1, frames=1, size=(24, 32), progress=False, world="rich", rich_parts="blur")
