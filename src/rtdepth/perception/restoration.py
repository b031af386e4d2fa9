"""``restore(image, report)``: pick a restorer by the quality report; a clean frame passes through unchanged.

Methods: ``classical`` (the per-kind restorers of :mod:`classical_restore`), ``learned`` (the shipped
all-in-one restorer conditioned on the report), ``auto`` (per kind, the method in ``AUTO_METHOD``: the one
that restored better on the held-out frames of ``benchmarks/perception.py``; blur is deconvolved only
on a confident report, see ``DECONVOLVED``), ``none``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from .classical_restore import CLASSICAL
from .degradations import check_image
from .report import QualityReport

Restorer = Callable[[np.ndarray, QualityReport], np.ndarray]
METHODS = ("auto", "classical", "learned", "none")

#: kind -> the method ``auto`` uses (from docs/PERCEPTION.md's restoration table, mean PSNR over severities)
AUTO_METHOD: dict[str, str] = {
    "noise": "classical", "motion_blur": "classical", "defocus": "classical", "low_light": "classical",
    "haze": "learned", "rain": "classical", "jpeg": "classical",
}
#: kinds restored by deconvolution: a wrong kernel (motion taken for defocus, an overestimated length or
#: radius) rings and loses PSNR, so ``auto`` deconvolves only when the report is confident,
#: ``p(primary) >= DECONVOLVE_CONFIDENCE``, and otherwise leaves the frame as it is (docs/PERCEPTION.md)
DECONVOLVED = ("motion_blur", "defocus")
DECONVOLVE_CONFIDENCE = 0.6
_CACHE: dict[tuple[Any, ...], Restorer] = {}


def classical_restorer(image: np.ndarray, report: QualityReport) -> np.ndarray:
    """The classical restorer of ``report.primary``."""
    return CLASSICAL[report.primary](image, report)


def load_restorer(name: Union[str, os.PathLike] = "learned", **options: Any) -> Restorer:
    """``learned`` (the shipped restorer; ``backend="torch"`` for PyTorch), ``classical``, or a folder with
    a trained restorer; a callable ``(image float [H,W,3], report) -> image``. Cached per (name, options)."""
    key = (str(name), tuple(sorted((k, repr(v)) for k, v in options.items())))
    if key in _CACHE:
        return _CACHE[key]
    if name == "classical":
        r: Restorer = classical_restorer
    elif name == "learned" or Path(name).is_dir():
        from .learned import LearnedRestorer

        r = LearnedRestorer(**options) if name == "learned" else LearnedRestorer(Path(name), **options)
    else:
        raise ValueError(f"unknown restorer {str(name)!r}: choose 'learned', 'classical' or a model folder")
    _CACHE[key] = r
    return r


def restore(image: np.ndarray, report: QualityReport | None = None, method: str = "auto",
            restorer: Restorer | None = None) -> np.ndarray:
    """Restore one RGB frame ``[H,W,3]`` (uint8, or float32 in [0,1]); the output has the input's dtype.

    Without a ``report`` the frame is assessed first (the shipped assessor). A frame reported ``clean``
    (or ``method="none"``) is returned unchanged (a copy with identical values). ``restorer`` overrides the
    method with any callable ``(image, report) -> image``."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    x = check_image(image)
    if report is None:
        from .assessment import assess

        report = assess(x)
    if not isinstance(report, QualityReport):
        raise TypeError(f"report must be a QualityReport, got {type(report).__name__}")
    if report.clean or method == "none":
        return image.copy()
    if (method == "auto" and restorer is None and report.primary in DECONVOLVED
            and report.probs.get(report.primary, 0.0) < DECONVOLVE_CONFIDENCE):
        return image.copy()
    if restorer is None:
        chosen = AUTO_METHOD.get(report.primary, "classical") if method == "auto" else method
        restorer = load_restorer(chosen)
    y = np.clip(restorer(x, report), 0.0, 1.0).astype(np.float32)
    if y.shape != x.shape:
        raise ValueError(f"restorer returned shape {list(y.shape)}, expected {list(x.shape)}")
    if image.dtype == np.uint8:
        return np.clip(np.round(y * 255.0), 0, 255).astype(np.uint8)
    return y.astype(image.dtype, copy=False)
