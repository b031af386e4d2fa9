"""The degradation registry: one :class:`DegradationKind` record per kind, from which everything else derives.

A record holds what the front-end needs to know about one corruption: its physical parameters per severity
1–5, ``apply`` (the corruption), the seeded random draws, the classical estimator (a rule on the features of
:func:`~rtdepth.perception.estimators.classical_features` and its severity thresholds) and the classical
restorer. The kinds list (:func:`kind_names`), the assessor's labels (:func:`labels`), ``degrade``'s dispatch,
the classical assessor's decision list, ``restore``'s classical dispatch, the ``auto`` default, the
``degrade --kind`` choices and the agents' ``restore_image`` schema are all read from here at call time, so
a kind registered with :func:`register_kind` is seen by all of them. The shipped kinds are the rows of
:mod:`rtdepth.perception.kinds` (the one place to add a degradation; docs/ARCHITECTURE.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from ..utils import Registry

if TYPE_CHECKING:
    from .report import QualityReport

#: the label of an undegraded frame
CLEAN = "clean"
#: every kind has this many severities, 1..SEVERITIES
SEVERITIES = 5

#: ``apply(image float [H,W,3], params, rng, depth [H,W] or None) -> image``
Apply = Callable[[np.ndarray, dict[str, Any], np.random.Generator, "np.ndarray | None"], np.ndarray]
#: ``draw(rng, (H, W), depth or None, params) -> extra params`` (the seeded random parts, recorded in ``meta``)
Draw = Callable[[np.random.Generator, tuple[int, int], "np.ndarray | None", dict[str, Any]], dict[str, Any]]
#: ``restore(image float [H,W,3], report) -> image``
Restore = Callable[[np.ndarray, "QualityReport"], np.ndarray]


@dataclass(frozen=True)
class SeverityRule:
    """The classical estimator's severity: ``1 + #{t : v > t}`` for the feature ``v`` (``v < t`` when
    ``decreasing``), with the 4 thresholds between severities 1..5."""

    feature: str
    thresholds: tuple[float, ...]
    decreasing: bool = False

    def __call__(self, features: Mapping[str, float]) -> int:
        v = features[self.feature]
        return 1 + int(sum((v < t) if self.decreasing else (v > t) for t in self.thresholds))


@dataclass(frozen=True)
class DegradationKind:
    """One degradation kind.

    ``severities``: the physical parameters at severity 1..5 (five dicts); ``apply``: the corruption;
    ``draw``: the seeded random parameters beside the table's (angles, airlight …), or ``None``;
    ``restore``: the classical restorer; ``detect``: the classical assessor's rule on the features
    (``None``: the classical assessor never reports this kind), checked in increasing ``priority`` (first
    match wins); ``severity``: its severity rule; ``auto``: the ``restore(method="auto")`` method when
    ``assets/perception_auto.json`` has not measured this kind; ``deconvolved``: restored by deconvolution
    (``auto`` then needs a confident report); ``function``: the pure function behind ``apply`` (docs)."""

    name: str
    doc: str
    severities: tuple[Mapping[str, float], ...]
    apply: Apply
    restore: Restore
    draw: Draw | None = None
    detect: Callable[[Mapping[str, float]], bool] | None = None
    priority: int = 100
    severity: SeverityRule | None = None
    auto: str = "classical"
    deconvolved: bool = False
    function: Callable[..., np.ndarray] | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or self.name == CLEAN:
            raise ValueError(f"degradation name must be an identifier other than {CLEAN!r}, got {self.name!r}")
        if len(self.severities) != SEVERITIES:
            raise ValueError(f"degradation {self.name!r}: needs {SEVERITIES} severity rows, got {len(self.severities)}")
        if self.auto not in ("classical", "learned"):
            raise ValueError(f"degradation {self.name!r}: auto must be 'classical' or 'learned', got {self.auto!r}")
        if self.detect is not None and self.severity is None:
            raise ValueError(f"degradation {self.name!r}: a classical 'detect' rule needs a 'severity' rule")


#: the kinds, in registration order (the shipped assessor's class order after ``clean``)
_KINDS: Registry[DegradationKind] = Registry("degradation")
#: ``register_kind(kind)`` appends a kind; ``unregister_kind(name)`` drops one; ``with registered(kind):``
#: registers inside the block only; ``kind_names()`` the names in order; ``get_kind(name)`` the record (an
#: unknown name is a ``ValueError`` naming the valid ones)
register_kind = _KINDS.add
unregister_kind = _KINDS.remove
registered = _KINDS.registered
kind_names = _KINDS.names
get_kind = _KINDS.get


def labels() -> tuple[str, ...]:
    """Every label a quality report may carry: ``clean`` then the kinds."""
    return (CLEAN, *_KINDS.names())


def severity_params(name: str, severity: int) -> dict[str, float]:
    """The parameters of ``name`` at ``severity`` (1..5); errors name the valid values."""
    kind = get_kind(name)
    if isinstance(severity, bool) or not isinstance(severity, (int, np.integer)) or not 1 <= severity <= SEVERITIES:
        raise ValueError(f"severity must be an integer 1..{SEVERITIES}, got {severity!r}")
    return dict(kind.severities[int(severity) - 1])


def severity_table() -> dict[str, list[dict[str, float]]]:
    """``{kind: [params at severity 1..5]}`` (a copy)."""
    return {k.name: [dict(r) for r in k.severities] for k in _KINDS.records()}
