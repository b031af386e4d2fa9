"""The embedded policy: a deterministic SDK ``Model`` that plays each agent's role with no server.

It reads the run's conversation (the same input items an LLM would get) and answers with one thought and one
call — a tool or a handoff — through the SDK's ordinary function-calling interface, so the frames, tools,
handoffs and trace are exactly those of an LLM run. The rules (the Orchestrator's plan, Fig. 1–2):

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

ROLES = ("orchestrator", "assessor", "augmenter", "estimator")


def next_action(role: str, h: History) -> tuple[str, str | None, dict[str, Any]]:
    """``(thought, call name or None for the final answer, arguments)`` for ``role`` after history ``h``."""
    frame = int(h.request.get("frame", 0))
    slam = bool(h.request.get("slam", False))
    mapping = bool(h.request.get("map", slam))
    q = h.observations.get("assess_quality")
    if role == "assessor":
        if q is None:
            return "I need the frame's quality before anything else.", "assess_quality", {"frame": frame}
        return f"Quality is {q['primary']} (severity {q['severity']}); reporting back.", "transfer_to_orchestrator", {}
    if role == "augmenter":
        if q is not None and q["primary"] != "clean" and not h.done("restore_image"):
            return (f"The frame shows {q['primary']} at severity {q['severity']}; restore it with the method "
                    "measured best for that kind.", "restore_image",
                    {"frame": frame, "degradation": q["primary"], "method": "auto"})
        return "Restoration done; reporting back.", "transfer_to_orchestrator", {}
    if role == "estimator":
        if not h.done("estimate_depth"):
            return "Let the router pick the depth expert and scale for this frame.", "estimate_depth", \
                {"frame": frame, "expert": "auto"}
        e = h.observations["estimate_depth"]
        return f"Depth from {e['expert']} at scale {e['scale']}; reporting back.", "transfer_to_orchestrator", {}
    if role != "orchestrator":
        raise ValueError(f"unknown role {role!r}; choose from {ROLES}")
    if q is None:
        return "A new segment: first find out what the camera sees.", "transfer_to_assessor", {}
    if q["primary"] != "clean" and not h.done("restore_image"):
        return f"The frame is degraded ({q['primary']}); the Augmenter restores it.", "transfer_to_augmenter", {}
    if not h.done("estimate_depth"):
        return "The image is ready; the Estimator routes it to a depth expert.", "transfer_to_estimator", {}
    if slam and not h.done("vo_step"):
        return "Depth is ready; track the camera.", "vo_step", {"frame": frame}
    if slam and mapping and not h.done("map_update"):
        return "Tracked; fuse the frame into the map.", "map_update", {"frame": frame}
    e = h.observations["estimate_depth"]
    r = h.observations.get("restore_image")
    plan = {"restore": r["restored"] if r else None, "method": r["method"] if r else "none",
            "expert": e["expert"], "scale": e["scale"], "quality": q["primary"]}
    return "Plan for this segment: " + json.dumps(plan), None, {}


def response(thought: str, call: str | None, arguments: dict[str, Any]) -> Any:
    """A ``ModelResponse`` with the thought as a message and (optionally) one function call."""
    from agents import ModelResponse, Usage
    from openai.types.responses import ResponseFunctionToolCall, ResponseOutputMessage, ResponseOutputText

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
