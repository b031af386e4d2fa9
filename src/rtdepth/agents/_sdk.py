"""The OpenAI Agents SDK, imported once; the package still imports without it (the SDK is the ``agents``
extra), and using a backend then says what to install."""

from __future__ import annotations

try:
    from agents import Model, RunContextWrapper, RunHooks

    HAVE_SDK = True
except ImportError:  # pragma: no cover - exercised by tests/test_package_imports.py
    Model = RunHooks = object  # type: ignore[assignment,misc]
    RunContextWrapper = None  # type: ignore[assignment,misc]
    HAVE_SDK = False


def require_sdk() -> None:
    """Raise a clear ``ImportError`` when the SDK is missing."""
    if not HAVE_SDK:
        raise ImportError("rtdepth.agents needs the OpenAI Agents SDK: pip install 'rtdepth[agents]' "
                          "(openai-agents, openai, jsonschema)")
