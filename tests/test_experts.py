"""Foundation experts (Depth Anything V2, ZoeDepth, DPT) built from tiny random configurations, offline.

The in-forward preprocessing is compared with the transformers image processors themselves (the PIL backends:
torchvision is not installed here). Tolerances: ZoeDepth's processor resizes float images with F.interpolate, so
it must agree to 1e-5. The DPT processor (Depth Anything, DPT) resizes 8-bit images with PIL in two passes,
rounding to 8 bits after each; on an image whose resampling never clips, the result equals the float pipeline up to
those two roundings, i.e. at most 1 grey level (+ float error): we allow 1.25 levels at any pixel and 0.4 levels
on average (two independent roundings give 1/3 on average), in units of the normalised tensor (levels/255/std).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from rtdepth.models import create_model, list_models, load_model
from rtdepth.models.experts import (FAMILIES, VARIANTS, Preprocess, postprocess_depth, preprocess_image,
                                    processor_size, reference_hf_config, zoe_padding)
from experts_fixtures import tiny_hf_config
from rtdepth.models.refine import NoEffectSimAM, seu

IMAGENET_MEAN = [0.485, 0.456, 0.406]
IMAGENET_STD = [0.229, 0.224, 0.225]


@pytest.fixture(scope="module")
def tf():
    return pytest.importorskip("transformers", reason="the foundation experts need transformers (rtdepth[hf])")


def smooth_image(h: int, w: int, seed: int = 0) -> np.ndarray:
    """A uint8 HWC image of smooth, band-limited structure in [30, 225] (no clipping when resampled)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 6, 3)
    chans = [128 + 60 * np.sin(xx / (9.0 + 3 * c) + ph[c]) * np.cos(yy / 11.0) + 30 * np.cos((xx + yy) / 23.0)
             for c in range(3)]
    return np.clip(np.stack(chans, -1), 0, 255).round().astype(np.uint8)


def to_tensor(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(a).permute(2, 0, 1)[None].float() / 255


def processors(tf):
    """The image processors with the hub checkpoints' preprocessing (DA-V2 and ZoeDepth override class defaults)."""
    return {
        "depth_anything": tf.DPTImageProcessorPil(size={"height": 518, "width": 518}, keep_aspect_ratio=True,
                                                  ensure_multiple_of=14, resample=3, image_mean=IMAGENET_MEAN,
                                                  image_std=IMAGENET_STD),
        "dpt": tf.DPTImageProcessorPil(),
        "zoedepth": tf.ZoeDepthImageProcessorPil(ensure_multiple_of=32),
    }


def grey_levels(a: torch.Tensor, b: torch.Tensor, std) -> torch.Tensor:
    """|a − b| of normalised tensors in 8-bit grey levels."""
    return (a - b).abs() * 255 * torch.tensor(std).view(1, 3, 1, 1)


# --- building, shapes, output kinds ------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_tiny_expert_shape_kind_and_range(tf, name):
    v = VARIANTS[name]
    torch.manual_seed(0)
    model = create_model(name, weights=None, hf_config=tiny_hf_config(name)).eval()
    assert model.output_kind == v.output_kind and model.output_stride == 1
    x = to_tensor(smooth_image(48, 64)).repeat(2, 1, 1, 1)
    with torch.no_grad():
        out = model(x)
    assert out.shape == (2, 1, 48, 64)
    assert torch.isfinite(out).all() and out.std() > 0
    if v.output_kind == "metric":
        expected = {"depth_anything_v2_metric_indoor": (1e-3, 20.0), "depth_anything_v2_metric_outdoor": (1e-3, 80.0),
                    "zoedepth_nyu_kitti": (1e-3, 80.0), "zoedepth_nyu": (1e-3, 10.0), "zoedepth_kitti": (1e-3, 80.0)}
        key = next(k for k in expected if name.startswith(k))
        assert (model.min_depth, model.max_depth) == pytest.approx(expected[key])
        assert out.min() >= model.min_depth and out.max() <= model.max_depth
    else:
        assert out.min() >= 0


def test_expert_tags_keep_experts_out_of_realtime():
    assert list_models(tag="expert") == sorted(VARIANTS)
    assert not set(list_models(tag="realtime")) & set(VARIANTS)


def test_hub_ids_follow_the_official_names():
    assert VARIANTS["depth_anything_v2_small"].hub_id == "depth-anything/Depth-Anything-V2-Small-hf"
    assert VARIANTS["depth_anything_v2_metric_indoor_small"].hub_id == \
        "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf"
    assert VARIANTS["depth_anything_v2_metric_outdoor_large"].hub_id == \
        "depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf"
    assert VARIANTS["zoedepth_nyu_kitti"].hub_id == "Intel/zoedepth-nyu-kitti"
    assert VARIANTS["dpt_large"].hub_id == "Intel/dpt-large"
    assert VARIANTS["dpt_hybrid"].hub_id == "Intel/dpt-hybrid-midas"


@pytest.mark.parametrize("name, published", [
    ("depth_anything_v2_small", 24.8e6), ("depth_anything_v2_base", 97.5e6), ("depth_anything_v2_large", 335.3e6),
    ("dpt_large", 343e6), ("dpt_hybrid", 123e6), ("zoedepth_nyu_kitti", 345e6)])
def test_published_architectures_have_the_published_parameter_counts(tf, name, published):
    # DA-V2 paper (Table 7): 24.8 M / 97.5 M / 335.3 M; DPT paper: 343 M / 123 M; ZoeD-NK 345 M
    with torch.device("meta"):
        model = create_model(name, weights=None)
    n = sum(p.numel() for p in model.parameters())
    tol = 0.05e6 if name.startswith("depth_anything") else 0.01 * published
    assert abs(n - published) <= tol, n


# --- preprocessing against the image processors --------------------------------------------------------------

SIZES = [(48, 64), (300, 600), (480, 640), (375, 1242), (600, 300), (518, 518), (1000, 333), (17, 900)]


@pytest.mark.parametrize("family", ["depth_anything", "dpt", "zoedepth"])
def test_processor_size_equals_transformers_rule(tf, family):
    from transformers.models.dpt.image_processing_pil_dpt import get_resize_output_image_size as dpt_size
    from transformers.models.zoedepth.image_processing_pil_zoedepth import get_resize_output_image_size as zoe_size

    prep = FAMILIES[family].preprocess
    for h, w in SIZES + [(h, w) for h in range(40, 700, 97) for w in range(40, 1300, 151)]:
        dummy = np.zeros((3, h, w), np.uint8)
        if family == "zoedepth":
            ref = tuple(int(s) for s in zoe_size(dummy, (prep.height, prep.width), True, 32, "channels_first"))
        else:
            r = dpt_size(dummy, (prep.height, prep.width), prep.keep_aspect_ratio, int(prep.multiple))
            ref = (r.height, r.width)
        ours = processor_size(h, w, prep)
        if min(ref) == 0:  # transformers would produce an empty image; we keep one multiple instead
            assert min(ours) == int(prep.multiple) and max(ours) == max(ref), (h, w)
        else:
            assert ours == ref, (h, w)


def test_processor_size_by_hand():
    da = FAMILIES["depth_anything"].preprocess
    # 480×640: s_h = 518/480 is closest to 1 → 518 × 690.7 → multiples of 14: 518 × 686
    assert processor_size(480, 640, da) == (518, 686)
    # 300×600: "minimal" fits the width (|1 − 0.863| < |1 − 1.727|): 259 → 252 (round half to even) × 518
    assert processor_size(300, 600, da) == (252, 518)
    # the DA-V2 reference's lower bound scales by the larger factor so that both sides reach 518
    lower = da.updated({"fit": "lower_bound"})
    assert processor_size(300, 600, lower) == (518, 1036)
    assert processor_size(480, 640, lower) == (518, 686)
    assert processor_size(480, 640, FAMILIES["dpt"].preprocess) == (384, 384)
    assert zoe_padding(48, 64) == (14, 16)  # int(√24·3) = 14, int(√32·3) = 16


@pytest.mark.parametrize("family", ["depth_anything", "dpt", "zoedepth"])
@pytest.mark.parametrize("size", [(60, 80), (420, 700)])  # upsampled and downsampled
def test_preprocess_equals_image_processor(tf, family, size):
    a = smooth_image(*size, seed=size[0])
    ref = processors(tf)[family](images=a, return_tensors="pt")["pixel_values"]
    prep = FAMILIES[family].preprocess
    ours, _ = preprocess_image(to_tensor(a), prep)
    assert ours.shape == ref.shape
    levels = grey_levels(ours, ref, prep.std)
    if family == "zoedepth":
        torch.testing.assert_close(ours, ref, atol=1e-5, rtol=0)
    else:
        assert levels.max() <= 1.25 and levels.mean() <= 0.4, (levels.max(), levels.mean())


def test_preprocess_tolerance_rejects_a_wrong_kernel(tf):
    """The tolerance above is tight enough to tell the processor's antialiased bicubic from plain bilinear."""
    a = smooth_image(420, 700)
    ref = processors(tf)["dpt"](images=a, return_tensors="pt")["pixel_values"]
    wrong = FAMILIES["dpt"].preprocess.updated({"resample": "bilinear", "antialias": False})
    ours, _ = preprocess_image(to_tensor(a), wrong)
    assert grey_levels(ours, ref, wrong.std).max() > 1.25


@pytest.mark.real
def test_preprocess_on_a_real_photo(tf, real_fixtures):
    """KITTI's 1242×375 frame: real edges make PIL's intermediate 8-bit clipping differ in places; on average the
    in-forward preprocessing stays within half a grey level of the processor."""
    from rtdepth.data.io import read_rgb

    a = read_rgb(real_fixtures / "kitti" / "rgb_0000000005.png")  # uint8 [375, 1242, 3]
    x = to_tensor(a)
    ref = processors(tf)["depth_anything"](images=a, return_tensors="pt")["pixel_values"]
    ours, _ = preprocess_image(x, FAMILIES["depth_anything"].preprocess)
    assert ours.shape == ref.shape == (1, 3, 518, 1722)
    levels = grey_levels(ours, ref, IMAGENET_STD)
    assert levels.mean() <= 0.5 and torch.quantile(levels.flatten()[::7], 0.999) <= 3.0


def test_zoe_postprocess_crops_the_padding():
    H, W = 48, 64
    ph, pw = zoe_padding(H, W)
    raw = torch.arange((H + 2 * ph) * (W + 2 * pw), dtype=torch.float32).view(1, 1, H + 2 * ph, W + 2 * pw)
    out = postprocess_depth(raw, (H, W), (ph, pw))
    assert torch.equal(out, raw[..., ph:ph + H, pw:pw + W])
    assert postprocess_depth(torch.ones(2, 1, 10, 12), (30, 40)).shape == (2, 1, 30, 40)


# --- loading from a local folder, clear errors ---------------------------------------------------------------

def _save_tiny_hf(tf, name: str, folder: Path, processor=None) -> None:
    family = FAMILIES[VARIANTS[name].family]
    cfg = getattr(tf, family.config_class).from_dict(tiny_hf_config(name))
    torch.manual_seed(1)
    getattr(tf, family.model_class)(cfg).save_pretrained(folder)
    if processor is not None:
        processor.save_pretrained(folder)


@pytest.mark.parametrize("name", ["depth_anything_v2_small", "dpt_large"])
def test_folder_expert_equals_transformers_pipeline(tf, tmp_path, name):
    """weights=folder: given the processor's pixel_values, the expert's head output and post-processing equal
    transformers' model + post_process_depth_estimation exactly; the folder's preprocessor_config.json is used."""
    family = VARIANTS[name].family
    proc = processors(tf)[family]
    if family == "depth_anything":
        proc = tf.DPTImageProcessorPil(size={"height": 266, "width": 266}, keep_aspect_ratio=True,
                                       ensure_multiple_of=14, resample=3, image_mean=IMAGENET_MEAN,
                                       image_std=IMAGENET_STD)
    _save_tiny_hf(tf, name, tmp_path / "w", proc)
    model = create_model(name, weights=str(tmp_path / "w")).eval()
    assert model.prep.height == proc.size["height"] and model.input_size == (proc.size["height"],) * 2
    hf = getattr(tf, FAMILIES[family].model_class).from_pretrained(tmp_path / "w").eval()
    a = smooth_image(90, 120)
    pixels = proc(images=a, return_tensors="pt")["pixel_values"]
    assert model.preprocess(to_tensor(a)).shape == pixels.shape
    with torch.no_grad():
        outputs = hf(pixel_values=pixels)
        ref = proc.post_process_depth_estimation(outputs, target_sizes=[(90, 120)])[0]["predicted_depth"]
        ours = postprocess_depth(model.forward_logits(pixels), (90, 120))
    torch.testing.assert_close(ours[0, 0], ref, atol=1e-6, rtol=1e-6)


def test_folder_zoedepth_equals_transformers_model(tf, tmp_path):
    proc = processors(tf)["zoedepth"]
    _save_tiny_hf(tf, "zoedepth_nyu_kitti", tmp_path / "w", proc)
    model = create_model("zoedepth_nyu_kitti", weights=str(tmp_path / "w")).eval()
    hf = tf.ZoeDepthForDepthEstimation.from_pretrained(tmp_path / "w").eval()
    a = smooth_image(48, 64)
    with torch.no_grad():
        raw = hf(pixel_values=proc(images=a, return_tensors="pt")["pixel_values"]).predicted_depth[:, None]
        ref = postprocess_depth(raw, (48, 64), zoe_padding(48, 64)).clamp(model.min_depth, model.max_depth)
        ours = model(to_tensor(a))
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-5)


def test_missing_weights_folder_says_where_to_put_them(tf, tmp_path):
    missing = tmp_path / "no" / "such" / "folder"
    with pytest.raises(FileNotFoundError) as err:
        create_model("depth_anything_v2_small", weights=str(missing))
    msg = str(err.value)
    for part in (str(missing), "config.json", "model.safetensors", "preprocessor_config.json",
                 "depth-anything/Depth-Anything-V2-Small-hf", "HF_HUB_OFFLINE", "weights=None"):
        assert part in msg, part
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        create_model("dpt_large", weights=str(tmp_path / "empty"))
    (tmp_path / "cfg_only").mkdir()
    (tmp_path / "cfg_only" / "config.json").write_text(json.dumps(tiny_hf_config("dpt_large")))
    with pytest.raises(FileNotFoundError, match="model.safetensors"):
        create_model("dpt_large", weights=str(tmp_path / "cfg_only"))


def test_offline_hub_id_gives_the_clear_error(tf, monkeypatch):
    import time

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    start = time.perf_counter()
    with pytest.raises(FileNotFoundError) as err:
        create_model("zoedepth_nyu_kitti")  # weights="default": the official hub id, not cached here
    assert time.perf_counter() - start < 10  # HF_HUB_OFFLINE is honoured without asking any server
    msg = str(err.value)
    assert "Intel/zoedepth-nyu-kitti" in msg and "HF_HUB_OFFLINE=1" in msg and "--local-dir" in msg


_OFFLINE_SCRIPT = """
import json, sys, time
import torch
torch.set_num_threads(1)
import transformers
transformers.DPTForDepthEstimation, transformers.ZoeDepthForDepthEstimation  # import first: time the loading only
from rtdepth.models import create_model
out = {}
t = time.perf_counter()
try:
    create_model("zoedepth_nyu")  # its hub id is not in the cache
    out["uncached"] = "loaded"
except FileNotFoundError as err:
    out["uncached"] = str(err)
out["uncached_s"] = time.perf_counter() - t
t = time.perf_counter()
model = create_model("dpt_large")  # its hub id is in the cache: loaded from there
out["cached_s"] = time.perf_counter() - t
out["cached_source"] = model.source
print(json.dumps(out))
"""


def test_unreachable_hub_falls_back_to_the_cache_at_once(tf, tmp_path):
    """Issue 9, item 7: without network a hub id used to wait for the client's retries (~28 s with a failing
    DNS, minutes with a silent server). Now one bounded probe decides: an uncached id fails at once with the
    clear error, a cached one loads from the cache. The hub here is a socket that accepts and never answers."""
    import os
    import socket

    snapshot = tmp_path / "hub" / "models--Intel--dpt-large" / "snapshots" / ("0" * 40)
    _save_tiny_hf(tf, "dpt_large", snapshot)
    (snapshot.parents[1] / "refs").mkdir()
    (snapshot.parents[1] / "refs" / "main").write_text("0" * 40)
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(16)
        env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
        env.update(HF_ENDPOINT=f"http://127.0.0.1:{silent.getsockname()[1]}", HF_HUB_CACHE=str(tmp_path / "hub"),
                   HF_HOME=str(tmp_path / "home"), HF_HUB_DISABLE_TELEMETRY="1")
        res = subprocess.run([sys.executable, "-c", _OFFLINE_SCRIPT], capture_output=True, text=True, env=env,
                             timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert "cannot be reached" in out["uncached"] and "not in the Hugging Face cache" in out["uncached"]
    assert "Intel/zoedepth-nyu" in out["uncached"] and "--local-dir" in out["uncached"]
    assert out["cached_source"] == "Intel/dpt-large"
    # the probe waits at most 3 s; the bound is generous for a loaded machine and far below the hub client's
    # retries against this server (over two minutes before the fix)
    assert out["uncached_s"] < 30 and out["cached_s"] < 30, out


def test_wrong_checkpoint_kind_is_refused(tf, tmp_path):
    _save_tiny_hf(tf, "dpt_large", tmp_path / "dpt")
    with pytest.raises(ValueError, match="'dpt' configuration cannot build 'depth_anything_v2_small'"):
        create_model("depth_anything_v2_small", weights=str(tmp_path / "dpt"))
    _save_tiny_hf(tf, "depth_anything_v2_small", tmp_path / "rel")
    with pytest.raises(ValueError, match="depth_estimation_type='relative'"):
        create_model("depth_anything_v2_metric_indoor_small", weights=str(tmp_path / "rel"))


def test_incomplete_checkpoint_is_refused(tf, tmp_path):
    """transformers would silently re-initialise a missing tensor; the expert refuses the checkpoint."""
    from safetensors.torch import load_file, save_file

    _save_tiny_hf(tf, "dpt_large", tmp_path / "w")
    state = load_file(tmp_path / "w" / "model.safetensors")
    del state["dpt.embeddings.position_embeddings"]
    save_file(state, str(tmp_path / "w" / "model.safetensors"), metadata={"format": "pt"})
    with pytest.raises(ValueError, match=r"do not fit the config: missing \['dpt.embeddings.position_embeddings'\]"):
        create_model("dpt_large", weights=str(tmp_path / "w"))


def test_bad_options_are_clear_errors(tf, tmp_path):
    with pytest.raises(ValueError, match="not both"):
        create_model("dpt_large", weights=str(tmp_path), hf_config=tiny_hf_config("dpt_large"))
    with pytest.raises(ValueError, match="cannot build 'dpt_large'"):
        create_model("dpt_large", weights=None, hf_config=tiny_hf_config("zoedepth_nyu"))
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['sise'\]"):
        create_model("dpt_large", weights=None, hf_config=tiny_hf_config("dpt_large"), preprocess={"sise": 3})
    with pytest.raises(ValueError, match="resample must be one of"):
        Preprocess(10, 10, False, 1, "nearest", False, False, False, (0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="simam.*not supported for zoedepth"):
        create_model("zoedepth_nyu", weights=None, hf_config=tiny_hf_config("zoedepth_nyu"), refine=["simam"])
    with pytest.raises(ValueError, match="too small for ZoeDepth"):
        create_model("zoedepth_nyu", weights=None, hf_config=tiny_hf_config("zoedepth_nyu"))(torch.rand(1, 3, 4, 40))


def test_transformers_is_optional():
    """Importing rtdepth.models works without transformers; building an expert names the extra to install."""
    code = ("import sys; sys.modules['transformers'] = None\n"
            "import rtdepth.models as m\n"
            "assert 'dpt_large' in m.list_models(tag='expert')\n"
            "try:\n    m.create_model('dpt_large', weights=None)\n"
            "except ImportError as e:\n    print('ERR', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ERR" in out.stdout and "pip install rtdepth[hf]" in out.stdout


# --- persistence --------------------------------------------------------------------------------------------

def test_save_load_round_trip_rebuilds_offline_from_the_stored_config(tf, tmp_path):
    _save_tiny_hf(tf, "depth_anything_v2_metric_outdoor_small", tmp_path / "src",
                  tf.DPTImageProcessorPil(size={"height": 140, "width": 140}, keep_aspect_ratio=True,
                                          ensure_multiple_of=14, resample=3, image_mean=IMAGENET_MEAN,
                                          image_std=IMAGENET_STD))
    model = create_model("depth_anything_v2_metric_outdoor_small", weights=str(tmp_path / "src"),
                         refine=["seu"], seu_beta=0.2).eval()
    assert model.model_config["weights"] is None and model.model_config["preprocess"]["height"] == 140
    assert model.model_config["hf_config"]["model_type"] == "depth_anything"
    model.save_pretrained(tmp_path / "saved")
    saved = json.loads((tmp_path / "saved" / "config.json").read_text())
    assert saved["hf_source"] == str(tmp_path / "src") and saved["config"]["seu_beta"] == 0.2
    for f in (tmp_path / "src").iterdir():  # the original weights are gone: load_model must not need them
        f.unlink()
    loaded = load_model(tmp_path / "saved")
    x = to_tensor(smooth_image(50, 70))
    with torch.no_grad():
        assert torch.equal(model(x), loaded(x))
    assert loaded.prep == model.prep and loaded.refine == ("seu",)


def test_predict_keeps_the_input_size_without_pre_resizing(tf):
    model = create_model("dpt_hybrid", weights=None, hf_config=tiny_hf_config("dpt_hybrid"))
    img = to_tensor(smooth_image(40, 100))[0]
    out = model.predict(img)
    assert out.shape == (1, 1, 40, 100)
    with torch.no_grad():
        assert torch.equal(out, model.eval()(img[None]))


# --- refinement plug-ins ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["depth_anything_v2_small", "depth_anything_v2_metric_indoor_small",
                                  "zoedepth_kitti"])
def test_seu_on_experts(tf, name):
    torch.manual_seed(0)
    base = create_model(name, weights=None, hf_config=tiny_hf_config(name)).eval()
    refined = create_model(name, weights=None, hf_config=tiny_hf_config(name), refine=["seu"]).eval()
    refined.load_state_dict(base.state_dict())
    x = to_tensor(smooth_image(48, 64))
    with torch.no_grad():
        d0, d1 = base(x), refined(x)
    if base.output_kind == "metric":
        expected = seu(d0).clamp(base.min_depth, base.max_depth)
    else:  # relative inverse depth: SEU in depth order through d = −v; near (large v) is pushed nearer
        expected = -seu(-d0)
        norm = (d0 - d0.min()) / (d0.max() - d0.min())
        assert torch.equal(d1 > d0, (norm > 0.5) & (norm < 1))
    assert torch.equal(d1, expected) and not torch.equal(d1, d0)


@pytest.mark.parametrize("name", ["depth_anything_v2_small", "dpt_large"])
def test_simam_on_experts_is_identity_at_eval_and_trains(tf, name):
    torch.manual_seed(0)
    with_simam = create_model(name, weights=None, hf_config=tiny_hf_config(name), refine=["simam"])
    assert isinstance(with_simam.pre_head, NoEffectSimAM)
    plain = create_model(name, weights=None, hf_config=tiny_hf_config(name))
    missing, unexpected = plain.load_state_dict(with_simam.state_dict(), strict=False)
    assert missing == [] and unexpected == ["pre_head.alpha"]
    x = to_tensor(smooth_image(40, 56))
    with torch.no_grad():
        assert torch.equal(with_simam.eval()(x), plain.eval()(x))
    with_simam.train()
    with_simam(x).mean().backward()
    g = with_simam.pre_head.alpha.grad
    assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0


def test_reference_configs_are_transformers_configs(tf):
    for name in VARIANTS:
        cfg = reference_hf_config(name)
        family = FAMILIES[VARIANTS[name].family]
        built = getattr(tf, family.config_class).from_dict(dict(cfg))
        assert built.model_type == VARIANTS[name].family
