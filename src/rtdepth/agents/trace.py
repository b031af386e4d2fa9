"""The JSONL trace, written from the SDK's run hooks: one line per step of every decision.

Events: ``decision`` (frame, reason, plan, backend, ms), ``llm`` (agent, backend, thought, calls, latency),
``tool`` (agent, tool, arguments, result summary, latency), ``handoff`` (from, to), ``fallback`` (agent,
reason). Each line carries the frame index and the seconds since the run started.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, TextIO

from ..utils import json_line
from ._sdk import RunHooks
from .backends import DecisionState


class TraceWriter:
    """Append JSON lines to ``path`` (``None``: keep them in memory only, e.g. for tests); ``records`` holds
    them all."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self._f: TextIO | None = open(self.path, "w", encoding="utf-8") if self.path is not None else None
        self.records: list[dict[str, Any]] = []
        self.t0 = time.perf_counter()
        self.frame: int | None = None

    def write(self, event: str, **fields: Any) -> None:
        rec = {"event": event, "frame": self.frame, "t": round(time.perf_counter() - self.t0, 4), **fields}
        self.records.append(rec)
        if self._f is not None:
            self._f.write(json_line(rec, default=str))
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def _summary(result: Any, limit: int = 300) -> Any:
    text = str(result)
    try:
        return json.loads(text)
    except (json.JSONDecodeError, TypeError):
        return text[:limit]


class TraceHooks(RunHooks):
    """SDK run hooks that write every LLM turn, tool call and handoff to a :class:`TraceWriter`."""

    def __init__(self, trace: TraceWriter, state: DecisionState) -> None:
        self.trace = trace
        self.state = state
        self._llm_t0: dict[str, float] = {}
        self._tool_t0: dict[str, float] = {}
        self._seen_fallbacks = 0

    def reset(self) -> None:
        """A new decision (its :class:`DecisionState` was reset)."""
        self._llm_t0.clear()
        self._tool_t0.clear()
        self._seen_fallbacks = 0

    def flush_fallbacks(self) -> None:
        self._fallbacks()

    def _fallbacks(self) -> None:
        for ev in self.state.events[self._seen_fallbacks:]:
            self.trace.write("fallback", agent=ev["role"], reason=ev["reason"], ms=ev["ms"])
        self._seen_fallbacks = len(self.state.events)

    async def on_llm_start(self, context, agent, system_prompt, input_items) -> None:
        self._llm_t0[agent.name] = time.perf_counter()

    async def on_llm_end(self, context, agent, response) -> None:
        from openai.types.responses import ResponseFunctionToolCall, ResponseOutputMessage

        ms = (time.perf_counter() - self._llm_t0.pop(agent.name, time.perf_counter())) * 1e3
        self._fallbacks()
        thought = " ".join(getattr(c, "text", "") for o in response.output if isinstance(o, ResponseOutputMessage)
                           for c in o.content).strip()
        calls = [{"name": o.name, "arguments": _summary(o.arguments)} for o in response.output
                 if isinstance(o, ResponseFunctionToolCall)]
        self.trace.write("llm", agent=agent.name, backend=self.state.last_backend, thought=thought, calls=calls,
                         ms=round(ms, 2))

    async def on_tool_start(self, context, agent, tool) -> None:
        self._tool_t0[getattr(context, "tool_call_id", tool.name)] = time.perf_counter()

    async def on_tool_end(self, context, agent, tool, result) -> None:
        key = getattr(context, "tool_call_id", tool.name)
        ms = (time.perf_counter() - self._tool_t0.pop(key, time.perf_counter())) * 1e3
        self.trace.write("tool", agent=agent.name, tool=tool.name,
                         arguments=_summary(getattr(context, "tool_arguments", "")), result=_summary(result),
                         ms=round(ms, 2))

    async def on_handoff(self, context, from_agent, to_agent) -> None:
        self.trace.write("handoff", **{"from": from_agent.name, "to": to_agent.name})
