"""The classical assessor: the estimators of :mod:`estimators` and a fixed decision list.

The rules are checked in order (first match wins); the thresholds were read off the estimators'
distributions on degraded *training* frames (10th/90th percentiles per kind and severity; see
docs/PERCEPTION.md) and are fixed data here, not fitted at run time:

1. low light  — ``p95(Y) < 0.45`` and ``mean(Y) < 0.25``; severity from ``mean(Y)``;
2. noise      — wavelet-MAD ``σ̂ > 0.022``; severity from ``σ̂``;
3. haze       — mean dark channel ``> 0.38``; severity from it;
4. JPEG       — blockiness ``> 1.2``; severity from it;
5. rain       — vertical-streak fraction ``> 0.06``; severity from it;
6. blur       — ``var(∇²Y) < 0.0045``; motion if the gradient anisotropy ``> 0.5`` else defocus;
   severity from ``var(∇²Y)``;
7. otherwise clean.

It has no notion of scene content, which is its known weakness (a textureless frame looks blurred).
"""

from __future__ import annotations

import time

import numpy as np

from .estimators import classical_features
from .report import QualityReport, one_hot

#: (feature, thresholds for severity 2..5, increasing severity when the feature *decreases*)
SEVERITY_RULES: dict[str, tuple[str, tuple[float, ...], bool]] = {
    "low_light": ("lum_mean", (0.16, 0.10, 0.06, 0.035), True),
    "noise": ("noise_sigma", (0.039, 0.055, 0.078, 0.105), False),
    "haze": ("dark_channel", (0.46, 0.55, 0.63, 0.69), False),
    "jpeg": ("blockiness", (1.55, 1.8, 2.3, 2.9), False),
    "rain": ("streaks", (0.08, 0.13, 0.19, 0.25), False),
    "motion_blur": ("laplacian_var", (0.0022, 0.0014, 0.0009, 0.0007), True),
    "defocus": ("laplacian_var", (0.001, 0.0005, 0.0002, 0.0001), True),
}


def _severity(kind: str, f: dict[str, float]) -> int:
    name, th, decreasing = SEVERITY_RULES[kind]
    v = f[name]
    return 1 + int(sum((v < t) if decreasing else (v > t) for t in th))


def classify(f: dict[str, float]) -> str:
    """The decision list above, on the features of :func:`classical_features`."""
    if f["lum_p95"] < 0.45 and f["lum_mean"] < 0.25:
        return "low_light"
    if f["noise_sigma"] > 0.022:
        return "noise"
    if f["dark_channel"] > 0.38:
        return "haze"
    if f["blockiness"] > 1.2:
        return "jpeg"
    if f["streaks"] > 0.06:
        return "rain"
    if f["laplacian_var"] < 0.0045:
        return "motion_blur" if f["anisotropy"] > 0.5 else "defocus"
    return "clean"


class ClassicalAssessor:
    """``assess`` with classical estimators only (no model file)."""

    name = "classical"

    def __call__(self, image: np.ndarray) -> QualityReport:
        t0 = time.perf_counter()
        f = classical_features(image)
        label = classify(f)
        sev = 0 if label == "clean" else _severity(label, f)
        return QualityReport(score=1.0 - sev / 5.0, probs=one_hot(label), primary=label, severity=sev,
                             source=self.name, ms=(time.perf_counter() - t0) * 1e3,
                             details={k: round(v, 6) for k, v in f.items()})
