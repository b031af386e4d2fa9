"""The MAV-SLAM front-end (§4.2): degradation synthesis, image-quality assessment, restoration.

- ``degrade(image, kind, severity, seed, depth=None)`` / ``degrade_sample(sample, ...)`` — the kinds in
  ``DEGRADATIONS`` at severity 1..5 (:mod:`.degradations`);
- ``assess(image, assessor=None) -> QualityReport`` — the shipped CNN (``load_assessor("learned")``), the
  classical estimators (``"classical"``) or a VLM over an OpenAI-compatible API (``"vlm"``);
- ``restore(image, report=None, method="auto")`` — classical or learned (``load_restorer``), chosen by the
  report; a clean frame passes through unchanged.

Modules: ``degradations`` (synthesis), ``estimators`` + ``classical`` (classical assessor), ``nets`` (the two
CNNs), ``learned`` (their runtimes), ``vlm``, ``assessment``, ``classical_restore``, ``restoration``, ``report``,
``frames`` (training/evaluation frames), ``training``, ``modelio``.
"""

from .assessment import ASSESSORS, assess, load_assessor
from .degradations import CLEAN, DEGRADATIONS, LABELS, SEVERITY_TABLE, degrade, degrade_sample
from .report import QualityReport
from .restoration import METHODS, load_restorer, restore

__all__ = [
    "ASSESSORS",
    "CLEAN",
    "DEGRADATIONS",
    "LABELS",
    "METHODS",
    "QualityReport",
    "SEVERITY_TABLE",
    "assess",
    "degrade",
    "degrade_sample",
    "load_assessor",
    "load_restorer",
    "restore",
]
