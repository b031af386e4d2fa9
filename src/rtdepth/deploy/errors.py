"""The deploy layer's error for an option a runtime cannot honour — apart from :mod:`.runtime` so that the
backend table (:mod:`.backends`) raises it without importing the runtime module that loads through it."""

from __future__ import annotations


class RuntimeConfigError(ValueError):
    """An option of :func:`~rtdepth.deploy.runtime.load_runtime` cannot be honoured here (unknown mode,
    unavailable provider…)."""
