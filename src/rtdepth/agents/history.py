"""Read a run's conversation (the SDK's input items) back into what has happened in this decision."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any


def _as_dict(item: Any) -> dict[str, Any]:
    if isinstance(item, dict):
        return item
    if hasattr(item, "model_dump"):
        return item.model_dump(exclude_unset=True)
    return {}


def _text(content: Any) -> str:
    if isinstance(content, str):
        return content
    if isinstance(content, list):
        return "".join(str(_as_dict(c).get("text", "")) for c in content)
    return ""


@dataclass
class History:
    """The decision so far: the request (first user message, JSON), tool observations by tool name (last
    one wins), and the order of calls."""

    request: dict[str, Any] = field(default_factory=dict)
    observations: dict[str, dict[str, Any]] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)

    @classmethod
    def read(cls, items: str | list[Any]) -> "History":
        h = cls()
        if isinstance(items, str):
            items = [{"role": "user", "content": items}]
        names: dict[str, str] = {}
        for raw in items:
            it = _as_dict(raw)
            kind = it.get("type")
            if not h.request and it.get("role") == "user":
                try:
                    h.request = json.loads(_text(it.get("content")))
                except (json.JSONDecodeError, TypeError):
                    h.request = {}
            elif kind == "function_call":
                names[str(it.get("call_id"))] = str(it.get("name"))
                h.order.append(str(it.get("name")))
            elif kind == "function_call_output":
                name = names.get(str(it.get("call_id")), "")
                try:
                    out = json.loads(it.get("output") if isinstance(it.get("output"), str) else _text(it.get("output")))
                except (json.JSONDecodeError, TypeError):
                    out = {"error": str(it.get("output"))}  # not a tool observation: the call failed
                if isinstance(out, dict) and "error" not in out:
                    h.observations[name] = out
        return h

    def done(self, tool: str) -> bool:
        return tool in self.observations
