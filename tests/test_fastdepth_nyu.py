"""``fastdepth_nyu``: the published NYU FastDepth read from its int8 TFLite file and shipped as a model folder.

Checked: the shipped folder loads as the pruned, BN-folded network (widths, parameters, RGB/255 input, licence and
provenance beside it); the layout converters against an independent NHWC convolution written here; hand-made
dequantisation; on the real file (skips without ``../shared`` or the ``tflite`` extra) every conv of PyTorch
against the interpreter's own int8 tensors, the whole network against the interpreter and the ground truth on
the authors' sanity frame, and the importer rebuilding the shipped weights exactly; ONNX Runtime and OpenVINO
giving PyTorch's depth; ``model.init=fastdepth_nyu`` fine-tuning from the shipped weights.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from rtdepth.models import count_parameters, create_model, list_models, load_model
from rtdepth.models.fastdepth import NYU_DECODER_CHANNELS, NYU_ENCODER_CHANNELS
from rtdepth.models.tflite_import import Tensor, conv_weight_to_torch, dequantize, depthwise_weight_to_torch

REPO = Path(__file__).resolve().parents[1]
ASSET = REPO / "src" / "rtdepth" / "assets" / "models" / "fastdepth_nyu"
WEIGHTS = REPO.parent / "shared" / "data" / "real" / "weights" / "fastdepth_nyu_224_int8"
TFLITE = WEIGHTS / "fast_depth_224.tflite"
STEP = 0.0716998  # the file's output quantisation step, metres


@pytest.fixture(scope="module")
def shipped():
    return load_model(ASSET)


@pytest.fixture(scope="module")
def real():
    """``(tflite path, rgb uint8, gt, authors' fp32 prediction)``; skips without the file or the extra."""
    pytest.importorskip("tflite")
    pytest.importorskip("ai_edge_litert")
    if not TFLITE.is_file():
        pytest.skip(f"the FastDepth TFLite file is not at {TFLITE} (it lives beside the repository in shared/)")
    rgb = np.round(np.load(WEIGHTS / "sanity" / "rgb.npy") * 255.0).astype(np.uint8)
    gt = np.load(WEIGHTS / "sanity" / "depth.npy").astype(np.float32)
    pred = np.load(WEIGHTS / "sanity" / "pred.npy").astype(np.float32).reshape(gt.shape)
    return TFLITE, rgb, gt, pred


def _depth(model, rgb: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return model(torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0)[0, 0].numpy()


def test_shipped_folder_is_the_pruned_folded_network_with_its_licence(shipped):
    assert "fastdepth_nyu" in list_models(tag="realtime")
    assert shipped.model_name == "fastdepth_nyu" and shipped.depth_map == "linear"
    assert (shipped.min_depth, shipped.max_depth) == (1e-3, 18.283)
    assert shipped.max_depth == pytest.approx(255 * STEP, abs=1e-3)
    assert torch.equal(shipped.mean.flatten(), torch.zeros(3)) and torch.equal(shipped.std.flatten(), torch.ones(3))
    assert not any(isinstance(m, nn.BatchNorm2d) for m in shipped.modules())  # folded: convs carry biases
    convs = [m for m in shipped.modules() if isinstance(m, nn.Conv2d)]
    assert len(convs) == 38 and all(c.bias is not None for c in convs)
    pw = [c.out_channels for c in convs if c.groups == 1]  # stem, 13 encoder + 5 decoder pointwise, head
    assert tuple(pw) == (*NYU_ENCODER_CHANNELS, *NYU_DECODER_CHANNELS, 1)
    assert count_parameters(shipped) == 1_352_225  # against 3,960,929 unpruned
    assert count_parameters(create_model("fastdepth_nyu")) == count_parameters(shipped)
    licence = (ASSET / "LICENSE").read_text()
    assert "Apache License" in licence and "MIT License" in licence
    source = (ASSET / "SOURCE.md").read_text()
    assert "e8957602750f16ac130210868f4403b38b4042f0d10c00b89ec03fc3dc840125" in source and "518.86" in source
    depth = shipped.predict(torch.rand(1, 3, 120, 160))
    assert depth.shape == (1, 1, 120, 160) and float(depth.min()) >= 1e-3 and float(depth.max()) <= 18.283


def test_metric_folder_is_the_same_weights_with_nyus_camera_at_the_input(shipped):
    from rtdepth.data.camera import focal_from_fov
    from rtdepth.models.fastdepth import nyu_input_focal

    metric = load_model(ASSET.with_name("fastdepth_nyu_metric"))
    # 518.8579 px at 640 wide, ×250/480 (resize), crop 304 wide kept, ×224/304 (resize to the input)
    assert nyu_input_focal() == pytest.approx(518.8579 * 250 / 480 * 224 / 304) == pytest.approx(199.123, abs=1e-3)
    assert metric.canonical_focal == 199.12 and shipped.canonical_focal is None
    a, b = metric.state_dict(), shipped.state_dict()
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    frame = torch.rand(1, 3, 480, 640)
    plain = shipped.predict(frame)
    # the canonical camera itself gives the original model's depth; no camera: the contract's assumed 60° camera
    torch.testing.assert_close(metric.predict(frame, fx=199.12 * 640 / 224), plain)
    torch.testing.assert_close(metric.predict(frame), metric.predict(frame, fx=focal_from_fov(60.0, 640)))
    for fx in (518.8579, 585.0):  # NYU's Kinect seen uncropped (×0.912), 7-Scenes' Kinect
        torch.testing.assert_close(metric.predict(frame, fx=fx), plain * (fx * 224 / 640) / 199.12)
    assert (ASSET.with_name("fastdepth_nyu_metric") / "LICENSE").read_text() == (ASSET / "LICENSE").read_text()


def test_the_variant_defaults_are_the_files_graph_and_widths_are_checked():
    m = create_model("fastdepth_nyu")
    assert m.depth_map == "linear" and m.model_config == {"depth_map": "linear"}
    assert create_model("fastdepth").depth_map == "log_sigmoid"  # the table's depth_map is per variant
    z = torch.tensor([-1.0, 0.0, 2.5, 30.0])
    assert torch.equal(m.logits_to_depth(z), torch.tensor([1e-3, 1e-3, 2.5, 18.283]))  # the ReLU head, in metres
    with pytest.raises(ValueError, match=r"decoder block 3 \(64 channels\) adds encoder layer 3 \(120 channels\)"):
        create_model("fastdepth_nyu", decoder_channels=(200, 256, 64, 56, 16))
    with pytest.raises(ValueError, match=r"encoder_channels must be 14 integers"):
        create_model("fastdepth", encoder_channels=(32, 64))


def _nhwc_conv(x: np.ndarray, k: np.ndarray, b: np.ndarray, stride: int, depthwise: bool) -> np.ndarray:
    """TFLite's VALID convolution, written out: ``y[n,i,j,o] = Σ_{h,w,c} x[n, s·i+h, s·j+w, c]·K[o,h,w,c] + b[o]``
    (dense, ``K`` OHWI) or ``Σ_{h,w} x[n, s·i+h, s·j+w, o]·K[0,h,w,o] + b[o]`` (depthwise, ``K`` 1HWC)."""
    n, H, W, _ = x.shape
    kh, kw = k.shape[1:3]
    ho, wo = (H - kh) // stride + 1, (W - kw) // stride + 1
    out = np.zeros((n, ho, wo, k.shape[3] if depthwise else k.shape[0]))
    for i in range(ho):
        for j in range(wo):
            patch = x[:, i * stride:i * stride + kh, j * stride:j * stride + kw, :]
            out[:, i, j] = (np.einsum("nhwc,hwc->nc", patch, k[0]) if depthwise
                            else np.einsum("nhwc,ohwc->no", patch, k)) + b
    return out


@pytest.mark.parametrize("depthwise,stride", [(False, 1), (False, 2), (True, 1), (True, 2)])
def test_layout_converters_match_an_independent_nhwc_convolution(depthwise, stride):
    rng = np.random.default_rng(3)
    c_in, c_out, ksize = 4, 4 if depthwise else 5, 3
    x = rng.normal(size=(2, 9, 11, c_in)).astype(np.float32)
    k = rng.normal(size=(1, ksize, 5, c_in) if depthwise else (c_out, ksize, 5, c_in)).astype(np.float32)
    b = rng.normal(size=c_out).astype(np.float32)
    want = _nhwc_conv(x.astype(np.float64), k.astype(np.float64), b, stride, depthwise)
    w = depthwise_weight_to_torch(k) if depthwise else conv_weight_to_torch(k)
    assert tuple(w.shape) == ((c_in, 1, ksize, 5) if depthwise else (c_out, c_in, ksize, 5))
    got = torch.nn.functional.conv2d(torch.from_numpy(x).permute(0, 3, 1, 2), w, torch.from_numpy(b),
                                     stride=stride, groups=c_in if depthwise else 1).permute(0, 2, 3, 1).numpy()
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match=r"DEPTHWISE_CONV_2D kernel is \[1,H,W,C\]"):
        depthwise_weight_to_torch(np.zeros((2, 3, 3, 4), np.float32))


def test_dequantize_per_channel_and_per_tensor_by_hand():
    q = np.array([[[[-128, 0, 127]], [[5, -5, 10]]]], np.int8)  # [1, 2, 1, 3]: channels on the last axis
    t = Tensor(0, "w", q.shape, np.int8, np.array([0.5, 0.25, 2.0], np.float32), np.array([0, 0, 1]), 3, q)
    w = dequantize(t)
    assert w[0, 0, 0].tolist() == [-64.0, 0.0, 252.0] and w[0, 1, 0].tolist() == [2.5, -1.25, 18.0]
    one = Tensor(1, "b", (2,), np.int32, np.array([0.1], np.float32), np.array([-3]), 0, np.array([7, -3], np.int32))
    np.testing.assert_allclose(dequantize(one), [1.0, 0.0], atol=1e-6)
    with pytest.raises(ValueError, match="2 scales for shape"):
        dequantize(Tensor(2, "bad", q.shape, np.int8, np.ones(2, np.float32), np.zeros(2, np.int64), 3, q))


def test_read_tflite_refuses_what_is_not_a_tflite_file(tmp_path):
    pytest.importorskip("tflite")
    from rtdepth.models.tflite_import import read_tflite

    bad = tmp_path / "x.tflite"
    bad.write_bytes(b"\x00" * 64)
    with pytest.raises(ValueError, match=r"x\.tflite: not a TFLite flatbuffer"):
        read_tflite(bad)
    with pytest.raises(FileNotFoundError, match="no such TFLite file"):
        read_tflite(tmp_path / "missing.tflite")


def test_every_conv_matches_the_interpreter_on_its_own_int8_tensors(real):
    from rtdepth.models.tflite_import import conv_errors, fastdepth_from_tflite, read_tflite, tflite_interpreter, tflite_predict

    path, rgb, _, _ = real
    model, graph = fastdepth_from_tflite(path), read_tflite(path)
    for reference in (False, True):  # XNNPACK and the reference kernels
        it = tflite_interpreter(path, keep_tensors=True, reference=reference)
        tflite_predict(it, rgb)
        errors = conv_errors(graph, it, model)
        assert len(errors) == 38 and max(errors) <= 0.6, errors  # exact arithmetic: ≤ 0.5 output steps


def test_pytorch_matches_the_int8_file_and_the_ground_truth_on_the_sanity_frame(real, shipped):
    from rtdepth.metrics.depth import depth_metrics
    from rtdepth.models.tflite_import import fastdepth_from_tflite, tflite_interpreter, tflite_predict

    path, rgb, gt, authors = real
    imported = fastdepth_from_tflite(path)
    a, b = imported.state_dict(), shipped.state_dict()
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)  # the folder is the importer's output
    pt = _depth(shipped, rgb)
    tfl = tflite_predict(tflite_interpreter(path), rgb)
    assert tfl.shape == pt.shape == gt.shape == (224, 224)
    err = np.abs(pt - tfl)
    # measured: mean 0.033 m, 99th percentile 0.142 m, max 0.303 m (int8 activations round and saturate)
    assert err.mean() <= 0.5 * STEP and np.percentile(err, 99) <= 2.5 * STEP and err.max() <= 5 * STEP
    assert np.corrcoef(pt.ravel(), tfl.ravel())[0, 1] >= 0.998
    assert np.corrcoef(pt.ravel(), authors.ravel())[0, 1] >= 0.998
    for pred in (pt, tfl, authors):
        assert depth_metrics(pred, gt)["abs_rel"] == pytest.approx(0.14, abs=0.01)
    assert abs(depth_metrics(pt, gt)["abs_rel"] - depth_metrics(authors, gt)["abs_rel"]) <= 0.002


def test_onnx_runtime_and_openvino_give_pytorchs_depth(shipped):
    from rtdepth.deploy import load_runtime, verification_samples

    x = torch.stack(verification_samples((224, 224), 1)[0])  # a rendered room (no ../shared needed)
    ref = shipped(x).detach()
    assert float(ref.std()) > 0.05  # real weights: a structured map, so the comparison means something
    backends = ["onnxruntime"]
    try:
        import openvino  # noqa: F401

        backends.append("openvino")
    except ImportError:
        pass
    for backend in backends:
        rt = load_runtime(ASSET, backend=backend, threads=1)
        assert rt.input_size == (224, 224) and (rt.min_depth, rt.max_depth) == (1e-3, 18.283)
        out = rt.forward(x)
        assert out.shape == ref.shape
        assert float((out - ref).abs().max()) <= 1e-3 * (18.283 - 1e-3), backend  # the export's tolerance
        frame = torch.rand(1, 3, 240, 320)
        assert float((rt.predict(frame) - shipped.predict(frame)).abs().max()) <= 0.02, backend


def test_model_init_fastdepth_nyu_fine_tunes_from_the_shipped_weights(tmp_path, shipped):
    from test_engine_support import write_folder_dataset

    from rtdepth.engine import Trainer, load_config
    from rtdepth.engine.finetune import init_model_spec

    folder, name, options = init_model_spec("fastdepth_nyu", None, {})
    assert folder == ASSET and name == "fastdepth_nyu" and options == {"depth_map": "linear"}
    root = write_folder_dataset(tmp_path / "data", n_train=4, n_val=2)
    cfg_args = ["model.init=fastdepth_nyu", f"data.root={root}", "data.size=64x64", "model.options.input_size=[64,64]",
                "loss.name=l1", "optim.lr=1e-4", "train.batch_size=2", "train.num_workers=0", "train.epochs=1",
                "train.max_steps_per_epoch=1", "train.tensorboard=false", "sched.name=none",
                f"out={tmp_path / 'run'}"]
    cfg = load_config(None, cfg_args)
    trainer = Trainer(cfg, progress=False)
    model = trainer.model
    assert model.model_name == "fastdepth_nyu" and model.depth_map == "linear" and model.input_size == (64, 64)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    assert all(torch.equal(before[k], v) for k, v in shipped.state_dict().items())
    trainer.train()
    after = trainer.model.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)  # one step moved the real weights
    # the output range is the variant's (not written in config.json): asking for another one is refused
    with pytest.raises(ValueError, match=r"outputs max_depth=18\.283, the model to train max_depth=10\.0"):
        Trainer(load_config(None, [*cfg_args[:-1], "model.options.max_depth=10.0", f"out={tmp_path / 'x'}"]),
                progress=False)


def test_batchnorm_option_builds_the_pruned_network_with_or_without_its_batchnorms():
    with_bn = create_model("fastdepth_nyu", batchnorm=True)
    assert count_parameters(with_bn) == 1_360_785  # the authors' 1.36 M: + γ/β per channel, − the conv biases
    assert sum(isinstance(m, nn.BatchNorm2d) for m in with_bn.modules()) == 37  # every conv but the head
    with pytest.raises(ValueError, match="batchnorm must be true or false"):
        create_model("fastdepth_nyu", batchnorm="false")


def test_graph_checks_refuse_tf_same_padding_a_wrong_stride_and_activation():
    """A hand-made two-op graph: ``PAD`` → ``CONV_2D`` 3×3 stride 2 against a PyTorch conv with padding 1."""
    from rtdepth.models.tflite_import import Graph, Op, check_conv

    def graph(pads, stride=(2, 2), act="relu6"):
        t = [Tensor(0, "x", (1, 8, 8, 3), np.int8), Tensor(1, "pads", (4, 2), np.int32, data=np.array(pads, np.int32)),
             Tensor(2, "xp", (1, 10, 10, 3), np.int8), Tensor(3, "w", (4, 3, 3, 3), np.int8),
             Tensor(4, "b", (4,), np.int32), Tensor(5, "y", (1, 4, 4, 4), np.int8)]
        ops = [Op("PAD", (0, 1), (2,), {}),
               Op("CONV_2D", (2, 3, 4), (5,), {"padding": "valid", "stride": stride, "dilation": (1, 1),
                                               "activation": act})]
        return Graph(t, ops, (0,), (5,))

    conv = nn.Conv2d(3, 4, 3, 2, 1)
    symmetric = [[0, 0], [1, 1], [1, 1], [0, 0]]
    g = graph(symmetric)
    check_conv(g, g.ops[1], conv, "relu6", "ok")  # PAD 1 all round + VALID = PyTorch's padding=1
    g = graph([[0, 0], [0, 1], [0, 1], [0, 0]])  # TensorFlow "same" for a stride-2 3×3: bottom/right only
    with pytest.raises(ValueError, match=r"the file pads \(0, 1, 0, 1\), the model 1 on every side"):
        check_conv(g, g.ops[1], conv, "relu6", "conv 0")
    g = graph(symmetric, stride=(1, 1))
    with pytest.raises(ValueError, match=r"stride \(1, 1\) in the file, \(2, 2\) in the model"):
        check_conv(g, g.ops[1], conv, "relu6", "conv 0")
    g = graph(symmetric, act="relu")
    with pytest.raises(ValueError, match="fused activation 'relu' in the file, 'relu6' in the model"):
        check_conv(g, g.ops[1], conv, "relu6", "conv 0")
