"""Shipped models and configs by name, from any working directory (a temporary folder, not the repository)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from rtdepth.data.io import write_rgb


def _run(args: list[str], cwd, code: str | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HOME": str(cwd)}
    cmd = [sys.executable, "-c", code] if code is not None else [sys.executable, "-m", "rtdepth.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_load_model_and_configs_by_name_outside_the_repository(tmp_path):
    code = """
from rtdepth.models import load_model
from rtdepth.engine import load_any, load_config
m = load_model("speed_real_indoor")
print("focal", m.canonical_focal)
print("router", type(load_any("router_indoor_outdoor_fast")).__name__)
cfg = load_config("speed_real_indoor")
print("init", cfg.model.init)
print("repo-path", load_config("configs/speed_synth.yaml").model.name)
from rtdepth.engine.finetune import resolve_init_path
print("resolved", resolve_init_path(cfg.model.init).name)
try:
    resolve_init_path("nope")
except FileNotFoundError as err:
    print("nope:", err)
"""
    r = _run([], tmp_path, code)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "focal 250.0" in out and "router Router" in out and "init speed_synth_indoor" in out
    assert "repo-path speed" in out and "resolved speed_synth_indoor" in out
    nope = next(line for line in out.splitlines() if line.startswith("nope:"))
    assert "speed_real_indoor" in nope and "perception_assessor" not in nope and "router" not in nope


def test_predict_a_shipped_model_by_name_from_a_temporary_folder(tmp_path):
    rng = np.random.default_rng(0)
    write_rgb(tmp_path / "img.png", (rng.random((48, 64, 3)) * 255).astype(np.uint8))
    outs = {}
    for fx in ("300", "600"):
        r = _run(["predict", "speed_real_indoor", "img.png", "--out", f"o{fx}", "--save", "npy", "--fx", fx,
                  "--no-progress"], tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        outs[fx] = np.load(tmp_path / f"o{fx}" / "img.npy")
    np.testing.assert_allclose(outs["600"], 2 * outs["300"], rtol=1e-4)  # a canonical-camera model: 2× fx, 2× depth


def test_unknown_names_list_what_is_shipped(tmp_path):
    r = _run(["predict", "no_such_model", "x.png", "--out", "o"], tmp_path)
    assert r.returncode == 2
    assert "not a shipped model" in r.stderr and "speed_real_indoor" in r.stderr and "Traceback" not in r.stderr
    r = _run(["train", "no_such_config"], tmp_path)
    assert r.returncode == 2 and "speed_synth" in r.stderr and "Traceback" not in r.stderr
    r = _run(["train", "."], tmp_path)
    assert r.returncode == 2 and "is a folder" in r.stderr


@pytest.mark.parametrize("kind", ["depth", "router", "perception"])
def test_shipped_kinds(kind):
    from rtdepth.models.assets import shipped_models

    names = shipped_models(kind)
    want = {"depth": "speed_real_indoor", "router": "router_indoor_outdoor", "perception": "perception_assessor"}
    assert want[kind] in names
    others = set(shipped_models(None)) - set(names)
    assert not others & set(names) and want[kind] not in others
