"""The canonical-camera transform (rtdepth.models.canonical) and its use by models, inference and evaluation."""

from __future__ import annotations

import math

import pytest
import torch

from rtdepth.data.sample import make_sample
from rtdepth.engine.data import resize_sample
from rtdepth.engine.evaluate import evaluate
from rtdepth.engine.inference import infer_images
from rtdepth.models import create_model, load_model
from rtdepth.models.canonical import focal_from_fov, from_canonical, input_focal, to_canonical


def test_focal_from_fov_hand_computed():
    assert focal_from_fov(90.0, 640) == pytest.approx(320.0)
    assert focal_from_fov(60.0, 256) == pytest.approx(128.0 / math.tan(math.radians(30.0)))
    with pytest.raises(ValueError, match="field of view"):
        focal_from_fov(180.0, 640)


def test_to_and_from_canonical_round_trip_and_values():
    d = torch.rand(2, 1, 4, 5) * 5 + 0.5
    f = torch.tensor([200.0, 400.0])
    dc = to_canonical(d, f, 250.0)
    assert torch.allclose(dc[0], d[0] * 1.25) and torch.allclose(dc[1], d[1] * 0.625)
    assert torch.allclose(from_canonical(dc, f, 250.0), d)
    assert input_focal(585.0, 640, 256) == pytest.approx(234.0)
    with pytest.raises(ValueError, match="one per image"):
        to_canonical(d, [1.0, 2.0, 3.0], 250.0)


def _model(canonical: float | None = 250.0):
    torch.manual_seed(0)
    opts = {"width": 0.25, "input_size": (64, 96)} if canonical is None else \
        {"width": 0.25, "input_size": (64, 96), "canonical_focal": canonical}
    return create_model("speed", **opts).eval()


def test_depth_scales_with_the_focal_length_and_config_round_trips(tmp_path):
    model = _model()
    x = torch.rand(1, 3, 64, 96)
    with torch.no_grad():
        base = model(x)  # no focal: the canonical camera
        assert torch.allclose(model(x, 250.0), base)
        assert torch.allclose(model(x, 500.0), 2 * base, rtol=1e-6)  # a 2× longer lens: the same picture is 2× farther
    model.save_pretrained(tmp_path / "m")
    again = load_model(tmp_path / "m")
    assert again.canonical_focal == 250.0 and again.model_config["canonical_focal"] == 250.0
    with pytest.raises(ValueError, match="canonical_focal"):
        create_model("speed", width=0.25, canonical_focal=-1.0)


def test_a_frame_resized_with_its_intrinsics_gives_the_same_metric_depth():
    """One frame at 640×480 (fx 585) and resized to 320×240 with K scaled (fx 292.5): predict(..., fx) must give
    the same metric depth. Both reach the network at its input size with the same input focal length, so the
    only difference is resampling: the median relative difference stays below 2 % (1 % typical)."""
    model = _model()
    g = torch.Generator().manual_seed(1)
    low = torch.rand(1, 3, 12, 16, generator=g)  # a smooth image: resizing changes little but is not exact
    big = torch.nn.functional.interpolate(low, size=(480, 640), mode="bilinear", align_corners=False)
    small = torch.nn.functional.interpolate(big, size=(240, 320), mode="bilinear", align_corners=False, antialias=True)
    d_big = model.predict(big, fx=585.0)
    d_small = model.predict(small, fx=292.5)
    d_big_at_small = torch.nn.functional.interpolate(d_big, size=(240, 320), mode="bilinear", align_corners=False)
    rel = ((d_small - d_big_at_small).abs() / d_big_at_small).median()
    assert rel < 0.02
    # and ignoring the focal length would be wrong by the lens ratio: fx 585 at 640 px vs the canonical 250 at 96 px
    d_ignored = model.predict(big, fx=250.0 * 640 / 96)  # the canonical camera itself
    assert torch.allclose(d_big / d_ignored, torch.full_like(d_big, 585.0 * 96 / 640 / 250.0), rtol=1e-5)
    # no camera given: the assumed camera of the predict contract (60° horizontal field of view), not the canonical
    assert torch.allclose(model.predict(big), model.predict(big, fx=focal_from_fov(60.0, 640)), rtol=1e-6)


def test_inference_and_evaluation_use_each_sample_focal_length():
    model = _model()
    img = torch.rand(3, 64, 96)
    a, b = infer_images(model, [img, img], fx=[125.0, 500.0])
    assert torch.allclose(b, 4 * a, rtol=1e-5)
    # evaluate: ground truth = the prediction at the sample's own fx → exact; scaled K → off by the ratio
    pred = model.predict(img[None], fx=300.0)[0]
    K = torch.tensor([[300.0, 0, 48], [0, 300.0, 32], [0, 0, 1]]).numpy()
    s = make_sample(img.permute(1, 2, 0).numpy(), pred[0].numpy(), {"dataset": "t", "name": "x", "min_depth": 1e-3,
                                                                  "max_depth": 100.0},
                    K=K)
    assert evaluate(model, [s], progress=False)["abs_rel"] < 1e-4
    s2 = dict(s, K=s["K"] * torch.tensor([[2.0, 1, 1], [1, 2.0, 1], [1, 1, 1]]))
    assert evaluate(model, [s2], progress=False)["abs_rel"] == pytest.approx(1.0, rel=1e-3)
    # resizing the sample with its intrinsics (resize_sample scales K) leaves the metrics nearly unchanged
    small = resize_sample(s, (32, 48))
    assert abs(evaluate(model, [small], progress=False)["abs_rel"] - 0.0) < 0.05


def test_a_model_without_canonical_focal_ignores_fx():
    model = _model(canonical=None)
    img = torch.rand(3, 64, 96)
    a, b = infer_images(model, [img, img], fx=[125.0, 500.0])
    assert torch.allclose(a, b)


def test_exported_onnx_carries_the_canonical_camera(tmp_path):
    """The ONNX graph outputs canonical depth; its metadata names f_c and the runtime maps back with fx."""
    from rtdepth.deploy.export import export_onnx
    from rtdepth.deploy.runtime import load_runtime

    model = _model()
    export_onnx(model, tmp_path / "m.onnx", verify=False)
    rt = load_runtime(tmp_path / "m.onnx", threads=1)
    assert rt.canonical_focal == 250.0
    img = torch.rand(1, 3, 120, 160)
    want = model.predict(img, fx=140.0)
    got = rt.predict(img, fx=140.0)
    assert torch.allclose(got, want, rtol=1e-3, atol=1e-4)
    a, b = infer_images(rt, [img[0], img[0]], fx=[140.0, 280.0])
    assert torch.allclose(b, 2 * a, rtol=1e-5)


def test_the_trainer_hands_each_sample_focal_length_to_a_canonical_model(tmp_path):
    """A spy on ``forward``: every training step of a canonical-camera model receives ``K[:, 0, 0]`` of its batch
    (at the training size), one value per sample; a trainer that drops it would pass ``None``."""
    from test_engine_support import write_folder_dataset

    from rtdepth.engine import Trainer, load_config

    root = write_folder_dataset(tmp_path / "data", n_train=4, n_val=1)
    cfg = load_config(None, ["loss.name=l1", "train.batch_size=2", "train.num_workers=0", "train.epochs=1",
                             "train.tensorboard=false", "sched.name=none", f"data.root={root}",
                             f"out={tmp_path / 'run'}"])
    model = create_model("speed", width=0.25, input_size=(64, 96), canonical_focal=F_C_TRAIN)
    seen: list[torch.Tensor | None] = []
    forward = model.forward

    def spy(image, focal=None):
        if model.training:
            seen.append(None if focal is None else torch.as_tensor(focal).detach().clone())
        return forward(image, focal)

    model.forward = spy
    trainer = Trainer(cfg, model=model, progress=False, files=False)
    want = {round(float(trainer.train_set[i]["K"][0, 0]), 4) for i in range(len(trainer.train_set))}
    trainer.train()
    assert seen and all(f is not None for f in seen)
    assert all(f.numel() == 2 for f in seen)  # one focal length per sample of the batch
    assert {round(float(v), 4) for f in seen for v in f} <= want


F_C_TRAIN = 250.0


def test_focal_checks_name_the_value_and_accept_any_positive_focal():
    from rtdepth.models.canonical import check_focal

    assert check_focal(0.5) == 0.5  # a focal below one pixel is odd but valid
    for bad in (0.0, -2.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"^focal length must be a positive number of pixels"):
            check_focal(bad)
    with pytest.raises(ValueError, match=r"^fx must be a positive number of pixels, got 0.0"):
        input_focal(0.0, 640, 96)
    d = torch.ones(3, 1, 2, 2)
    assert torch.equal(to_canonical(d, 125.0, 250.0), 2 * d)  # one focal for a batch of three
    assert torch.equal(from_canonical(d, [125.0, 250.0, 500.0], 250.0)[:, 0, 0, 0], torch.tensor([0.5, 1.0, 2.0]))
    with pytest.raises(ValueError, match=r"^focal: one value or one per image \(3\), got 2$"):
        to_canonical(d, [1.0, 2.0], 250.0)
