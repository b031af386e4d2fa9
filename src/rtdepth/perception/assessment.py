"""``assess(image) -> QualityReport`` and the assessor registry (``learned``, ``classical``, ``vlm``)."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from .classical import ClassicalAssessor
from .degradations import check_image
from .report import QualityReport

Assessor = Callable[[np.ndarray], QualityReport]
ASSESSORS = ("learned", "classical", "vlm")
_CACHE: dict[tuple[Any, ...], Assessor] = {}


def load_assessor(name: Union[str, os.PathLike] = "learned", **options: Any) -> Assessor:
    """An assessor by name — ``learned`` (the shipped CNN, ONNX Runtime; ``backend="torch"`` for PyTorch),
    ``classical`` (estimators + rules), ``vlm`` (OpenAI-compatible API, see :mod:`vlm`) — or a folder
    holding a trained assessor. Loaded once and cached per (name, options)."""
    key = (str(name), tuple(sorted((k, repr(v)) for k, v in options.items())))
    if key in _CACHE:
        return _CACHE[key]
    if name == "classical":
        a: Assessor = ClassicalAssessor()
    elif name == "learned":
        from .learned import LearnedAssessor

        a = LearnedAssessor(**options)
    elif name == "vlm":
        from .vlm import VLMAssessor

        a = VLMAssessor(**options)
    elif Path(name).is_dir():
        from .learned import LearnedAssessor

        a = LearnedAssessor(Path(name), **options)
    else:
        raise ValueError(f"unknown assessor {str(name)!r}: choose one of {list(ASSESSORS)} or a model folder")
    _CACHE[key] = a
    return a


def assess(image: np.ndarray, assessor: Union[str, Assessor, None] = None) -> QualityReport:
    """Assess one RGB frame ``[H,W,3]`` (uint8, or float32 in [0,1]).

    ``assessor`` is a name or folder for :func:`load_assessor`, a callable ``image -> QualityReport``, or
    ``None`` for the shipped learned assessor. ``report.ms`` is the whole call's wall time."""
    t0 = time.perf_counter()
    x = check_image(image)
    if assessor is None:
        assessor = "learned"
    fn = load_assessor(assessor) if isinstance(assessor, (str, os.PathLike)) else assessor
    report = fn(x)
    if not isinstance(report, QualityReport):
        raise TypeError(f"assessor returned {type(report).__name__}, expected QualityReport")
    report.ms = (time.perf_counter() - t0) * 1e3
    return report
