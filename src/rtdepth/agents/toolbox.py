"""The agents' tool registry: one :class:`AgentTool` record per tool — the one place to add a tool.

A record names the tool, its plain function ``fn(ctx: FrameContext, **arguments) -> observation dict`` (the
frame loop calls the same function), its description and arguments (JSON schema per argument; a callable
for choices read at build time, such as the registered degradation kinds), which agent holds it, when it is
offered (SLAM on, mapping on) and the embedded policy's rule (``due``: the arguments when the tool is due
after the conversation so far, else ``None``; plus the thoughts it says). From the table derive the SDK's
``FunctionTool`` objects (:func:`sdk_tools`), each agent's tools in :func:`rtdepth.agents.team.build_agents`
and the embedded policy's next action (:func:`rtdepth.agents.policy.next_action`): the Orchestrator walks
the tools in table order — its own it calls, another agent's it hands off for — and a specialist calls its
due tool or hands back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from ..perception import METHODS, kind_names
from ..utils import Registry
from . import tools as T
from .history import History

#: the agents (MAV-SLAM Fig. 1): the Orchestrator and the specialists it hands off to
ROLES = ("orchestrator", "assessor", "augmenter", "estimator")

Params = Mapping[str, Mapping[str, Any]]


@dataclass(frozen=True)
class AgentTool:
    """One tool: ``params`` maps each argument to its JSON schema (``description``, ``type`` or ``enum``,
    optional ``default``), or is a callable returning that mapping when the tools are built."""

    name: str
    fn: Callable[..., dict[str, Any]]
    description: str
    params: Params | Callable[[], Params]
    holder: str
    due: Callable[[History], dict[str, Any] | None]
    thought: Callable[[History], str]
    handoff_thought: Callable[[History], str] = lambda h: "Hand off to the agent that holds the next tool."
    report_thought: Callable[[History], str] = lambda h: "Done; reporting back."
    needs_slam: bool = False
    needs_map: bool = False

    def __post_init__(self) -> None:
        if self.holder not in ROLES:
            raise ValueError(f"tool {self.name!r}: holder must be one of {ROLES}, got {self.holder!r}")

    def offered(self, slam: bool, mapping: bool) -> bool:
        """Whether the tool is given to its agent in a run with ``slam`` / ``mapping``."""
        return (slam or not self.needs_slam) and (mapping or not self.needs_map)

    def schema(self) -> dict[str, Any]:
        """The strict JSON schema of the arguments (every argument required, as the SDK's strict mode wants)."""
        params = self.params() if callable(self.params) else self.params
        props = {k: {"title": k.replace("_", " ").title(), **v} for k, v in params.items()}
        return {"additionalProperties": False, "properties": props, "required": list(props),
                "title": f"{self.name}_args", "type": "object"}


#: the tools, in the Orchestrator's order
_TOOLS: Registry[AgentTool] = Registry("agent tool")
#: ``register_tool(tool)`` appends a tool; ``unregister_tool(name)`` drops one; ``with registered(tool):``
#: registers inside the block only; ``agent_tools()`` the records in order, ``tool_names()`` their names
register_tool = _TOOLS.add
unregister_tool = _TOOLS.remove
registered = _TOOLS.registered
agent_tools = _TOOLS.records
tool_names = _TOOLS.names


def held_by(role: str, slam: bool, mapping: bool) -> list[AgentTool]:
    """The tools ``role`` holds in a run with ``slam`` / ``mapping``."""
    return [t for t in _TOOLS.records() if t.holder == role and t.offered(slam, mapping)]


def _invoker(tool: AgentTool) -> Callable[[Any, str], Any]:
    async def invoke(ctx: Any, arguments: str) -> str:
        try:
            args = json.loads(arguments or "{}")
        except ValueError as err:
            return json.dumps({"error": f"{tool.name}: arguments are not JSON ({err})"})
        if not isinstance(args, dict):
            return json.dumps({"error": f"{tool.name}: arguments must be a JSON object"})
        return T.observe(tool.fn, ctx.context, **args)

    return invoke


def _sdk_tools() -> dict[str, Any]:
    from agents import FunctionTool

    return {t.name: FunctionTool(name=t.name, description=t.description, params_json_schema=t.schema(),
                                 on_invoke_tool=_invoker(t), strict_json_schema=True) for t in _TOOLS.records()}


class _Cached:
    """``sdk_tools()``: the SDK ``FunctionTool`` per registered tool, rebuilt when the tools or the degradation
    kinds (the ``restore_image`` choices) change."""

    def __init__(self) -> None:
        self._key: tuple[Any, ...] | None = None
        self._value: dict[str, Any] = {}

    def __call__(self) -> dict[str, Any]:
        key = (_TOOLS.records(), kind_names())
        if key != self._key:
            self._value, self._key = _sdk_tools(), key
        return self._value


sdk_tools = _Cached()


# --- the shipped tools (MAV-SLAM Fig. 1-2) ----------------------------------------------------------------
_FRAME = {"frame": {"description": "index of the current frame.", "type": "integer"}}


def _frame(h: History) -> dict[str, Any]:
    return {"frame": int(h.request.get("frame", 0))}


def _quality(h: History) -> dict[str, Any] | None:
    return h.observations.get("assess_quality")


def _slam(h: History) -> bool:
    return bool(h.request.get("slam", False))


def _degraded(h: History) -> bool:
    q = _quality(h)
    return q is not None and q["primary"] != "clean"


def _restore_params() -> Params:
    return {"frame": _FRAME["frame"],
            "degradation": {"description": "the degradation to remove (as reported by assess_quality).",
                            "enum": list(kind_names()), "type": "string"},
            "method": {"default": "auto", "description": "restoration method: auto (best measured per kind), "
                       "classical, learned or none.", "enum": list(METHODS), "type": "string"}}


SHIPPED: tuple[AgentTool, ...] = (
    AgentTool(
        "assess_quality", T.assess_quality,
        "Assess the image quality of a frame (degradation class, severity 0-5, quality score in [0,1]).",
        _FRAME, "assessor", due=lambda h: _frame(h) if _quality(h) is None else None,
        thought=lambda h: "I need the frame's quality before anything else.",
        handoff_thought=lambda h: "A new segment: first find out what the camera sees.",
        report_thought=lambda h: f"Quality is {_quality(h)['primary']} (severity {_quality(h)['severity']}); "
                                 "reporting back."),
    AgentTool(
        "restore_image", T.restore_image, "Restore a degraded frame before depth estimation.", _restore_params,
        "augmenter",
        due=lambda h: ({**_frame(h), "degradation": _quality(h)["primary"], "method": "auto"}
                       if _degraded(h) and not h.done("restore_image") else None),
        thought=lambda h: (f"The frame shows {_quality(h)['primary']} at severity {_quality(h)['severity']}; "
                           "restore it with the method measured best for that kind."),
        handoff_thought=lambda h: f"The frame is degraded ({_quality(h)['primary']}); the Augmenter restores it.",
        report_thought=lambda h: "Restoration done; reporting back."),
    AgentTool(
        "estimate_depth", T.estimate_depth,
        "Estimate metric depth for the (restored) frame with a routed depth expert.",
        {**_FRAME, "expert": {"default": "auto", "description": "'auto' lets the learned router pick the expert "
                              "and scale; or an expert name.", "type": "string"}}, "estimator",
        due=lambda h: {**_frame(h), "expert": "auto"} if not h.done("estimate_depth") else None,
        thought=lambda h: "Let the router pick the depth expert and scale for this frame.",
        handoff_thought=lambda h: "The image is ready; the Estimator routes it to a depth expert.",
        report_thought=lambda h: (f"Depth from {h.observations['estimate_depth']['expert']} at scale "
                                  f"{h.observations['estimate_depth']['scale']}; reporting back.")),
    AgentTool(
        "vo_step", T.vo_step,
        "Track the camera for this frame (visual odometry on the restored image and estimated depth).",
        _FRAME, "orchestrator", due=lambda h: _frame(h) if _slam(h) and not h.done("vo_step") else None,
        thought=lambda h: "Depth is ready; track the camera.", needs_slam=True),
    AgentTool(
        "map_update", T.map_update, "Fuse the tracked frame into the 3D map (TSDF).", _FRAME, "orchestrator",
        due=lambda h: (_frame(h) if _slam(h) and bool(h.request.get("map", _slam(h))) and not h.done("map_update")
                       else None),
        thought=lambda h: "Tracked; fuse the frame into the map.", needs_slam=True, needs_map=True),
)

for _tool in SHIPPED:
    register_tool(_tool)
