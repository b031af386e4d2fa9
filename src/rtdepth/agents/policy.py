"""The embedded policy: a deterministic SDK ``Model`` that plays each agent's role with no server.

It reads the run's conversation (the same input items an LLM would get) and answers with one thought and one
call — a tool or a handoff — through the SDK's ordinary function-calling interface, so the frames, tools,
handoffs and trace are exactly those of an LLM run. The rules come from the tool records of :mod:`.toolbox`
(each tool's ``due``); for the shipped tools they are the Orchestrator's plan (Fig. 1–2):

1. Orchestrator → Assessor (``assess_quality``) → back;
2. degraded (``primary != clean``) → Augmenter: ``restore_image(degradation=primary, method=auto)`` → back;
3. → Estimator: ``estimate_depth(expert=auto)`` (the GRPO router decides the expert and scale) → back;
4. with SLAM: Orchestrator calls ``vo_step`` then ``map_update``; then answers with the plan.
"""

from __future__ import annotations

import json
import uuid
from typing import Any

from ._sdk import Model, require_sdk
from .history import History
from .toolbox import ROLES, agent_tools


def next_action(role: str, h: History) -> tuple[str, str | None, dict[str, Any]]:
    """``(thought, call name or None for the final answer, arguments)`` for ``role`` after history ``h``.

    The Orchestrator walks the registered tools in order (:mod:`.toolbox`): the first one due it calls if it
    holds it, else it hands off to the agent that does; with none due it answers with the plan. A specialist
    calls its first due tool, else hands back."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; choose from {ROLES}")
    for tool in agent_tools():
        if role != "orchestrator" and tool.holder != role:
            continue
        args = tool.due(h)
        if args is None:
            continue
        if tool.holder == role:
            return tool.thought(h), tool.name, args
        return tool.handoff_thought(h), f"transfer_to_{tool.holder}", {}
    if role != "orchestrator":
        own = [t for t in agent_tools() if t.holder == role]
        return (own[0].report_thought(h) if own else "Nothing to do; reporting back."), "transfer_to_orchestrator", {}
    q = h.observations["assess_quality"]
    e = h.observations["estimate_depth"]
    r = h.observations.get("restore_image")
    plan = {"restore": r["restored"] if r else None, "method": r["method"] if r else "none",
            "expert": e["expert"], "scale": e["scale"], "quality": q["primary"]}
    return json.dumps(plan), None, {}  # the final answer: the Orchestrator's output_type, PlanAnswer


def response(thought: str, call: str | None, arguments: dict[str, Any]) -> Any:
    """A ``ModelResponse`` with the thought as a message and (optionally) one function call."""
    from agents import ModelResponse, Usage
    from openai.types.responses import (
        ResponseFunctionToolCall,
        ResponseOutputMessage,
        ResponseOutputText,
    )

    out: list[Any] = [ResponseOutputMessage(
        id=f"msg_{uuid.uuid4().hex[:12]}", type="message", role="assistant", status="completed",
        content=[ResponseOutputText(type="output_text", text=thought, annotations=[])])]
    if call is not None:
        out.append(ResponseFunctionToolCall(id=f"fc_{uuid.uuid4().hex[:12]}", call_id=f"call_{uuid.uuid4().hex[:12]}",
                                            type="function_call", name=call, arguments=json.dumps(arguments),
                                            status="completed"))
    return ModelResponse(output=out, usage=Usage(), response_id=None)


class EmbeddedPolicyModel(Model):
    """The embedded backend for one agent ``role`` (see the module docstring)."""

    name = "embedded"

    def __init__(self, role: str) -> None:
        require_sdk()
        if role not in ROLES:
            raise ValueError(f"unknown role {role!r}; choose from {ROLES}")
        self.role = role

    async def get_response(self, system_instructions, input, model_settings, tools, output_schema, handoffs,
                           tracing, *, previous_response_id=None, conversation_id=None, prompt=None) -> Any:
        thought, call, args = next_action(self.role, History.read(input))
        offered = {t.name for t in tools} | {h.tool_name for h in handoffs}
        if call is not None and call not in offered:
            raise RuntimeError(f"embedded policy ({self.role}): {call} is not offered ({sorted(offered)})")
        return response(thought, call, args)

    def stream_response(self, *args: Any, **kwargs: Any):  # pragma: no cover - the pipeline never streams
        raise NotImplementedError("the embedded policy does not stream")
