"""Training: the loop learns, the run folder, exact resume, best-checkpoint selection, the ``train`` command."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from rtdepth.cli import app
from rtdepth.engine import BestTracker, Trainer, evaluate, load_any, load_config
from rtdepth.engine.data import open_split
from rtdepth.losses import LOSSES
from rtdepth.utils import parse_size
from test_engine_support import tiny_model, write_folder_dataset  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")

BASE = ["model.name=engine_tiny", "loss.name=l1", "optim.lr=1e-2", "train.batch_size=2", "train.num_workers=0",
        "train.log_every=1", "train.tensorboard=false", "sched.name=none"]


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory) -> Path:
    return write_folder_dataset(tmp_path_factory.mktemp("data") / "tiny", n_train=8, n_val=3)


def _cfg(root: Path, out: Path, *extra: str):
    return load_config(None, [*BASE, f"data.root={root}", f"out={out}", *extra])


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@torch.no_grad()
def _train_set_loss(trainer: Trainer) -> float:
    """Mean loss of the current weights over the training samples (eval mode, fixed order)."""
    trainer.model.eval()
    total = 0.0
    for i in range(len(trainer.train_set)):
        s = trainer.train_set[i]
        total += float(trainer.loss_fn(trainer.model(s["image"][None]), s["depth"][None], s["depth"][None] > 0))
    trainer.model.train()
    return total / len(trainer.train_set)


def test_one_epoch_learns_and_writes_the_run_folder(tiny_root, tmp_path):
    out = tmp_path / "run"
    cfg = _cfg(tiny_root, out, "train.epochs=1", "train.batch_size=1", "train.tensorboard=true",
               "model.options.max_depth=40", "model.init_depth=20.0")  # starts far from the 1-9 m scenes
    trainer = Trainer(cfg, progress=False)
    before = _train_set_loss(trainer)
    summary = trainer.train()
    losses = trainer.step_losses
    assert len(losses) == 8
    after = _train_set_loss(trainer)
    assert after < 0.7 * before  # eight steps reduce the loss on the training set
    for name in ("config.yaml", "log.csv", "checkpoint.pt", "metrics.json", "model/config.json",
                 "model/model.safetensors", "last/model.safetensors"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())  # TensorBoard events (tensorboard is installed here)
    assert load_config(out / "config.yaml") == cfg
    rows = _rows(out / "log.csv")
    train_rows = [r for r in rows if r["phase"] == "train"]
    assert [int(r["step"]) for r in train_rows] == list(range(1, 9))
    assert [float(r["loss"]) for r in train_rows] == pytest.approx(losses, rel=1e-7)
    val = [r for r in rows if r["phase"] == "val"]
    assert len(val) == 1 and float(val[0]["val_abs_rel"]) == pytest.approx(summary["best"]["value"], rel=1e-7)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["best"]["epoch"] == 1 and metrics["steps"] == 8 and metrics["samples_seen"] == 8
    assert metrics["samples_per_s"] > 0 and metrics["train_time_s"] > 0 and metrics["protocol"] == "none"
    # the saved best model reproduces the logged validation metrics
    again = evaluate(load_any(out / "model"), open_split(cfg.data, "val"), progress=False)
    assert again["abs_rel"] == pytest.approx(metrics["best"]["value"], rel=1e-6)
    assert again["d1"] == pytest.approx(metrics["final"]["metrics"]["d1"], rel=1e-6)


def test_resume_continues_exactly(tiny_root, tmp_path):
    # dropout (torch RNG), augmentation and random crops (keyed by seed, epoch, index), a OneCycle schedule
    # and AMSGrad state must all continue exactly for the curves to agree
    extra = ["train.epochs=2", "model.options.dropout=0.2", "data.augment=ori+flip+brightness",
             "data.size=24x16", "data.fit=crop", "sched.name=onecycle", "optim.amsgrad=true", "train.seed=5"]
    full = Trainer(_cfg(tiny_root, tmp_path / "full", *extra), progress=False)
    full.train()
    first = Trainer(_cfg(tiny_root, tmp_path / "cut", *extra), progress=False)
    first.train(stop_after_epoch=1)
    assert not (tmp_path / "cut" / "metrics.json").exists()
    second = Trainer(_cfg(tiny_root, tmp_path / "cut", *extra), resume=True, progress=False)
    assert (second.epoch, second.step) == (1, 4)
    second.train()
    assert len(full.step_losses) == 8
    assert first.step_losses + second.step_losses == full.step_losses  # bit-exact on CPU
    a = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "cut" / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    # the log of the resumed run is the log of the uninterrupted one
    strip = lambda rows: [(r["step"], r["phase"], r["loss"], r["lr"], r["val_abs_rel"]) for r in rows]  # noqa: E731
    assert strip(_rows(tmp_path / "cut" / "log.csv")) == strip(_rows(tmp_path / "full" / "log.csv"))
    m_full = json.loads((tmp_path / "full" / "metrics.json").read_text())
    m_cut = json.loads((tmp_path / "cut" / "metrics.json").read_text())
    assert m_cut["best"] == m_full["best"] and m_cut["steps"] == 8


def test_run_folder_guards(tiny_root, tmp_path):
    cfg = _cfg(tiny_root, tmp_path / "run", "train.epochs=1")
    with pytest.raises(FileNotFoundError, match="--resume: no .*checkpoint.pt"):
        Trainer(cfg, resume=True, progress=False)
    Trainer(cfg, progress=False).train()
    with pytest.raises(FileExistsError, match="already holds a run"):
        Trainer(cfg, progress=False)
    with pytest.raises(FileNotFoundError, match="data.root: .*does not exist"):
        Trainer(_cfg(tmp_path / "missing", tmp_path / "r2"), progress=False)
    with pytest.raises(ValueError, match="model: .*unknown model 'nope'"):
        Trainer(_cfg(tiny_root, tmp_path / "r3", "model.name=nope"), progress=False)


def test_best_tracker_min_max_and_ties():
    t = BestTracker("abs_rel", "min")
    seq = [0.5, 0.2, 0.3, 0.2, float("nan"), 0.25]
    assert [t.update(i + 1, {"abs_rel": v}) for i, v in enumerate(seq)] == [True, True, False, False, False, False]
    assert (t.epoch, t.value) == (2, 0.2)
    u = BestTracker("d1", "max")
    assert [u.update(i + 1, {"d1": v}) for i, v in enumerate([0.1, 0.7, 0.6, 0.8])] == [True, True, False, True]
    assert u.epoch == 4
    with pytest.raises(KeyError, match="'rmse' is not among the validation metrics"):
        BestTracker("rmse").update(1, {"abs_rel": 0.1})


def test_best_checkpoint_is_the_best_epochs_weights(tiny_root, tmp_path, monkeypatch):
    """Feed a sequence of validation metrics; model/ must hold the weights of the epoch with the lowest one."""
    sequence = iter([0.5, 0.2, 0.3, 0.25])
    snapshots = {}

    def fake_validate(self):
        snapshots[self.epoch] = {k: v.clone() for k, v in self.model.state_dict().items()}
        self.last_metrics = {"abs_rel": next(sequence), "d1": 0.5}
        return self.last_metrics

    monkeypatch.setattr(Trainer, "validate", fake_validate)
    out = tmp_path / "run"
    trainer = Trainer(_cfg(tiny_root, out, "train.epochs=4"), progress=False)
    summary = trainer.train()
    assert summary["best"]["epoch"] == 2 and summary["best"]["value"] == 0.2
    best = load_any(out / "model").state_dict()
    assert all(torch.equal(best[k], snapshots[2][k]) for k in best)
    assert not all(torch.equal(best[k], snapshots[4][k]) for k in best)
    last = load_any(out / "last").state_dict()
    assert all(torch.equal(last[k], snapshots[4][k]) for k in last)


def test_train_command_with_overrides_and_config_errors(tiny_root, tmp_path):
    cfg_file = tmp_path / "tiny.yaml"
    cfg_file.write_text("model: {name: engine_tiny}\nloss: {name: l1}\n"
                        "train: {epochs: 1, batch_size: 4, num_workers: 0, tensorboard: false}\n")
    runner = CliRunner()
    out = tmp_path / "run"
    res = runner.invoke(app, ["train", str(cfg_file), f"data.root={tiny_root}", f"out={out}", "optim.lr=1e-3",
                              "--no-progress"])
    assert res.exit_code == 0, res.output
    assert (out / "model" / "config.json").is_file()
    assert load_config(out / "config.yaml").optim.lr == 1e-3
    res = runner.invoke(app, ["train", str(cfg_file), f"data.root={tiny_root}", f"out={out}", "--resume",
                              "--no-progress"])
    assert res.exit_code == 0, res.output  # nothing left to do: already at train.epochs
    res = runner.invoke(app, ["train", str(cfg_file), "optim.lr=fast"])
    assert res.exit_code == 2 and "optim.lr: input should be a valid number" in res.output
    res = runner.invoke(app, ["train", str(cfg_file), f"data.root={tiny_root}", f"out={out}", "--no-progress"])
    assert res.exit_code == 2 and "already holds a run" in res.output  # bad usage (issue 25)


def test_synthetic_data_is_rendered_when_root_is_missing(tmp_path):
    root = tmp_path / "synth"
    cfg = load_config(None, [*BASE, f"data.root={root}", f"out={tmp_path / 'run'}", "train.epochs=1",
                             "data.synthetic.sequences=3", "data.synthetic.frames=2", "data.synthetic.size=32x24"])
    summary = Trainer(cfg, progress=False).train()
    assert (root / "dataset.json").is_file() and len((root / "train.txt").read_text().split()) == 2
    assert summary["best"]["epoch"] == 1 and summary["final"]["metrics"]["count"] == 2  # the val sequence


SYNTH_CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*_synth.yaml"))


@pytest.mark.parametrize("path", SYNTH_CONFIGS, ids=[p.stem for p in SYNTH_CONFIGS])
def test_shipped_synthetic_configs_run_one_step(path, tmp_path):
    """Each ready config builds its real model, loss, optimiser, schedule and data, and takes a step.

    The shipped file must validate as it is and train at its model's native size; the step itself runs on
    96x64 renders (``data.size``) so that the four configs take seconds: the model is built as shipped and
    validation still resizes to its native input."""
    shipped = load_config(path)
    cfg = load_config(path, [f"data.root={tmp_path / 'data'}", f"out={tmp_path / 'run'}", "train.epochs=1",
                             "train.max_steps_per_epoch=1", "train.batch_size=2", "train.num_workers=0",
                             "train.tensorboard=false", "train.save_last=false", "data.synthetic.sequences=3",
                             "data.synthetic.frames=1", "data.synthetic.size=96x64", "data.size=96x64"])
    trainer = Trainer(cfg, progress=False, verbose=False)
    assert parse_size(shipped.data.size) == trainer.model.input_size
    assert isinstance(trainer.loss_fn, LOSSES[shipped.loss.name])
    summary = trainer.train()
    assert len(trainer.step_losses) == 1 and math.isfinite(trainer.step_losses[0])
    assert summary["final"]["metrics"]["count"] == 1 and (tmp_path / "run" / "model" / "config.json").is_file()


def test_cpu_bf16_autocast(tiny_root, tmp_path):
    trainer = Trainer(_cfg(tiny_root, tmp_path / "run", "train.epochs=1", "train.cpu_bf16=true"), progress=False)
    assert trainer.amp_dtype is torch.bfloat16 and not trainer.scaler.is_enabled()
    trainer.train()
    assert all(math.isfinite(v) for v in trainer.step_losses)
    assert next(trainer.model.parameters()).dtype == torch.float32  # master weights stay fp32


def test_grad_scaler_unscales_before_clipping(tiny_root, tmp_path):
    """The float16 path's GradScaler (a power-of-two scale) with clipping must give the unscaled update."""
    extra = ["train.epochs=1", "train.grad_clip=0.01", "data.val_split=null", "optim.name=sgd", "optim.lr=1.0"]
    plain = Trainer(_cfg(tiny_root, tmp_path / "a", *extra), progress=False)
    plain.train()
    scaled = Trainer(_cfg(tiny_root, tmp_path / "b", *extra), progress=False)
    scaled.scaler = torch.amp.GradScaler("cpu", init_scale=2.0**12, enabled=True)
    scaled.train()
    assert scaled.scaler.get_scale() == 2.0**12  # no overflow, no skipped step
    assert scaled.step_losses == pytest.approx(plain.step_losses, rel=1e-6)
    for k, v in plain.model.state_dict().items():
        torch.testing.assert_close(scaled.model.state_dict()[k], v, rtol=1e-5, atol=1e-7)


def test_given_model_and_dataset_with_callbacks_and_no_files(tiny_root, tmp_path):
    """The in-process path fine-tuning uses: an existing model and dataset, ``max_steps`` across epochs, a callback
    seeing every step, nothing written; the model keeps its weights at the start (no output initialisation)."""
    from rtdepth.engine import TrainCallback
    from rtdepth.models import create_model

    class Count(TrainCallback):
        def __init__(self) -> None:
            self.backward = self.step = 0
            self.grads_seen = True

        def after_backward(self, trainer: Trainer) -> None:
            self.backward += 1
            self.grads_seen &= all(p.grad is not None for p in trainer.model.parameters() if p.requires_grad)

        def after_step(self, trainer: Trainer) -> None:
            self.step += 1

    model = create_model("engine_tiny")
    start = {k: v.clone() for k, v in model.state_dict().items()}
    train_set = open_split(load_config(None, [f"data.root={tiny_root}"]).data, "train")  # 8 samples
    out = tmp_path / "never"
    cfg = _cfg(tiny_root, out, "train.max_steps=7", "train.batch_size=3", "data.val_split=null")  # 2 steps / epoch
    trainer = Trainer(cfg, model=model, train_set=train_set, callbacks=[counter := Count()], files=False,
                      progress=False, verbose=False)
    assert trainer.model is model and all(torch.equal(v, model.state_dict()[k]) for k, v in start.items())
    assert (trainer.steps_per_epoch, cfg.train.epochs, trainer.total_steps) == (2, 4, 7)
    trainer.train()
    assert trainer.step == 7 and len(trainer.step_losses) == 7
    assert (counter.backward, counter.step, counter.grads_seen) == (7, 7, True)
    assert not out.exists()
    with pytest.raises(ValueError, match="resume"):
        Trainer(cfg, model=model, resume=True)


# --- train.ema: the moving average of the weights --------------------------------------------------------
def test_ema_average_computed_by_hand():
    from rtdepth.engine.trainer import build_ema, ema_decay

    assert ema_decay(0.99, 1) == pytest.approx(2 / 11) and ema_decay(0.9, 1000) == 0.9
    model = torch.nn.Sequential(torch.nn.Linear(2, 1), torch.nn.BatchNorm1d(1))
    ws = [torch.tensor([[1.0, -2.0]]), torch.tensor([[3.0, 0.0]]), torch.tensor([[-1.0, 4.0]])]
    ema = build_ema(model, 0.5)
    for i, w in enumerate(ws):
        with torch.no_grad():
            model[0].weight.copy_(w)
            model[1].running_mean.fill_(float(i))
            model[1].num_batches_tracked.fill_(10 * i)
        ema.update_parameters(model)
    b1, b2 = 2 / 11, min(0.5, 3 / 12)  # the second update averages one set, the third two
    expect = b2 * (b1 * ws[0] + (1 - b1) * ws[1]) + (1 - b2) * ws[2]
    assert torch.allclose(ema.module[0].weight, expect)
    assert ema.module[1].running_mean.item() == pytest.approx(b2 * (1 - b1) * 1.0 + (1 - b2) * 2.0)
    assert int(ema.module[1].num_batches_tracked) == 20  # integer buffers: the current value
    assert ema.module[0].weight.data_ptr() != model[0].weight.data_ptr()


def test_ema_run_validates_and_saves_the_average_and_resumes_exactly(tiny_root, tmp_path):
    extra = ["train.epochs=2", "train.ema=0.9", "sched.name=onecycle", "train.seed=3"]
    full = Trainer(_cfg(tiny_root, tmp_path / "full", *extra), progress=False)
    summary = full.train()
    saved = load_any(tmp_path / "full" / "last").state_dict()
    avg, raw = full.ema.module.state_dict(), full.model.state_dict()
    assert all(torch.equal(saved[k], avg[k]) for k in saved)
    assert any(not torch.equal(avg[k], raw[k]) for k in raw if raw[k].is_floating_point())
    again = evaluate(load_any(tmp_path / "full" / "last"), open_split(full.cfg.data, "val"), progress=False)
    assert again["abs_rel"] == pytest.approx(summary["final"]["metrics"]["abs_rel"], rel=1e-6)
    first = Trainer(_cfg(tiny_root, tmp_path / "cut", *extra), progress=False)
    first.train(stop_after_epoch=1)
    second = Trainer(_cfg(tiny_root, tmp_path / "cut", *extra), resume=True, progress=False)
    second.train()
    cut = load_any(tmp_path / "cut" / "last").state_dict()
    assert all(torch.equal(cut[k], saved[k]) for k in saved)  # the average continues exactly too
    with pytest.raises(ValueError, match="without train.ema"):
        plain = _cfg(tiny_root, tmp_path / "plain", "train.epochs=2")
        Trainer(plain, progress=False).train(stop_after_epoch=1)
        Trainer(_cfg(tiny_root, tmp_path / "plain", "train.epochs=2", "train.ema=0.9"), resume=True,
                progress=False)


# --- resume after a SIGKILL: mid-epoch, and in the middle of writing the checkpoint ---------------------------
_KILL_TRAIN = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import test_engine_support as s
s.register_tiny()
import torch
from rtdepth.engine import Trainer, load_config
from rtdepth.engine import trainer as T
mode, marker, overrides = sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
if mode == "mid_epoch":  # slow steps, so that the kill lands inside an epoch
    step = T.Trainer.train_step
    def slow(self, batch):
        out = step(self, batch)
        time.sleep(0.2)
        return out
    T.Trainer.train_step = slow
else:  # the second checkpoint write stops half way: a torn temporary file beside the last good checkpoint
    save, calls = torch.save, []
    def torn(obj, f, *a, **k):
        if "checkpoint.pt" in str(f):
            calls.append(f)
            if len(calls) == 2:
                with open(f, "wb") as fh:
                    fh.write(b"\x80\x02half a checkpoint")
                open(marker, "w").close()
                time.sleep(600)
        return save(obj, f, *a, **k)
    torch.save = torn
Trainer(load_config(None, overrides), progress=False).train()
"""

_RESUME_EXTRA = ["train.epochs=3", "model.options.dropout=0.2", "data.augment=ori+flip+brightness",
                 "data.size=24x16", "data.fit=crop", "sched.name=onecycle", "optim.amsgrad=true", "train.seed=5"]


@pytest.fixture(scope="module")
def uninterrupted(tiny_root, tmp_path_factory):
    from test_engine_support import register_tiny

    register_tiny()
    out = tmp_path_factory.mktemp("full") / "run"
    Trainer(_cfg(tiny_root, out, *_RESUME_EXTRA), progress=False).train()
    return out


def _kill_child(tiny_root: Path, out: Path, mode: str) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    marker = out.parent / f"{mode}.marker"
    overrides = [*BASE, f"data.root={tiny_root}", f"out={out}", *_RESUME_EXTRA]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    proc = subprocess.Popen([sys.executable, "-c", _KILL_TRAIN, str(Path(__file__).parent), mode, str(marker),
                             json.dumps(overrides)], env=env, stderr=subprocess.PIPE)
    log = out / "log.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if mode == "mid_epoch" and log.is_file() and log.read_text().count(",train,") >= 6:
            break  # 6 of the 12 steps: half way through epoch 2 (4 steps an epoch)
        if mode == "checkpoint" and marker.exists():
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]


def _assert_same_run(a: Path, b: Path) -> None:
    ca = torch.load(a / "checkpoint.pt", weights_only=False)
    cb = torch.load(b / "checkpoint.pt", weights_only=False)
    assert (cb["epoch"], cb["step"]) == (ca["epoch"], ca["step"]) == (3, 12)
    for part in ("model", "optimizer"):
        fa, fb = ca[part], cb[part]
        if part == "optimizer":
            fa, fb = ({k: v for p in d["state"].values() for k, v in p.items()} for d in (fa, fb))
        assert fa.keys() == fb.keys() and all(torch.equal(torch.as_tensor(fa[k]), torch.as_tensor(fb[k])) for k in fa)
    for folder in ("model", "last"):
        assert (a / folder / "model.safetensors").read_bytes() == (b / folder / "model.safetensors").read_bytes()
    strip = lambda rows: [(r["step"], r["phase"], r["loss"], r["lr"], r["val_abs_rel"]) for r in rows]  # noqa: E731
    assert strip(_rows(b / "log.csv")) == strip(_rows(a / "log.csv"))
    ma, mb = (json.loads((p / "metrics.json").read_text()) for p in (a, b))
    assert mb["best"] == ma["best"] and mb["final"]["metrics"] == ma["final"]["metrics"] and mb["steps"] == 12


@pytest.mark.parametrize("mode", ["mid_epoch", "checkpoint"])
def test_sigkill_then_resume_equals_an_uninterrupted_run(mode, tiny_root, tmp_path, uninterrupted):
    """Checkpoints are written at epoch ends: a kill mid-epoch 2 or while epoch 2's checkpoint is being
    written leaves epoch 1's checkpoint, and ``--resume`` from it ends bit-exact with the uninterrupted run."""
    out = tmp_path / "run"
    _kill_child(tiny_root, out, mode)
    assert not (out / "metrics.json").exists()
    kept = torch.load(out / "checkpoint.pt", weights_only=False)
    assert (kept["epoch"], kept["step"]) == (1, 4)  # the last complete checkpoint, not the torn one
    if mode == "checkpoint":
        torn = [p for p in out.iterdir() if p.name.startswith(".checkpoint.pt.")]
        assert len(torn) == 1 and torn[0].read_bytes().startswith(b"\x80\x02half")
    else:
        assert _rows(out / "log.csv")[-1]["step"] in {"6", "7"}  # killed with epoch 2 part done
    resumed = Trainer(_cfg(tiny_root, out, *_RESUME_EXTRA), resume=True, progress=False)
    assert (resumed.epoch, resumed.step) == (1, 4)
    resumed.train()
    _assert_same_run(uninterrupted, out)
