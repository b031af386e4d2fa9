"""Distillation (``train.teacher``): the student's loss is computed against the teacher's depth, by value."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from rtdepth.engine import Trainer, load_config
from rtdepth.engine.config import ConfigError
from rtdepth.engine.data import collate_samples
from rtdepth.engine.distill import Teacher, distill_loss
from rtdepth.models import create_model
from test_engine_support import tiny_model, write_folder_dataset  # noqa: F401  (fixture)

pytestmark = pytest.mark.usefixtures("tiny_model")

BASE = ["model.name=engine_tiny", "loss.name=l1", "optim.lr=1e-2", "train.batch_size=2", "train.num_workers=0",
        "train.tensorboard=false", "sched.name=none", "train.epochs=1", "data.size=32x24"]
F_C = 20.0  # the teacher's canonical focal length (pixels at its 24×32 input)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return write_folder_dataset(tmp_path_factory.mktemp("data") / "tiny", n_train=4, n_val=2)


@pytest.fixture()
def teacher_dir(tmp_path_factory) -> Path:
    """A canonical-camera tiny model with its own random weights, saved as a model folder."""
    torch.manual_seed(123)
    model = create_model("engine_tiny", canonical_focal=F_C, max_depth=10.0)
    return model.save_pretrained(tmp_path_factory.mktemp("teacher") / "t")


def _l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """mean |upsample(pred) − target| over ``mask``, written out (not rtdepth.losses)."""
    up = F.interpolate(pred, size=target.shape[-2:], mode="bilinear", align_corners=False)
    return (up - target).abs()[mask].mean()


def _in_range(d: torch.Tensor) -> torch.Tensor:
    return (d > 0) & (d >= 0.1) & (d <= 10.0)  # the tiny dataset's depth range (dataset.json)


def test_teacher_depth_is_the_teachers_canonical_depth_in_each_samples_camera(teacher_dir):
    teacher = Teacher(str(teacher_dir))
    assert teacher.needs_camera
    torch.manual_seed(0)
    image = torch.rand(2, 3, 48, 64)
    K = torch.tensor([[[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]], [[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]]])
    got = teacher(image, K)
    # by hand: resize to the 24×32 input (antialiased), canonical depth × f_in / f_c, upsample to 48×64
    x = F.interpolate(image, size=(24, 32), mode="bilinear", align_corners=False, antialias=True)
    with torch.no_grad():
        d_c = teacher.model(x)  # no focal: the canonical camera's depth
    f_in = torch.tensor([40.0, 80.0]) * 32 / 64
    want = F.interpolate(d_c * (f_in / F_C).view(2, 1, 1, 1), size=(48, 64), mode="bilinear", align_corners=False)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="needs each training sample's intrinsics K"):
        teacher(image, None)


@pytest.mark.parametrize("weight", [1.0, 0.25])
def test_student_loss_is_computed_against_the_teachers_output(root, teacher_dir, tmp_path, weight):
    cfg = load_config(None, [*BASE, f"data.root={root}", f"out={tmp_path / 'run'}", f"train.teacher={teacher_dir}",
                             f"train.teacher_weight={weight}"])
    trainer = Trainer(cfg, progress=False, verbose=False)
    batch = next(iter(trainer.loader))
    image, gt = batch["image"], batch["depth"]
    with torch.no_grad():
        pred = trainer.model(image)  # the student before its step (no BatchNorm, no dropout: same as in train_step)
        t = Teacher(str(teacher_dir)).model
        f_in = batch["K"][:, 0, 0] * 32 / image.shape[-1]
        x = F.interpolate(image, size=(24, 32), mode="bilinear", align_corners=False,
                          antialias=image.shape[-1] > 32)
        target = F.interpolate(t(x, f_in), size=gt.shape[-2:], mode="bilinear", align_corners=False)
    want = weight * _l1(pred, target, _in_range(target)) + (1 - weight) * _l1(pred, gt, _in_range(gt))
    assert _in_range(gt).any()
    assert not torch.allclose(target, gt)  # the two targets differ, so the weight is visible in the value
    got = trainer.train_step(batch)
    assert got == pytest.approx(float(want), rel=1e-5)
    summary_teacher = trainer._summary()["teacher"]
    assert summary_teacher["teacher"] == str(teacher_dir) and summary_teacher["weight"] == weight


def test_a_source_without_ground_truth_is_learned_from_the_teacher_alone(root, teacher_dir, tmp_path):
    mix = f"data.mix=[{{kind: folder, root: {root}, split: train, ground_truth: false}}]"
    cfg = load_config(None, [*BASE, f"data.root={root}", f"out={tmp_path / 'run'}", f"train.teacher={teacher_dir}",
                             "train.teacher_weight=0.25", mix])
    trainer = Trainer(cfg, progress=False, verbose=False)
    n = len(trainer.train_set.datasets[0])
    samples = [trainer.train_set[n + i] for i in range(2)]  # the mixed-in source: its depth is dropped
    assert all(float(s["depth"].abs().sum()) == 0.0 and s["meta"]["ground_truth"] is False for s in samples)
    assert float(trainer.train_set[0]["depth"].sum()) > 0  # the main split keeps its ground truth
    batch = collate_samples(samples)
    with torch.no_grad():
        pred = trainer.model(batch["image"])
        target = trainer.teacher(batch["image"], batch["K"])
    # no ground-truth pixel in the batch: the teacher's term alone, whatever the weight
    assert trainer.train_step(batch) == pytest.approx(float(_l1(pred, target, _in_range(target))), rel=1e-5)


def test_distill_loss_mixes_and_checks_its_weight():
    loss = lambda p, t, m: (p - t).abs()[m].mean()  # noqa: E731
    p, gt, t = torch.full((1, 1, 2, 2), 2.0), torch.full((1, 1, 2, 2), 1.0), torch.full((1, 1, 2, 2), 4.0)
    m = torch.ones_like(p, dtype=torch.bool)
    assert float(distill_loss(loss, p, gt, m, t, m, 0.25)) == pytest.approx(0.25 * 2 + 0.75 * 1)
    assert float(distill_loss(loss, p, gt, ~m, t, m, 0.25)) == pytest.approx(2.0)  # no GT pixel: teacher only
    with pytest.raises(ValueError, match=r"teacher_weight must lie in \[0, 1\]"):
        distill_loss(loss, p, gt, m, t, m, 1.5)


def test_config_errors_name_the_field(root, tmp_path):
    mix = f"data.mix=[{{kind: folder, root: {root}, ground_truth: false}}]"
    with pytest.raises(ConfigError, match=r"ground_truth: false needs train.teacher"):
        load_config(None, [*BASE, f"data.root={root}", mix])
    with pytest.raises(ConfigError, match="teacher_weight"):
        load_config(None, [*BASE, "train.teacher=fastdepth_nyu_metric", "train.teacher_weight=2"])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Trainer(load_config(None, [*BASE, f"data.root={root}", f"out={tmp_path / 'x'}",
                                   f"train.teacher={tmp_path / 'nowhere'}"]), progress=False)


def test_the_shipped_nyu_teacher_resolves_by_name():
    teacher = Teacher("fastdepth_nyu_metric")
    assert teacher.needs_camera and teacher.describe()["canonical_focal"] == pytest.approx(199.12)
    image = torch.rand(1, 3, 96, 128)
    K = torch.tensor([[[130.0, 0, 63.5], [0, 130.0, 47.5], [0, 0, 1]]])
    d1, d2 = teacher(image, K), teacher(image, K * torch.tensor([[2.0], [2.0], [1.0]]))
    torch.testing.assert_close(d2, 2 * d1, rtol=1e-5, atol=1e-6)  # twice the focal length, twice as far
