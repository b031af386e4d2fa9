"""Backends: an OpenAI-compatible chat-completions server, with the embedded policy as fallback.

:class:`FallbackModel` wraps the server's model (``OpenAIChatCompletionsModel`` over an ``AsyncOpenAI``
client) for one agent role. A timeout, a transport or API error, a refusal, an empty answer, or a malformed
tool call (an unknown name, arguments that are not a JSON object or break the tool's JSON schema) makes the
embedded policy answer instead — for the rest of that decision, so a segment's plan is never half one and
half the other. Each fallback is recorded in the decision's :class:`DecisionState` (and the trace).

A **circuit breaker** keeps a hanging server from costing the timeout at every decision: after a timeout or a
connection error the server is not asked for the next ``retry_after`` decisions (``RTDEPTH_LLM_RETRY_AFTER``,
default 10), which the embedded policy makes at once; it is said once (logger ``rtdepth.agents``) and each
skipped decision's fallback reason in the trace says why. Then one decision tries the server again.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import time
from dataclasses import dataclass, field
from typing import Any

from ._sdk import Model, require_sdk
from .policy import EmbeddedPolicyModel

API_KEY_ENV = ("RTDEPTH_LLM_API_KEY", "OPENAI_API_KEY")


log = logging.getLogger("rtdepth.agents")


def _retry_after_default() -> int:
    text = os.environ.get("RTDEPTH_LLM_RETRY_AFTER", "10").strip()
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"RTDEPTH_LLM_RETRY_AFTER must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise ValueError(f"RTDEPTH_LLM_RETRY_AFTER must be an integer >= 0, got {text!r}")
    return value


@dataclass
class DecisionState:
    """Shared by one team's models during one decision: whether it has fallen back, and why; across
    decisions, the circuit breaker (``skip_left`` decisions not to ask the server, ``open_reason``)."""

    fallback: bool = False
    events: list[dict[str, Any]] = field(default_factory=list)
    last_backend: str = "embedded"
    retry_after: int = field(default_factory=_retry_after_default)
    skip_left: int = 0
    open_reason: str | None = None

    def reset(self) -> None:
        """A new decision (the circuit breaker's state carries over)."""
        self.fallback, self.events, self.last_backend = False, [], "embedded"

    def open_circuit(self, why: str) -> None:
        if self.retry_after == 0:
            return
        if self.open_reason is None:
            log.warning("the LLM server did not answer (%s): the embedded policy makes the next %d decisions "
                        "without asking it, then it is tried again", why, self.retry_after)
        self.open_reason, self.skip_left = why, self.retry_after


class MalformedCall(ValueError):
    pass


def check_response(resp: Any, tools: list[Any], handoffs: list[Any]) -> None:
    """Raise :class:`MalformedCall` on a refusal, an empty answer or a tool call the tools cannot take
    (``resp`` is the SDK's ``ModelResponse``)."""
    import jsonschema
    from openai.types.responses import ResponseFunctionToolCall, ResponseOutputMessage, ResponseOutputRefusal

    schemas = {t.name: getattr(t, "params_json_schema", None) for t in tools}
    names = set(schemas) | {h.tool_name for h in handoffs}
    calls = [o for o in resp.output if isinstance(o, ResponseFunctionToolCall)]
    texts = []
    for o in resp.output:
        if isinstance(o, ResponseOutputMessage):
            for c in o.content:
                if isinstance(c, ResponseOutputRefusal):
                    raise MalformedCall(f"refusal: {c.refusal[:200]}")
                texts.append(getattr(c, "text", ""))
    if not calls and not "".join(texts).strip():
        raise MalformedCall("empty answer (no text, no tool call)")
    for c in calls:
        if c.name not in names:
            raise MalformedCall(f"unknown tool {c.name!r} (offered: {sorted(names)})")
        try:
            args = json.loads(c.arguments or "{}")
        except json.JSONDecodeError as err:
            raise MalformedCall(f"{c.name}: arguments are not JSON ({err.msg}): {c.arguments[:120]!r}") from None
        if not isinstance(args, dict):
            raise MalformedCall(f"{c.name}: arguments must be a JSON object, got {type(args).__name__}")
        schema = schemas.get(c.name)
        if schema:
            try:
                jsonschema.validate(args, schema)
            except jsonschema.ValidationError as err:
                raise MalformedCall(f"{c.name}: {err.message}") from None


class FallbackModel(Model):
    """The server's model for one role, falling back to :class:`EmbeddedPolicyModel` (see module docstring)."""

    def __init__(self, primary: Any, role: str, state: DecisionState, timeout_s: float = 20.0) -> None:
        require_sdk()
        self.primary = primary
        self.fallback = EmbeddedPolicyModel(role)
        self.role = role
        self.state = state
        self.timeout_s = float(timeout_s)

    async def get_response(self, system_instructions, input, model_settings, tools, output_schema, handoffs,
                           tracing, *, previous_response_id=None, conversation_id=None, prompt=None) -> Any:
        args = (system_instructions, input, model_settings, tools, output_schema, handoffs, tracing)
        kw = dict(previous_response_id=previous_response_id, conversation_id=conversation_id, prompt=prompt)
        if not self.state.fallback and self.state.skip_left > 0:  # the circuit is open: do not wait again
            self.state.skip_left -= 1
            self.state.fallback = True
            self.state.events.append({"role": self.role, "ms": 0.0,
                                      "reason": f"skipped: the server did not answer earlier "
                                                f"({self.state.open_reason}); retrying after "
                                                f"{self.state.skip_left} decision(s)"})
        if not self.state.fallback:
            t0 = time.perf_counter()
            try:
                resp = await asyncio.wait_for(self.primary.get_response(*args, **kw), self.timeout_s)
                check_response(resp, tools, handoffs)
                self.state.last_backend = "llm"
                self.state.open_reason = None  # the server answers again
                return resp
            except asyncio.TimeoutError:
                why = f"timeout after {self.timeout_s:g} s"
                self.state.open_circuit(why)
            except MalformedCall as err:
                why = f"malformed: {err}"
            except Exception as err:  # noqa: BLE001 - any server failure falls back; it is logged
                name = type(err).__name__
                why = "timeout" if "Timeout" in name else f"{name}: {str(err)[:200]}"
                if "Timeout" in name or "Connection" in name:
                    self.state.open_circuit(why)
            self.state.fallback = True
            self.state.events.append({"role": self.role, "reason": why,
                                      "ms": round((time.perf_counter() - t0) * 1e3, 1)})
        self.state.last_backend = "embedded"
        return await self.fallback.get_response(*args, **kw)

    def stream_response(self, *args: Any, **kwargs: Any):  # pragma: no cover - the pipeline never streams
        raise NotImplementedError("the perceive pipeline does not stream")


def llm_model(base_url: str, model: str, timeout_s: float = 20.0, api_key: str | None = None) -> Any:
    """``OpenAIChatCompletionsModel`` for ``model`` at ``base_url`` (key from ``RTDEPTH_LLM_API_KEY`` or
    ``OPENAI_API_KEY``; local servers take any key). No retries: a failure falls back at once."""
    require_sdk()
    from agents import OpenAIChatCompletionsModel
    from openai import AsyncOpenAI

    if not base_url.startswith(("http://", "https://")):
        raise ValueError(f"--llm-base-url must start with http:// or https://, got {base_url!r}")
    key = api_key or next((os.environ[k] for k in API_KEY_ENV if os.environ.get(k)), "none")
    client = AsyncOpenAI(base_url=base_url, api_key=key, timeout=timeout_s, max_retries=0)
    return OpenAIChatCompletionsModel(model=model, openai_client=client)
