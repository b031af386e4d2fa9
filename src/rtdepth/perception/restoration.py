"""``restore(image, report)``: pick a restorer by the quality report; a clean frame passes through unchanged.

Methods: ``classical`` (each kind's classical restorer, from its record in :mod:`.kinds`), ``learned``
(the shipped all-in-one restorer conditioned on the report), ``auto`` (per kind, the method of
:func:`auto_methods`; blur is deconvolved only on a confident report, see :func:`deconvolved`), ``none``.

The ``auto`` choice is data, not a guess: ``assets/perception_auto.json``, written by
``benchmarks/perception.py`` from its restoration table — per kind, the method with the higher mean PSNR
(oracle report, severities 1–5, synthetic and real held-out frames), with the numbers it was chosen on. It is
read on first use (never at import); a kind it has not measured gets its record's ``auto`` default.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from pathlib import Path
from typing import Any, Callable, Union

import numpy as np

from .degradations import check_image
from .registry import get_kind, kind_names
from .report import QualityReport

Restorer = Callable[[np.ndarray, QualityReport], np.ndarray]
METHODS = ("auto", "classical", "learned", "none")

#: where the measured per-kind choice of ``auto`` lives (written by ``benchmarks/perception.py``)
AUTO_FILE = Path(__file__).resolve().parents[1] / "assets" / "perception_auto.json"


def load_auto_methods(path: str | os.PathLike = AUTO_FILE) -> dict[str, str]:
    """``{kind: "classical" | "learned"}`` from a choice file ``{"methods": {...}, ...}``, for every registered
    kind: a kind the file lacks gets its record's ``auto`` default; a kind the file names must be registered and
    its method known, else a ``ValueError`` naming the file and field."""
    path = Path(path)
    try:
        methods = json.loads(path.read_text())["methods"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: cannot read the 'methods' of auto restoration ({e})") from None
    if not isinstance(methods, dict):
        raise ValueError(f"{path}: 'methods' must be an object {{kind: method}}, got {methods!r}")
    unknown = sorted(set(methods) - set(kind_names()))
    if unknown:
        raise ValueError(f"{path}: 'methods' names unknown kinds {unknown}; the kinds are {list(kind_names())}")
    bad = {k: v for k, v in methods.items() if v not in ("classical", "learned")}
    if bad:
        raise ValueError(f"{path}: 'methods' values must be 'classical' or 'learned', got {bad}")
    return {k: methods.get(k, get_kind(k).auto) for k in kind_names()}


def choose_auto_methods(table: dict[str, dict[str, dict[str, list[float]]]]) -> dict[str, Any]:
    """Per kind, the restorer with the higher mean PSNR in a restoration table
    ``{set: {"kind/severity": {"classical": [psnr, ssim], "learned": [psnr, ssim], ...}}}`` (ties go to
    classical: no model file needed), for the kinds the table has; returns ``{"methods": ..., "mean_psnr": ..., "mean_ssim": ...}``."""
    acc: dict[str, dict[str, list[list[float]]]] = {}
    for rows in table.values():
        for key, v in rows.items():
            kind = key.split("/")[0]
            for m in ("classical", "learned"):
                acc.setdefault(kind, {}).setdefault(m, []).append(v[m])
    mean = {k: {m: np.mean(v, axis=0).tolist() for m, v in d.items()} for k, d in acc.items()}
    methods = {k: "learned" if mean[k]["learned"][0] > mean[k]["classical"][0] else "classical" for k in mean}
    return {"methods": methods,
            "mean_psnr": {k: {m: round(v[0], 3) for m, v in d.items()} for k, d in mean.items()},
            "mean_ssim": {k: {m: round(v[1], 4) for m, v in d.items()} for k, d in mean.items()}}


#: in-process overrides of the measured choice: ``benchmarks/perception.py`` sets the kinds it has just
#: measured (what ``restore(method="auto")`` uses from then on, in that process)
AUTO_OVERRIDES: dict[str, str] = {}


@functools.lru_cache(maxsize=1)
def measured_auto_methods() -> dict[str, str]:
    """:func:`load_auto_methods` of ``AUTO_FILE``, read once, on first use."""
    return load_auto_methods(AUTO_FILE)


def auto_method(kind: str) -> str:
    """The method ``auto`` uses for ``kind``: an override, else the measured one, else the record's default."""
    return AUTO_OVERRIDES.get(kind) or measured_auto_methods().get(kind) or get_kind(kind).auto


def auto_methods() -> dict[str, str]:
    """``{kind: method}`` of ``auto`` for every registered kind."""
    return {k: auto_method(k) for k in kind_names()}


def deconvolved() -> tuple[str, ...]:
    """Kinds restored by deconvolution: a wrong kernel (motion taken for defocus, an overestimated length or
    radius) rings and loses PSNR, so ``auto`` deconvolves only when the report is confident,
    ``p(primary) >= DECONVOLVE_CONFIDENCE``, and otherwise leaves the frame as it is (docs/PERCEPTION.md)."""
    return tuple(k for k in kind_names() if get_kind(k).deconvolved)


DECONVOLVE_CONFIDENCE = 0.6
#: ``auto`` deconvolves with the kernel of ``severity − DECONVOLVE_SEVERITY_BACKOFF`` (at least 1): a kernel
#: larger than the blur rings and falls below the degraded frame, a smaller one still sharpens part-way,
#: and the regressed severity of real frames runs high (their own optics already blur; docs/PERCEPTION.md)
DECONVOLVE_SEVERITY_BACKOFF = 1
_CACHE: dict[tuple[Any, ...], Restorer] = {}


def classical_restorer(image: np.ndarray, report: QualityReport) -> np.ndarray:
    """The classical restorer of ``report.primary`` (its record's ``restore``)."""
    return get_kind(report.primary).restore(image, report)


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
    deconvolve = method == "auto" and restorer is None and get_kind(report.primary).deconvolved
    if deconvolve and report.probs.get(report.primary, 0.0) < DECONVOLVE_CONFIDENCE:
        return image.copy()
    if deconvolve:
        report = dataclasses.replace(report, severity=max(1, report.severity - DECONVOLVE_SEVERITY_BACKOFF))
    if restorer is None:
        chosen = auto_method(report.primary) if method == "auto" else method
        restorer = load_restorer(chosen)
    y = np.clip(restorer(x, report), 0.0, 1.0).astype(np.float32)
    if y.shape != x.shape:
        raise ValueError(f"restorer returned shape {list(y.shape)}, expected {list(x.shape)}")
    if image.dtype == np.uint8:
        return np.clip(np.round(y * 255.0), 0, 255).astype(np.uint8)
    return y.astype(image.dtype, copy=False)
