"""The classical assessor: the estimators of :mod:`estimators` and a fixed decision list.

Each kind's record (:mod:`.kinds`) holds its rule on the features and its severity thresholds; the rules are
checked in increasing ``priority`` (first match wins). The thresholds were read off the estimators'
distributions on degraded *training* frames (10th/90th percentiles per kind and severity; see
docs/PERCEPTION.md) and are fixed data, not fitted at run time. For the shipped kinds the list is:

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
from typing import cast

import numpy as np

from .estimators import classical_features
from .registry import CLEAN, DegradationKind, SeverityRule, get_kind, kind_names
from .report import QualityReport, one_hot


def _severity(kind: str, f: dict[str, float]) -> int:
    """The kind's severity rule on the features (every kind with a ``detect`` rule has one)."""
    return cast(SeverityRule, get_kind(kind).severity)(f)


def decision_list() -> list[DegradationKind]:
    """The kinds the classical assessor can report, in the order their rules are checked."""
    return sorted((get_kind(k) for k in kind_names() if get_kind(k).detect is not None), key=lambda r: r.priority)


def classify(f: dict[str, float]) -> str:
    """The decision list above, on the features of :func:`classical_features`."""
    for kind in decision_list():
        if kind.detect(f):  # type: ignore[misc]
            return kind.name
    return CLEAN


class ClassicalAssessor:
    """``assess`` with classical estimators only (no model file)."""

    name = "classical"

    def __call__(self, image: np.ndarray) -> QualityReport:
        t0 = time.perf_counter()
        f = classical_features(image)
        label = classify(f)
        sev = 0 if label == CLEAN else _severity(label, f)
        return QualityReport(score=1.0 - sev / 5.0, probs=one_hot(label), primary=label, severity=sev,
                             source=self.name, ms=(time.perf_counter() - t0) * 1e3,
                             details={k: round(v, 6) for k, v in f.items()})
