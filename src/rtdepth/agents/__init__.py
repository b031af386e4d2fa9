"""MAV-SLAM agents (§3–4.1, Figs. 1–2): Orchestrator, Assessor, Augmenter, Estimator on the OpenAI Agents SDK.

- :class:`Team` — the four agents with handoffs; ``decide(ctx, reason) -> Plan`` is one SDK run; backends:
  the embedded deterministic policy (:class:`EmbeddedPolicyModel`, offline) or any OpenAI-compatible
  chat-completions server (``llm=(base_url, model)``) with per-decision fallback to the embedded policy;
- tools (:mod:`.tools`): ``assess_quality``, ``restore_image``, ``estimate_depth``, ``vo_step``,
  ``map_update`` — the real perception / route / slam functions with typed arguments;
- :class:`Perceiver` — the frame loop: decisions per segment (:class:`SegmentRule`), the plan reused between;
- :class:`TraceWriter` + :class:`TraceHooks` — the JSONL trace from the SDK's run hooks;
- :func:`perceive` (:mod:`.run`) — a whole input to ``OUT/``.
"""

from .backends import DecisionState, FallbackModel, check_response, llm_model
from .plan import Plan, SegmentRule
from .policy import EmbeddedPolicyModel, next_action
from .team import Team, build_agents
from .tools import FrameContext, ToolError
from .trace import TraceHooks, TraceWriter
from .pipeline import FrameRecord, Perceiver, depth_errors

__all__ = ["DecisionState", "EmbeddedPolicyModel", "FallbackModel", "FrameContext", "FrameRecord", "Perceiver",
           "Plan", "SegmentRule", "Team", "ToolError", "TraceHooks", "TraceWriter", "build_agents",
           "check_response", "depth_errors", "llm_model", "next_action"]
