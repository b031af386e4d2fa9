"""Fine-tuning (``model.init``) and the initial output depth (``model.init_depth``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

from rtdepth.engine import Trainer, evaluate, load_config
from rtdepth.engine.config import ConfigError
from rtdepth.engine.data import open_split
from rtdepth.engine.finetune import median_depth, resolve_init_path
from rtdepth.models import create_model, load_model
from test_engine_support import tiny_model, write_folder_dataset  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")

BASE = ["loss.name=l1", "optim.lr=1e-2", "train.batch_size=2", "train.num_workers=0", "train.log_every=1",
        "train.tensorboard=false", "sched.name=none", "train.epochs=1"]


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return write_folder_dataset(tmp_path_factory.mktemp("data") / "tiny", n_train=6, n_val=3)


@pytest.fixture()
def source(root, tmp_path) -> Path:
    """A trained tiny model (one epoch) saved as a run folder."""
    out = tmp_path / "src_run"
    cfg = load_config(None, [*BASE, "model.name=engine_tiny", "model.options.max_depth=20", f"data.root={root}",
                             f"out={out}"])
    Trainer(cfg, progress=False).train()
    return out


def _val_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f) if r["phase"] == "val"]


def test_finetune_starts_from_the_source_weights_and_first_validation_equals_the_source(root, source, tmp_path):
    src_model = load_model(source / "model")
    want = evaluate(src_model, open_split(load_config(source / "config.yaml").data, "val"), progress=False)
    out = tmp_path / "ft"
    # a run folder is accepted (its model/); name and options come from the source
    cfg = load_config(None, [*BASE, f"model.init={source}", f"data.root={root}", f"out={out}", "optim.lr=1e-3"])
    trainer = Trainer(cfg, progress=False)
    assert trainer.model.model_name == "engine_tiny" and trainer.model.max_depth == 20.0
    for (k, a), b in zip(trainer.model.state_dict().items(), src_model.state_dict().values()):
        assert torch.equal(a, b), k
    trainer.train()
    rows = _val_rows(out / "log.csv")
    assert [int(r["epoch"]) for r in rows] == [0, 1]  # validation before training, then after epoch 1
    assert float(rows[0]["val_abs_rel"]) == pytest.approx(want["abs_rel"], rel=1e-6)
    assert float(rows[0]["val_rmse"]) == pytest.approx(want["rmse"], rel=1e-6)
    assert float(rows[1]["val_abs_rel"]) != float(rows[0]["val_abs_rel"])  # and it did train
    assert load_config(out / "config.yaml").model.options["max_depth"] == 20.0  # resolved model recorded
    assert json.loads((out / "metrics.json").read_text())["init"] == str(source)


def test_finetune_errors_name_what_differs(root, source, tmp_path):
    def make(*extra: str) -> None:
        Trainer(load_config(None, [*BASE, f"model.init={source}", f"data.root={root}", f"out={tmp_path / 'x'}",
                                   *extra]), progress=False)

    with pytest.raises(ValueError, match=r"holds a 'engine_tiny' model, but model.name is 'speed'"):
        make("model.name=speed")
    with pytest.raises(ValueError, match=r"trained for max_depth=20.*asks for max_depth=80"):
        make("model.options.max_depth=80")
    with pytest.raises(ValueError, match=r"depth_map='log_sigmoid'.*depth_map='sigmoid'"):
        make("model.options.depth_map=sigmoid")
    with pytest.raises(ValueError, match="do not fit"):
        make("model.options.width=3")  # same name and range, other architecture
    with pytest.raises(FileNotFoundError, match="does not exist"):
        resolve_init_path(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="neither a model folder"):
        resolve_init_path(tmp_path / "empty")
    with pytest.raises(ConfigError, match="init_depth"):
        load_config(None, ["model.init_depth=-1.0"])


def test_shipped_model_loads_with_its_old_mapping_and_finetunes(root, tmp_path):
    """A version-1 model folder (no depth_map) keeps the sigmoid map it was trained with, and model.init takes it."""
    from rtdepth.engine.demo import shipped_model_path

    path = shipped_model_path("indoor")
    if path is None:
        pytest.skip("no shipped model in this checkout")
    model = load_model(path)
    assert model.depth_map == "sigmoid"
    x = torch.rand(1, 3, *model.input_size)
    with torch.no_grad():
        z = model.forward_logits(model.normalize(x))
        torch.testing.assert_close(model(x), 0.1 + 9.9 * torch.sigmoid(z))
    out = tmp_path / "ft_shipped"
    cfg = load_config(None, [*BASE, f"model.init={path}", f"data.root={root}", f"out={out}", "data.size=64x48",
                             "train.max_steps_per_epoch=1", "train.epochs=1", "optim.lr=1e-5"])
    trainer = Trainer(cfg, progress=False)
    assert trainer.model.depth_map == "sigmoid" and trainer.cfg.model.name == "speed"
    assert resolve_init_path(path.name) == path  # a shipped model by name


def test_initial_output_is_the_training_median(root, tmp_path):
    cfg = load_config(None, [*BASE, "model.name=engine_tiny", "model.options.max_depth=40", f"data.root={root}",
                             f"out={tmp_path / 'r'}"])
    trainer = Trainer(cfg, progress=False)
    want = median_depth(open_split(cfg.data, "train"))
    assert trainer.init_depth == pytest.approx(want)
    bias = float(trainer.model.output_conv().bias.detach())
    assert float(trainer.model.logits_to_depth(torch.tensor(bias))) == pytest.approx(want, rel=1e-3)
    # the head's bias for a given depth, for every map (inverse of logits_to_depth)
    for kind in ("log_sigmoid", "sigmoid", "linear"):
        m = create_model("engine_tiny", max_depth=40.0, depth_map=kind)
        m.init_output(3.0)
        assert float(m.logits_to_depth(m.output_conv().bias.detach())) == pytest.approx(3.0, rel=1e-5)
