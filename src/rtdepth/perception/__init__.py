"""The MAV-SLAM front-end (§4.2): degradation synthesis, image-quality assessment, restoration.

- ``degrade(image, kind, severity, seed, depth=None)`` / ``degrade_sample(sample, ...)`` — the registered
  kinds (``kind_names()``, ``DEGRADATIONS``) at severity 1..5 (:mod:`.degradations`); one
  :class:`DegradationKind` record per kind (:mod:`.registry`), the shipped ones in :mod:`.kinds`;
- ``assess(image, assessor=None) -> QualityReport`` — the shipped CNN (``load_assessor("learned")``), the
  classical estimators (``"classical"``) or a VLM over an OpenAI-compatible API (``"vlm"``);
- ``restore(image, report=None, method="auto")`` — classical or learned (``load_restorer``), chosen by the
  report; a clean frame passes through unchanged.

``DEGRADATIONS``, ``LABELS`` and ``SEVERITY_TABLE`` are read from the registry when accessed (a kind registered
later shows in them from then on).

Modules: ``registry`` + ``kinds`` (the kinds), ``degradations`` (synthesis), ``estimators`` + ``classical``
(classical assessor), ``nets`` (the two CNNs), ``learned`` (their runtimes), ``vlm``, ``assessment``,
``classical_restore``, ``restoration``, ``report``, ``frames`` (training/evaluation frames), ``training``,
``modelio``.
"""

from typing import Any

from .assessment import ASSESSORS, assess, load_assessor
from .degradations import degrade, degrade_sample
from .kinds import KINDS
from .registry import CLEAN, DegradationKind, SeverityRule, kind_names, labels, register_kind, severity_table
from .report import QualityReport
from .restoration import METHODS, load_restorer, restore

_LIVE = {"DEGRADATIONS": kind_names, "LABELS": labels, "SEVERITY_TABLE": severity_table}


def __getattr__(name: str) -> Any:
    """``DEGRADATIONS`` (the kinds), ``LABELS`` (clean + the kinds), ``SEVERITY_TABLE``: the registry's now."""
    if name in _LIVE:
        return _LIVE[name]()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ASSESSORS",
    "CLEAN",
    "DEGRADATIONS",
    "DegradationKind",
    "KINDS",
    "LABELS",
    "METHODS",
    "QualityReport",
    "SEVERITY_TABLE",
    "SeverityRule",
    "assess",
    "degrade",
    "degrade_sample",
    "kind_names",
    "labels",
    "load_assessor",
    "load_restorer",
    "register_kind",
    "restore",
    "severity_table",
]
