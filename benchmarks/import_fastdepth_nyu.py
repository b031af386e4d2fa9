"""Import the published NYU FastDepth (int8 TFLite) as the rtdepth model folder ``assets/models/fastdepth_nyu``.

    python benchmarks/import_fastdepth_nyu.py [--weights ../shared/data/real/weights/fastdepth_nyu_224_int8]
                                              [--out src/rtdepth/assets/models/fastdepth_nyu] [--check-only]

Needs the ``tflite`` extra (``tflite`` to read the file, ``ai-edge-litert`` to run it). Steps:

1. :func:`rtdepth.models.tflite_import.fastdepth_from_tflite` reads the file, checks that its graph is
   FastDepth's and loads the dequantised weights into the ``fastdepth_nyu`` variant (the file's widths);
2. per conv: PyTorch on the interpreter's own int8 input vs the interpreter's int8 output (≤ 0.5 output steps
   is exact arithmetic; a layout, pad or activation error shows as many steps), XNNPACK and reference kernels;
3. on the sanity frame (dwofk/fast-depth's deploy/data: one NYU v2 test frame, its ground truth, the authors'
   fp32 prediction): PyTorch fp32 vs TFLite int8 and vs the authors' fp32, in metres, and each one's metrics
   against the ground truth (protocol none: every pixel with depth > 0);
4. writes ``config.json`` + ``model.safetensors`` (atomically), ``SOURCE.md`` with these numbers,
   ``training.json`` (provenance, NYU's camera), keeps the folder's ``LICENSE``, and checks that ``load_model`` of
   the written folder gives the same depth; the same for ``OUT_metric`` (``fastdepth_nyu_metric``: the same
   weights with NYU's camera at the input, 199.12 px, as ``canonical_focal``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import shutil
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from rtdepth.metrics.depth import depth_metrics  # noqa: E402
from rtdepth.models import count_parameters, create_model, load_model  # noqa: E402
from rtdepth.models.fastdepth import NYU_FX, NYU_PREPROCESS, nyu_input_focal  # noqa: E402
from rtdepth.models.tflite_import import (conv_errors, fastdepth_from_tflite, read_tflite,  # noqa: E402
                                          tflite_interpreter, tflite_predict)
from rtdepth.utils import atomic_path, write_json_atomic  # noqa: E402

WEIGHTS = REPO.parent / "shared" / "data" / "real" / "weights" / "fastdepth_nyu_224_int8"
OUT = REPO / "src" / "rtdepth" / "assets" / "models" / "fastdepth_nyu"
TFLITE = "fast_depth_224.tflite"
KEYS = ("abs_rel", "rmse", "d1")


def sanity_frame(weights: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb uint8 [224,224,3], gt [224,224] m, authors' fp32 prediction [224,224] m)``."""
    rgb = np.load(weights / "sanity" / "rgb.npy")  # float64 in [0, 1], exactly k/255
    u8 = np.round(rgb * 255.0).astype(np.uint8)
    if np.abs(u8 / 255.0 - rgb).max() > 1e-9:
        raise ValueError(f"{weights / 'sanity' / 'rgb.npy'}: not 8-bit RGB/255")
    gt = np.load(weights / "sanity" / "depth.npy").astype(np.float32)
    pred = np.load(weights / "sanity" / "pred.npy").astype(np.float32).reshape(gt.shape)
    return u8, gt, pred


def torch_depth(model: torch.nn.Module, rgb: np.ndarray) -> np.ndarray:
    x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0
    with torch.no_grad():
        return model(x)[0, 0].numpy()


def diff(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    d = np.abs(a.astype(np.float64) - b.astype(np.float64))
    return {"max_abs_m": float(d.max()), "mean_abs_m": float(d.mean()), "p99_abs_m": float(np.percentile(d, 99)),
            "pearson": float(np.corrcoef(a.ravel(), b.ravel())[0, 1])}


def verify(path: Path, weights: Path, model: torch.nn.Module) -> dict:
    graph = read_tflite(path)
    rgb, gt, authors = sanity_frame(weights)
    pt = torch_depth(model, rgb)
    out: dict = {"conv_errors_steps": {}, "vs_tflite": {}}
    tfl = {}
    for name, reference in (("xnnpack", False), ("reference_kernels", True)):
        it = tflite_interpreter(path, keep_tensors=True, reference=reference)
        tfl[name] = tflite_predict(it, rgb)
        out["conv_errors_steps"][name] = max(conv_errors(graph, it, model))
        out["vs_tflite"][name] = diff(pt, tfl[name])
    out["vs_authors_fp32"] = diff(pt, authors)
    out["int8_step_m"] = float(graph.tensors[graph.outputs[0]].scale[0])
    out["metrics"] = {name: {k: round(float(depth_metrics(p, gt)[k]), 4) for k in KEYS}
                      for name, p in (("pytorch_fp32", pt), ("tflite_int8", tfl["xnnpack"]), ("authors_fp32", authors))}
    out["pytorch_min_depth_m"] = float(pt.min())
    return out


FIXED_CAMERA = """- **a fixed-camera model**: NYU's Kinect, fx = 518.86 px at 640 px width, seen through the preprocessing above
  (fx = 199.12 px at the 224-pixel input). Its metres are right for that camera and view; another camera's
  focal length (or the uncropped view) scales its depth. `fastdepth_nyu_metric` is the same weights with that
  camera as its canonical camera."""
METRIC_CAMERA = """- **canonical camera**: NYU's Kinect seen through the preprocessing above, `canonical_focal` = 518.86 ·
  (250/480) · (224/304) = {focal:.2f} px at the input; `predict(image, fx=...)` maps the prediction to the image's
  camera, d = d_c · (fx · 224 / W) / {focal:.2f} (no fx: NYU's camera, i.e. `fastdepth_nyu` itself). For 4:3
  frames the input keeps the training view's aspect, so fx is the whole difference; other aspects are resized
  differently in x and y from training, and only fx is corrected."""


def source_md(path: Path, report: dict, params: int, canonical_focal: float | None = None) -> str:
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    camera = FIXED_CAMERA if canonical_focal is None else METRIC_CAMERA.format(focal=canonical_focal)
    title = "fastdepth_nyu" if canonical_focal is None else "fastdepth_nyu_metric"
    m, v = report["metrics"], report["vs_tflite"]["xnnpack"]
    rows = "\n".join(f"| {name} | {r['abs_rel']:.4f} | {r['rmse']:.4f} | {r['d1']:.4f} |" for name, r in m.items())
    return f"""# {title}: FastDepth trained on NYU Depth v2 (the published weights), float32

FastDepth (Wofk et al., ICRA 2019): MobileNet encoder, NNConv5 depthwise decoder, additive skips,
NetAdapt-pruned; trained by its authors on NYU Depth v2 (~50k frames of 464 indoor scenes). Licence: LICENSE
in this folder (Apache-2.0 for the distributed int8 file, MIT upstream).

## Where the weights come from
- `{path.name}` (sha256 `{sha}`), a full-integer TFLite file: openmv/openmv@49a017eafd3aebda9b6b827bd2a367ded1592efc
  `lib/models/fast_depth_224.tflite`, the same file as the STMicroelectronics model zoo's
  `depth_estimation/fastdepth/.../nyu_depthv2/fastdepth_224/fastdepth_224_int8.tflite` (a conversion of
  PINTO_model_zoo 146, itself of dwofk/fast-depth).
- `model.safetensors` = its weights dequantised (w = s_c·(q − z_c), per output channel; biases int32 at
  s_in·s_w,c), BatchNorm already folded by the converter; rtdepth's `fastdepth_nyu` variant ({params:,}
  parameters). Written by `python benchmarks/import_fastdepth_nyu.py` ({platform.machine()}, torch {torch.__version__}).

## The model
- input: RGB in [0, 1] (RGB/255, no mean/std), 224×224; output: metres, 224×224, ReLU → `linear` map clamped to
  [0.001, 18.283] m (18.283 m = 255 × the file's output step {report['int8_step_m']:.7f} m).
- preprocessing of the training data (dwofk/fast-depth `dataloaders/nyu.py`, NYU 640×480): resize ×250/480
  (to 333×250), centre-crop 304×228, resize to 224×224 (the weights folder's own SOURCE.md says 320×240; the
  authors' code says 250/480). rtdepth's `predict` resizes the whole frame to 224×224 instead (no crop); for
  a 640×480 frame that is the training view zoomed out by 0.912 (the crop keeps 91.2 % of each side).
{camera}

## Verification (sanity frame: dwofk/fast-depth deploy/data, one NYU v2 test frame)
- every conv of the file, run by PyTorch on the interpreter's own int8 input: at most
  {report['conv_errors_steps']['xnnpack']:.3f} output steps from the interpreter's output (XNNPACK;
  reference kernels {report['conv_errors_steps']['reference_kernels']:.3f}) after clamping to the output's int8 range;
  exact arithmetic gives ≤ 0.5, a wrong layout or pad many steps.
- PyTorch fp32 vs TFLite int8 (XNNPACK), metres: max {v['max_abs_m']:.4f}, mean {v['mean_abs_m']:.4f},
  99th percentile {v['p99_abs_m']:.4f}, Pearson {v['pearson']:.4f} (one int8 step: {report['int8_step_m']:.4f} m;
  the int8 file saturates and rounds every layer's activations, the fp32 model does not).
- PyTorch fp32 vs the authors' fp32 prediction: max {report['vs_authors_fp32']['max_abs_m']:.4f} m, mean
  {report['vs_authors_fp32']['mean_abs_m']:.4f} m, Pearson {report['vs_authors_fp32']['pearson']:.4f}.
- against the ground truth (every pixel, protocol none):

| prediction | abs_rel | rmse (m) | δ1 |
|---|---|---|---|
{rows}
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", type=Path, default=WEIGHTS, help="folder with fast_depth_224.tflite and sanity/")
    ap.add_argument("--out", type=Path, default=OUT, help="model folder to write")
    ap.add_argument("--check-only", action="store_true", help="verify, write nothing")
    args = ap.parse_args(argv)
    path = args.weights / TFLITE
    try:
        model = fastdepth_from_tflite(path)
        report = verify(path, args.weights, model)
    except (OSError, ValueError, ImportError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2))
    if args.check_only:
        return 0
    metric = create_model("fastdepth_nyu", canonical_focal=round(nyu_input_focal(), 2))
    metric.load_state_dict(model.state_dict())
    rgb, _, _ = sanity_frame(args.weights)
    for out, m, focal in ((args.out, model, None), (args.out.with_name(args.out.name + "_metric"), metric,
                                                    metric.canonical_focal)):
        m.save_pretrained(out)
        with atomic_path(out / "SOURCE.md") as tmp:
            tmp.write_text(source_md(path, report, count_parameters(m), focal))
        write_json_atomic(out / "training.json", training_json(report, focal))
        if not (out / "LICENSE").is_file():
            shutil.copyfile(OUT / "LICENSE", out / "LICENSE")
        if not np.array_equal(torch_depth(load_model(out), rgb), torch_depth(model, rgb)):
            print(f"error: {out} does not load back to the same model", file=sys.stderr)
            return 1
        print(f"wrote {out}")
    return 0


def training_json(report: dict, canonical_focal: float | None) -> dict:
    """What the shipped-model tools read (``scene_kind``, ``train_camera_fx_over_width``) and where it came from."""
    scale, crop, size = NYU_PREPROCESS
    return {"model": "fastdepth_nyu", "trained_by": "Wofk et al., ICRA 2019 (dwofk/fast-depth); not trained here",
            "data": "NYU Depth v2 (~50k frames of 464 indoor scenes)", "scene_kind": "indoor",
            "imported_with": "python benchmarks/import_fastdepth_nyu.py", "canonical_focal": canonical_focal,
            "train_camera": {"fx": NYU_FX, "width": 640, "height": 480,
                             "preprocess": {"resize": scale, "center_crop_hw": list(crop), "input_hw": list(size)}},
            "train_camera_fx_over_width": nyu_input_focal() / size[1],
            "sanity_frame": report["metrics"], "vs_tflite_int8_m": report["vs_tflite"]["xnnpack"]}


if __name__ == "__main__":
    raise SystemExit(main())
