"""Every registered real-time model trains: a short run lowers the validation error and ends below the constant
baseline (the training set's median depth everywhere).

A small set keeps each model's run to seconds on one thread: 6 rendered rooms × 6 frames (rendered at 128×64);
frames 0–4 of each room train (30 frames: 7 steps an epoch), frame 5 validates (unseen views of seen rooms: what a
few dozen steps can learn). Every model runs at a 32×64 input — the smallest multiples of 32, a third of the
pixels of the benchmark's 64×96 — except MonoDepth at 64×64 (``INPUT``), with the same recipe (SPEED's loss, Adam
with a one-cycle schedule peaking at 2e-3 after a 20 % warm-up — EMTNet's attention diverges without it —
gradients clipped at norm 1, batch 4); only the number of steps differs, sized so that each model takes about
the same time (the slow ones get fewer steps), and full-width EMTNet peaks at a lower learning rate (``LR``).
The longer runs on a larger set with held-out rooms are in ``benchmarks/train_evidence.py``
(docs/BENCHMARKS.md).
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from rtdepth.engine import Trainer, evaluate, load_config
from rtdepth.engine.baseline import ConstantDepth
from rtdepth.engine.data import open_split
from rtdepth.engine.finetune import median_depth
from rtdepth.models import create_model, list_models

#: optimisation steps per model (the slow ones get fewer: about the same CPU time each); models not listed get
#: DEFAULT_STEPS
STEPS = {"speed_050": 60, "fastdepth": 42, "monodepth": 28, "monodepth_r50": 28,
         "emtnet": 14, "emtnet_sa": 21, "emtnet_s": 28}
DEFAULT_STEPS = 35
#: peak learning rate 2e-3, except full-width EMTNet: at 2e-3 its output saturates at max_depth within a few Adam
#: steps (the sigmoid's gradient then vanishes and it never recovers)
LR = {"emtnet": 3e-4, "emtnet_sa": 3e-4}
REALTIME = list_models(tag="realtime")
#: the model input (and the data's size), (H, W): 32×64, the smallest multiples of 32; MonoDepth's decoder
#: reflection-pads its stride-32 map, which needs at least 2 pixels a side, so MonoDepth runs at 64×64
INPUT = {"monodepth": (64, 64), "monodepth_r50": (64, 64)}
DEFAULT_INPUT = (32, 64)
#: variants that differ from another only in their default input size build the same network at a given input
#: (checked below), so that model's run covers them
SAME_AS = {"speed_96x128": "speed"}
TRAINED = [n for n in REALTIME if n not in SAME_AS]


def _build(name: str, seed: int = 0):
    import torch

    H, W = INPUT.get(name, DEFAULT_INPUT)
    torch.manual_seed(seed)
    return create_model(name, input_size=[H, W], min_depth=0.1, max_depth=10.0)


@pytest.mark.parametrize("name", sorted(SAME_AS))
def test_a_covered_variant_builds_the_same_network_as_the_trained_one(name):
    import torch

    assert set(TRAINED) | set(SAME_AS) == set(REALTIME) and SAME_AS[name] in TRAINED
    a, b = _build(name), _build(SAME_AS[name])
    assert type(a) is type(b) and repr(a) == repr(b) and a.model_config == b.model_config
    sa, sb = a.state_dict(), b.state_dict()
    assert list(sa) == list(sb)
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    x = torch.rand(2, 3, *INPUT.get(name, DEFAULT_INPUT))
    a.eval(), b.eval()
    with torch.no_grad():
        assert torch.equal(a(x), b(x))


@pytest.fixture(scope="module")
def rooms(tmp_path_factory) -> Path:
    from rtdepth.data.synthetic import render_dataset

    root = tmp_path_factory.mktemp("rooms") / "indoor"
    render_dataset(root, scene="indoor", sequences=6, frames=6, size=(64, 128), seed=7, split="train",
                   progress=False)
    names = (root / "train.txt").read_text().split()
    (root / "fit.txt").write_text("\n".join(n for n in names if not n.endswith("f0005")) + "\n")
    (root / "heldout.txt").write_text("\n".join(n for n in names if n.endswith("f0005")) + "\n")
    return root


def _val_abs_rel(out: Path) -> list[float]:
    with (out / "log.csv").open(newline="") as f:
        return [float(r["val_abs_rel"]) for r in csv.DictReader(f) if r["phase"] == "val"]


@pytest.mark.slow
@pytest.mark.parametrize("name", TRAINED)
def test_short_run_lowers_validation_error_below_the_constant_baseline(name, rooms, tmp_path):
    H, W = INPUT.get(name, DEFAULT_INPUT)
    epochs = -(-STEPS.get(name, DEFAULT_STEPS) // 7)  # 30 frames, batch 4, drop_last: 7 steps an epoch
    cfg = load_config(None, [
        f"model.name={name}", f"model.options={{input_size: [{H}, {W}], min_depth: 0.1, max_depth: 10.0}}",
        f"data.root={rooms}", "data.train_split=fit", "data.val_split=heldout", f"data.size={W}x{H}",
        "data.augment=null", "loss.name=speed", f"optim.lr={LR.get(name, 2e-3)}", "sched.name=onecycle",
        "sched.pct_start=0.2", "train.grad_clip=1.0",
        "train.batch_size=4", f"train.epochs={epochs}", f"train.val_every={epochs}", "train.num_workers=0",
        "train.val_at_start=true", "train.tensorboard=false", "train.save_last=false", "train.log_every=1000",
        f"out={tmp_path / 'run'}",
    ])
    Trainer(cfg, progress=False, verbose=False).train()
    curve = _val_abs_rel(tmp_path / "run")
    val = open_split(cfg.data, "heldout")
    baseline = evaluate(ConstantDepth(median_depth(open_split(cfg.data, "fit")), input_size=(H, W)), val,
                        progress=False)["abs_rel"]
    print(f"{name}: val abs_rel {curve}, constant baseline {baseline:.4f}")  # shown with pytest -s
    # the head's bias starts at the training median, but random features spread the initial output, so the
    # first validation is near the constant's error, not at it (widest for emtnet_sa: 0.295 against 0.219)
    assert curve[0] == pytest.approx(baseline, rel=0.4)
    assert curve[-1] < curve[0], curve
    assert curve[-1] < baseline, (curve, baseline)
