"""The learned assessor and restorer as per-frame runtimes (ONNX Runtime on the deploy artifact, PyTorch
as the reference), with the pre/post-processing a caller would otherwise get wrong."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch

from .frames import WORK_SIZE
from .modelio import DEFAULT_ASSESSOR, DEFAULT_RESTORER, OnnxSession, load_net
from .nets import LEGACY_LABELS
from .registry import CLEAN
from .report import QualityReport

BACKENDS = ("onnxruntime", "torch")


def _check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    return backend


def to_work_size(image: np.ndarray) -> np.ndarray:
    """The assessor sees the working resolution (192×256): larger frames are area-resized to it (as the real
    training frames were); smaller ones are assessed at their own size (the network is fully convolutional
    with global pooling; upsampling would add blur)."""
    h, w = WORK_SIZE
    if image.shape[0] <= h and image.shape[1] <= w:
        return image
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)


def report_from_outputs(logits: np.ndarray, sev_hat: float, source: str, ms: float,
                        labels: Sequence[str] = LEGACY_LABELS) -> QualityReport:
    """Softmax probabilities, ``primary = argmax``, ``severity = round(clip(ŝ, 1, 5))`` unless clean, and
    ``score = 1 − (1 − p_clean)·ŝ/5``."""
    e = np.exp(np.asarray(logits, np.float64) - float(np.max(logits)))
    p = (e / e.sum()).tolist()
    probs = dict(zip(labels, p))
    primary = labels[p.index(max(p))]
    s = min(max(float(sev_hat), 1.0), 5.0)
    severity = 0 if primary == CLEAN else int(round(s))
    score = min(max(1.0 - (1.0 - probs[CLEAN]) * s / 5.0, 0.0), 1.0)
    return QualityReport(score=score, probs=probs, primary=primary, severity=severity, source=source, ms=ms,
                         details={"severity_regressed": round(float(sev_hat), 4)})


class _LearnedNet:
    """A saved perception network (``config.json`` + weights + ``model.onnx``) on ONNX Runtime or PyTorch;
    ``labels`` are the ones its ``config.json`` names."""

    def __init__(self, path: str | os.PathLike, backend: str = "onnxruntime", threads: int = 1) -> None:
        self.path = Path(path)
        self.backend = _check_backend(backend)
        self.net, self.config = load_net(self.path)
        self.session = OnnxSession(self.path / "model.onnx", threads) if backend == "onnxruntime" else None
        self.name = f"learned/{backend}"
        self.labels: list[str] = self.config["labels"]


class LearnedAssessor(_LearnedNet):
    """The shipped CNN assessor (``assets/models/perception_assessor``).

    ``config.json`` may hold ``clean_logit_bias`` *b*: the clean logit is raised by *b* before the softmax,
    i.e. the clean class's prior odds are multiplied by ``e^b`` — the operating point between missed
    degradations and false alarms, chosen on a validation split (``benchmarks/perception_select.py``)."""

    def __init__(self, path: str | os.PathLike = DEFAULT_ASSESSOR, backend: str = "onnxruntime",
                 threads: int = 1) -> None:
        super().__init__(path, backend, threads)
        self.clean_bias = float(self.config.get("clean_logit_bias", 0.0))

    def raw(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """The network's logits ``[C]`` (before ``clean_logit_bias``) and the regressed severity for one float
        RGB image at any size."""
        x = np.ascontiguousarray(to_work_size(image).transpose(2, 0, 1)[None], dtype=np.float32)
        if self.session is not None:
            logits, sev = self.session.run(x)
        else:
            with torch.no_grad():
                lt, st = self.net(torch.from_numpy(x))
            logits, sev = lt.numpy(), st.numpy()
        return logits[0], float(np.asarray(sev).reshape(-1)[0])

    def __call__(self, image: np.ndarray) -> QualityReport:
        t0 = time.perf_counter()
        logits, sev = self.raw(image)
        logits[self.labels.index(CLEAN)] += self.clean_bias
        return report_from_outputs(logits, sev, self.name, (time.perf_counter() - t0) * 1e3, self.labels)


def condition_vector(report: QualityReport, labels: Sequence[str]) -> np.ndarray:
    """The restorer's condition ``c = [p(label) for label in labels] + [severity/5]`` over the restorer's own
    ``labels`` (its ``config.json``)."""
    c = np.zeros(len(labels) + 1, np.float32)
    for i, k in enumerate(labels):
        c[i] = float(report.probs.get(k, 0.0))
    c[:len(labels)] /= max(float(c[:len(labels)].sum()), 1e-8)
    c[-1] = report.severity / 5.0
    return c


class LearnedRestorer(_LearnedNet):
    """The shipped all-in-one restorer (``assets/models/perception_restorer``), conditioned on a report.

    Inputs of any size are reflect-padded to a multiple of 4 and cropped back."""

    def __init__(self, path: str | os.PathLike = DEFAULT_RESTORER, backend: str = "onnxruntime",
                 threads: int = 1) -> None:
        super().__init__(path, backend, threads)

    def __call__(self, image: np.ndarray, report: QualityReport) -> np.ndarray:
        h, w = image.shape[:2]
        ph, pw = (-h) % 4, (-w) % 4
        x = np.pad(image, ((0, ph), (0, pw), (0, 0)), mode="reflect") if (ph or pw) else image
        x = np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)
        c = condition_vector(report, self.labels)[None]
        if self.session is not None:
            y = self.session.run(x, c)[0]
        else:
            with torch.no_grad():
                y = self.net(torch.from_numpy(x), torch.from_numpy(c)).numpy()
        return np.ascontiguousarray(y[0].transpose(1, 2, 0)[:h, :w], dtype=np.float32)
