"""``floor_views``: the same indoor rooms with a plain floor and the camera pitched 25–45° down."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rtdepth.data.synthetic import render_dataset
from rtdepth.data.synthetic.indoor import DEFAULT_PITCH, FLOOR_VIEW_PITCH, _pitch
from rtdepth.data.synthetic.layouts import make_scene
from rtdepth.data.synthetic.sequence import SequenceRenderer
from rtdepth.data.synthetic.textures import SOLID


def _pitch_deg(pose: np.ndarray) -> float:
    """Elevation of the camera's optical axis (its third column, world z up) in degrees."""
    f = pose[:3, 2]
    return float(np.degrees(np.arcsin(f[2] / np.linalg.norm(f))))


def test_pitch_map_is_linear_onto_the_floor_view_range():
    assert _pitch(-7.0, False) == -7.0
    assert _pitch(DEFAULT_PITCH[0], True) == pytest.approx(FLOOR_VIEW_PITCH[0])
    assert _pitch(DEFAULT_PITCH[1], True) == pytest.approx(FLOOR_VIEW_PITCH[1])
    assert _pitch(-11.0, True) == pytest.approx(-35.0)  # the middle maps to the middle


@pytest.mark.parametrize("sequence", [0, 1, 2])
def test_same_room_plain_floor_and_a_steeper_camera(sequence: int):
    base, views = make_scene("indoor", 5, sequence, 8), make_scene("indoor", 5, sequence, 8, floor_views=True)
    # every other draw is the same: the same primitives and camera loop centre
    assert base.prims.n == views.prims.n
    np.testing.assert_array_equal(base.prims.center, views.prims.center)
    np.testing.assert_allclose(base.path.pose(0)[:3, 3], views.path.pose(0)[:3, 3])
    # the floor's material is plain (SOLID); the default floor is patterned
    floor_face = 4  # faces: four walls, floor, ceiling
    mat_b = base.materials.materials[int(base.background.face_material[floor_face])]
    mat_v = views.materials.materials[int(views.background.face_material[floor_face])]
    assert mat_b.pattern != SOLID and mat_v.pattern == SOLID
    # the camera looks 25–45° down (± the pitch oscillation of up to 6°) instead of 4–18°
    pv = [_pitch_deg(views.path.pose(i)) for i in range(0, 200, 10)]
    pb = [_pitch_deg(base.path.pose(i)) for i in range(0, 200, 10)]
    assert -51.0 <= min(pv) and max(pv) <= -19.0
    assert -24.1 <= min(pb) and max(pb) <= 2.1
    assert np.mean(pv) < np.mean(pb) - 10.0


def test_floor_fills_more_of_the_frame_and_the_dataset_records_it(tmp_path):
    share = {}
    for fv in (False, True):
        r = SequenceRenderer("indoor", 4, (48, 64), seed=21, sequence=0, floor_views=fv)
        fr = r.frame(2)
        floor = [k for k, v in fr.instance_classes.items() if v == "floor"]
        share[fv] = float(np.isin(fr.instances, floor).mean())
    assert share[True] > share[False] + 0.2
    root = render_dataset(tmp_path / "fv", "indoor", 1, 2, (48, 64), 3, split="train", progress=False, floor_views=True)
    assert json.loads((root / "dataset.json").read_text())["synthetic"]["floor_views"] is True
    with pytest.raises(ValueError, match="indoor option"):
        render_dataset(tmp_path / "street", "outdoor", 1, 2, (48, 64), 3, progress=False, floor_views=True)


def test_cli_floor_views(tmp_path):
    from typer.testing import CliRunner

    from rtdepth.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["synth", str(tmp_path / "fv"), "--floor-views", "--frames", "1", "--size", "40x30",
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "fv" / "dataset.json").read_text())["synthetic"]["floor_views"] is True
    res = runner.invoke(app, ["synth", str(tmp_path / "st"), "--scene", "outdoor", "--floor-views", "--no-progress"])
    assert res.exit_code == 2 and "floor_views" in res.stderr and "indoor option" in res.stderr
