"""Trial bodies: what a trial of each kind computes from its spec (a pure function of it), run by an executor.

:func:`run_job` is the one entry point an executor calls (a module-level function, so that a spawn pool or a
Ray worker imports it by name). A *job* is ``{"hash", "spec", "trials_root", "inputs"}``: the hashed spec, and
the unhashed locations the trial needs (the data root, a pretrained folder). The kinds:

* ``train`` — :class:`rtdepth.engine.Trainer` on the recipe (``data.augment`` in the paper's ``expand`` mode)
  with the loss and budget of the spec; REL is ``abs_rel`` of the best validation epoch (the weights saved in
  ``run/model``). A trial killed mid-training **resumes from the engine's ``checkpoint.pt``** (written at the
  end of every epoch, so at most the epoch in progress is redone) with ``resume=True``, which on CPU with a
  fixed seed continues exactly as the uninterrupted run. With a ``parent`` (step 2 with
  ``step2_init: step1``) training starts from the parent's weights.
* ``eval`` — a candidate with ``train: false``: the model (``pretrained`` folder, or ``create_model`` with its
  options, e.g. an expert's ``weights``) evaluated as it is, with ``align`` for relative-depth models.
* ``compress`` — ``rtdepth.deploy.compress`` of the parent's weights with one scheme into ``artifact/``; REL
  of the artifact through :func:`rtdepth.deploy.load_runtime` on the validation split (the same
  :func:`rtdepth.engine.evaluate` as steps 1–2), size on disk of its files. Restarted if interrupted.
* ``bench`` — latency of the parent's model or artifact on the target backend (``rtdepth.deploy.bench``);
  run by the search driver only, one at a time. Restarted if interrupted.
"""

from __future__ import annotations

import json
import os
import platform
import time
import traceback
from pathlib import Path
from typing import Any, Mapping

from .trials import RESULT_NAME, TrialStore

__all__ = ["run_job", "machine_fingerprint", "model_size_bytes", "resolve_model_path"]


def machine_fingerprint(provider: str | None = None) -> dict[str, Any]:
    """What a latency depends on beside the model: CPU model and count, platform, torch / onnxruntime versions,
    the GPU when a CUDA provider is asked for. Part of a bench trial's hash: another machine re-measures."""
    import torch

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    fp: dict[str, Any] = {"cpu": cpu, "cpu_count": os.cpu_count(), "machine": platform.machine(),
                          "system": platform.system(), "torch": torch.__version__}
    for lib in ("onnxruntime", "openvino"):
        try:
            fp[lib] = __import__(lib).__version__
        except ImportError:
            fp[lib] = None
    if provider is not None and "cuda" in provider.lower() and torch.cuda.is_available():
        fp["gpu"] = torch.cuda.get_device_name(0)
    return fp


def model_size_bytes(path: str | os.PathLike) -> int:
    """Bytes on disk of a model folder, an ONNX file or an artifact (what loading it reads)."""
    from ..deploy.artifact import read_artifact

    return int(read_artifact(path).size_bytes)


def resolve_model_path(trials_root: str | os.PathLike, h: str) -> Path:
    """The model folder or artifact that the finished trial ``h`` produced (absolute path)."""
    store = TrialStore(trials_root)
    result = store.load(h)
    if result is None:
        raise FileNotFoundError(f"trial {h} has not finished: no {store.dir(h) / RESULT_NAME}")
    rel = result.get("artifact") or result.get("model")
    if rel is None:
        raise ValueError(f"trial {h} ({result.get('kind')}) produced no model or artifact")
    p = Path(rel)
    return p if p.is_absolute() else store.dir(h) / p


def _rel(path: Path, base: Path) -> str:
    """``path`` relative to ``base`` when inside it, else absolute (results survive moving the search folder)."""
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path.resolve())


def _val_set(spec: Mapping[str, Any], root: str) -> Any:
    from ..data import load_dataset

    d = spec["data"]
    return load_dataset(d["kind"], root, split=d["val_split"], **d["options"])


def _evaluate(model: Any, spec: Mapping[str, Any], root: str, align: str | None = None) -> dict[str, Any]:
    from ..engine import evaluate

    e = spec["eval"]
    return evaluate(model, _val_set(spec, root), protocol=e["protocol"], align=align, batch_size=e["batch_size"],
                    min_depth=e["min_depth"], max_depth=e["max_depth"], progress=False, description="rel")


def _metrics(m: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
            for k, v in m.items() if k != "per_image"}


# --- train -------------------------------------------------------------------------------------------------
def run_config(spec: Mapping[str, Any], data_root: str, out: Path) -> dict[str, Any]:
    """The engine's :class:`~rtdepth.engine.RunConfig` mapping for a ``train`` spec."""
    d, t = spec["data"], spec["training"]
    recipe = spec["recipe"]
    return {
        "model": {"name": spec["model"]["name"], "options": spec["model"]["options"]},
        "data": {"kind": d["kind"], "root": data_root, "train_split": d["train_split"], "val_split": d["val_split"],
                 "size": d["size"], "fit": d["fit"], "augment": None if recipe == "ori" else recipe,
                 "augment_mode": "expand", "augment_options": d["augment_options"], "options": d["options"]},
        "loss": {"name": spec["loss"]["name"], "options": spec["loss"]["options"]},
        "optim": t["optim"],
        "sched": t["sched"],
        "train": {"epochs": t["epochs"], "batch_size": t["batch_size"], "num_workers": t["num_workers"],
                  "max_steps_per_epoch": t["max_steps_per_epoch"], "grad_clip": t["grad_clip"],
                  "val_every": t["val_every"], "cpu_bf16": t["cpu_bf16"], "device": t["device"],
                  "seed": spec["seed"], "best_metric": "abs_rel", "best_mode": "min", "tensorboard": False,
                  "log_every": 10, "save_last": False},
        "eval": {"protocol": spec["eval"]["protocol"], "batch_size": spec["eval"]["batch_size"],
                 "min_depth": spec["eval"]["min_depth"], "max_depth": spec["eval"]["max_depth"]},
        "out": str(out),
    }


def _train(spec: Mapping[str, Any], job: Mapping[str, Any], tdir: Path) -> dict[str, Any]:
    from ..engine import validate_config
    from ..engine.trainer import CHECKPOINT_NAME, Trainer
    from ..models import load_model

    run_dir = tdir / "run"
    cfg = validate_config(run_config(spec, job["inputs"]["data_root"], run_dir), source=f"trial {job['hash']}")
    resume = (run_dir / CHECKPOINT_NAME).is_file()
    trainer = Trainer(cfg, resume=resume, progress=False)
    if not resume:
        init = None
        if spec.get("parent") is not None:
            init = resolve_model_path(job["trials_root"], spec["parent"])
        elif job["inputs"].get("pretrained"):
            init = Path(job["inputs"]["pretrained"])
        if init is not None:
            src = load_model(init)
            try:
                trainer.model.load_state_dict(src.state_dict())
            except RuntimeError as err:
                raise ValueError(f"{init}: weights do not fit {spec['model']['name']} with options "
                                 f"{spec['model']['options']} ({err})") from err
    summary = trainer.train()
    best = summary["best"]
    if best["value"] is None:
        raise ValueError(f"trial {job['hash']}: training produced no validation REL (split "
                         f"{spec['data']['val_split']!r} empty or every value NaN)")
    model_dir = run_dir / "model"
    return {"rel": float(best["value"]), "metrics": _metrics(best["metrics"]), "best_epoch": best["epoch"],
            "model": _rel(model_dir, tdir), "size_bytes": model_size_bytes(model_dir),
            "params": sum(p.numel() for p in trainer.model.parameters()),
            "train": {"epochs": summary["epochs"], "steps": summary["steps"], "time_s": summary["train_time_s"],
                      "resumed": resume}}


# --- eval (train: false) -------------------------------------------------------------------------------------
def _eval(spec: Mapping[str, Any], job: Mapping[str, Any], tdir: Path) -> dict[str, Any]:
    from ..engine import load_any
    from ..models import create_model

    pretrained = job["inputs"].get("pretrained")
    if pretrained:
        model = load_any(pretrained)
        model_dir = Path(pretrained)
    else:
        m = spec["model"]
        try:
            model = create_model(m["name"], **m["options"])
        except (KeyError, ValueError, TypeError) as err:
            raise ValueError(f"candidate {m['name']!r}: {err}") from err
        model.eval()
        model_dir = tdir / "model"
        model.save_pretrained(model_dir)
    metrics = _evaluate(model, spec, job["inputs"]["data_root"], align=spec.get("align"))
    return {"rel": float(metrics["abs_rel"]), "metrics": _metrics(metrics), "model": _rel(model_dir, tdir),
            "size_bytes": model_size_bytes(model_dir), "params": sum(p.numel() for p in model.parameters())}


# --- compress ------------------------------------------------------------------------------------------------
def artifact_format(scheme: str, backend: str) -> str:
    """The artifact format of ``scheme`` for a target ``backend``: an OpenVINO IR for the ``ov_*`` schemes and
    for the OpenVINO target's fp32 and pruning schemes; PyTorch (``torch``) when the target runs PyTorch and the
    scheme can stay a PyTorch model; else ONNX (INT8, fp16 and structured pruning are ONNX-only)."""
    steps = {s.split(":")[0] for s in scheme.split("+")}
    if steps & {"ov_int8", "ov_bf16"}:
        return "openvino"
    if backend == "openvino" and not steps & {"int8", "fp16"}:
        return "openvino"
    if backend in ("torch", "jit") and "int8" not in steps and "sprune" not in steps:
        return "torch"
    return "onnx"


#: the artifact formats each target backend runs (a PyTorch folder is exported to ONNX for the ONNX runtimes)
RUNS_FORMATS = {"torch": ("torch",), "jit": ("torch",), "onnxruntime": ("onnx", "torch"),
                "openvino": ("openvino", "onnx", "torch")}


def _compress(spec: Mapping[str, Any], job: Mapping[str, Any], tdir: Path) -> dict[str, Any]:
    import shutil

    from ..data import load_dataset
    from ..deploy import load_runtime
    from ..deploy.compress import Finetune, compress

    source = resolve_model_path(job["trials_root"], spec["parent"])
    out = tdir / "artifact"
    if out.exists():  # an interrupted attempt: start over
        shutil.rmtree(out)
    d, c, root = spec["data"], spec["calib"], job["inputs"]["data_root"]
    calib = load_dataset(d["kind"], root, split=c["split"], **d["options"])
    finetune = None
    if spec.get("finetune"):
        train_set = load_dataset(d["kind"], root, split=d["train_split"], **d["options"])
        finetune = Finetune(data=train_set, **spec["finetune"])
    val = _val_set(spec, root)
    report = compress(str(source), spec["scheme"], str(out), calib=calib, calib_samples=c["samples"],
                      finetune=finetune, eval_data=val, format=spec["format"])
    runtime = load_runtime(str(out))
    metrics = _evaluate(runtime, spec, root, align=spec.get("align"))
    rep = report.to_dict()
    loaded = model_size_bytes(out)
    sparse = rep.get("sparse_size_bytes")
    return {"rel": float(metrics["abs_rel"]), "metrics": _metrics(metrics), "artifact": _rel(out, tdir),
            # SIZE of Eq. 5: the stored size (a pruned model's sparse file, as the paper's Table 5 counts it)
            "size_bytes": int(sparse) if sparse is not None else loaded, "loaded_size_bytes": loaded,
            "sparse_size_bytes": sparse, "format": rep.get("format"), "precision": rep.get("precision"),
            "sparsity": rep.get("sparsity"), "report": json.loads(json.dumps(rep, default=str))}


# --- bench (driver only) -----------------------------------------------------------------------------------
def _bench(spec: Mapping[str, Any], job: Mapping[str, Any], tdir: Path) -> dict[str, Any]:
    import torch

    from ..deploy.artifact import read_artifact
    from ..deploy.bench import benchmark, benchmark_subprocess

    from ..deploy.backends import default_backend

    target = spec["target"]
    path = resolve_model_path(job["trials_root"], spec["parent"])
    info = read_artifact(path)
    measured = path
    # one backend per comparison: every artifact is measured on the target runtime when that runtime can run
    # it (a PyTorch folder is exported to ONNX for ONNX Runtime / OpenVINO on load); only an artifact the
    # target cannot run (an INT8 ONNX file for a PyTorch target) falls back to its own runtime, flagged
    wanted = target["backend"]
    same = info.format in RUNS_FORMATS[wanted]
    used = wanted if same else default_backend(info.format)
    kwargs: dict[str, Any] = dict(threads=target["threads"], runs=target["runs"], warmup=target["warmup"],
                                  mode="jit" if used == "jit" else "eager", provider=target.get("provider"),
                                  backend="torch" if used == "jit" else used,
                                  precision=target.get("precision") if info.precision == "fp32" else None)
    if target.get("fresh_process"):
        res = benchmark_subprocess(str(measured), **kwargs)
    else:
        prev = torch.get_num_threads()
        try:
            res = benchmark(str(measured), **kwargs)
        finally:
            torch.set_num_threads(prev)  # the PyTorch runtime sets the process-global thread count
    d = res.to_dict()
    return {"latency_ms": float(d["p50_ms"]),
            "latency": {k: float(d[f"{k}_ms"]) for k in ("p50", "p90", "p99", "mean", "min", "max", "std")},
            "backend": used, "runtime": d.get("name"), "threads": d.get("threads"),
            "precision": d.get("precision"), "target_backend": same,
            "size_bytes": model_size_bytes(path), "params": d.get("params"), "macs": d.get("macs"),
            "bench": json.loads(json.dumps(d, default=str))}


_BODIES = {"train": _train, "eval": _eval, "compress": _compress, "bench": _bench}


def run_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """Run one trial and store its result (``result.json``) or its failure (``error.json``); never raises for
    a failing trial — the returned record has ``status`` ``"ok"`` or ``"failed"`` (with ``error``)."""
    store = TrialStore(job["trials_root"])
    h, spec = job["hash"], job["spec"]
    done = store.load(h)
    if done is not None:  # finished meanwhile (another driver, or a retried Ray task)
        return done
    tdir = store.begin(h, spec)
    t0 = time.perf_counter()
    try:
        body = _BODIES[spec["kind"]]
        out = body(spec, job, tdir)
    except Exception as err:  # noqa: BLE001 - a failed trial is a result, reported and retried next time
        msg = f"{type(err).__name__}: {err}"
        rec = store.fail(h, msg)
        rec["traceback"] = traceback.format_exc(limit=8)
        return rec
    result = {"kind": spec["kind"], "status": "ok", **out, "time_s": time.perf_counter() - t0,
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
    return store.save(h, result)
