"""``rtdepth degrade | assess | restore``: outputs, JSON, skipped and failed counts, exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.data.io import read_rgb, write_rgb
from rtdepth.data.synthetic import render_dataset

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    render_dataset(root, scene="indoor", sequences=1, frames=2, size=(96, 128), seed=5, progress=False)
    return root


def test_degrade_uses_dataset_depth_and_records_params(dataset, tmp_path):
    out = tmp_path / "hazy"
    r = runner.invoke(app, ["degrade", str(dataset / "rgb"), "--kind", "haze", "--severity", "4", "--out", str(out),
                            "--no-progress"])
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "degradations.json").read_text())
    assert rec["summary"]["processed"] == 2 and rec["summary"]["failed"] == 0
    assert all(img["params"]["depth_source"] == "sample" for img in rec["images"])
    name = rec["images"][0]["name"]
    assert read_rgb(out / f"{name}.png").shape == (96, 128, 3)


def test_degrade_bad_kind_is_usage_error(dataset, tmp_path):
    r = runner.invoke(app, ["degrade", str(dataset / "rgb"), "--kind", "fog", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "--kind must be one of" in r.output


def test_assess_json_counts_and_failed_file(dataset, tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    notes = tmp_path / "notes.txt"
    notes.write_text("x")
    js = tmp_path / "q.json"
    r = runner.invoke(app, ["assess", str(dataset / "rgb"), str(bad), str(notes), "--assessor", "classical",
                            "--json", str(js), "--no-progress"])
    assert r.exit_code == 1, r.output  # one image failed to decode
    d = json.loads(js.read_text())
    assert d["summary"]["processed"] == 2 and d["summary"]["failed"] == 1 and d["summary"]["skipped"] == 1
    assert sum(d["counts"].values()) == 2
    assert all(0 <= rep["score"] <= 1 and rep["source"] == "classical" for rep in d["reports"])
    assert "cannot decode" in d["errors"][0]


def test_restore_writes_images_and_passes_clean_ones_unchanged(dataset, tmp_path):
    # a synthetic frame the classical assessor calls clean, and the same frame with sensor noise
    name = sorted((dataset / "rgb").glob("*.png"))[0]
    base = read_rgb(name).astype(np.float32) / 255
    noisy = np.clip(base + np.random.default_rng(0).normal(0, 0.08, base.shape), 0, 1)
    src = tmp_path / "in"
    write_rgb(src / "noisy.png", (noisy * 255 + 0.5).astype(np.uint8))
    write_rgb(src / "sharp.png", read_rgb(name))
    out = tmp_path / "out"
    r = runner.invoke(app, ["restore", str(src), "--out", str(out), "--assessor", "classical", "--method", "classical",
                            "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "1 image(s) restored, 1 clean passed through unchanged" in r.output
    rec = {i["name"]: i for i in json.loads((out / "restore.json").read_text())["images"]}
    assert rec["noisy"]["report"]["primary"] == "noise" and rec["noisy"]["restored"]
    assert rec["sharp"]["report"]["primary"] == "clean" and not rec["sharp"]["restored"]
    restored = read_rgb(out / "noisy.png").astype(np.float32) / 255
    assert np.abs(restored - base).mean() < 0.6 * np.abs(noisy - base).mean()
    np.testing.assert_array_equal(read_rgb(out / "sharp.png"), read_rgb(name))
