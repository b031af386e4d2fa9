"""The registered models' tags (``realtime``: exportable, ``expert``: a foundation expert), by model name.

Kept apart from :mod:`.registry` so that :mod:`.base` (reading an old ``config.json``) can ask a model's tags
without importing the registry, which imports :mod:`.base`."""

from __future__ import annotations

import difflib

TAGS: dict[str, set[str]] = {}


def model_tags(name: str) -> set[str]:
    """The tags of the registered model ``name``; an unknown name is a ``KeyError`` with close matches."""
    if name not in TAGS:
        close = difflib.get_close_matches(name, TAGS, n=3)
        hint = f"; did you mean {close}?" if close else ""
        raise KeyError(f"unknown model {name!r}{hint} (rtdepth models lists them)")
    return set(TAGS[name])
