"""Bad command lines end in one clear line and a documented exit code, never a traceback (issue 9, item 5)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.cli.console import EXIT_SOME_FAILED, EXIT_USAGE
from rtdepth.data.io import write_rgb
from rtdepth.models import create_model
from test_engine_support import scene, tiny_model, write_folder_dataset  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture()
def model_dir(tmp_path):
    torch.manual_seed(0)
    create_model("engine_tiny", input_size=(24, 32)).save_pretrained(tmp_path / "model")
    return tmp_path / "model"


def _invoke(*args: str):
    res = CliRunner().invoke(app, list(args), terminal_width=240)
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output
    return res


def _one_error_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, output
    return lines[0]


def test_predict_out_that_is_a_file_or_under_a_file(tmp_path, model_dir):
    write_rgb(tmp_path / "a.png", scene(np.random.default_rng(0), (24, 32))[0])
    (tmp_path / "taken").write_text("a file")
    res = _invoke("predict", str(model_dir), str(tmp_path / "a.png"), "--out", str(tmp_path / "taken"))
    assert res.exit_code == EXIT_USAGE
    assert _one_error_line(res.output) == f"error: --out {tmp_path / 'taken'}: is an existing file, not a folder"
    res = _invoke("predict", str(model_dir), str(tmp_path / "a.png"), "--out", str(tmp_path / "taken" / "sub"))
    assert res.exit_code == EXIT_USAGE and "which is a file" in _one_error_line(res.output)
    res = _invoke("predict", str(model_dir), str(tmp_path / "a.png"), "--out", str(tmp_path / "o"), "--cx", "3")
    assert res.exit_code == EXIT_USAGE and "--fy/--cx/--cy need --fx" in _one_error_line(res.output)
    res = _invoke("predict", str(model_dir), str(tmp_path / "a.png"), "--out", str(tmp_path / "o"),
                  "--colormap", "jet")
    assert res.exit_code == EXIT_USAGE and "--colormap must be one of" in _one_error_line(res.output)


def test_predict_exit_code_when_some_inputs_failed(tmp_path, model_dir):
    rng = np.random.default_rng(0)
    for i in range(6):
        write_rgb(tmp_path / "in" / f"ok{i}.png", scene(rng, (24, 32))[0])
    for i in range(7):
        (tmp_path / "in" / f"bad{i}.png").write_bytes(b"not a png")
    res = _invoke("predict", str(model_dir), str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--no-progress")
    assert res.exit_code == EXIT_SOME_FAILED
    assert "6 frame(s) written, 0 already done, 7 failed" in res.output and "7 input(s) failed" in res.output
    res = _invoke("predict", str(model_dir), str(tmp_path / "in" / "ok0.png"), "--out", str(tmp_path / "out"),
                  "--no-progress")
    assert res.exit_code == 0 and "1 already done" in res.output


def test_eval_json_or_csv_naming_a_folder(tmp_path, model_dir):
    root = write_folder_dataset(tmp_path / "tiny", n_train=1, n_val=1)
    for option in ("--json", "--csv"):
        res = _invoke("eval", str(model_dir), "--data", f"folder:{root}", "--split", "val", option, str(tmp_path),
                      "--no-progress")
        assert res.exit_code == EXIT_USAGE
        assert _one_error_line(res.output).startswith(f"error: {option} {tmp_path}: is a folder; give a file name")
    (tmp_path / "f").write_text("")
    res = _invoke("eval", str(model_dir), "--data", f"folder:{root}", "--json", str(tmp_path / "f" / "r.json"))
    assert res.exit_code == EXIT_USAGE and "which is a file" in res.output


def test_train_resume_with_another_model_names_both(tmp_path):
    root = write_folder_dataset(tmp_path / "tiny", n_train=2, n_val=1)
    base = ["train", str(_cfg(tmp_path)), f"data.root={root}", f"out={tmp_path / 'run'}", "--no-progress"]
    assert _invoke(*base).exit_code == 0
    res = _invoke(*base, "model.name=speed_050", "--resume")
    assert res.exit_code != 0
    line = _one_error_line(res.output)
    assert "model.name='engine_tiny'" in line and "'speed_050'" in line
    res = _invoke(*base, "model.options.width=4", "--resume")
    assert res.exit_code != 0 and "do not fit model 'engine_tiny'" in _one_error_line(res.output)


def _cfg(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text("model: {name: engine_tiny}\nloss: {name: l1}\nsched: {name: none}\n"
                    "train: {epochs: 1, batch_size: 2, num_workers: 0, tensorboard: false}\n")
    return path


def test_real_process_prints_one_line_and_exits_2(tmp_path, model_dir):
    (tmp_path / "taken").write_text("")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "rtdepth.cli", "predict", str(model_dir), str(tmp_path),
                           "--out", str(tmp_path / "taken")], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == EXIT_USAGE
    assert proc.stderr.strip() == f"error: --out {tmp_path / 'taken'}: is an existing file, not a folder"
